//! The per-pixel complementary filter of Scheerlinck, Barnes & Mahony (ACCV 2018), run on every raw pixel
//! of the mosaic as in the PDAVIS work. See `cf.md`.
//!
//! Per pixel p: dL̂/dt = E(p, t) − α(p)·(L̂ − L^F). Between events the ODE is solved exactly, so an event
//! (t, σ) costs O(1): β = exp(−α·(t − t_last)), L̂ ← β·L̂ + (1 − β)·L^F + σ·c, t_last ← t. A frame enters
//! at its exposure midpoint in the paper's order: events up to it first, then every pixel is propagated
//! with the old L^F, then L^F is replaced by the new log frame (L̂ does not jump) and α(p) recomputed from
//! the adaptive gain. The first frame initialises L̂ = L^F. With no frames (the events-only high-pass
//! variant) L^F stays 0 and α is the high-pass cutoff. Beside L̂ each pixel carries its frame part (the
//! same ODE without events, updated only at frames), which the polarization readout's deadband needs
//! (`deadband.rs`).
//!
//! With [`CfConfig::kalman`] the frames act through a Kalman gain per pixel and frame instead of α
//! (`kalman.rs`): no pull between frames, and a correction at each frame from a fitted noise model.
//!
//! Time is integer µs; L̂ is kept in f64 so that hours of pure integration do not drift. Time going
//! backwards is an error, never a silent reset.

use crate::error::{Error, Result};
use crate::log_domain::LogDomain;
use crate::thresholds::Thresholds;
use polfuse_io::output::snapshot::{SnapshotReader, SnapshotWriter};
use polfuse_io::{EventBatch, Frame, MosaicLayout, SensorGeometry};
use std::f64::consts::PI;

mod deadband;
mod kalman;
mod kernels;

pub use kalman::{KalmanGain, PARAMETERS as KALMAN_PARAMETERS};

pub use kernels::{decay, exp_fast};
use kernels::{decay_chunk, FrameSwap, Readout};

/// The adaptive gain of the paper: less frame weight near under- and over-exposure.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdaptiveGain {
    /// Fraction of α kept at the extremes.
    pub lambda: f64,
    /// Width of the reduced-gain margins as a fraction of the log range.
    pub kappa: f64,
}

impl Default for AdaptiveGain {
    fn default() -> Self {
        Self {
            lambda: 0.1,
            kappa: 0.05,
        }
    }
}

impl AdaptiveGain {
    /// α(p) for a log frame value `lf` in the range [lmin, lmax].
    pub fn alpha(&self, alpha: f64, lf: f64, lmin: f64, lmax: f64) -> f64 {
        let span = lmax - lmin;
        if span <= 0.0 {
            return alpha;
        }
        let (l1, l2) = (lmin + self.kappa * span, lmax - self.kappa * span);
        let lf = lf.clamp(lmin, lmax);
        if lf < l1 {
            alpha * (self.lambda + (1.0 - self.lambda) * (lf - lmin) / (l1 - lmin))
        } else if lf > l2 {
            alpha * (self.lambda + (1.0 - self.lambda) * (lf - lmax) / (l2 - lmax))
        } else {
            alpha
        }
    }
}

/// Settings of the filter.
#[derive(Debug, Clone, PartialEq)]
pub struct CfConfig {
    /// Crossover α in rad/s (time constant 1/α); default 2π (1 Hz).
    pub alpha_rad_s: f64,
    /// Adaptive gain, or None for a constant α.
    pub adaptive: Option<AdaptiveGain>,
    /// The event thresholds (per channel, optionally per pixel).
    pub thresholds: Thresholds,
    /// Polarizer layout, for per-channel thresholds.
    pub mosaic: MosaicLayout,
    /// Below this |L̂ − L^F| a pixel counts as settled and leaves the incremental readout.
    pub settle_tolerance: f64,
    /// The polarization readout's deadband, in contrast thresholds (0: off): a macro-pixel's
    /// event-driven change of polarization smaller than this is taken as quantisation noise (see
    /// [`ComplementaryFilter::readout_linear_deadband`]).
    pub polarization_deadband: f64,
    /// The frames' gain per pixel and frame from a fitted noise model (`kalman.rs`) instead of the
    /// paper's crossover: α and the adaptive gain then serve only before the first frame.
    pub kalman: Option<KalmanGain>,
}

impl Default for CfConfig {
    fn default() -> Self {
        Self {
            alpha_rad_s: 2.0 * PI,
            adaptive: Some(AdaptiveGain::default()),
            thresholds: Thresholds::default(),
            mosaic: MosaicLayout::E2P,
            settle_tolerance: 1e-6,
            polarization_deadband: 1.0,
            kalman: None,
        }
    }
}

/// What an event reads before its decay is known: when the pixel last changed, how fast it forgets,
/// and what it forgets toward (16 bytes, four per cache line).
#[derive(Debug, Clone, Copy, Default)]
#[repr(C)]
struct Clock {
    t_last: i64,
    alpha: f32,
    lf: f32,
}

impl Clock {
    /// The estimate `l` (at `t_last`) carried to `t` ≥ `t_last` between events: β·l + (1 − β)·L^F.
    #[inline(always)]
    fn toward(&self, l: f64, t: i64) -> f64 {
        let beta = decay(self.alpha as f64 * (t - self.t_last).max(0) as f64);
        beta * l + (1.0 - beta) * self.lf as f64
    }

    /// The estimate read out at `t`: [`Clock::toward`], less `h` times the overstatement of the
    /// events' first step since the latest frame under the Kalman gain (`kalman.rs`; `h` is 0 for the
    /// crossover, where `lf` is the frame and not the estimate after it).
    #[inline(always)]
    fn estimate(&self, p: &Level, t: i64, h: f64) -> f64 {
        let l = self.toward(p.l, t);
        if h == 0.0 {
            l
        } else {
            l - h * kalman::overstatement(p, p.l - self.lf as f64)
        }
    }
}

/// What an event changes: the estimate, and the steps it adds (16 bytes). Split from [`Clock`] so that
/// each pass over a batch touches one 16-byte record per event (1.4 MB for a DAVIS346, within L2).
#[derive(Debug, Clone, Copy, Default)]
#[repr(C)]
struct Level {
    l: f64,
    /// The step of an OFF and of an ON event, −c_off and c_on, indexed by the polarity: a branch on a
    /// polarity that is ON half the time would be mispredicted half the time.
    step: [f32; 2],
}

/// Events are applied in chunks of this many, through scratch that stays in L1.
const CHUNK: usize = 1024;

/// How many events ahead the pixel records are prefetched: random pixels miss L2 once the event
/// stream itself has passed through it, and the loads of one event do not depend on the previous one.
const PREFETCH: usize = 32;

/// Asks for `records[idx]` to be brought into cache (a hint only: no effect on results).
#[inline(always)]
fn prefetch<T>(records: &[T], idx: Option<&u32>) {
    #[cfg(target_arch = "x86_64")]
    if let Some(p) = idx.and_then(|&i| records.get(i as usize)) {
        // SAFETY: a prefetch never faults, and the pointer is in bounds anyway.
        unsafe { std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(p as *const T as *const i8) };
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (records, idx);
}

/// Per-chunk scratch of the event path: pixel index, then α·Δt turned into the decay β, and the frame
/// term (1 − β)·L^F.
#[derive(Default)]
struct EventScratch {
    idx: Vec<u32>,
    beta: Vec<f64>,
    lf: Vec<f32>,
    pull: Vec<f64>,
}

/// The filter over a whole sensor.
pub struct ComplementaryFilter {
    geometry: SensorGeometry,
    config: CfConfig,
    /// Per pixel; α is stored ·1e-6, so that the event path multiplies by Δt in µs directly.
    clock: Vec<Clock>,
    level: Vec<Level>,
    scratch: EventScratch,
    t_latest: i64,
    exposure_term: f64,
    has_frame: bool,
    /// The log and α tables of the latest frame, kept for the next.
    frame_luts: (Vec<f32>, Vec<f32>),
    /// Per pixel, the frame part of L̂ at the latest frame: what the estimate would be had no event
    /// come since the first frame. The filter is linear, so L̂ minus this part carried to any time is
    /// the events' part, which the polarization deadband acts on.
    anchor: Vec<f32>,
    /// Time of the latest frame, µs.
    t_frame: i64,
    /// Pixels still settling after the last frame or readout (deduplicated).
    active: Vec<u32>,
    is_active: Vec<bool>,
    /// Pixels hit by events since the last incremental readout, with repeats (a sequential push keeps
    /// the event path cheap); folded into `active` at readout. Past `pixels()` entries it is dropped and
    /// `all_dirty` set instead, which bounds its memory.
    touched: Vec<u32>,
    all_dirty: bool,
    events_seen: u64,
    kalman: Option<kalman::KalmanState>,
    /// h of the Kalman gain's readout (0 for the crossover and before the first frame).
    shift: f64,
}

impl ComplementaryFilter {
    /// A filter with L̂ = L^F = 0 everywhere.
    pub fn new(geometry: SensorGeometry, config: CfConfig) -> Result<Self> {
        if !(config.alpha_rad_s.is_finite() && config.alpha_rad_s >= 0.0) {
            return Err(Error::Setting(format!(
                "alpha {} rad/s must be finite and >= 0",
                config.alpha_rad_s
            )));
        }
        if !(config.polarization_deadband.is_finite() && config.polarization_deadband >= 0.0) {
            return Err(Error::Setting(format!(
                "polarization deadband {} must be finite and >= 0",
                config.polarization_deadband
            )));
        }
        config.thresholds.validate(geometry)?;
        let clock = vec![
            Clock {
                alpha: (config.alpha_rad_s * 1e-6) as f32,
                ..Default::default()
            };
            geometry.pixels()
        ];
        let mut level = vec![Level::default(); geometry.pixels()];
        for y in 0..geometry.height {
            for x in 0..geometry.width {
                let c = config.thresholds.at(x, y, geometry.width, config.mosaic);
                let p = &mut level[y as usize * geometry.width as usize + x as usize];
                p.step = [-c.off as f32, c.on as f32];
            }
        }
        Ok(Self {
            geometry,
            clock,
            level,
            scratch: EventScratch::default(),
            t_latest: i64::MIN,
            exposure_term: 0.0,
            has_frame: false,
            frame_luts: (Vec::new(), Vec::new()),
            anchor: vec![0.0; geometry.pixels()],
            t_frame: 0,
            active: Vec::new(),
            is_active: vec![false; geometry.pixels()],
            touched: Vec::new(),
            all_dirty: false,
            events_seen: 0,
            kalman: config
                .kalman
                .map(|k| kalman::KalmanState::new(k, geometry.width as usize, geometry.height as usize)),
            shift: 0.0,
            config,
        })
    }

    /// The sensor.
    pub fn geometry(&self) -> SensorGeometry {
        self.geometry
    }

    /// The settings.
    pub fn config(&self) -> &CfConfig {
        &self.config
    }

    /// Latest time the filter has seen, µs.
    pub fn time_us(&self) -> i64 {
        self.t_latest
    }

    /// The Kalman gain's noise model in use, (a, b, u, v, w, w_c, h) of `kalman.rs`; None with the
    /// crossover.
    pub fn kalman_noise(&self) -> Option<[f64; KALMAN_PARAMETERS]> {
        self.kalman.as_ref().map(|k| k.theta())
    }

    /// Events processed so far.
    pub fn events_seen(&self) -> u64 {
        self.events_seen
    }

    /// ln(exposure_ms) of the current frame (0 before any frame).
    pub fn exposure_term(&self) -> f64 {
        self.exposure_term
    }

    fn check_time(&self, t: i64, what: &'static str) -> Result<()> {
        crate::error::ensure_forward(what, t, self.t_latest)
    }

    /// Applies time-ordered events. O(1) per event.
    pub fn events(&mut self, batch: &EventBatch) -> Result<()> {
        let Some(first) = batch.first_t() else { return Ok(()) };
        self.check_time(first, "event")?;
        // Sign bits of the successive differences, OR-ed: vectorises even on baseline x86-64.
        let n = batch.len();
        let backwards = batch.t[1..]
            .iter()
            .zip(&batch.t[..n - 1])
            .fold(0u64, |acc, (&b, &a)| acc | (b.wrapping_sub(a) as u64 >> 63));
        // The flag can also fire on an overflowing difference (times ±2⁶³ apart); re-check exactly. A
        // backwards pair that far apart could slip through, and Δt is clamped at 0 below for that case.
        if backwards != 0 {
            if let Some(i) = batch.t.windows(2).position(|w| w[1] < w[0]) {
                return Err(Error::TimeWentBackwards {
                    what: "event",
                    t_us: batch.t[i + 1],
                    last_us: batch.t[i],
                });
            }
        }
        let (w, h) = (self.geometry.width, self.geometry.height);
        // Validate the whole batch first (branch-free, vectorised) so that a bad batch changes nothing.
        let inside = batch
            .x
            .iter()
            .zip(&batch.y)
            .fold(true, |ok, (&x, &y)| ok & (x < w) & (y < h));
        if !inside {
            let i = (0..batch.len())
                .find(|&i| batch.x[i] >= w || batch.y[i] >= h)
                .expect("an outside event");
            return Err(Error::Size(format!(
                "event at ({}, {}) outside the {w}x{h} sensor",
                batch.x[i], batch.y[i]
            )));
        }
        let track = !self.all_dirty && self.touched.len() + batch.len() <= self.clock.len();
        if !track {
            self.all_dirty = true;
            self.touched.clear();
        }
        let mut start = 0;
        while start < n {
            let end = n.min(start + CHUNK);
            self.apply_chunk(batch, start, end);
            if track {
                self.touched.extend_from_slice(&self.scratch.idx);
            }
            start = end;
        }
        self.events_seen += batch.len() as u64;
        self.t_latest = batch.t[batch.len() - 1];
        Ok(())
    }

    /// Events `start..end` of a validated batch, in three passes over the chunk. The first reads each
    /// event's pixel clock (sequentially, so repeats of a pixel see the time of the one before), the
    /// second turns α·Δt into decays for the whole chunk at once, and the third updates the estimates
    /// (sequentially again). Each estimate is computed exactly as one fused pass would compute it,
    /// β·L̂ + (1 − β)·L^F + σ·c; the passes only let the exponentials run side by side.
    fn apply_chunk(&mut self, batch: &EventBatch, start: usize, end: usize) {
        let w = self.geometry.width as usize;
        let sc = &mut self.scratch;
        sc.idx.clear();
        sc.idx.extend(
            batch.x[start..end]
                .iter()
                .zip(&batch.y[start..end])
                .map(|(&x, &y)| (y as usize * w + x as usize) as u32),
        );
        let m = end - start;
        sc.beta.resize(m, 0.0);
        sc.lf.resize(m, 0.0);
        sc.pull.resize(m, 0.0);
        for (k, ((&idx, &t), (beta, lf))) in sc
            .idx
            .iter()
            .zip(&batch.t[start..end])
            .zip(sc.beta.iter_mut().zip(sc.lf.iter_mut()))
            .enumerate()
        {
            prefetch(&self.clock, sc.idx.get(k + PREFETCH));
            let c = &mut self.clock[idx as usize];
            *beta = c.alpha as f64 * t.saturating_sub(c.t_last).max(0) as f64;
            *lf = c.lf;
            c.t_last = t;
        }
        decay_chunk(&mut sc.beta, &sc.lf, &mut sc.pull);
        for (k, (((&idx, &beta), &pull), &on)) in sc
            .idx
            .iter()
            .zip(&sc.beta)
            .zip(&sc.pull)
            .zip(&batch.polarity[start..end])
            .enumerate()
        {
            prefetch(&self.level, sc.idx.get(k + PREFETCH));
            let p = &mut self.level[idx as usize];
            p.l = beta * p.l + pull + p.step[on as usize] as f64;
        }
    }

    /// Enters a frame at its exposure midpoint (call after all events before it). O(pixels).
    pub fn frame(&mut self, frame: &Frame) -> Result<()> {
        if frame.width != self.geometry.width || frame.height != self.geometry.height {
            return Err(Error::Size(format!(
                "frame of {}x{} on a {}x{} filter",
                frame.width, frame.height, self.geometry.width, self.geometry.height
            )));
        }
        let t = frame.timestamp_us;
        self.check_time(t, "frame")?;
        let domain = self.config.thresholds.domain;
        // L^F and α(p) depend only on the sample value: one table of each per frame.
        let (mut log, mut gain_lut) = std::mem::take(&mut self.frame_luts);
        domain.log_lut(frame, &mut log);
        self.exposure_term = domain.exposure_term(frame);
        let (lmin, lmax) = domain.range(self.exposure_term);
        let alpha = self.config.alpha_rad_s;
        let gain = self.config.adaptive;
        gain_lut.clear();
        // Under the Kalman gain no pixel is pulled: no α to tabulate.
        if self.kalman.is_none() {
            gain_lut.extend(log.iter().map(|&new| {
                let a = gain.map_or(alpha, |g| g.alpha(alpha, new as f64, lmin, lmax));
                (a * 1e-6) as f32
            }));
        }
        let swap = FrameSwap {
            t,
            t_previous: self.t_frame,
            first: !self.has_frame,
            log: &log,
            alpha: &gain_lut,
        };
        match &mut self.kalman {
            Some(k) => k.frame(
                t,
                self.has_frame
                    .then(|| t.saturating_sub(self.t_frame).max(0) as f64 * 1e-6),
                &log,
                self.exposure_term,
                LogDomain::dn8_scale(frame),
                domain.offset,
                &mut self.clock,
                &mut self.level,
                &mut self.anchor,
                &frame.pixels,
            ),
            None => swap.run(&mut self.clock, &mut self.level, &mut self.anchor, &frame.pixels),
        }
        self.shift = self.kalman.as_ref().map_or(0.0, |k| k.theta()[6]);
        self.t_frame = t;
        self.frame_luts = (log, gain_lut);
        self.has_frame = true;
        self.t_latest = t;
        // Every pixel settles anew: the next incremental readout reads them all (marked lazily, so a
        // frame costs nothing here when no incremental readout follows).
        self.touched.clear();
        self.all_dirty = true;
        Ok(())
    }

    /// Writes the filter's state for a checkpoint (the settings are the caller's to restore).
    pub fn save(&self, w: &mut SnapshotWriter) {
        w.u64(self.clock.len() as u64);
        w.f64s(&self.level.iter().map(|p| p.l).collect::<Vec<_>>());
        w.i64s(&self.clock.iter().map(|c| c.t_last).collect::<Vec<_>>());
        w.f32s(&self.clock.iter().map(|c| c.lf).collect::<Vec<_>>());
        w.f32s(&self.clock.iter().map(|c| c.alpha).collect::<Vec<_>>());
        w.f32s(&self.level.iter().map(|p| p.step[1]).collect::<Vec<_>>());
        w.f32s(&self.level.iter().map(|p| -p.step[0]).collect::<Vec<_>>());
        w.f32s(&self.anchor);
        w.i64(self.t_frame);
        w.i64(self.t_latest);
        w.f64(self.exposure_term);
        w.bool(self.has_frame);
        w.u64(self.events_seen);
        if let Some(k) = &self.kalman {
            k.save(w);
        }
    }

    /// Restores what [`ComplementaryFilter::save`] wrote into a filter made with the same geometry
    /// and settings. The next incremental readout reads every pixel.
    pub fn restore(&mut self, r: &mut SnapshotReader) -> Result<()> {
        let n = r.u64()? as usize;
        r.expect_len("filter pixels", n, self.clock.len())?;
        let l = r.f64s()?;
        let t = r.i64s()?;
        let f32s: Vec<Vec<f32>> = (0..5).map(|_| r.f32s()).collect::<polfuse_io::Result<_>>()?;
        for v in [l.len(), t.len()].into_iter().chain(f32s.iter().map(|v| v.len())) {
            r.expect_len("filter pixels", v, n)?;
        }
        for (k, (c, p)) in self.clock.iter_mut().zip(&mut self.level).enumerate() {
            *c = Clock {
                t_last: t[k],
                lf: f32s[0][k],
                alpha: f32s[1][k],
            };
            *p = Level {
                l: l[k],
                step: [-f32s[3][k], f32s[2][k]],
            };
        }
        self.anchor.copy_from_slice(&f32s[4]);
        self.t_frame = r.i64()?;
        self.t_latest = r.i64()?;
        self.exposure_term = r.f64()?;
        self.has_frame = r.bool()?;
        self.events_seen = r.u64()?;
        if let Some(k) = &mut self.kalman {
            k.restore(r)?;
            if self.has_frame {
                self.shift = k.theta()[6];
            }
        }
        self.touched.clear();
        self.all_dirty = true;
        Ok(())
    }

    /// True once a frame has been entered.
    pub fn has_frame(&self) -> bool {
        self.has_frame
    }

    /// L̂ of pixel `idx` at time `t` (≥ its last update), without changing the state.
    #[inline]
    pub fn log_at(&self, idx: usize, t: i64) -> f64 {
        self.clock[idx].estimate(&self.level[idx], t, self.shift)
    }

    /// The log estimate of every pixel at `t` into `out` (resized); each value is
    /// [`ComplementaryFilter::log_at`]'s, in one vectorised pass.
    pub fn readout_log(&self, t: i64, out: &mut Vec<f32>) -> Result<()> {
        self.readout(t, None, out)
    }

    /// Incremental readout at `t`: updates in `out` only the pixels that changed since the previous
    /// incremental readout (events, or still settling after a frame). `out` must hold the previous
    /// readout (or be empty: then every pixel is written). Returns the number of pixels written.
    pub fn readout_log_incremental(&mut self, t: i64, out: &mut Vec<f32>) -> Result<usize> {
        self.check_time(t, "readout")?;
        if out.len() != self.clock.len() {
            self.readout(t, None, out)?;
            return Ok(self.clock.len());
        }
        if std::mem::take(&mut self.all_dirty) {
            self.active.clear();
            self.active.extend(0..self.clock.len() as u32);
            self.is_active.iter_mut().for_each(|a| *a = true);
        }
        for &idx in &self.touched {
            if !self.is_active[idx as usize] {
                self.is_active[idx as usize] = true;
                self.active.push(idx);
            }
        }
        self.touched.clear();
        let tol = self.config.settle_tolerance;
        let mut keep = 0;
        let n = self.active.len();
        for k in 0..n {
            let idx = self.active[k] as usize;
            let v = self.log_at(idx, t);
            out[idx] = v as f32;
            // A pixel that does not decay (α = 0) holds its value until the next event or frame.
            let c = &self.clock[idx];
            if c.alpha != 0.0 && (v - c.lf as f64).abs() > tol {
                self.active[keep] = idx as u32;
                keep += 1;
            } else {
                self.is_active[idx] = false;
            }
        }
        self.active.truncate(keep);
        Ok(n)
    }

    /// Pixels that an incremental readout would touch now (an upper bound while events are pending).
    pub fn active_pixels(&self) -> usize {
        if self.all_dirty {
            self.clock.len()
        } else {
            self.active.len() + self.touched.len()
        }
    }

    /// Linear estimate (8-bit-scaled DN, ≥ 0) of every pixel at `t`.
    pub fn readout_linear(&self, t: i64, out: &mut Vec<f32>) -> Result<()> {
        self.readout_linear_scaled(t, 1.0, out)
    }

    /// [`ComplementaryFilter::readout_linear`] times `scale`, in one pass that runs in vector
    /// registers: the decay to `t`, the estimate, and its exponential (the log domain's inverse,
    /// [`crate::log_domain::LogDomain::dn8_of`], with [`exp_fast`]).
    pub fn readout_linear_scaled(&self, t: i64, scale: f64, out: &mut Vec<f32>) -> Result<()> {
        self.readout(t, Some(scale), out)
    }

    /// Every pixel at `t`: the log estimate, or with `scale` the scaled linear one.
    fn readout(&self, t: i64, scale: Option<f64>, out: &mut Vec<f32>) -> Result<()> {
        self.check_time(t, "readout")?;
        out.resize(self.clock.len(), 0.0);
        let k = Readout {
            t,
            offset: self.config.thresholds.domain.offset,
            exposure: self.exposure_term,
            scale,
            shift: self.shift,
        };
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx512f") {
                // SAFETY: the CPU has AVX-512F, checked just above.
                unsafe { k.run_avx512(&self.clock, &self.level, out) };
                return Ok(());
            }
            if std::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU has AVX2, checked just above.
                unsafe { k.run_avx2(&self.clock, &self.level, out) };
                return Ok(());
            }
        }
        k.run(&self.clock, &self.level, out);
        Ok(())
    }
}

#[cfg(test)]
mod tests;
