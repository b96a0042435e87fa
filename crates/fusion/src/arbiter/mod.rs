//! The arbiter: a per-macro-pixel blend of the candidates (the frame baseline, the complementary filter,
//! E2P, Polarization FireNet) weighted by how reliable each has measurably been, in that region and in that
//! regime of motion.
//!
//! **The evidence.** Every new frame is a measurement no candidate has seen. Before the filter absorbs it,
//! the fuser reads every candidate at the frame's time (the frame baseline is then the previous frame, the
//! networks their latest output) and [`Arbiter::observe`] compares each with the new frame on its
//! well-exposed macro-pixels: residuals of the log intensity ln(I + 1/255) and of the normalized Stokes
//! vector (S1, S2)/S0. Their products are accumulated per cell (a tile of `tile` × `tile` macro-pixels × a
//! bin of recent event activity) with the new frame's own noise variance, which every residual shares:
//! [`reliability`] turns them into the candidates' error second moments, shrunk toward the sensor-wide bin
//! and a prior where evidence is thin, and those into minimum-variance convex weights. The frame noise is
//! measured too, from pixels that did not change between two frames ([`noise`]).
//!
//! **The regimes.** A macro-pixel's activity a is its events, each decaying with `memory_us`; bin b holds
//! log2(max(a, 1)) ≈ b (linear between bins), so that a lone event, what sensor noise gives, counts for
//! nothing. Sensor noise alone (0.5 Hz per pixel) keeps a near 0.04 with the default memory, and two noise
//! events within a few milliseconds in one macro-pixel are rare: still regions stay in the first bin, where
//! the residuals show the frames (or the filter's average of them) to be right, whatever the noise events.
//! Regions that move land in higher bins, where the residuals show which candidate follows motion. The
//! polarization's evidence is further sorted by the DoLP class of the latest frame (below or above
//! [`reliability::DOLP_CLASS`]): the AoLP error counts where the light is polarized, and there the
//! candidates rank otherwise than on the weakly polarized rest (on slow pans the filter's AoLP beats the
//! frames' on polarized objects while the frames' DoLP wins on the background).
//!
//! **Significance.** The filter is read unless a cell's evidence shows another single candidate or a
//! blend significantly better: [`reliability::weights`] moves from the filter toward the
//! minimum-variance blend only as far as the blend's estimated gain exceeds two standard errors of that
//! estimate. A blend that follows its estimation noise costs more than it gains (weights clipped at
//! zero are pushed only upward by noise).
//!
//! **The blend.** At a readout each macro-pixel takes its cell's weights (per quantity): the log intensity
//! and the normalized Stokes vector are blended as Σ w_k x_k, a convex combination, so DoLP stays in [0, 1]
//! and angles are never averaged. Where the latest frame is clipped, or so dark that its own noise in a
//! quantity exceeds twice that quantity's residual clip (a dark frame is only noisy, and its noise is
//! measured: above that it could not be scored; a dark macro-pixel can still measure its intensity when its
//! polarization is lost), the frame baseline is left out of that quantity, and with no evidence for anyone
//! there the filter alone is read (its adaptive gain follows the events where the frame clips). The
//! networks never enter the intensity blend: their intensity is an encoding clipped to [0, 1] of full
//! scale, normalised as their training truth was, not a radiometric level. Each macro-pixel's
//! frame-baseline precision is corrected from the cell's mean frame noise to its own (dark macro-pixels are
//! noisier). A macro-pixel whose weights are all on one candidate copies it. Before any evidence the
//! filter is read (the prior, which trusts the frames where still and the filter elsewhere, only
//! shrinks thin evidence; it is not evidence).

// Candidate and quantity indices address several small arrays at once (weights, moments, images).
#![allow(clippy::needless_range_loop)]

mod fast;
pub mod noise;
mod planes;
pub mod reliability;
#[cfg(test)]
mod tests;

use crate::error::{Error, Result};
use noise::NoiseTable;
pub use planes::Planes;
use polfuse_io::output::snapshot::{SnapshotReader, SnapshotWriter};
use polfuse_io::{EventBatch, Frame, MosaicLayout, PolarizationImage, PolarizerAngle, SensorGeometry, Stokes};
use reliability::{Moments, Reliability, BINS, DOLP_CLASS, MAX_CANDIDATES, QUANTITIES, REGIMES};

/// What the arbiter can blend.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Candidate {
    /// The latest frame's polarization.
    Frames,
    /// The complementary filter.
    Filter,
    /// E2P.
    E2p,
    /// Polarization FireNet.
    FireNet,
}

impl Candidate {
    /// The candidate's name in outputs (`frames`, `cf`, `e2p`, `firenet`).
    pub fn name(self) -> &'static str {
        match self {
            Candidate::Frames => "frames",
            Candidate::Filter => "cf",
            Candidate::E2p => "e2p",
            Candidate::FireNet => "firenet",
        }
    }
}

/// Settings of the [`Arbiter`].
#[derive(Debug, Clone, PartialEq)]
pub struct ArbiterConfig {
    /// Time constant of the activity trace, µs.
    pub memory_us: i64,
    /// Side of a statistics tile, macro-pixels.
    pub tile: usize,
    /// Share of a cell's old statistics forgotten at each frame that brings it new evidence.
    pub forget: f64,
    /// Fraction of the DN range below saturation where a frame counts as clipped (and, for the noise
    /// pairs, also above black).
    pub exposure_margin: f64,
}

impl Default for ArbiterConfig {
    fn default() -> Self {
        Self {
            memory_us: 20_000,
            tile: 8,
            forget: 0.1,
            exposure_margin: 0.05,
        }
    }
}

impl ArbiterConfig {
    fn validate(&self) -> Result<()> {
        if self.memory_us <= 0 {
            return Err(Error::Setting(format!(
                "arbiter memory {} µs must be positive",
                self.memory_us
            )));
        }
        if self.tile == 0 {
            return Err(Error::Setting("arbiter tile size must be at least 1".into()));
        }
        if !(self.forget > 0.0 && self.forget <= 1.0) {
            return Err(Error::Setting(format!(
                "arbiter forgetting {} must be in (0, 1]",
                self.forget
            )));
        }
        if !(0.0..0.5).contains(&self.exposure_margin) {
            return Err(Error::Setting(format!(
                "arbiter exposure margin {} must be in [0, 0.5)",
                self.exposure_margin
            )));
        }
        Ok(())
    }
}

/// Intensity offset of the log residuals and blend (the metric's: 1/255 of full scale).
const EPS: f32 = 1.0 / 255.0;
/// Prior error variance of the log intensity and of the normalized Stokes vector.
const PRIOR_VAR: [f64; QUANTITIES] = [0.01, 0.002];
/// Residuals are clipped to these lengths (log intensity, normalized Stokes) before they are
/// accumulated (winsorised, as in Huber's estimator): a candidate that misses a moving edge of a
/// strongly polarized object by 0.9 is wrong there, but no more wrong than one that misses by 0.3,
/// and without the clip such rare large misses, not the bulk of the image, would set the weights.
const CLIP: [f32; QUANTITIES] = [0.5, 0.3];

#[inline]
fn clip(r: [f32; 2], c: f32) -> [f32; 2] {
    let n = (r[0] * r[0] + r[1] * r[1]).sqrt();
    if n > c && n.is_finite() {
        [r[0] * c / n, r[1] * c / n]
    } else if n.is_finite() {
        r
    } else {
        [c, 0.0]
    }
}

/// The arbiter's state: activity traces, frame noise, reliability statistics.
#[derive(Debug, Clone)]
pub struct Arbiter {
    config: ArbiterConfig,
    geometry: SensorGeometry,
    /// Channel offsets (0°, 45°, 90°, 135°) within a macro-pixel.
    offsets: [(usize, usize); 4],
    candidates: Vec<Candidate>,
    activity: Vec<f32>,
    t_last: Vec<i64>,
    /// Events per macro-pixel since the latest frame (saturating).
    since_frame: Vec<u16>,
    /// What the latest frame measures at each macro-pixel: bit 0 its log intensity, bit 1 its
    /// normalized Stokes vector.
    exposed: Vec<u8>,
    /// The latest frame's DoLP class per macro-pixel (0 below [`DOLP_CLASS`], 1 above).
    dolp_class: Vec<u8>,
    /// The latest frame's noise variance per macro-pixel: log intensity, normalized Stokes.
    frame_noise: [Vec<f32>; QUANTITIES],
    noise: NoiseTable,
    rel: Reliability,
    global: Vec<Moments>,
    /// The latest frame in unit full scale, with its exposure (for noise pairs).
    previous: Option<(Vec<f32>, i64)>,
    t_frame: Option<i64>,
    interval_us: i64,
    t_latest: i64,
    tiles_w: usize,
    /// The statistics tile of every macro-pixel (derived from the geometry and the tile size).
    tile_index: Vec<u32>,
}

/// Weights of one cell, per quantity and candidate, and per quantity the frame baseline's error parts
/// in that cell: (mean frame noise σ̄², motion φ·D²).
#[derive(Debug, Clone, Copy, Default)]
struct CellWeights {
    w: [[f32; MAX_CANDIDATES]; QUANTITIES],
    frames: [(f32, f32); QUANTITIES],
}

impl Arbiter {
    /// An arbiter of `candidates` (at most four, each once) on a sensor with a polarized `mosaic`.
    pub fn new(
        geometry: SensorGeometry,
        mosaic: MosaicLayout,
        candidates: &[Candidate],
        config: ArbiterConfig,
    ) -> Result<Self> {
        config.validate()?;
        if candidates.is_empty() || candidates.len() > MAX_CANDIDATES {
            return Err(Error::Setting(format!(
                "the arbiter blends 1 to {MAX_CANDIDATES} candidates, not {}",
                candidates.len()
            )));
        }
        for (i, c) in candidates.iter().enumerate() {
            if candidates[..i].contains(c) {
                return Err(Error::Setting(format!("candidate {} given twice", c.name())));
            }
        }
        let MosaicLayout::Polarized(_) = mosaic else {
            return Err(Error::Setting("the arbiter needs a polarized mosaic".into()));
        };
        let offsets = PolarizerAngle::ALL.map(|a| mosaic.offset_of(a).expect("polarized"));
        let (mw, mh) = geometry.macro_size();
        let tiles_w = mw.div_ceil(config.tile);
        let tiles = tiles_w * mh.div_ceil(config.tile);
        let tile = config.tile;
        let tile_index = (0..mw * mh)
            .map(|k| ((k / mw / tile) * tiles_w + (k % mw) / tile) as u32)
            .collect();
        let pos = |c| candidates.iter().position(|&x| x == c);
        let rel = Reliability::new(
            candidates.len(),
            tiles,
            config.forget,
            PRIOR_VAR,
            pos(Candidate::Frames),
            pos(Candidate::Filter),
        );
        let global = rel.global();
        Ok(Self {
            config,
            geometry,
            offsets,
            candidates: candidates.to_vec(),
            activity: vec![0.0; mw * mh],
            t_last: vec![i64::MIN; mw * mh],
            since_frame: vec![0; mw * mh],
            exposed: vec![0; mw * mh],
            frame_noise: [vec![0.0; mw * mh], vec![0.0; mw * mh]],
            dolp_class: vec![0; mw * mh],
            noise: NoiseTable::default(),
            rel,
            global,
            previous: None,
            t_frame: None,
            interval_us: 40_000,
            t_latest: i64::MIN,
            tiles_w,
            tile_index,
        })
    }

    /// The settings it runs with.
    pub fn config(&self) -> &ArbiterConfig {
        &self.config
    }

    /// The candidates in the order [`Arbiter::observe`] and [`Arbiter::blend`] take them.
    pub fn candidates(&self) -> &[Candidate] {
        &self.candidates
    }

    fn decay(&self, dt: i64) -> f32 {
        crate::complementary_filter::decay(dt.max(0) as f64 / self.config.memory_us as f64) as f32
    }

    fn check_time(&self, t: i64, what: &'static str) -> Result<()> {
        crate::error::ensure_forward(what, t, self.t_latest)
    }

    fn tile_of(&self, k: usize) -> usize {
        self.tile_index[k] as usize
    }

    /// Activity of macro-pixel k at t, as a bin position: log2(1 + a − 1), where a lone event (what
    /// sensor noise gives: a = 1 right after it) counts for nothing.
    #[inline]
    fn bin_position(&self, k: usize, t: i64) -> f32 {
        // log2(a·e^(−dt/τ)) = log2 a − dt·log2(e)/τ. Never seen: t_last is i64::MIN and a is 0.
        let dt = t.saturating_sub(self.t_last[k]).max(0) as f32;
        let l = fast::ln(self.activity[k].max(1e-30)) * std::f32::consts::LOG2_E;
        (l - dt * (std::f32::consts::LOG2_E / self.config.memory_us as f32)).clamp(0.0, (BINS - 1) as f32)
    }

    /// [`Arbiter::bin_position`] of every macro-pixel at t.
    fn bin_positions(&self, t: i64) -> Vec<f32> {
        (0..self.activity.len()).map(|k| self.bin_position(k, t)).collect()
    }

    /// Adds a batch of events (time-ordered, after everything seen so far) to the activity traces.
    pub fn events(&mut self, batch: &EventBatch) -> Result<()> {
        let Some(first) = batch.first_t() else { return Ok(()) };
        self.check_time(first, "event")?;
        let (mw, mh) = self.geometry.macro_size();
        let (w, h) = (self.geometry.width, self.geometry.height);
        let mut prev = first;
        for i in 0..batch.len() {
            let (t, x, y) = (batch.t[i], batch.x[i], batch.y[i]);
            crate::error::ensure_forward("event", t, prev)?;
            prev = t;
            if x >= w || y >= h {
                return Err(Error::Size(format!("event at ({x}, {y}) outside the {w}x{h} sensor")));
            }
            let (u, v) = (x as usize / 2, y as usize / 2);
            if u >= mw || v >= mh {
                continue; // the odd last row or column belongs to no macro-pixel
            }
            let k = v * mw + u;
            let d = if self.t_last[k] == i64::MIN {
                0.0
            } else {
                self.decay(t - self.t_last[k])
            };
            self.activity[k] = self.activity[k] * d + 1.0;
            self.t_last[k] = t;
            self.since_frame[k] = self.since_frame[k].saturating_add(1);
        }
        self.t_latest = prev;
        Ok(())
    }

    /// The four channels (0°, 45°, 90°, 135°) of macro-pixel (u, v) of a unit-scale mosaic.
    #[inline]
    fn channels(&self, unit: &[f32], u: usize, v: usize) -> [f32; 4] {
        let w = self.geometry.width as usize;
        self.offsets.map(|(dx, dy)| unit[(2 * v + dy) * w + 2 * u + dx])
    }

    /// Takes a new frame as evidence. `estimates` are the candidates' estimates at the frame's time, read
    /// before any of them absorbed it, in the order of [`Arbiter::candidates`] (the frame baseline's is
    /// the previous frame's); `None` where a candidate has none yet, and then nothing is scored for
    /// this frame. Call it before the filter takes the frame.
    pub fn observe(&mut self, frame: &Frame, estimates: &[Option<&PolarizationImage>]) -> Result<()> {
        let planes: Vec<Option<Planes>> = estimates.iter().map(|e| e.map(Planes::of)).collect();
        let both: Vec<Option<&Planes>> = planes.iter().map(Option::as_ref).collect();
        self.observe_planes(frame, &both)
    }

    /// [`Arbiter::observe`] with the estimates given as their [`Planes`].
    pub fn observe_planes(&mut self, frame: &Frame, estimates: &[Option<&Planes>]) -> Result<()> {
        self.check_time(frame.timestamp_us, "frame")?;
        let g = self.geometry;
        if (frame.width, frame.height) != (g.width, g.height) {
            return Err(Error::Size(format!(
                "frame of {}x{} for a {}x{} sensor",
                frame.width, frame.height, g.width, g.height
            )));
        }
        if estimates.len() != self.candidates.len() {
            return Err(Error::Size(format!(
                "{} estimates for {} candidates",
                estimates.len(),
                self.candidates.len()
            )));
        }
        let (mw, mh) = g.macro_size();
        for p in estimates.iter().flatten() {
            if p.len() != mw * mh {
                return Err(Error::Size(format!(
                    "an estimate of {} macro-pixels for a {mw}x{mh} macro-pixel grid",
                    p.len()
                )));
            }
        }
        let unit = frame.to_unit_f32();
        let margin = self.config.exposure_margin as f32;
        let black = 2.0 / frame.max_value() as f32;
        let w = g.width as usize;
        // The frames' noise, from pixels of macro-pixels that saw no event since the previous frame.
        if let Some((prev, exposure)) = &self.previous {
            if *exposure == frame.exposure_us() {
                let (offsets, since) = (self.offsets, &self.since_frame);
                let pairs = (0..mh)
                    .flat_map(move |v| (0..mw).map(move |u| (u, v)))
                    .filter(|&(u, v)| (u | v) & 1 == 0 && since[v * mw + u] == 0)
                    .flat_map(move |(u, v)| offsets.map(|(dx, dy)| (2 * v + dy) * w + 2 * u + dx));
                let pairs = pairs
                    .map(|i| (prev[i], unit[i]))
                    .filter(|&(a, b)| a.min(b) > margin && a.max(b) < 1.0 - margin);
                self.noise.add_pairs(pairs);
            }
        }
        let k = self.candidates.len();
        let complete = estimates.iter().all(Option::is_some);
        let variances = self.noise.variances();
        for v in 0..mh {
            for u in 0..mw {
                let m = v * mw + u;
                let ch = self.channels(&unit, u, v);
                let hi = ch.iter().fold(0.0f32, |a, &b| a.max(b));
                let mean = ch.iter().sum::<f32>() / 4.0;
                // Saturation loses the level; a dark frame is only noisy, and its noise is measured: it
                // measures a quantity while its noise there stays below twice the residual clip
                // (beyond, nearly every residual would be clipped and rank nothing). A dark macro-pixel
                // may still measure its intensity when its polarization is lost in the noise.
                let (var_l, var_s) = noise::macro_pixel(&variances, ch, EPS as f64);
                let lit = hi <= 1.0 - margin && mean >= black;
                let ok = |var: f64, c: f32| lit && var < (4.0 * c * c) as f64;
                let good = ok(var_l, CLIP[0]) as u8 | (ok(var_s, CLIP[1]) as u8) << 1;
                self.exposed[m] = good;
                self.frame_noise[0][m] = var_l as f32;
                self.frame_noise[1][m] = var_s as f32;
                let s0 = ch[0] + ch[2];
                let dolp = if s0 > 0.0 {
                    let (d1, d2) = (ch[0] - ch[2], ch[1] - ch[3]);
                    (d1 * d1 + d2 * d2).sqrt() / s0
                } else {
                    0.0
                };
                self.dolp_class[m] = (dolp >= DOLP_CLASS) as u8;
                // The evidence from one macro-pixel in four (even row and column): each tile still
                // gives 16 samples a frame, at a quarter of the cost.
                if good == 0 || !complete || (u | v) & 1 != 0 {
                    continue;
                }
                let s = Stokes::from_channels(
                    ch[0] as f64,
                    ch[1] as f64,
                    ch[2] as f64,
                    ch[3] as f64,
                    polfuse_io::StokesConvention::E2p,
                );
                let y_l = fast::ln(s.intensity() as f32 + EPS);
                let y_s = [(s.s1 / s.s0) as f32, (s.s2 / s.s0) as f32];
                let class = self.dolp_class[m] as usize * BINS;
                let mut rl = [[0.0f32; 2]; MAX_CANDIDATES];
                let mut rs = [[0.0f32; 2]; MAX_CANDIDATES];
                for (c, p) in estimates.iter().enumerate() {
                    let p = p.expect("complete");
                    rl[c] = clip([p.l[m] - y_l, 0.0], CLIP[0]);
                    rs[c] = clip([p.z1[m] - y_s[0], p.z2[m] - y_s[1]], CLIP[1]);
                }
                let pos = self.bin_position(m, frame.timestamp_us);
                let b0 = pos as usize;
                let f = (pos - b0 as f32) as f64;
                let tile = self.tile_of(m);
                for (b, wt) in [(b0, 1.0 - f), (b0 + 1, f)] {
                    if b >= BINS || wt <= 0.0 {
                        continue;
                    }
                    // The DoLP class sorts the polarization's evidence only; the intensity's is one.
                    if good & 1 != 0 {
                        self.rel.fresh(tile, b, 0).push(&rl, k, var_l, wt);
                    }
                    if good & 2 != 0 {
                        self.rel.fresh(tile, class + b, 1).push(&rs, k, var_s, wt);
                    }
                }
            }
        }
        if complete {
            self.rel.commit();
            self.global = self.rel.global();
        }
        if let Some(t0) = self.t_frame {
            self.interval_us = (frame.timestamp_us - t0).max(1);
        }
        self.t_frame = Some(frame.timestamp_us);
        self.since_frame.fill(0);
        self.previous = Some((unit, frame.exposure_us()));
        self.t_latest = frame.timestamp_us;
        Ok(())
    }

    /// Weights of the cells marked in `used` (per cell: 1 with the frame baseline, 2 without, 3 both)
    /// at phase `phi` of the frame interval, with and without the frame baseline.
    fn cell_weights(&self, phi: f64, used: &[u8]) -> (Vec<CellWeights>, Vec<CellWeights>) {
        let k = self.candidates.len();
        let frames = self.candidates.iter().position(|&c| c == Candidate::Frames);
        let filter = self.candidates.iter().position(|&c| c == Candidate::Filter);
        let n_tiles = self.tiles_w * self.geometry.macro_size().1.div_ceil(self.config.tile);
        let mut all = vec![CellWeights::default(); n_tiles * REGIMES];
        let mut without = all.clone();
        let mut present = [false; MAX_CANDIDATES];
        present[..k].fill(true);
        // The networks' intensity is an encoding clipped to [0, 1] of full scale, normalised as their
        // training truth was, not a radiometric level: the intensity is blended from the frames and the
        // filter only (where there is one of them).
        let mut present_l = present;
        for (i, c) in self.candidates.iter().enumerate() {
            if matches!(c, Candidate::E2p | Candidate::FireNet) {
                present_l[i] = false;
            }
        }
        if !present_l.iter().any(|&p| p) {
            present_l = present;
        }
        // Where the frame is clipped or dark: no frame baseline.
        let mut absent = present;
        if let Some(f) = frames {
            absent[f] = false;
        }
        let mut absent_l = absent;
        // The filter alone where it runs: there is no evidence for anyone where the frame is bad, and
        // the filter is built for it (its adaptive gain follows the events where the frame clips).
        if let Some(f) = self.candidates.iter().position(|&c| c == Candidate::Filter) {
            absent = [false; MAX_CANDIDATES];
            absent[f] = true;
            absent_l = absent;
        }
        for t in 0..n_tiles {
            for b in 0..REGIMES {
                let u = used[t * REGIMES + b];
                if u == 0 {
                    continue;
                }
                for q in 0..QUANTITIES {
                    let (c, noise, samples) = self.rel.moments(t, b, q, &self.global);
                    // The filter is read unless the evidence shows a blend significantly better.
                    let evidence = reliability::Evidence {
                        samples,
                        default: filter,
                    };
                    // The frame baseline ages in the polarization only: the filter takes in each
                    // frame's intensity as well (its gain, Kalman or crossover) and is never staler
                    // than the frame there, so an intensity weight bought by a fresh frame is not
                    // earned (on slow pans it cost 2.5 %, seed 0).
                    let phase = if q == 0 { 1.0 } else { phi };
                    let fr = frames.map(|f| (f, phase, noise));
                    if u & 1 != 0 {
                        let mask = if q == 0 { &present_l } else { &present };
                        all[t * REGIMES + b].w[q] = reliability::weights(&c, k, mask, fr, evidence);
                        if let Some(f) = frames {
                            let m_ff = c[f * MAX_CANDIDATES + f];
                            let motion = (m_ff - 2.0 * noise).max(0.0) * phase.min(1.0);
                            all[t * REGIMES + b].frames[q] = (noise as f32, motion as f32);
                        }
                    }
                    if u & 2 != 0 {
                        let mask = if q == 0 { &absent_l } else { &absent };
                        without[t * REGIMES + b].w[q] = reliability::weights(&c, k, mask, None, evidence);
                    }
                }
            }
        }
        (all, without)
    }

    /// Blends the candidates' estimates at `t` (in the order of [`Arbiter::candidates`]; `None` leaves a
    /// candidate out) into `out`. `weights` receives each candidate's polarization weight per
    /// macro-pixel, candidate-major (K planes of the macro grid). [`Arbiter::blend_planes`] does the
    /// same with the estimates' [`Planes`] computed once by the caller.
    pub fn blend(
        &self,
        t: i64,
        estimates: &[Option<&PolarizationImage>],
        weights: &mut Vec<f32>,
        out: &mut PolarizationImage,
    ) -> Result<()> {
        let planes: Vec<Option<Planes>> = estimates.iter().map(|e| e.map(Planes::of)).collect();
        let both: Vec<Option<(&PolarizationImage, &Planes)>> =
            estimates.iter().zip(&planes).map(|(e, p)| e.zip(p.as_ref())).collect();
        self.blend_planes(t, &both, weights, out)
    }

    /// [`Arbiter::blend`] of estimates given with their [`Planes`] (which must be those of the image).
    pub fn blend_planes(
        &self,
        t: i64,
        estimates: &[Option<(&PolarizationImage, &Planes)>],
        weights: &mut Vec<f32>,
        out: &mut PolarizationImage,
    ) -> Result<()> {
        self.check_time(t, "readout")?;
        let (mw, mh) = self.geometry.macro_size();
        let n = mw * mh;
        let k = self.candidates.len();
        if estimates.len() != k {
            return Err(Error::Size(format!("{} estimates for {k} candidates", estimates.len())));
        }
        for (img, planes) in estimates.iter().flatten() {
            if (img.width, img.height) != (mw, mh) || planes.len() != n {
                return Err(Error::Size(format!(
                    "an estimate of {}x{} ({} planes) for a {mw}x{mh} macro-pixel grid",
                    img.width,
                    img.height,
                    planes.len()
                )));
            }
        }
        if (out.width, out.height) != (mw, mh) {
            *out = PolarizationImage::zeros(mw, mh);
        }
        weights.clear();
        weights.resize(k * n, 0.0);
        let phi = match self.t_frame {
            Some(tf) => ((t - tf) as f64 / self.interval_us as f64).clamp(0.0, 2.0),
            None => 1.0,
        };
        // Bin positions first, to compute the weights of the cells in use only.
        let n_tiles = self.tiles_w * mh.div_ceil(self.config.tile);
        let mut used = vec![0u8; n_tiles * REGIMES];
        let positions = self.bin_positions(t);
        let tiles = &self.tile_index;
        for (m, &pos) in positions.iter().enumerate() {
            let b0 = (pos as usize).min(BINS - 1);
            let b1 = (b0 + 1).min(BINS - 1);
            let e = if self.t_frame.is_none() { 3 } else { self.exposed[m] };
            // 1: a quantity reads the table with the frame baseline, 2: one reads it without.
            let bit = (e != 0) as u8 | ((e != 3) as u8) << 1;
            let base = tiles[m] as usize * REGIMES;
            let cell = base + self.dolp_class[m] as usize * BINS;
            for c in [base + b0, base + b1, cell + b0, cell + b1] {
                used[c] |= bit;
            }
        }
        let (all, without) = self.cell_weights(phi, &used);
        let frames = self.candidates.iter().position(|&c| c == Candidate::Frames);
        let present: Vec<bool> = estimates.iter().map(Option::is_some).collect();
        // The blended log intensity and normalized Stokes vector, turned into the output below in one
        // pass; macro-pixels whose weights are all on one candidate copy it instead (listed).
        let (mut bl, mut b1, mut b2) = (vec![0.0f32; n], vec![0.0f32; n], vec![0.0f32; n]);
        let mut copies: Vec<(u32, u8)> = Vec::new();
        for (m, &pos) in positions.iter().enumerate() {
            let b0 = (pos as usize).min(BINS - 1);
            let bb = (b0 + 1).min(BINS - 1);
            let f = pos - b0 as f32;
            let e = if self.t_frame.is_none() { 3 } else { self.exposed[m] };
            let tile = tiles[m] as usize;
            let mut w = [[0.0f32; MAX_CANDIDATES]; QUANTITIES];
            for q in 0..QUANTITIES {
                let table = if e >> q & 1 != 0 { &all } else { &without };
                // The intensity's statistics are the DoLP class 0 cells (they hold all its evidence).
                let cell = tile * REGIMES + if q == 1 { self.dolp_class[m] as usize * BINS } else { 0 };
                let (c0, c1) = (&table[cell + b0], &table[cell + bb]);
                let mut sum = 0.0;
                for c in 0..k {
                    let v = if present[c] {
                        (1.0 - f) * c0.w[q][c] + f * c1.w[q][c]
                    } else {
                        0.0
                    };
                    w[q][c] = v;
                    sum += v;
                }
                // The frame baseline's precision at this macro-pixel against its cell's: its own noise
                // (from its levels) in place of the cell's mean, the motion part kept.
                if let (Some(fr), true) = (frames, sum > 0.0) {
                    let (noise, motion) = (
                        (1.0 - f) * c0.frames[q].0 + f * c1.frames[q].0,
                        (1.0 - f) * c0.frames[q].1 + f * c1.frames[q].1,
                    );
                    let own = self.frame_noise[q][m];
                    if w[q][fr] > 0.0 && noise > 0.0 && own > 0.0 {
                        let g = ((noise + motion) / (own + motion)).clamp(0.05, 20.0);
                        let wf = w[q][fr] / sum;
                        let new = wf * g / (wf * g + 1.0 - wf);
                        let rest = if wf < 1.0 { (1.0 - new) / (1.0 - wf) } else { 0.0 };
                        for c in 0..k {
                            w[q][c] = if c == fr { new } else { w[q][c] / sum * rest };
                        }
                        sum = 1.0;
                    }
                }
                if sum > 0.0 {
                    let inv = 1.0 / sum;
                    w[q][..k].iter_mut().for_each(|v| *v = (*v * inv).clamp(0.0, 1.0));
                } else if let Some(c) = (0..k)
                    .find(|&c| present[c] && Some(c) != frames)
                    .or_else(|| (0..k).find(|&c| present[c]))
                {
                    w[q][c] = 1.0;
                }
            }
            for c in 0..k {
                weights[c * n + m] = w[1][c];
            }
            // All on one candidate with a physical estimate: copy it.
            if let Some(c) = (0..k)
                .find(|&c| w[0][c] >= 0.999 && w[1][c] >= 0.999 && estimates[c].is_some_and(|(_, p)| p.physical[m]))
            {
                copies.push((m as u32, c as u8));
                continue;
            }
            let (mut l, mut s1, mut s2) = (0.0f32, 0.0f32, 0.0f32);
            for (c, est) in estimates.iter().enumerate() {
                let Some((_, p)) = est else { continue };
                l += w[0][c] * p.l[m];
                s1 += w[1][c] * p.z1[m];
                s2 += w[1][c] * p.z2[m];
            }
            (bl[m], b1[m], b2[m]) = (l, s1, s2);
        }
        // |(s1, s2)| ≤ 1 for a convex blend of vectors of length ≤ 1; the clamp guards rounding.
        for m in 0..n {
            let i = (fast::exp(bl[m]) - EPS).max(0.0);
            out.intensity[m] = if i.is_finite() { i } else { 0.0 };
            let (s1, s2) = (b1[m], b2[m]);
            let d = (s1 * s1 + s2 * s2).sqrt().min(1.0);
            out.dolp[m] = d;
            let a = if d > 0.0 { 0.5 * fast::atan2(s2, s1) } else { 0.0 };
            out.aolp[m] = if a <= -std::f32::consts::FRAC_PI_2 {
                a + std::f32::consts::PI
            } else {
                a
            };
        }
        for (m, c) in copies {
            let (m, img) = (m as usize, estimates[c as usize].expect("weighted").0);
            out.intensity[m] = img.intensity[m];
            out.aolp[m] = img.aolp[m];
            out.dolp[m] = img.dolp[m];
        }
        Ok(())
    }

    /// Writes the arbiter's state for a checkpoint.
    pub fn save(&self, w: &mut SnapshotWriter) {
        w.f32s(&self.activity);
        w.i64s(&self.t_last);
        w.u16s(&self.since_frame);
        w.bytes(&self.exposed);
        w.f32s(&self.frame_noise[0]);
        w.f32s(&self.frame_noise[1]);
        w.bytes(&self.dolp_class);
        self.noise.save(w);
        self.rel.save(w);
        match &self.previous {
            Some((p, e)) => {
                w.bool(true);
                w.f32s(p);
                w.i64(*e);
            }
            None => w.bool(false),
        }
        w.bool(self.t_frame.is_some());
        w.i64(self.t_frame.unwrap_or(0));
        w.i64(self.interval_us);
        w.i64(self.t_latest);
    }

    /// Restores what [`Arbiter::save`] wrote into an arbiter of the same geometry and candidates.
    pub fn restore(&mut self, r: &mut SnapshotReader) -> Result<()> {
        let n = self.activity.len();
        let (a, t, s) = (r.f32s()?, r.i64s()?, r.u16s()?);
        let e = r.bytes()?.to_vec();
        let fnoise = [r.f32s()?, r.f32s()?];
        let class = r.bytes()?.to_vec();
        for len in [
            a.len(),
            t.len(),
            s.len(),
            e.len(),
            fnoise[0].len(),
            fnoise[1].len(),
            class.len(),
        ] {
            r.expect_len("arbiter cells", len, n)?;
        }
        self.noise.restore(r)?;
        self.rel.restore(r)?;
        self.previous = if r.bool()? {
            let p = r.f32s()?;
            r.expect_len("arbiter frame", p.len(), self.geometry.pixels())?;
            Some((p, r.i64()?))
        } else {
            None
        };
        let has = r.bool()?;
        let tf = r.i64()?;
        self.t_frame = has.then_some(tf);
        self.interval_us = r.i64()?.max(1);
        self.t_latest = r.i64()?;
        (self.activity, self.t_last, self.since_frame) = (a, t, s);
        self.exposed = e;
        self.frame_noise = fnoise;
        self.dolp_class = class;
        self.global = self.rel.global();
        Ok(())
    }
}
