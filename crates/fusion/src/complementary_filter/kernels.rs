//! The filter's arithmetic over many pixels or events at once, written so that it runs in vector
//! registers: the branch-free exponentials, the decays of a chunk of events, the readout of every pixel
//! and the frame update. Each path gives the same bits as the per-event definition in the parent module.

use super::{Clock, Level};

/// exp(−x) for x ≥ 0, branch-free and without libm (real per-pixel Δt makes any branch unpredictable,
/// and `exp` dominated the event path on real data). With y = −x·log₂e rounded to n by the 1.5·2⁵²
/// trick, exp(−x) = 2ⁿ·e^g, g = (y − n)·ln 2 ∈ [−ln2/2, ln2/2], e^g from a degree-7 series in Estrin
/// form (relative error < 1e-8) and 2ⁿ from the exponent bits. Below 2^−1020 the result is that tiny
/// constant rather than 0, which no state can tell apart.
#[inline(always)]
pub fn decay(x: f64) -> f64 {
    exp2_clamped((-x * std::f64::consts::LOG2_E).max(-1020.0))
}

/// exp(x) for any finite x, branch-free like [`decay`] and with the same relative error (< 1e-8):
/// below e^−707 it gives that tiny constant, above e^709 a finite value near f64::MAX.
#[inline(always)]
pub fn exp_fast(x: f64) -> f64 {
    exp2_clamped((x * std::f64::consts::LOG2_E).clamp(-1020.0, 1023.0))
}

/// 2^y for y in [−1020, 1023].
#[inline(always)]
fn exp2_clamped(y: f64) -> f64 {
    const SHIFT: f64 = 6_755_399_441_055_744.0; // 1.5·2⁵²: adding it rounds to an integer
    let t = y + SHIFT;
    let n = t - SHIFT;
    let g = (y - n) * std::f64::consts::LN_2;
    let g2 = g * g;
    let p = (1.0 + g)
        + g2 * (0.5 + g * (1.0 / 6.0))
        + g2 * g2 * ((1.0 / 24.0 + g * (1.0 / 120.0)) + g2 * (1.0 / 720.0 + g * (1.0 / 5040.0)));
    let k = t.to_bits() as i64 - SHIFT.to_bits() as i64;
    p * f64::from_bits(((k + 1023) as u64) << 52)
}

/// β = exp(−x) in place, and the frame term (1 − β)·L^F, for a chunk of events: no dependency between
/// events, so it runs in vector registers (AVX-512 or AVX2 when the CPU has them; the arithmetic, and so
/// every bit of the result, is the same on each path).
pub(super) fn decay_chunk(beta: &mut [f64], lf: &[f32], pull: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512F, checked just above.
            return unsafe { decay_chunk_avx512(beta, lf, pull) };
        }
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, checked just above.
            return unsafe { decay_chunk_avx2(beta, lf, pull) };
        }
    }
    decay_chunk_generic(beta, lf, pull)
}

#[inline(always)]
fn decay_chunk_generic(beta: &mut [f64], lf: &[f32], pull: &mut [f64]) {
    for ((b, &f), p) in beta.iter_mut().zip(lf).zip(pull.iter_mut()) {
        *b = decay(*b);
        *p = (1.0 - *b) * f as f64;
    }
}

/// The safe code compiled for AVX-512F, so that the compiler vectorises it.
///
/// # Safety
/// The CPU must have AVX-512F; the body is safe code.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn decay_chunk_avx512(beta: &mut [f64], lf: &[f32], pull: &mut [f64]) {
    decay_chunk_generic(beta, lf, pull)
}

/// The safe code compiled for AVX2, so that the compiler vectorises it.
///
/// # Safety
/// The CPU must have AVX2; the body is safe code.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn decay_chunk_avx2(beta: &mut [f64], lf: &[f32], pull: &mut [f64]) {
    decay_chunk_generic(beta, lf, pull)
}

/// The readout of every pixel (see [`ComplementaryFilter::readout_log`] and
/// [`ComplementaryFilter::readout_linear_scaled`]).
pub(super) struct Readout {
    pub(super) t: i64,
    pub(super) offset: f64,
    pub(super) exposure: f64,
    /// None: the log estimate; else the linear one times this.
    pub(super) scale: Option<f64>,
    /// h of [`Clock::estimate`].
    pub(super) shift: f64,
}

impl Readout {
    #[inline(always)]
    fn pixels<const LINEAR: bool>(&self, clock: &[Clock], level: &[Level], out: &mut [f32]) {
        let scale = self.scale.unwrap_or(1.0);
        for ((c, p), o) in clock.iter().zip(level).zip(out.iter_mut()) {
            let l = c.estimate(p, self.t, self.shift);
            *o = if LINEAR {
                // exp_fast is finite, so the DN is the clamp of dn8_of without its non-finite cases.
                ((exp_fast(l + self.exposure) - self.offset).max(0.0) * scale) as f32
            } else {
                l as f32
            };
        }
    }

    #[inline(always)]
    pub(super) fn run(&self, clock: &[Clock], level: &[Level], out: &mut [f32]) {
        match self.scale {
            None => self.pixels::<false>(clock, level, out),
            Some(_) => self.pixels::<true>(clock, level, out),
        }
    }

    /// The safe code compiled for AVX-512F and AVX-512DQ, so that the compiler vectorises it.
    ///
    /// # Safety
    /// The CPU must have AVX-512F and AVX-512DQ; the body is safe code.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512dq")]
    pub(super) unsafe fn run_avx512(&self, clock: &[Clock], level: &[Level], out: &mut [f32]) {
        self.run(clock, level, out)
    }

    /// The safe code compiled for AVX2, so that the compiler vectorises it.
    ///
    /// # Safety
    /// The CPU must have AVX2; the body is safe code.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn run_avx2(&self, clock: &[Clock], level: &[Level], out: &mut [f32]) {
        self.run(clock, level, out)
    }
}

/// A frame entering every pixel: propagate with the old L^F (or start at the new one on the first
/// frame), then swap in the new L^F and α from the per-value tables. The frame part of the estimate
/// (the anchor) is propagated the same way from the previous frame's time.
pub(super) struct FrameSwap<'a> {
    pub(super) t: i64,
    pub(super) t_previous: i64,
    pub(super) first: bool,
    pub(super) log: &'a [f32],
    pub(super) alpha: &'a [f32],
}

impl FrameSwap<'_> {
    pub(super) fn run(&self, clock: &mut [Clock], level: &mut [Level], anchor: &mut [f32], samples: &[u16]) {
        let top = self.log.len() - 1;
        let dt = self.t.saturating_sub(self.t_previous).max(0) as f64;
        let mut memo = (f32::NAN, 0.0);
        for (((c, p), a), &v) in clock.iter_mut().zip(level.iter_mut()).zip(anchor).zip(samples) {
            let v = (v as usize).min(top);
            let new = self.log[v];
            p.l = if self.first { new as f64 } else { c.toward(p.l, self.t) };
            *a = if self.first {
                new
            } else {
                // Most pixels hold the same α (all but those near the ends of the range under the
                // adaptive gain), so the decay over the frame interval is mostly the one just computed.
                if c.alpha != memo.0 {
                    memo = (c.alpha, decay(c.alpha as f64 * dt));
                }
                (memo.1 * *a as f64 + (1.0 - memo.1) * c.lf as f64) as f32
            };
            c.t_last = self.t;
            c.lf = new;
            c.alpha = self.alpha[v];
        }
    }
}
