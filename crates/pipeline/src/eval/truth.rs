//! Scoring against exact ground truth on simulated data: the complementary filter and the frame-only
//! baseline (polarization of the latest frame) are compared with the simulator's truth every
//! `truth_every_us` after the first frame (not at the extra samples the simulator gives at frame times,
//! where the frames would be favoured). The grid itself knows nothing of the frames, but on the presets
//! (frames at 20 + 40k ms) the default 5 ms grid includes every frame time, 1 sample in 8, where the
//! frame baseline holds a fresh frame that the filter has not yet absorbed; this favours the frames a
//! little and is kept so that figures stay comparable. With a network, E2P and the
//! arbiter are scored at the samples where E2P steps, beside the filter and the frames at those samples. Metrics follow `metrics.md`:
//! intensity as mean |ln(I + 1/255) − ln(I_gt + 1/255)| (full-scale units, robust across HDR), AoLP as the
//! DoLP-weighted circular π-periodic mean absolute error in degrees, DoLP as mean absolute error.

use crate::fuse::{Fuser, FuserConfig, Method};
use crate::settings::FilterSettings;
use polfuse_fusion::calibration::{Calibration, CalibrationOptions, Calibrator};
use polfuse_fusion::{CfConfig, Thresholds};
use polfuse_io::Item;
use polfuse_sim::{preset, Preset, SimConfig, Simulator};
use serde::Serialize;

use super::metrics::Mean;
pub use super::metrics::{errors, Errors};

/// Result of the truth protocol.
#[derive(Debug, Clone, Serialize)]
pub struct TruthResult {
    /// The simulated preset, or the recording's path.
    pub scene: String,
    /// Seconds of recording scored.
    pub seconds: f64,
    /// The simulator's seed (None for a recording).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// Where the methods were scored ([`ScoreAt`]).
    pub protocol: String,
    /// Truth samples scored.
    pub samples: usize,
    /// Events the methods saw.
    pub events: u64,
    /// The filter's settings, so that a result says what produced it.
    pub filter: FilterSettings,
    /// The complementary filter's scores.
    pub cf: Errors,
    /// The frame baseline's scores.
    pub frames: Errors,
    /// Compute time per second of recording, ms, of each method scored (the arbiter's includes the
    /// filter and the network it needs; `arbiter_own` is its own work alone).
    pub compute_ms_per_s: std::collections::BTreeMap<String, f64>,
    /// With a network: the truth samples at its steps, and E2P and the arbiter scored there (with the
    /// filter and the frames at the same samples, for a fair comparison).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub network: Option<NetworkResult>,
    /// The calibration the filter's thresholds came from, when they were calibrated ([`calibrate`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub calibration: Option<Calibration>,
}

/// The scores at the network's steps.
#[derive(Debug, Clone, Serialize)]
pub struct NetworkResult {
    /// Truth samples at the network's steps.
    pub samples: usize,
    /// The network's step interval, µs (0: a step at every truth sample).
    pub every_us: i64,
    /// E2P's scores.
    pub e2p: Errors,
    #[serde(skip_serializing_if = "Option::is_none")]
    /// Polarization FireNet's scores, when it ran.
    pub firenet: Option<Errors>,
    /// The arbiter's scores.
    pub arbiter: Errors,
    /// The share of E2P's tiles its steps computed (1 dense; less with sparsity or the arbiter's mask).
    pub e2p_tile_share: f64,
    /// The filter's scores at the same samples.
    pub cf: Errors,
    /// The frame baseline's scores at the same samples.
    pub frames: Errors,
}

/// A network to score beside the filter: E2P steps every `every_us` (on the events since its last
/// step), and the arbiter blends it with the filter; Polarization FireNet runs on the same windows
/// when given.
pub struct NetworkSetup {
    /// E2P with its weights.
    pub net: polfuse_e2p::nets::e2p::E2p,
    /// Polarization FireNet, scored on E2P's windows when given.
    pub firenet: Option<polfuse_e2p::nets::firenet::PolarizationFireNet>,
    /// E2P's step interval, µs (0: a step at every truth sample).
    pub every_us: i64,
    /// The arbiter's settings.
    pub arbiter: polfuse_fusion::ArbiterConfig,
    /// Background-activity filter window for the networks' and the arbiter's events, µs (None: off).
    pub noise_filter_us: Option<i64>,
    /// Where E2P is computed ([`crate::fuse::E2pMask`]; None: everywhere).
    pub e2p_mask: Option<crate::fuse::E2pMask>,
}

/// Thresholds calibrated on `scene` as simulated for `seconds` (the same seed, so the same pixels): a
/// first run of the simulator feeds its frames and events, never its truth, to a [`Calibrator`].
/// Channels without enough samples keep `fallback`'s values.
pub fn calibrate(
    scene: &str,
    seconds: f64,
    seed: u64,
    opts: CalibrationOptions,
    fallback: &Thresholds,
) -> crate::Result<(Thresholds, Calibration)> {
    let g = polfuse_io::SensorGeometry::DAVIS346;
    let p = preset(scene, seed, g)?;
    let cfg = p.sim_config(seed);
    let mut cal = Calibrator::new(g, polfuse_io::MosaicLayout::E2P, opts);
    let mut sim = Simulator::new(p.scene.as_ref(), cfg)?;
    sim.run((seconds * 1e6).round() as i64, &mut |item| {
        cal.feed(&item);
        Ok(())
    })?;
    let c = cal.finish();
    crate::ensure!(
        c.frame_pairs > 0,
        "calibrating on {scene}: {seconds} s of simulation hold fewer than two frames; simulate longer"
    );
    Ok((c.thresholds(fallback), c))
}

/// Simulates `scene` for `seconds` and scores the methods every `truth_every_us`.
pub fn run(
    scene: &str,
    seconds: f64,
    seed: u64,
    filter: &CfConfig,
    truth_every_us: i64,
    network: Option<NetworkSetup>,
) -> crate::Result<TruthResult> {
    let p = preset(scene, seed, polfuse_io::SensorGeometry::DAVIS346)?;
    run_preset(p, seconds, seed, filter, truth_every_us, network)
}

/// Where the methods are read out and scored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScoreAt {
    /// At the truth samples on a regular grid of this many µs (the simulator's samples at the frame
    /// times, where the frames would be favoured, are skipped).
    Grid(i64),
    /// At every truth sample the source gives (E2PD: one per frame). A sample at a frame's time is
    /// scored before any method takes that frame, so that every method predicts it from what came
    /// before (the frame baseline is then the previous frame); a network steps at every sample, on the
    /// events since the previous one (the E2P paper's between-frames windows).
    Samples,
}

/// Feeds items to a [`Fuser`] and scores its readouts against the truth items.
struct Scorer {
    fuser: Fuser,
    at: ScoreAt,
    /// The network's step interval (grid scoring with a network).
    every: Option<i64>,
    has_network: bool,
    next_step: Option<i64>,
    /// All samples: [frames, cf]; network samples: [frames, cf, e2p, arbiter, (firenet)].
    all: [Mean; 2],
    at_net: [Mean; 5],
    /// E2P's tiles computed and in all, summed over its steps.
    tiles: (u64, u64),
    events: u64,
    /// With [`ScoreAt::Samples`]: the latest frame, held until the item after it shows whether a truth
    /// sample falls at its time.
    held: Option<polfuse_io::Frame>,
    span: Option<(i64, i64)>,
    /// Told the time of every item (for a progress bar).
    progress: Option<Progress>,
}

/// A callback told the time (µs) of every item scored, for a progress bar.
pub type Progress = Box<dyn FnMut(i64)>;

impl Scorer {
    fn item(&mut self, item: Item) -> crate::Result<()> {
        let last = match &item {
            Item::Events(b) => b.t.last().copied(),
            _ => item.first_t(),
        };
        if let (Some(t0), Some(t1)) = (item.first_t(), last) {
            let (a, b) = self.span.get_or_insert((t0, t1));
            (*a, *b) = ((*a).min(t0), (*b).max(t1));
            if let Some(p) = &mut self.progress {
                p(t1);
            }
        }
        match item {
            Item::Events(b) => {
                self.release()?;
                self.events += b.len() as u64;
                self.fuser.events(&b)?;
            }
            Item::Frame(f) if self.at == ScoreAt::Samples => {
                self.release()?;
                self.held = Some(f);
            }
            Item::Frame(f) => self.fuser.frame(f)?,
            Item::Truth(t) => match self.at {
                // The simulator also gives truth at every frame time, where the frame baseline is at its
                // best; only the regular grid, which knows nothing of the frames, is scored.
                ScoreAt::Grid(every) if t.timestamp_us % every != 0 => {}
                ScoreAt::Grid(_) => {
                    let ts = t.timestamp_us;
                    let step = self.every.is_some_and(|e| ts >= *self.next_step.get_or_insert(ts + e));
                    if step {
                        self.next_step = self.next_step.map(|n| n + self.every.unwrap_or(0));
                    }
                    self.score(&t, step)?;
                }
                ScoreAt::Samples => {
                    if self.held.as_ref().is_some_and(|f| f.timestamp_us != t.timestamp_us) {
                        self.release()?;
                    }
                    self.score(&t, self.has_network)?;
                    self.release()?;
                }
            },
        }
        Ok(())
    }

    /// Gives the held frame to the fuser.
    fn release(&mut self) -> crate::Result<()> {
        match self.held.take() {
            Some(f) => self.fuser.frame(f),
            None => Ok(()),
        }
    }

    fn score(&mut self, t: &polfuse_io::Truth, step: bool) -> crate::Result<()> {
        let r = self.fuser.readout(t.timestamp_us, step)?;
        if step {
            self.tiles.0 += r.tiles.0 as u64;
            self.tiles.1 += r.tiles.1 as u64;
        }
        for (k, (_, img)) in r.images.iter().enumerate() {
            crate::ensure!(
                (img.width, img.height) == (t.image.width, t.image.height),
                "truth at {} µs is {}x{}, the estimates {}x{}",
                t.timestamp_us,
                t.image.width,
                t.image.height,
                img.width,
                img.height
            );
            let e = errors(img, &t.image);
            if k < 2 {
                self.all[k].add(e);
            }
            if step {
                self.at_net[k].add(e);
            }
        }
        Ok(())
    }

    /// The result, with `seconds` of recording for the compute rates.
    fn finish(
        self,
        scene: String,
        seconds: f64,
        seed: Option<u64>,
        filter: &CfConfig,
        methods: &[Method],
    ) -> crate::Result<TruthResult> {
        let samples = self.all[1].n;
        crate::ensure!(
            samples > 0,
            "no truth sample after the first frame; {}",
            if seed.is_some() {
                "simulate longer"
            } else {
                "the recording holds no truth where the methods have an estimate"
            }
        );
        let costs = self.fuser.costs();
        let seconds = seconds.max(1e-6);
        let mut compute_ms_per_s: std::collections::BTreeMap<String, f64> = methods
            .iter()
            .map(|&m| (m.name().to_string(), costs.of(m).as_secs_f64() * 1e3 / seconds))
            .collect();
        if methods.contains(&Method::Arbiter) {
            // Its own work alone: scoring the candidates at each frame and blending at each readout.
            compute_ms_per_s.insert("arbiter_own".into(), costs.arbiter.as_secs_f64() * 1e3 / seconds);
        }
        let every_us = match self.at {
            ScoreAt::Grid(_) => self.every,
            ScoreAt::Samples => self.has_network.then_some(0),
        };
        Ok(TruthResult {
            scene,
            seconds,
            seed,
            protocol: match self.at {
                ScoreAt::Grid(us) => format!("every {} ms", us as f64 / 1e3),
                ScoreAt::Samples => "at the truth samples, before their frames".into(),
            },
            samples,
            events: self.events,
            filter: filter.into(),
            frames: self.all[0].mean(),
            cf: self.all[1].mean(),
            compute_ms_per_s,
            network: every_us.map(|every_us| NetworkResult {
                samples: self.at_net[0].n,
                every_us,
                frames: self.at_net[0].mean(),
                cf: self.at_net[1].mean(),
                e2p: self.at_net[2].mean(),
                firenet: (self.at_net[4].n > 0).then(|| self.at_net[4].mean()),
                arbiter: self.at_net[3].mean(),
                e2p_tile_share: self.tiles.0 as f64 / self.tiles.1.max(1) as f64,
            }),
            calibration: None,
        })
    }
}

/// The methods scored, and a fuser that runs them.
fn scorer(
    g: polfuse_io::SensorGeometry,
    filter: &CfConfig,
    at: ScoreAt,
    network: Option<NetworkSetup>,
) -> crate::Result<(Scorer, Vec<Method>)> {
    let every = network.as_ref().map(|n| n.every_us);
    let has_network = network.is_some();
    let mut methods = vec![Method::Frames, Method::Cf];
    if let Some(n) = &network {
        methods.extend([Method::E2p, Method::Arbiter]);
        if n.firenet.is_some() {
            methods.push(Method::FireNet);
        }
    }
    let mut config = FuserConfig {
        methods: methods.clone(),
        filter: filter.clone(),
        ..FuserConfig::default()
    };
    if let Some(n) = network {
        (config.e2p, config.firenet, config.arbiter) = (Some(n.net), n.firenet, n.arbiter);
        config.noise_window_us = n.noise_filter_us;
        config.e2p_mask = n.e2p_mask;
    }
    let fuser = Fuser::new(g, filter.mosaic, config)?;
    let s = Scorer {
        fuser,
        at,
        every,
        has_network,
        next_step: None,
        all: Default::default(),
        at_net: Default::default(),
        tiles: (0, 0),
        events: 0,
        held: None,
        span: None,
        progress: None,
    };
    Ok((s, methods))
}

/// [`run`] on a preset built by the caller (for example with other sensor settings).
pub fn run_preset(
    p: Preset,
    seconds: f64,
    seed: u64,
    filter: &CfConfig,
    truth_every_us: i64,
    network: Option<NetworkSetup>,
) -> crate::Result<TruthResult> {
    run_preset_at(p, seconds, seed, filter, ScoreAt::Grid(truth_every_us), network)
}

/// [`run_preset`] scored at `at`; [`ScoreAt::Samples`] scores the simulator's samples at the frame
/// times, as an E2PD file written by `polfuse simulate` holds them.
pub fn run_preset_at(
    p: Preset,
    seconds: f64,
    seed: u64,
    filter: &CfConfig,
    at: ScoreAt,
    network: Option<NetworkSetup>,
) -> crate::Result<TruthResult> {
    run_preset_with(p, seconds, seed, filter, at, network, None)
}

/// [`run_preset_at`] with a [`Progress`] callback.
pub fn run_preset_with(
    p: Preset,
    seconds: f64,
    seed: u64,
    filter: &CfConfig,
    at: ScoreAt,
    network: Option<NetworkSetup>,
    progress: Option<Progress>,
) -> crate::Result<TruthResult> {
    let g = polfuse_io::SensorGeometry::DAVIS346;
    let scene = p.name.clone();
    let cfg = SimConfig {
        truth_every_us: match at {
            ScoreAt::Grid(us) => Some(us),
            ScoreAt::Samples => None,
        },
        ..p.sim_config(seed)
    };
    let mut sim = Simulator::new(p.scene.as_ref(), cfg)?;
    let (mut sc, methods) = scorer(g, filter, at, network)?;
    sc.progress = progress;
    let mut failure: Option<crate::Error> = None;
    let run = sim.run((seconds * 1e6).round() as i64, &mut |item| {
        // Stop simulating at the first failure; the failure itself is reported below.
        sc.item(item).map_err(|e| {
            let msg = e.to_string();
            failure.get_or_insert(e);
            polfuse_sim::Error::Sink(msg)
        })
    });
    if let Some(e) = failure {
        return Err(e);
    }
    run?;
    sc.finish(scene, seconds, Some(seed), filter, &methods)
}

/// Scores the methods on a recording that carries truth (E2PD's `intensity`/`aolp`/`dolp` at the frame
/// times, or a file `polfuse simulate` wrote), at its truth samples ([`ScoreAt::Samples`]). Compute
/// rates are per second of the recording's span.
pub fn run_recording(
    mut reader: Box<dyn polfuse_io::RecordingReader>,
    filter: &CfConfig,
    network: Option<NetworkSetup>,
    progress: Option<Progress>,
) -> crate::Result<TruthResult> {
    let info = reader.info().clone();
    let name = info.path.display().to_string();
    let why = if info.format == polfuse_io::Format::E2pd {
        "it has no /intensity, /aolp and /dolp".to_string()
    } else {
        format!("{} recordings carry none", info.format.name())
    };
    crate::ensure!(
        reader.has_truth(),
        "{name} carries no ground truth ({why}); score it with --protocol holdout-frames"
    );
    let (mut sc, methods) = scorer(info.geometry, filter, ScoreAt::Samples, network)?;
    sc.progress = progress;
    while let Some(item) = reader.next_item()? {
        sc.item(item)?;
    }
    let seconds = sc.span.map_or(0.0, |(a, b)| (b - a) as f64 / 1e6);
    sc.finish(name, seconds, None, filter, &methods)
}
