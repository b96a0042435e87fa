//! Offline fusion: one pass over a recording's events and frames in time order feeds the methods asked
//! for, and a readout at any time gives each method's polarization on the macro-pixel grid:
//! - `frames`: the latest APS frame (what a plain polarization camera gives);
//! - `cf`: the complementary filter on the raw mosaic;
//! - `e2p`: E2P on the events since the previous readout (one recurrent step per readout);
//! - `arbiter`: the frames, the filter, E2P (and FireNet when it runs) blended per macro-pixel by the
//!   [`Arbiter`], with weights from each one's measured error against every new frame, per region and
//!   regime of motion (still regions take the frame side, whatever E2P forgets);
//! - `firenet`: the Polarization FireNet baseline on the same windows as E2P (needs its weights).
//!
//! Work a method does not need is skipped: without `cf` or `arbiter` no filter runs, without `e2p` or
//! `arbiter` no network. [`grid`] runs a whole recording on a regular readout grid, resumable from
//! checkpoints (`checkpoint` saves and restores a fuser).

use crate::reconstruct::Reconstructor;
use polfuse_e2p::nets::e2p::E2p;
use polfuse_e2p::nets::firenet::PolarizationFireNet;
use polfuse_fusion::arbiter::Planes;
use polfuse_fusion::background_activity::BackgroundActivityFilter;
use polfuse_fusion::polarization_readout::{filter_polarization, frame_polarization};
use polfuse_fusion::{Arbiter, ArbiterConfig, Candidate, CfConfig, ComplementaryFilter};
use polfuse_io::{EventBatch, Frame, PolarizationImage, SensorGeometry, StokesConvention};
use std::fmt;
use std::str::FromStr;
use std::time::{Duration, Instant};

mod checkpoint;

/// Why `fuse` and `reconstruct` refuse a recording without a polarizer mosaic.
pub const NO_MOSAIC: &str = "the mosaic is 'none' (a plain DAVIS, or --mosaic none): polarization needs the \
     2x2 polarizer layout; for a polarization camera give it with --mosaic e2p|jaer|erwv|a,b,c,d (intensity \
     alone: `polfuse eval` and `polfuse calibrate` take --mosaic none)";

pub mod at_frames;
pub mod at_times;
pub mod grid;

pub use at_frames::run_at_frames;
pub use at_times::run_at_times;
pub use grid::{run_grid, GridState};

/// When a run over a recording reads the methods out.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Readouts {
    /// On a regular grid of `every_us` ([`run_grid`]): through `start_us` when given (the readouts at
    /// or after the first item), else from the first item on.
    Every {
        /// The interval, µs.
        every_us: i64,
        /// A time on the grid, µs.
        start_us: Option<i64>,
    },
    /// At every frame's timestamp, before the frame is taken ([`run_at_frames`]).
    AtFrames,
    /// At these times, µs, increasing ([`run_at_times`]).
    At(std::sync::Arc<[i64]>),
}

impl Readouts {
    /// From a `--every` value: a duration, or `between-frames` (also written `frames`).
    pub fn from_spec(spec: polfuse_io::window::WindowSpec) -> crate::Result<Self> {
        use polfuse_io::window::WindowSpec;
        match spec {
            WindowSpec::Duration(us) => Ok(Readouts::Every {
                every_us: us,
                start_us: None,
            }),
            WindowSpec::BetweenFrames => Ok(Readouts::AtFrames),
            WindowSpec::EventCount(_) => crate::bail!(
                "--every must be a duration such as 50ms or 20000us, or frames (at every frame's timestamp)"
            ),
        }
    }
}

/// [`run_grid`] or [`run_at_frames`], as `readouts` says.
pub fn run<E: From<crate::Error>>(
    rec: &mut polfuse_io::format::Recording,
    fuser: &mut Fuser,
    readouts: Readouts,
    seconds: Option<f64>,
    resume: Option<GridState>,
    on: impl FnMut(Readout, &Fuser, &GridState) -> Result<(), E>,
) -> Result<usize, E> {
    match readouts {
        Readouts::Every { every_us, start_us } => run_grid(rec, fuser, every_us, start_us, seconds, resume, on),
        Readouts::AtFrames => run_at_frames(rec, fuser, seconds, resume, on),
        Readouts::At(times) => run_at_times(rec, fuser, &times, seconds, resume, on),
    }
}

/// A fusion method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Method {
    /// The latest APS frame's polarization (what a plain polarization camera gives).
    Frames,
    /// The complementary filter on the raw mosaic.
    Cf,
    /// E2P on the events since the previous readout.
    E2p,
    /// The arbiter's blend of the frames, the filter and the networks.
    Arbiter,
    /// The Polarization FireNet baseline (needs its weights).
    FireNet,
}

impl Method {
    /// Every method, in the order of the command line's documentation.
    pub const ALL: [Method; 5] = [
        Method::Frames,
        Method::Cf,
        Method::E2p,
        Method::Arbiter,
        Method::FireNet,
    ];

    /// What runs without extra weights: everything but Polarization FireNet.
    pub const DEFAULT: [Method; 4] = [Method::Frames, Method::Cf, Method::E2p, Method::Arbiter];

    /// The method's name on the command line and in outputs.
    pub fn name(self) -> &'static str {
        match self {
            Method::Frames => "frames",
            Method::Cf => "cf",
            Method::E2p => "e2p",
            Method::Arbiter => "arbiter",
            Method::FireNet => "firenet",
        }
    }

    /// Whether the method needs APS frames.
    pub fn needs_frames(self) -> bool {
        !matches!(self, Method::E2p | Method::FireNet)
    }

    /// Whether the method needs the E2P network.
    pub fn needs_network(self) -> bool {
        matches!(self, Method::E2p | Method::Arbiter)
    }

    /// Whether the method needs the complementary filter.
    pub fn needs_filter(self) -> bool {
        matches!(self, Method::Cf | Method::Arbiter)
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Method::ALL
            .into_iter()
            .find(|m| m.name() == s.trim())
            .ok_or_else(|| format!("unknown method '{s}' (frames, cf, e2p, arbiter, firenet)"))
    }
}

/// Time spent in each part of the fusion, for run time against error.
#[derive(Debug, Clone, Copy, Default)]
pub struct Costs {
    /// Frame baseline: polarization of the latest frame at each readout.
    pub frames: Duration,
    /// Complementary filter: events, frames and readouts.
    pub filter: Duration,
    /// E2P: voxel grids and steps.
    pub network: Duration,
    /// Polarization FireNet: its four channel sequences.
    pub firenet: Duration,
    /// The arbiter's own work: activity traces, scoring the candidates at each frame (the filter's
    /// readout there included), blending.
    pub arbiter: Duration,
}

impl Costs {
    /// What a method costs on its own (the arbiter needs the filter and the network).
    pub fn of(&self, m: Method) -> Duration {
        match m {
            Method::Frames => self.frames,
            Method::Cf => self.filter,
            Method::E2p => self.network,
            Method::Arbiter => self.filter + self.network + self.arbiter,
            Method::FireNet => self.firenet,
        }
    }
}

/// The arbiter's [`Planes`] of the candidates' latest estimates: the frame baseline's by its frame's
/// timestamp, the networks' until their next step (None: not computed since), the filter's of its
/// latest readout.
#[derive(Debug, Default)]
struct PlaneCache {
    frames: Option<(i64, Planes)>,
    e2p: Option<Planes>,
    firenet: Option<Planes>,
    cf: Planes,
}

impl PlaneCache {
    /// Brings the cached planes up to the estimates given.
    fn refresh(
        &mut self,
        frames: Option<&(i64, PolarizationImage)>,
        e2p: Option<&PolarizationImage>,
        firenet: Option<&PolarizationImage>,
    ) {
        if let Some((ts, img)) = frames {
            if self.frames.as_ref().is_none_or(|(t, _)| t != ts) {
                self.frames = Some((*ts, Planes::of(img)));
            }
        }
        for (cache, img) in [(&mut self.e2p, e2p), (&mut self.firenet, firenet)] {
            if let (None, Some(img)) = (&cache, img) {
                *cache = Some(Planes::of(img));
            }
        }
    }

    /// The planes in the arbiter's order; `None` where `present` says the estimate is absent.
    fn in_order<'a>(&'a self, present: &[bool], candidates: &[Candidate]) -> Vec<Option<&'a Planes>> {
        candidates
            .iter()
            .zip(present)
            .map(|(c, &p)| {
                if !p {
                    return None;
                }
                match c {
                    Candidate::Frames => self.frames.as_ref().map(|(_, p)| p),
                    Candidate::Filter => Some(&self.cf),
                    Candidate::E2p => self.e2p.as_ref(),
                    Candidate::FireNet => self.firenet.as_ref(),
                }
            })
            .collect()
    }
}

/// The methods' state over one recording: feed it events and frames in time order, read it out at any
/// time.
///
/// ```
/// use polfuse_io::{Event, EventBatch, Frame, MosaicLayout, SensorGeometry};
/// use polfuse_pipeline::fuse::{Fuser, FuserConfig, Method};
///
/// let g = SensorGeometry { width: 8, height: 6 };
/// let mut fuser = Fuser::new(g, MosaicLayout::E2P, FuserConfig::default())?;
/// fuser.frame(Frame::new(8, 6, 10, 0, 1000, vec![300; 48])?)?;
/// let mut events = EventBatch::new();
/// events.push(Event { t: 2000, x: 3, y: 2, polarity: true });
/// fuser.events(&events)?;
/// let r = fuser.readout(3000, true)?;
/// assert_eq!(r.images.len(), 2);
/// assert_eq!((r.images[1].0, r.images[1].1.width), (Method::Cf, 4));
/// # Ok::<(), polfuse_pipeline::Error>(())
/// ```
pub struct Fuser {
    geometry: SensorGeometry,
    mosaic: polfuse_io::MosaicLayout,
    methods: Vec<Method>,
    cf: Option<ComplementaryFilter>,
    net: Option<Reconstructor>,
    firenet: Option<Reconstructor>,
    firenet_out: Option<PolarizationImage>,
    /// The frame baseline of the latest frame (by its timestamp).
    frames_out: Option<(i64, PolarizationImage)>,
    arbiter: Option<Arbiter>,
    latest: Option<Frame>,
    /// Events since the previous readout (the network's next window).
    window: EventBatch,
    e2p_out: Option<PolarizationImage>,
    scratch: Vec<f32>,
    weights: Vec<f32>,
    /// The arbiter's planes of each candidate's latest estimate, computed once per estimate.
    planes: PlaneCache,
    costs: Costs,
    /// Background-activity filter of the events that the networks and the arbiter's activity see
    /// (the complementary filter sees every event), and its output buffer.
    noise: Option<BackgroundActivityFilter>,
    denoised: EventBatch,
    /// Where E2P is computed, and the network steps taken (the mask's exploration clock).
    e2p_mask: Option<E2pMask>,
    steps: u64,
}

/// One readout: an image per requested method, in the order asked for.
#[derive(Debug, Clone)]
pub struct Readout {
    /// Position among the readouts with images (set by [`run_grid`]; 0 from [`Fuser::readout`]).
    pub index: usize,
    /// The readout's time, µs.
    pub t_us: i64,
    /// Each requested method's estimate on the macro-pixel grid.
    pub images: Vec<(Method, PolarizationImage)>,
    /// Events in the network's window, and its tiles computed / in all (0, 0 without a network).
    pub events: usize,
    /// Tiles the network computed, and tiles in all.
    pub tiles: (usize, usize),
    /// With the arbiter: E2P's polarization weight per macro-pixel (0 = none of E2P, 1 = E2P alone).
    pub arbiter_weights: Option<Vec<f32>>,
    /// With the arbiter: every candidate's polarization weight per macro-pixel, in the order of
    /// [`Fuser::arbiter_candidates`] (candidate-major planes of the macro grid).
    pub candidate_weights: Option<Vec<f32>>,
}

/// What a [`Fuser`] runs, and how. `Default` runs the frames and the complementary filter, which need
/// no weights; add the networks for `e2p`, `arbiter` and `firenet`:
///
/// ```
/// use polfuse_pipeline::fuse::{FuserConfig, Method};
/// let config = FuserConfig {
///     methods: Method::DEFAULT.to_vec(),
///     e2p: Some(polfuse_pipeline::reconstruct::shipped_e2p()?),
///     ..FuserConfig::default()
/// };
/// assert!(config.e2p.is_some());
/// # Ok::<(), polfuse_pipeline::Error>(())
/// ```
pub struct FuserConfig {
    /// The methods to read out, in the order of [`Readout::images`].
    pub methods: Vec<Method>,
    /// The complementary filter's settings (its mosaic is the recording's).
    pub filter: CfConfig,
    /// The arbiter's settings.
    pub arbiter: ArbiterConfig,
    /// E2P's weights: needed for `e2p` and `arbiter`.
    pub e2p: Option<E2p>,
    /// Polarization FireNet's weights: needed for `firenet`.
    pub firenet: Option<PolarizationFireNet>,
    /// A background-activity filter of this window, µs, on the events the networks and the arbiter's
    /// activity see ([`Fuser::with_noise_filter`]).
    pub noise_window_us: Option<i64>,
    /// With the arbiter: E2P computes only the tiles where the arbiter gave it weight at the previous
    /// readout (None: every tile, as the settings of its sparsity say).
    pub e2p_mask: Option<E2pMask>,
}

/// Where E2P is computed when the arbiter decides: the 16x16-macro-pixel tiles whose largest E2P
/// weight at the previous readout reached `min_weight` (grown by E2P's halo), and every tile at every
/// `explore_every`-th step, so that a region E2P left can win it back. A tile left out keeps E2P's
/// state and output there, and the arbiter scores that output against the next frame as it scores any
/// estimate: what it would blend is what it measures. A checkpoint holds the mask's clock and inputs
/// but not the intermediates that left-out tiles keep, so the first step after a resume computes every
/// tile: a resume is exact when that step explores anyway ([`Fuser::resumes_exactly_here`], which
/// `fuse` waits for), and otherwise close to the uninterrupted run, not the same bytes.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct E2pMask {
    /// The E2P weight a tile needs somewhere to be computed.
    pub min_weight: f32,
    /// Every this many network steps, every tile is computed (at least 1).
    pub explore_every: u64,
}

impl Default for E2pMask {
    fn default() -> Self {
        Self {
            min_weight: 0.02,
            explore_every: 8,
        }
    }
}

impl Default for FuserConfig {
    fn default() -> Self {
        Self {
            methods: vec![Method::Frames, Method::Cf],
            filter: CfConfig::default(),
            arbiter: ArbiterConfig::default(),
            e2p: None,
            firenet: None,
            noise_window_us: None,
            e2p_mask: None,
        }
    }
}

impl Fuser {
    /// A fuser of a sensor of `geometry` behind the polarizer `mosaic`. Errors when no method is asked
    /// for, the mosaic is not a polarizer layout, or a method's weights are missing.
    pub fn new(geometry: SensorGeometry, mosaic: polfuse_io::MosaicLayout, config: FuserConfig) -> crate::Result<Self> {
        let FuserConfig {
            methods,
            filter: cf,
            arbiter,
            e2p: net,
            firenet,
            noise_window_us,
            e2p_mask,
        } = config;
        if let Some(m) = e2p_mask {
            crate::ensure!(
                m.explore_every >= 1 && m.min_weight.is_finite() && (0.0..=1.0).contains(&m.min_weight),
                "the E2P mask needs a weight in [0, 1] and a step count of at least 1, not {} and {}",
                m.min_weight,
                m.explore_every
            );
        }
        let methods = methods.as_slice();
        crate::ensure!(!methods.is_empty(), "no method asked for");
        crate::ensure!(matches!(mosaic, polfuse_io::MosaicLayout::Polarized(_)), "{NO_MOSAIC}");
        let wants = |m: &[Method]| methods.iter().any(|x| m.contains(x));
        let needs_net = methods.iter().any(|m| m.needs_network());
        crate::ensure!(!needs_net || net.is_some(), "e2p and arbiter need E2P weights");
        let needs_firenet = wants(&[Method::FireNet]);
        crate::ensure!(
            !needs_firenet || firenet.is_some(),
            "firenet needs the FireNet weights (firenet_1000.pth.tar)"
        );
        let fuser = Self {
            geometry,
            mosaic,
            methods: methods.to_vec(),
            cf: if methods.iter().any(|m| m.needs_filter()) {
                Some(ComplementaryFilter::new(geometry, cf)?)
            } else {
                None
            },
            net: if needs_net { net.map(Reconstructor::e2p) } else { None },
            firenet: if needs_firenet {
                firenet.map(Reconstructor::firenet)
            } else {
                None
            },
            firenet_out: None,
            frames_out: None,
            arbiter: if wants(&[Method::Arbiter]) {
                let mut c = vec![Candidate::Frames, Candidate::Filter, Candidate::E2p];
                if needs_firenet {
                    c.push(Candidate::FireNet);
                }
                Some(Arbiter::new(geometry, mosaic, &c, arbiter)?)
            } else {
                None
            },
            latest: None,
            window: EventBatch::new(),
            e2p_out: None,
            scratch: Vec::new(),
            weights: Vec::new(),
            planes: PlaneCache::default(),
            costs: Costs::default(),
            noise: None,
            denoised: EventBatch::new(),
            e2p_mask,
            steps: 0,
        };
        Ok(match noise_window_us {
            Some(us) => fuser.with_noise_filter(us),
            None => fuser,
        })
    }

    /// Filters the events that E2P, FireNet and the arbiter's activity traces see with a
    /// background-activity filter of `window_us` (sensor noise is isolated in space and time); the
    /// complementary filter still sees every event.
    /// The filter also drops the events of the hot pixels that the complementary filter's thresholds
    /// list (a calibration finds them).
    pub fn with_noise_filter(mut self, window_us: i64) -> Self {
        let hot = self.cf.as_ref().map_or(&[][..], |c| &c.config().thresholds.hot_pixels);
        self.noise = Some(BackgroundActivityFilter::new(self.geometry, window_us).with_hot_pixels(hot));
        self
    }

    /// True when a checkpoint taken now resumes to the uninterrupted run's outputs as far as the E2P
    /// mask goes: without a mask always; with one when the next network step explores every tile,
    /// which is what a restored E2P computes on its first step (the checkpoint does not hold the
    /// intermediates that masked tiles keep). `fuse` delays a due checkpoint to such a readout.
    pub fn resumes_exactly_here(&self) -> bool {
        self.net.is_none() || self.e2p_mask.is_none_or(|m| self.steps.is_multiple_of(m.explore_every))
    }

    /// Hot pixels whose events the noise filter drops (0 without one).
    pub fn hot_pixel_count(&self) -> usize {
        self.noise.as_ref().map_or(0, BackgroundActivityFilter::hot_pixel_count)
    }

    /// Events passed and dropped by the noise filter so far (None without one).
    pub fn noise_counts(&self) -> Option<(u64, u64)> {
        self.noise.as_ref().map(BackgroundActivityFilter::counts)
    }

    /// True once a frame arrived (the frame-based methods have an estimate).
    pub fn has_frame(&self) -> bool {
        self.latest.is_some()
    }

    /// Time spent so far, per part.
    pub fn costs(&self) -> Costs {
        self.costs
    }

    /// The arbiter's candidates, in the order of [`Readout::candidate_weights`] (empty without it).
    pub fn arbiter_candidates(&self) -> &[Candidate] {
        self.arbiter.as_ref().map_or(&[], |a| a.candidates())
    }

    /// The frame baseline of the latest frame, computed once per frame.
    fn frames_image(&mut self) -> crate::Result<Option<&PolarizationImage>> {
        let Some(f) = &self.latest else { return Ok(None) };
        if self.frames_out.as_ref().is_none_or(|(ts, _)| *ts != f.timestamp_us) {
            let started = Instant::now();
            let img = frame_polarization(f, self.mosaic, StokesConvention::E2p)?;
            self.costs.frames += started.elapsed();
            self.frames_out = Some((f.timestamp_us, img));
        }
        Ok(self.frames_out.as_ref().map(|(_, img)| img))
    }

    /// The candidates' estimates in the arbiter's order: frames, filter, E2P (, FireNet).
    fn estimates<'a>(
        frames: Option<&'a PolarizationImage>,
        cf: Option<&'a PolarizationImage>,
        e2p: Option<&'a PolarizationImage>,
        firenet: Option<&'a PolarizationImage>,
        candidates: &[Candidate],
    ) -> Vec<Option<&'a PolarizationImage>> {
        candidates
            .iter()
            .map(|c| match c {
                Candidate::Frames => frames,
                Candidate::Filter => cf,
                Candidate::E2p => e2p,
                Candidate::FireNet => firenet,
            })
            .collect()
    }

    /// Whether any requested method needs frames.
    pub fn needs_frames(&self) -> bool {
        self.methods.iter().any(|m| m.needs_frames())
    }

    /// Events in time order (after everything fed so far).
    pub fn events(&mut self, b: &EventBatch) -> crate::Result<()> {
        if let Some(cf) = &mut self.cf {
            if cf.has_frame() {
                let t = Instant::now();
                cf.events(b)?;
                self.costs.filter += t.elapsed();
            }
        }
        let mut denoised = std::mem::take(&mut self.denoised);
        let b = match &mut self.noise {
            Some(f) => {
                denoised.clear();
                f.filter_into(b, &mut denoised);
                &denoised
            }
            None => b,
        };
        if let Some(a) = &mut self.arbiter {
            let t = Instant::now();
            a.events(b)?;
            self.costs.arbiter += t.elapsed();
        }
        if self.net.is_some() || self.firenet.is_some() {
            let t = Instant::now();
            self.window.extend_from(b);
            self.costs.network += t.elapsed();
        }
        self.denoised = denoised;
        Ok(())
    }

    /// A frame, after the events up to its timestamp.
    pub fn frame(&mut self, f: Frame) -> crate::Result<()> {
        if self.arbiter.is_some() {
            // The evidence: every candidate at this frame's time, before any has seen it (the frame
            // baseline from its cache, borrowed beside the arbiter rather than copied).
            self.frames_image()?;
            let started = Instant::now();
            // The filter's planes straight from its linear readout: the evidence needs no angles.
            let cf_ready = match &self.cf {
                Some(cf) if cf.has_frame() => {
                    cf.readout_linear_deadband(f.timestamp_us, 1.0 / 255.0, &mut self.scratch)?;
                    self.planes
                        .cf
                        .set_from_mosaic(&self.scratch, self.geometry, self.mosaic)?;
                    true
                }
                _ => false,
            };
            self.planes.refresh(
                self.frames_out.as_ref(),
                self.e2p_out.as_ref(),
                self.firenet_out.as_ref(),
            );
            let a = self.arbiter.as_mut().expect("checked");
            let present: Vec<bool> = a
                .candidates()
                .iter()
                .map(|c| match c {
                    Candidate::Frames => self.frames_out.is_some(),
                    Candidate::Filter => cf_ready,
                    Candidate::E2p => self.e2p_out.is_some(),
                    Candidate::FireNet => self.firenet_out.is_some(),
                })
                .collect();
            a.observe_planes(&f, &self.planes.in_order(&present, a.candidates()))?;
            self.costs.arbiter += started.elapsed();
        }
        if let Some(cf) = &mut self.cf {
            let t = Instant::now();
            cf.frame(&f)?;
            self.costs.filter += t.elapsed();
        }
        self.latest = Some(f);
        Ok(())
    }

    /// Every requested method's estimate at `t` (none before the first frame when a method needs
    /// frames). With `step_network`, the network first takes the events since its previous step;
    /// otherwise its last output is reused.
    pub fn readout(&mut self, t: i64, step_network: bool) -> crate::Result<Readout> {
        let (mut events, mut tiles) = (0, (0, 0));
        if step_network {
            events = self.window.len();
            if let Some(net) = &mut self.net {
                let started = Instant::now();
                if let Some(m) = self.e2p_mask {
                    let explore = self.steps.is_multiple_of(m.explore_every);
                    net.want_tiles(if explore {
                        None
                    } else {
                        e2p_tiles(&self.weights, self.arbiter.as_ref(), self.geometry, m)
                    });
                }
                self.steps += 1;
                let r = net.step(&self.window, self.geometry)?;
                self.costs.network += started.elapsed();
                tiles = r.tiles;
                self.e2p_out = Some(r.image);
                self.planes.e2p = None;
            }
            if let Some(net) = &mut self.firenet {
                let started = Instant::now();
                let r = net.step(&self.window, self.geometry)?;
                self.costs.firenet += started.elapsed();
                self.firenet_out = Some(r.image);
                self.planes.firenet = None;
            }
            self.window.clear();
        }
        if self.needs_frames() && !self.has_frame() {
            // Nothing to show before the first frame; the network still took its step.
            return Ok(Readout {
                index: 0,
                t_us: t,
                images: Vec::new(),
                events,
                tiles,
                arbiter_weights: None,
                candidate_weights: None,
            });
        }
        let started = Instant::now();
        let cf_image = match &self.cf {
            Some(cf) if cf.has_frame() => Some(filter_polarization(cf, t, StokesConvention::E2p, &mut self.scratch)?),
            _ => None,
        };
        self.costs.filter += started.elapsed();
        let (mw, mh) = self.geometry.macro_size();
        let mut images = Vec::with_capacity(self.methods.len());
        let (mut arbiter_weights, mut candidate_weights) = (None, None);
        let frames_image = if self
            .methods
            .iter()
            .any(|m| matches!(m, Method::Frames | Method::Arbiter))
        {
            self.frames_image()?.cloned()
        } else {
            None
        };
        for &m in &self.methods {
            let img = match m {
                Method::Frames => frames_image
                    .clone()
                    .ok_or_else(|| crate::Error::Invalid(format!("frames: no frame before {t} µs")))?,
                Method::Cf => cf_image
                    .clone()
                    .ok_or_else(|| crate::Error::Invalid(format!("cf: no frame before {t} µs")))?,
                Method::E2p => self.e2p_out.clone().unwrap_or_else(|| PolarizationImage::zeros(mw, mh)),
                Method::FireNet => self
                    .firenet_out
                    .clone()
                    .unwrap_or_else(|| PolarizationImage::zeros(mw, mh)),
                Method::Arbiter => {
                    let a = self.arbiter.as_ref().expect("the arbiter runs when asked for");
                    crate::ensure!(cf_image.is_some(), "arbiter: no frame before {t} µs");
                    let est = Self::estimates(
                        frames_image.as_ref(),
                        cf_image.as_ref(),
                        self.e2p_out.as_ref(),
                        self.firenet_out.as_ref(),
                        a.candidates(),
                    );
                    let started = Instant::now();
                    // The filter's planes from its linear readout, still in `scratch`.
                    self.planes
                        .cf
                        .set_from_mosaic(&self.scratch, self.geometry, self.mosaic)?;
                    self.planes.refresh(
                        self.frames_out.as_ref(),
                        self.e2p_out.as_ref(),
                        self.firenet_out.as_ref(),
                    );
                    let present: Vec<bool> = est.iter().map(Option::is_some).collect();
                    let planes = self.planes.in_order(&present, a.candidates());
                    let both: Vec<_> = est.iter().zip(&planes).map(|(e, p)| e.zip(*p)).collect();
                    let mut out = PolarizationImage::zeros(mw, mh);
                    a.blend_planes(t, &both, &mut self.weights, &mut out)?;
                    self.costs.arbiter += started.elapsed();
                    let e2p = a
                        .candidates()
                        .iter()
                        .position(|&c| c == Candidate::E2p)
                        .expect("E2P is a candidate");
                    let n = mw * mh;
                    arbiter_weights = Some(self.weights[e2p * n..(e2p + 1) * n].to_vec());
                    candidate_weights = Some(self.weights.clone());
                    out
                }
            };
            images.push((m, img));
        }
        Ok(Readout {
            index: 0,
            t_us: t,
            images,
            events,
            tiles,
            arbiter_weights,
            candidate_weights,
        })
    }
}

/// The E2P tiles (16x16 macro-pixels, row-major) whose largest E2P weight in `weights` (the last
/// blend's, candidate-major planes) reaches the mask's; None before the first blend.
fn e2p_tiles(weights: &[f32], arbiter: Option<&Arbiter>, g: SensorGeometry, m: E2pMask) -> Option<Vec<bool>> {
    use polfuse_e2p::engine::tiles::TILE;
    let a = arbiter?;
    let e2p = a.candidates().iter().position(|&c| c == Candidate::E2p)?;
    let (mw, mh) = g.macro_size();
    let n = mw * mh;
    let plane = weights.get(e2p * n..(e2p + 1) * n)?;
    let (gy, gx) = polfuse_e2p::nets::e2p::E2pState::tile_grid(g.height as usize, g.width as usize);
    let mut wanted = vec![false; gy * gx];
    for (k, &w) in plane.iter().enumerate() {
        if w >= m.min_weight {
            let (u, v) = (k % mw, k / mw);
            // E2P's tiles are TILE x TILE at half resolution: TILE x TILE macro-pixels.
            wanted[(v / TILE).min(gy - 1) * gx + (u / TILE).min(gx - 1)] = true;
        }
    }
    Some(wanted)
}

#[cfg(test)]
mod tests {
    use super::*;
    use polfuse_io::Event;
    use std::path::Path;

    const G: SensorGeometry = SensorGeometry { width: 64, height: 48 };

    fn frame(t: i64, dn: impl Fn(usize) -> u16) -> Frame {
        Frame::new(64, 48, 8, t - 500, t + 500, (0..64 * 48).map(dn).collect()).unwrap()
    }

    fn fuser(methods: &[Method]) -> Fuser {
        let net = methods.iter().any(|m| m.needs_network()).then(|| {
            let sd =
                polfuse_e2p::checkpoint::load_bytes(Path::new("shipped"), crate::reconstruct::SHIPPED_E2P).unwrap();
            E2p::new(&sd).unwrap()
        });
        let config = FuserConfig {
            methods: methods.to_vec(),
            e2p: net,
            ..FuserConfig::default()
        };
        Fuser::new(G, polfuse_io::MosaicLayout::E2P, config).unwrap()
    }

    fn burst(t0: i64, x: u16, y: u16, n: usize) -> EventBatch {
        let mut b = EventBatch::new();
        for k in 0..n {
            b.push(Event {
                t: t0 + k as i64,
                x,
                y,
                polarity: k % 2 == 0,
            });
        }
        b
    }

    #[test]
    fn each_method_is_what_it_runs_on_its_own() {
        let f = frame(1000, |i| (40 + i % 200) as u16);
        let mut all = fuser(&[Method::Frames, Method::Cf, Method::Arbiter]);
        assert!(
            all.readout(500, true).unwrap().images.is_empty(),
            "nothing before the first frame"
        );
        all.frame(f.clone()).unwrap();
        let r = all.readout(2000, true).unwrap();
        let want_frames = frame_polarization(&f, polfuse_io::MosaicLayout::E2P, StokesConvention::E2p).unwrap();
        assert_eq!(r.images[0].1, want_frames);
        let mut cf = ComplementaryFilter::new(G, CfConfig::default()).unwrap();
        cf.frame(&f).unwrap();
        let want_cf = filter_polarization(&cf, 2000, StokesConvention::E2p, &mut Vec::new()).unwrap();
        assert_eq!(r.images[1].1, want_cf);
        // No evidence yet and no event: the arbiter's prior blends the frames and the filter, so every
        // macro-pixel lies between the two.
        let (a, fr, c) = (&r.images[2].1, &r.images[0].1, &r.images[1].1);
        for k in 0..a.intensity.len() {
            let (lo, hi) = (fr.intensity[k].min(c.intensity[k]), fr.intensity[k].max(c.intensity[k]));
            assert!(a.intensity[k] >= lo - 1e-5 && a.intensity[k] <= hi + 1e-5, "{k}");
        }
        let w = r.candidate_weights.as_ref().unwrap();
        let n = a.intensity.len();
        assert_eq!(w.len(), 3 * n, "frames, filter, E2P");
        assert!((0..n).all(|k| (w[k] + w[n + k] + w[2 * n + k] - 1.0).abs() < 1e-5));
    }

    #[test]
    fn the_arbiter_scores_its_candidates_at_every_frame() {
        let mut fz = fuser(&[Method::Frames, Method::Cf, Method::E2p, Method::Arbiter]);
        assert_eq!(
            fz.arbiter_candidates(),
            [Candidate::Frames, Candidate::Filter, Candidate::E2p]
        );
        // A still, well-exposed scene: after a few frames the shipped E2P, which knows nothing of it,
        // has lost its weight to the frames and the filter.
        let pattern = |i: usize| (60 + (i * 7) % 120) as u16;
        for n in 0..8 {
            let t = 20_000 + 40_000 * n;
            fz.frame(frame(t, pattern)).unwrap();
            let r = fz.readout(t + 20_000, true).unwrap();
            if n == 7 {
                let e2p = r.arbiter_weights.unwrap();
                let mean = e2p.iter().sum::<f32>() / e2p.len() as f32;
                assert!(mean < 0.05, "E2P keeps weight {mean} on a still scene");
            }
        }
        // The window was consumed: the next step sees no events.
        fz.events(&burst(400_000, 10, 10, 200)).unwrap();
        assert_eq!(fz.readout(401_000, true).unwrap().events, 200);
        assert_eq!(fz.readout(402_000, true).unwrap().events, 0);
    }

    /// With the arbiter's mask, E2P is computed where the arbiter gives it weight and everywhere at
    /// the exploration steps: on a still scene that E2P does not know, it loses its weight, and the
    /// other steps compute fewer tiles; a mask out of range is refused.
    #[test]
    fn the_arbiter_mask_limits_e2p_to_where_it_has_weight() {
        let sd = polfuse_e2p::checkpoint::load_bytes(Path::new("shipped"), crate::reconstruct::SHIPPED_E2P).unwrap();
        let g = SensorGeometry { width: 96, height: 64 };
        let config = FuserConfig {
            methods: vec![Method::Frames, Method::Cf, Method::E2p, Method::Arbiter],
            e2p: Some(E2p::new(&sd).unwrap()),
            e2p_mask: Some(E2pMask {
                min_weight: 0.05,
                explore_every: 4,
            }),
            ..FuserConfig::default()
        };
        let mut fz = Fuser::new(g, polfuse_io::MosaicLayout::E2P, config).unwrap();
        let pattern = |i: usize| (60 + (i * 7) % 120) as u16;
        let mut tiles = Vec::new();
        for n in 0..12 {
            let t = 20_000 + 40_000 * n;
            fz.frame(Frame::new(96, 64, 8, t - 500, t + 500, (0..96 * 64).map(pattern).collect()).unwrap())
                .unwrap();
            fz.events(&burst(t + 1_000, 40, 30, 50)).unwrap();
            tiles.push(fz.readout(t + 20_000, true).unwrap().tiles);
        }
        let total = tiles[0].1;
        assert_eq!(total, 6, "a 3x2 grid of 16x16 tiles on the 48x32 macro-pixels");
        for (k, &(computed, all)) in tiles.iter().enumerate() {
            assert_eq!(all, total);
            if k % 4 == 0 {
                assert_eq!(computed, total, "step {k} explores");
            }
        }
        assert!(
            tiles[8..]
                .iter()
                .enumerate()
                .any(|(k, &(c, _))| (k + 8) % 4 != 0 && c < total),
            "E2P lost its weight on the still scene and was skipped somewhere: {tiles:?}"
        );
        let bad = FuserConfig {
            e2p_mask: Some(E2pMask {
                min_weight: 2.0,
                explore_every: 4,
            }),
            ..FuserConfig::default()
        };
        assert!(Fuser::new(g, polfuse_io::MosaicLayout::E2P, bad).is_err());
    }

    #[test]
    fn asking_for_a_network_without_weights_is_an_error() {
        let only = |m| FuserConfig {
            methods: vec![m],
            ..FuserConfig::default()
        };
        let e = Fuser::new(G, polfuse_io::MosaicLayout::E2P, only(Method::Arbiter));
        assert!(e.err().unwrap().to_string().contains("E2P weights"));
        let e = Fuser::new(G, polfuse_io::MosaicLayout::E2P, only(Method::FireNet));
        assert!(e.err().unwrap().to_string().contains("FireNet weights"));
        assert!("cf, bogus".split(',').map(str::parse::<Method>).any(|m| m.is_err()));
        assert_eq!(" arbiter".parse::<Method>().unwrap(), Method::Arbiter);
    }
}
