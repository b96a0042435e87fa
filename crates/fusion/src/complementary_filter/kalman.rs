//! The frames' gain chosen per pixel and per frame: a scalar Kalman update whose noise model is fitted
//! online to the frames' innovations, so that the filter sets its own crossover from the data.
//!
//! The paper's filter pulls every pixel toward the latest frame at a fixed rate α. That rate is wrong
//! both ways: in slow scenes the events' quantisation makes the frames the better estimate and α is
//! too small, in fast scenes the pull drags the estimate back toward a stale frame, and in the dark the
//! frames are noisy and should be averaged over many. Here each pixel carries the variance P of its
//! estimate instead, in the filter's log domain (and each 2x2 block the variance of what its pixels
//! share):
//!
//! - **Between frames** only the events move the estimate (no pull): L̂ ← L̂ + σ·c. What they add to
//!   the variance grows with the change they made since the previous frame, Δ = L̂⁻ − L̂⁺_prev, and
//!   with the time T since it:
//!   P⁻ = P⁺ + u·Δ² + v·c·|Δ| + w·T.
//!   u is the relative mismatch of the thresholds (n steps of c(1 ± s) in one direction err by n·c·s,
//!   so u = s²), v the quantisation and noise of the steps (the true change lies within about ±c of
//!   their sum), w what changes without events (drift under one threshold).
//! - **The first event after a frame overstates the change.** A pixel fires when its log has moved one
//!   threshold from where it last fired, and at a frame it stands anywhere in that interval, so the
//!   change from the frame to its first event is on average about half a threshold, not a whole
//!   one; photoreceptor lag and refractory losses push the other way. The estimate read out is
//!   therefore L̂ − h·sgn(D)·min(|D|, c), D = L̂ − L̂⁺ the events' change since the latest frame, with h
//!   fitted at every frame (prior ½) to the pixels that had events, by regressing their innovations
//!   on −sgn(D)·min(|D|, c). It acts on the readout and on the frame update alike.
//! - **A frame** measures L with variance R = (a + b·DN₈) / (DN₈ + o)² (read noise a and shot noise b,
//!   in 8-bit DN², carried through ln(DN₈ + o)); a clipped sample (0, or 98 % of full scale and more)
//!   measures nothing (R = ∞). The first frame sets L̂ = L^F and P = R.
//! - **Shared and own errors.** What drifts without events is mostly shared by the four pixels of a
//!   2x2 block (a sub-threshold pan moves all four), while frame noise and the events' quantisation
//!   are each pixel's own. So the innovation y_i = L^F_i − L̂⁻_i of a block is split into its mean ȳ
//!   and each pixel's deviation y_i − ȳ. The mean takes the block's gain
//!   K_c = (D⁻ + P̄/n) / (D⁻ + P̄/n + R̄/n), with D⁻ = D⁺ + w_c·T the shared drift's variance and P̄, R̄
//!   the means over the block's n measured pixels; each deviation takes the pixel's own gain
//!   K_i = P⁻_i / (P⁻_i + R_i). So L̂⁺_i = L̂⁻_i + K_c·ȳ + K_i·(y_i − ȳ), P⁺_i = (1 − K_i)·P⁻_i, and D⁺ is what
//!   the shared update leaves beyond the pixels' own. Where all gains are equal this is the scalar
//!   Kalman step K·y_i; in practice the intensity follows the frames through a drift, while the
//!   polarization (the deviations) averages the frames' noise over many frames.
//! - **The fit**, in parts, each a weighted regression whose normal equations every frame adds to and
//!   forgets with a memory of about `memory_frames` frames:
//!   - the frames' noise (a, b), from blocks with no event since the last frame: the deviation of each
//!     pixel's change of frame value from the block's mean change has E[·] ≈ ¾·(R before + R after),
//!     with no shared drift in it. It is fitted apart from the events' terms on purpose: fitted from
//!     the innovations, a lagging estimate would read as frame noise, lower the gain and lag more;
//!   - the events' terms and the own drift (u, v, w), from each pixel's deviation, whose
//!     E[(y_i − ȳ)²] ≈ ¾·(P⁺_i + R_i + u·Δ² + v·c·|Δ| + w·T);
//!   - the shared drift w_c, from the block means, E[ȳ²] = D⁺ + P̄/n + R̄/n + w_c·T;
//!   - the overstatement h, from the pixels with events (above).
//!
//!   Each sample is weighted by 1/E[·]² (a squared Gaussian's variance is 2·E[·]², so this is the
//!   efficient weighting; 1/E[·] for h, a plain regression), and clipped at |y| ≤ 1 so that occlusion
//!   edges do not swamp the fit. A weak prior (worth [`PRIOR_PIXELS`] pixels at typical features)
//!   keeps θ = (a, b, u, v, w, w_c, h) defined where the data say nothing (no events yet, say). θ is the
//!   non-negative least-squares solution (by coordinate descent) and serves from the next frame on.
//!
//! The filter stays linear between frames, so the polarization deadband's split of L̂ into a frame part
//! and an events part holds: the frame part takes the same Kalman step.

// Parameter indices address several small arrays at once (normal equations, θ, priors).
#![allow(clippy::needless_range_loop)]

use super::{Clock, Level};
use polfuse_io::output::snapshot::{SnapshotReader, SnapshotWriter};
use rayon::prelude::*;

/// The prior's weight, in pixels at typical features.
pub const PRIOR_PIXELS: f64 = 200.0;

/// The number of parameters of the noise model, θ = (a, b, u, v, w, w_c, h).
pub const PARAMETERS: usize = 7;

/// Settings of the Kalman frame gain.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KalmanGain {
    /// The noise model θ = (a, b, u, v, w, w_c, h) held fixed instead of fitted (None: fitted online, from
    /// [`KalmanGain::PRIOR`]).
    pub fixed: Option<[f64; PARAMETERS]>,
    /// Memory of the fit, in frames.
    pub memory_frames: f64,
}

impl Default for KalmanGain {
    fn default() -> Self {
        Self {
            fixed: None,
            memory_frames: 20.0,
        }
    }
}

impl KalmanGain {
    /// Where the fit starts: 2 DN read noise, the shot noise of a gain of 0.1 DN per electron, 15 %
    /// threshold mismatch, a quantisation of c²/12 per threshold, 0.01 ln² per second of drift of each
    /// pixel and as much shared by a block, and half a threshold of overstatement.
    pub const PRIOR: [f64; PARAMETERS] = [4.0, 0.1, 0.0225, 1.0 / 12.0, 0.01, 0.01, 0.5];
}

/// Normal equations of an N-parameter weighted least-squares fit (the full matrix; N ≤ 3 here).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Normal<const N: usize> {
    a: [[f64; N]; N],
    b: [f64; N],
}

impl<const N: usize> Default for Normal<N> {
    fn default() -> Self {
        Self {
            a: [[0.0; N]; N],
            b: [0.0; N],
        }
    }
}

impl<const N: usize> Normal<N> {
    #[inline(always)]
    fn add(&mut self, x: [f64; N], target: f64, weight: f64) {
        for j in 0..N {
            for m in j..N {
                self.a[j][m] += weight * x[j] * x[m];
            }
            self.b[j] += weight * x[j] * target;
        }
    }

    /// `keep`·self + other.
    fn forget_and_add(&mut self, keep: f64, other: &Self) {
        for j in 0..N {
            for m in j..N {
                self.a[j][m] = keep * self.a[j][m] + other.a[j][m];
            }
            self.b[j] = keep * self.b[j] + other.b[j];
        }
    }

    /// The non-negative solution with a ridge toward `prior` of `strength[j]` on parameter j, by
    /// coordinate descent from `start`.
    fn solve(&self, prior: [f64; N], strength: [f64; N], start: [f64; N]) -> [f64; N] {
        let mut a = self.a;
        let mut b = self.b;
        for j in 0..N {
            for m in 0..j {
                a[j][m] = a[m][j];
            }
            a[j][j] += strength[j];
            b[j] += strength[j] * prior[j];
        }
        let mut x = start;
        for _ in 0..200 {
            for j in 0..N {
                let off: f64 = (0..N).filter(|&m| m != j).map(|m| a[j][m] * x[m]).sum();
                x[j] = ((b[j] - off) / a[j][j]).max(0.0);
            }
        }
        if x.iter().all(|v| v.is_finite()) {
            x
        } else {
            start
        }
    }

    fn to_vec(self) -> Vec<f64> {
        self.a.iter().flatten().chain(&self.b).copied().collect()
    }

    fn from_slice(v: &[f64]) -> Self {
        let mut n = Self::default();
        for j in 0..N {
            n.a[j].copy_from_slice(&v[j * N..(j + 1) * N]);
        }
        n.b.copy_from_slice(&v[N * N..]);
        n
    }
}

/// What one frame adds to the fits.
#[derive(Default)]
struct Fits {
    noise: Normal<2>,
    events: Normal<3>,
    shared: Normal<1>,
    over: Normal<1>,
}

impl Fits {
    fn add(&mut self, o: &Fits) {
        self.noise.forget_and_add(1.0, &o.noise);
        self.events.forget_and_add(1.0, &o.events);
        self.shared.forget_and_add(1.0, &o.shared);
        self.over.forget_and_add(1.0, &o.over);
    }
}

/// Per pixel and fitted state of the Kalman gain.
#[derive(Debug, Clone)]
pub(super) struct KalmanState {
    settings: KalmanGain,
    width: usize,
    /// P⁺ per pixel, after the latest frame: the error each pixel has on its own.
    variance: Vec<f32>,
    /// D⁺ per 2x2 block, after the latest frame: the error its pixels share.
    common: Vec<f32>,
    /// L^F per pixel of the latest frame (the clock's `lf` holds L̂⁺ instead, from which the
    /// readout measures the events' change).
    last_frame: Vec<f32>,
    /// ln(exposure_ms) of the latest frame, to turn its L^F back into DN₈.
    exposure: f64,
    /// The log domain's offset (set at each frame).
    offset: f64,
    noise: Normal<2>,
    events: Normal<3>,
    shared: Normal<1>,
    overstatement: Normal<1>,
    theta: [f64; PARAMETERS],
    /// R per sample value of the latest frame's format.
    r_lut: Vec<f32>,
}

/// sgn(D)·min(|D|, c) for the events' change D since the latest frame, c the threshold of its sign:
/// what the readout takes h times off the estimate.
#[inline(always)]
pub(super) fn overstatement(p: &Level, d: f64) -> f64 {
    if d > 0.0 {
        d.min(p.step[1] as f64)
    } else if d < 0.0 {
        d.max(p.step[0] as f64)
    } else {
        0.0
    }
}

/// R of a sample of `dn` 8-bit DN under the noise model (a, b).
#[inline(always)]
fn frame_variance(a: f64, b: f64, dn: f64, offset: f64) -> f64 {
    (a + b * dn) / ((dn + offset) * (dn + offset))
}

/// The frame-noise features of a sample: R(dn) = a·x[0] + b·x[1].
#[inline(always)]
fn noise_features(dn: f64, offset: f64) -> [f64; 2] {
    let d = 1.0 / ((dn + offset) * (dn + offset));
    [d, dn * d]
}

/// The part of a 2x2 block's variance that a pixel's own deviation from the block's mean keeps.
const OWN: f64 = 0.75;

/// What one pixel brings to its block's update.
#[derive(Clone, Copy, Default)]
struct Pixel {
    idx: usize,
    /// Raw estimate at the frame, and with the overstatement taken off.
    raw: f64,
    l: f64,
    shift: f64,
    /// |Δ| and the threshold, for the events' features.
    delta: f64,
    step: f64,
    /// P⁺ before, P⁻, R, L^F, and L^F of the previous frame.
    prior: f64,
    predicted: f64,
    r: f64,
    new: f64,
    last: f64,
    /// The frame's sample in 8-bit DN.
    dn: f64,
}

impl KalmanState {
    pub(super) fn new(settings: KalmanGain, width: usize, height: usize) -> Self {
        let blocks = width.div_ceil(2) * height.div_ceil(2);
        Self {
            settings,
            width,
            variance: vec![0.0; width * height],
            common: vec![0.0; blocks],
            last_frame: vec![0.0; width * height],
            exposure: 0.0,
            offset: 0.0,
            noise: Normal::default(),
            events: Normal::default(),
            shared: Normal::default(),
            overstatement: Normal::default(),
            theta: settings.fixed.unwrap_or(KalmanGain::PRIOR),
            r_lut: Vec::new(),
        }
    }

    /// The noise model in use: (a, b, u, v, w, w_c, h).
    pub(super) fn theta(&self) -> [f64; PARAMETERS] {
        self.theta
    }

    /// Fills the table of R per sample value (`scale` to 8-bit DN, `offset` of the log domain, `top`
    /// the largest sample value); clipped samples measure nothing.
    fn fill_r(&mut self, scale: f64, offset: f64, top: usize) {
        let [a, b, ..] = self.theta;
        self.r_lut.clear();
        self.r_lut.extend((0..=top).map(|v| {
            let dn = v as f64 * scale;
            if v == 0 || dn >= 0.98 * 255.0 {
                f32::INFINITY
            } else {
                frame_variance(a, b, dn, offset).max(1e-12) as f32
            }
        }));
    }

    /// Enters a frame: `log` is L^F per sample value (`exposure` its ln(exposure_ms) term), `t_us`
    /// the frame's time and `interval_s` the time since the previous frame (None for the first).
    /// Updates the estimates, the frame parts, the clocks (α = 0: no pull) and, unless fixed, the
    /// noise model.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn frame(
        &mut self,
        t_us: i64,
        interval_s: Option<f64>,
        log: &[f32],
        exposure: f64,
        scale: f64,
        offset: f64,
        clock: &mut [Clock],
        level: &mut [Level],
        anchor: &mut [f32],
        samples: &[u16],
    ) {
        let top = log.len() - 1;
        self.offset = offset;
        self.fill_r(scale, offset, top);
        let Some(t) = interval_s else {
            for (i, ((c, p), a)) in clock
                .iter_mut()
                .zip(level.iter_mut())
                .zip(anchor.iter_mut())
                .enumerate()
            {
                let s = (samples[i] as usize).min(top);
                let (new, r) = (log[s], self.r_lut[s]);
                p.l = new as f64;
                *a = new;
                self.variance[i] = if r.is_finite() { r } else { 1.0 };
                self.last_frame[i] = new;
                *c = Clock {
                    t_last: t_us,
                    alpha: 0.0,
                    lf: new,
                };
            }
            self.common.iter_mut().for_each(|d| *d = 0.0);
            self.exposure = exposure;
            return;
        };
        // Rows of blocks are independent (each its own pixels and block parts): in parallel, with
        // their fits summed in row order, so that the result does not depend on the threads.
        let w = self.width.max(1);
        let ctx = FrameContext {
            theta: self.theta,
            exposure: self.exposure,
            offset: self.offset,
            r_lut: &self.r_lut,
            log,
            top,
            scale,
            t,
            t_us,
            width: w,
        };
        let rows: Vec<Fits> = self
            .variance
            .par_chunks_mut(2 * w)
            .zip(self.last_frame.par_chunks_mut(2 * w))
            .zip(self.common.par_chunks_mut(w.div_ceil(2)))
            .zip(clock.par_chunks_mut(2 * w))
            .zip(level.par_chunks_mut(2 * w))
            .zip(anchor.par_chunks_mut(2 * w))
            .zip(samples.par_chunks(2 * w))
            .map(
                |((((((variance, last_frame), common), clock), level), anchor), samples)| {
                    ctx.row(BlockRow {
                        variance,
                        last_frame,
                        common,
                        clock,
                        level,
                        anchor,
                        samples,
                    })
                },
            )
            .collect();
        let mut fits = Fits::default();
        for r in &rows {
            fits.add(r);
        }
        self.exposure = exposure;
        if self.settings.fixed.is_none() {
            let keep = 1.0 - 1.0 / self.settings.memory_frames.max(1.0);
            self.noise.forget_and_add(keep, &fits.noise);
            self.events.forget_and_add(keep, &fits.events);
            self.shared.forget_and_add(keep, &fits.shared);
            self.overstatement.forget_and_add(keep, &fits.over);
            self.theta = self.solve(offset, t);
        }
    }

    /// θ from the fits and the prior: [`PRIOR_PIXELS`] pixels at 50 DN with a change of one
    /// threshold of 0.2 over `interval_s`, each feature alone, at the weight such a pixel would have.
    fn solve(&self, offset: f64, interval_s: f64) -> [f64; PARAMETERS] {
        let [pa, pb, pu, pv, pw, pc, ph] = KalmanGain::PRIOR;
        let (dn, c) = (50.0, 0.2);
        let xn = noise_features(dn, offset).map(|x| 2.0 * OWN * x);
        let en = pa * xn[0] + pb * xn[1];
        let [a, b] = self.noise.solve(
            [pa, pb],
            xn.map(|x| PRIOR_PIXELS * x * x / (en * en)),
            [self.theta[0], self.theta[1]],
        );
        let xe = [c * c, c * c, interval_s];
        let ee = frame_variance(pa, pb, dn, offset) + pu * xe[0] + pv * xe[1] + pw * xe[2];
        let [u, v, w] = self.events.solve(
            [pu, pv, pw],
            xe.map(|x| PRIOR_PIXELS * x * x / (ee * ee)),
            [self.theta[2], self.theta[3], self.theta[4]],
        );
        let es = ee / 4.0 + pc * interval_s;
        let blocks = PRIOR_PIXELS / 4.0;
        let [wc] = self
            .shared
            .solve([pc], [blocks * interval_s * interval_s / (es * es)], [self.theta[5]]);
        let [h] = self
            .overstatement
            .solve([ph], [PRIOR_PIXELS * c * c / ee], [self.theta[6]]);
        [a, b, u, v, w, wc, h]
    }

    pub(super) fn save(&self, w: &mut SnapshotWriter) {
        w.f32s(&self.variance);
        w.f32s(&self.common);
        w.f32s(&self.last_frame);
        w.f64(self.exposure);
        w.f64s(&self.noise.to_vec());
        w.f64s(&self.events.to_vec());
        w.f64s(&self.shared.to_vec());
        w.f64s(&self.overstatement.to_vec());
        w.f64s(&self.theta);
    }

    pub(super) fn restore(&mut self, r: &mut SnapshotReader) -> polfuse_io::Result<()> {
        let n = self.variance.len();
        let (variance, common, last_frame) = (r.f32s()?, r.f32s()?, r.f32s()?);
        r.expect_len("Kalman pixels", variance.len(), n)?;
        r.expect_len("Kalman blocks", common.len(), self.common.len())?;
        r.expect_len("Kalman pixels", last_frame.len(), n)?;
        let exposure = r.f64()?;
        let (noise, events, shared, over, theta) = (r.f64s()?, r.f64s()?, r.f64s()?, r.f64s()?, r.f64s()?);
        r.expect_len("Kalman noise fit", noise.len(), 6)?;
        r.expect_len("Kalman events fit", events.len(), 12)?;
        r.expect_len("Kalman shared fit", shared.len(), 2)?;
        r.expect_len("Kalman overstatement fit", over.len(), 2)?;
        r.expect_len("Kalman noise model", theta.len(), PARAMETERS)?;
        self.variance = variance;
        self.common = common;
        self.last_frame = last_frame;
        self.exposure = exposure;
        self.noise = Normal::from_slice(&noise);
        self.events = Normal::from_slice(&events);
        self.shared = Normal::from_slice(&shared);
        self.overstatement = Normal::from_slice(&over);
        self.theta.copy_from_slice(&theta);
        Ok(())
    }
}

/// What every block of one frame's update reads.
struct FrameContext<'a> {
    theta: [f64; PARAMETERS],
    /// ln(exposure_ms) of the previous frame, and the log domain's offset.
    exposure: f64,
    offset: f64,
    r_lut: &'a [f32],
    log: &'a [f32],
    top: usize,
    scale: f64,
    t: f64,
    t_us: i64,
    width: usize,
}

/// The state of one row of blocks: two sensor rows (one at the bottom of an odd height), and the
/// rows' block parts.
struct BlockRow<'a> {
    variance: &'a mut [f32],
    last_frame: &'a mut [f32],
    common: &'a mut [f32],
    clock: &'a mut [Clock],
    level: &'a mut [Level],
    anchor: &'a mut [f32],
    samples: &'a [u16],
}

impl FrameContext<'_> {
    /// Updates one row of blocks; returns what the fits learn from it.
    fn row(&self, mut row: BlockRow) -> Fits {
        let w = self.width;
        let h = row.variance.len() / w;
        let mut fits = Fits::default();
        for bx in 0..w.div_ceil(2) {
            let mut block = [Pixel::default(); 4];
            let mut n = 0;
            for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                let (x, y) = (2 * bx + dx, dy);
                if x < w && y < h {
                    let i = y * w + x;
                    block[n] = self.pixel(i, (row.samples[i] as usize).min(self.top), &row);
                    n += 1;
                }
            }
            self.update(&block[..n], bx, &mut fits, &mut row);
        }
        fits
    }

    /// One pixel's prediction at the frame (`i` its index in the row, `s` its sample clamped to the
    /// format).
    #[inline(always)]
    fn pixel(&self, i: usize, s: usize, row: &BlockRow) -> Pixel {
        let [_, _, u, v, wp, _, h] = self.theta;
        let (c, p) = (&row.clock[i], &row.level[i]);
        let raw = c.toward(p.l, self.t_us);
        let shift = overstatement(p, raw - c.lf as f64);
        let l = raw - h * shift;
        let delta = (l - c.lf as f64).abs();
        let step = 0.5 * (p.step[1] - p.step[0]) as f64;
        let prior = row.variance[i] as f64;
        Pixel {
            idx: i,
            raw,
            l,
            shift,
            delta,
            step,
            prior,
            predicted: prior + u * delta * delta + v * step * delta + wp * self.t,
            r: self.r_lut[s] as f64,
            new: self.log[s] as f64,
            last: row.last_frame[i] as f64,
            dn: s as f64 * self.scale,
        }
    }

    /// The update of one block (`b` its index in the row): the shared part of the innovation at the
    /// shared gain, each pixel's deviation from it at its own gain; and what the fits learn from it.
    fn update(&self, block: &[Pixel], b: usize, fits: &mut Fits, row: &mut BlockRow) {
        let [a0, b0, _, _, _, wc, _] = self.theta;
        let t = self.t;
        let anchor = &mut *row.anchor;
        let valid = || block.iter().filter(|q| q.r.is_finite());
        let nv = valid().count() as f64;
        let shared_prior = row.common[b] as f64 + wc * t;
        // Means over the block's measured pixels: the innovation, the frame part's innovation, and
        // the variances of the mean's own errors (R / n and P⁻ / n).
        let (mut y_mean, mut a_mean, mut r_mean, mut p_mean, mut kc) = (0.0, 0.0, 0.0, 0.0, 0.0);
        if nv > 0.0 {
            for q in valid() {
                y_mean += q.new - q.l;
                a_mean += q.new - anchor[q.idx] as f64;
                r_mean += q.r;
                p_mean += q.predicted;
            }
            (y_mean, a_mean, r_mean, p_mean) = (y_mean / nv, a_mean / nv, r_mean / (nv * nv), p_mean / (nv * nv));
            let total = shared_prior + p_mean;
            kc = total / (total + r_mean);
            // What the fits learn: the shared innovation, each pixel's deviation from it, the frames'
            // noise where no event came, and the overstatement where one did.
            let e = total + r_mean;
            let target = y_mean.clamp(-1.0, 1.0).powi(2) - row.common[b] as f64 - p_mean - r_mean;
            fits.shared.add([t], target, 1.0 / (e * e));
            let full = nv == 4.0;
            let quiet = full && block.iter().all(|q| q.delta == 0.0);
            let d_mean = if quiet {
                block.iter().map(|q| q.new - q.last).sum::<f64>() / 4.0
            } else {
                0.0
            };
            for q in valid() {
                let e = q.predicted + q.r;
                if q.shift != 0.0 {
                    fits.over.add([-q.shift], (q.new - q.raw).clamp(-1.0, 1.0), 1.0 / e);
                }
                if full {
                    let dev = (q.new - q.l - y_mean).clamp(-1.0, 1.0);
                    fits.events.add(
                        [q.delta * q.delta, q.step * q.delta, t],
                        dev * dev / OWN - q.prior - q.r,
                        1.0 / (e * e),
                    );
                }
                let before = (q.last + self.exposure).exp() - self.offset;
                if quiet && before > 0.0 && before < 0.98 * 255.0 {
                    let (x0, x1) = (noise_features(before, self.offset), noise_features(q.dn, self.offset));
                    let x = [OWN * (x0[0] + x1[0]), OWN * (x0[1] + x1[1])];
                    let d = (q.new - q.last - d_mean).clamp(-1.0, 1.0);
                    let e = (a0 * x[0] + b0 * x[1]).max(1e-12);
                    fits.noise.add(x, d * d, 1.0 / (e * e));
                }
            }
        }
        let mut own_after = 0.0;
        for q in block {
            let p = &mut row.level[q.idx];
            let a = &mut anchor[q.idx];
            let after = if q.r.is_finite() {
                let k = q.predicted / (q.predicted + q.r);
                p.l = q.l + kc * y_mean + k * (q.new - q.l - y_mean);
                *a += (kc * a_mean + k * (q.new - *a as f64 - a_mean)) as f32;
                own_after += (1.0 - k) * q.predicted;
                (1.0 - k) * q.predicted
            } else {
                // A clipped sample measures nothing: the events carry the pixel.
                p.l = q.l;
                q.predicted
            };
            // L̂⁺ is kept at f32 precision, as the clock holds it, so that a pixel without events
            // reads D = 0 exactly (between frames the events still add up in f64).
            p.l = p.l as f32 as f64;
            row.variance[q.idx] = after as f32;
            row.last_frame[q.idx] = q.new as f32;
            row.clock[q.idx] = Clock {
                t_last: self.t_us,
                alpha: 0.0,
                lf: p.l as f32,
            };
        }
        if nv > 0.0 {
            own_after /= nv * nv;
        }
        row.common[b] = ((1.0 - kc) * (shared_prior + p_mean) - own_after).max(0.0) as f32;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::complementary_filter::{CfConfig, ComplementaryFilter};
    use crate::thresholds::Thresholds;
    use polfuse_io::output::snapshot::{SnapshotReader, SnapshotWriter};
    use polfuse_io::testing::XorShift;
    use polfuse_io::{Event, EventBatch, Frame, MosaicLayout, SensorGeometry};

    fn filter(g: SensorGeometry, fixed: Option<[f64; PARAMETERS]>) -> ComplementaryFilter {
        let cfg = CfConfig {
            thresholds: Thresholds::uniform(0.2, 0.2),
            mosaic: MosaicLayout::E2P,
            polarization_deadband: 0.0,
            kalman: Some(KalmanGain {
                fixed,
                ..KalmanGain::default()
            }),
            ..Default::default()
        };
        ComplementaryFilter::new(g, cfg).unwrap()
    }

    fn events(t: i64, xy: &[(u16, u16, bool)]) -> EventBatch {
        xy.iter().map(|&(x, y, polarity)| Event { t, x, y, polarity }).collect()
    }

    fn gaussian(r: &mut XorShift) -> f64 {
        // Box–Muller on two uniforms in (0, 1].
        let u1 = (r.below(1 << 30) as f64 + 1.0) / (1u64 << 30) as f64;
        let u2 = r.below(1 << 30) as f64 / (1u64 << 30) as f64;
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }

    /// A 2x2 block under a fixed model, against the update written out by hand: the first frame
    /// sets L̂ = L^F and P = R; one ON event on pixel 0; at the second frame the shared innovation
    /// takes the shared gain and each pixel's deviation its own; the readout after it takes h of the
    /// next event's step off.
    #[test]
    fn one_block_follows_the_update_written_out() {
        let g = SensorGeometry { width: 2, height: 2 };
        let theta = [4.0, 0.1, 0.04, 0.1, 0.02, 0.03, 0.4];
        let [a, b, u, v, w, wc, h] = theta;
        let mut cf = filter(g, Some(theta));
        let (d1, d2) = ([100u16, 120, 80, 60], [110u16, 118, 82, 61]);
        let dom = cf.config().thresholds.domain;
        let lf = |dn: u16| dom.log_dn8(dn as f64, 0.0) as f32 as f64;
        let r = |dn: u16| {
            let dn = dn as f64;
            ((a + b * dn) / ((dn + dom.offset) * (dn + dom.offset))) as f32 as f64
        };
        cf.frame(&Frame::new(2, 2, 8, 0, 0, d1.to_vec()).unwrap()).unwrap();
        cf.events(&events(10_000, &[(0, 0, true)])).unwrap();
        cf.frame(&Frame::new(2, 2, 8, 50_000, 50_000, d2.to_vec()).unwrap())
            .unwrap();
        let t = 0.05;
        // By hand: the overstatement takes h·c off pixel 0 before the update.
        let l: Vec<f64> = (0..4)
            .map(|i| lf(d1[i]) + if i == 0 { (1.0 - h) * 0.2 } else { 0.0 })
            .collect();
        let delta: Vec<f64> = (0..4).map(|i| (l[i] - lf(d1[i])).abs()).collect();
        let pm: Vec<f64> = (0..4)
            .map(|i| r(d1[i]) as f32 as f64 + u * delta[i] * delta[i] + v * 0.2 * delta[i] + w * t)
            .collect();
        let y: Vec<f64> = (0..4).map(|i| lf(d2[i]) - l[i]).collect();
        let y_mean = y.iter().sum::<f64>() / 4.0;
        let (r_mean, p_mean) = (
            (0..4).map(|i| r(d2[i])).sum::<f64>() / 16.0,
            pm.iter().sum::<f64>() / 16.0,
        );
        let kc = (wc * t + p_mean) / (wc * t + p_mean + r_mean);
        let mut out = Vec::new();
        cf.readout_log(50_000, &mut out).unwrap();
        for i in 0..4 {
            let k = pm[i] / (pm[i] + r(d2[i]));
            let want = l[i] + kc * y_mean + k * (y[i] - y_mean);
            assert!((out[i] as f64 - want).abs() < 2e-6, "pixel {i}: {} vs {want}", out[i]);
        }
        // An OFF event after the frame: the readout takes h of its step off.
        cf.events(&events(60_000, &[(1, 0, false)])).unwrap();
        let mut after = Vec::new();
        cf.readout_log(60_000, &mut after).unwrap();
        let want = out[1] as f64 - 0.2 * (1.0 - h);
        assert!((after[1] as f64 - want).abs() < 2e-6, "{} vs {want}", after[1]);
        assert_eq!(cf.kalman_noise(), Some(theta));
    }

    /// Still frames with read noise of known size and no events: the fit finds the frames' noise,
    /// and the estimate averages the frames, so it ends nearer the truth than any one frame is.
    #[test]
    fn still_frames_give_their_noise_and_are_averaged() {
        let g = SensorGeometry { width: 40, height: 30 };
        let mut cf = filter(g, None);
        let mut rng = XorShift::new(7);
        let truth: Vec<f64> = (0..g.pixels()).map(|i| 60.0 + (i % 17) as f64 * 8.0).collect();
        let sigma = 3.0;
        let mut last = Vec::new();
        for k in 0..60 {
            let pixels: Vec<u16> = truth
                .iter()
                .map(|&d| (d + sigma * gaussian(&mut rng)).round() as u16)
                .collect();
            let t = k * 50_000;
            cf.frame(&Frame::new(g.width, g.height, 8, t, t, pixels.clone()).unwrap())
                .unwrap();
            last = pixels;
        }
        let [a, b, ..] = cf.kalman_noise().unwrap();
        // R at 100 DN against the truth's (σ² plus the rounding's 1/12).
        let dn = 100.0;
        let (got, want) = (a + b * dn, sigma * sigma + 1.0 / 12.0);
        assert!((got / want - 1.0).abs() < 0.2, "a + b·100 = {got}, want {want}");
        let mut out = Vec::new();
        cf.readout_linear(3_000_000, &mut out).unwrap();
        let err = |v: &[f64]| v.iter().zip(&truth).map(|(x, t)| (x - t).abs()).sum::<f64>() / truth.len() as f64;
        let (fused, frame) = (
            err(&out.iter().map(|&x| x as f64).collect::<Vec<_>>()),
            err(&last.iter().map(|&x| x as f64).collect::<Vec<_>>()),
        );
        assert!(fused < 0.5 * frame, "fused {fused} vs frame {frame}");
    }

    /// Events that carry only noise (isolated ON/OFF at random) on still frames: the estimate stays
    /// with the frames, and its polarization error with them, rather than taking the noise in.
    #[test]
    fn noise_events_fall_back_to_the_frames() {
        let g = SensorGeometry { width: 40, height: 30 };
        let mut cf = filter(g, None);
        let mut rng = XorShift::new(3);
        let truth: Vec<f64> = (0..g.pixels()).map(|i| 80.0 + ((i * 7) % 23) as f64 * 5.0).collect();
        for k in 0..40i64 {
            let t = k * 50_000;
            let pixels: Vec<u16> = truth
                .iter()
                .map(|&d| (d + 2.0 * gaussian(&mut rng)).round() as u16)
                .collect();
            cf.frame(&Frame::new(g.width, g.height, 8, t, t, pixels).unwrap())
                .unwrap();
            let noise: Vec<(u16, u16, bool)> = (0..60)
                .map(|_| (rng.below(40) as u16, rng.below(30) as u16, rng.below(2) == 1))
                .collect();
            cf.events(&events(t + 20_000, &noise)).unwrap();
        }
        cf.frame(
            &Frame::new(
                g.width,
                g.height,
                8,
                2_000_000,
                2_000_000,
                truth.iter().map(|&d| d.round() as u16).collect(),
            )
            .unwrap(),
        )
        .unwrap();
        let mut out = Vec::new();
        cf.readout_linear(2_000_000, &mut out).unwrap();
        let worst = out
            .iter()
            .zip(&truth)
            .map(|(&x, t)| (x as f64 / t).ln().abs())
            .fold(0.0, f64::max);
        // One noise event left alone would be 0.2 (one threshold).
        assert!(worst < 0.08, "worst |Δ ln| {worst}");
    }

    /// Saturated, black and changing frames with bursts of events: never NaN, and a clipped sample
    /// leaves its pixel to the events.
    #[test]
    fn extreme_frames_stay_finite() {
        let g = SensorGeometry { width: 4, height: 4 };
        let mut cf = filter(g, None);
        for k in 0..30i64 {
            let t = k * 10_000;
            let v = [0u16, 255, 1, 254, 128][k as usize % 5];
            cf.frame(&Frame::new(4, 4, 8, t, t, vec![v; 16]).unwrap()).unwrap();
            let burst: Vec<(u16, u16, bool)> = (0..200)
                .map(|i| ((i % 4) as u16, ((i / 4) % 4) as u16, k % 2 == 0))
                .collect();
            cf.events(&events(t + 5_000, &burst)).unwrap();
            let mut out = Vec::new();
            cf.readout_log(t + 5_000, &mut out).unwrap();
            assert!(out.iter().all(|x| x.is_finite()), "frame {k}: {out:?}");
            assert!(cf.kalman_noise().unwrap().iter().all(|x| x.is_finite() && *x >= 0.0));
        }
    }

    /// A filter restored from a checkpoint goes on exactly as the one that wrote it.
    #[test]
    fn the_frame_update_does_not_depend_on_the_threads() {
        // An odd height (a last row of half blocks) and many rows of blocks.
        let g = SensorGeometry { width: 10, height: 31 };
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                let mut cf = filter(g, None);
                let mut rng = XorShift::new(3);
                for k in 0..12i64 {
                    let t = k * 20_000;
                    let pixels = (0..g.pixels())
                        .map(|i| (30 + (i * 7 + k as usize * 11) % 200) as u16)
                        .collect();
                    cf.frame(&Frame::new(10, 31, 8, t, t, pixels).unwrap()).unwrap();
                    let e: Vec<(u16, u16, bool)> = (0..60)
                        .map(|_| (rng.below(10) as u16, rng.below(31) as u16, rng.below(2) == 1))
                        .collect();
                    cf.events(&events(t + 7_000, &e)).unwrap();
                }
                let mut out = Vec::new();
                cf.readout_log(240_000, &mut out).unwrap();
                (out, cf.kalman_noise())
            })
        };
        let one = run(1);
        assert_eq!(one, run(3));
        assert!(one.0.iter().all(|v| v.is_finite()));
    }

    #[test]
    fn a_restored_filter_continues_bit_for_bit() {
        let g = SensorGeometry { width: 6, height: 4 };
        let run = |cf: &mut ComplementaryFilter, from: i64, to: i64| {
            let mut rng = XorShift::new(from as u64 + 1);
            for k in from..to {
                let t = k * 20_000;
                let pixels = (0..24).map(|i| (50 + (i * 5 + k as usize * 3) % 150) as u16).collect();
                cf.frame(&Frame::new(6, 4, 8, t, t, pixels).unwrap()).unwrap();
                let e: Vec<(u16, u16, bool)> = (0..10)
                    .map(|_| (rng.below(6) as u16, rng.below(4) as u16, rng.below(2) == 1))
                    .collect();
                cf.events(&events(t + 7_000, &e)).unwrap();
            }
        };
        let mut a = filter(g, None);
        run(&mut a, 0, 10);
        let mut w = SnapshotWriter::new();
        a.save(&mut w);
        let bytes = w.into_bytes();
        let mut b = filter(g, None);
        b.restore(&mut SnapshotReader::new(std::path::Path::new("cp"), &bytes).unwrap())
            .unwrap();
        run(&mut a, 10, 20);
        run(&mut b, 10, 20);
        let (mut x, mut y) = (Vec::new(), Vec::new());
        a.readout_log(400_000, &mut x).unwrap();
        b.readout_log(400_000, &mut y).unwrap();
        assert_eq!(x, y);
        assert_eq!(a.kalman_noise(), b.kalman_noise());
    }
}
