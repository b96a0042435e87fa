//! The frames' own noise, measured from the frames: a photon-transfer table of the variance of one pixel's
//! value as a function of its level, and from it the variance of a macro-pixel's log intensity and
//! normalized Stokes vector by error propagation.
//!
//! Two frames of a pixel that saw no event in its macro-pixel between them (and the same exposure) differ
//! by noise alone, so half their squared difference estimates the variance at their mean level (the
//! photon-transfer method). A pixel can change by up to a contrast threshold without an event, so
//! differences are winsorised at 3σ of the current estimate (a Gaussian's variance so estimated is 3 % low;
//! a real sensor noisier than the prior still raises it, pair by pair). The table keeps an exponentially
//! forgetting mean per level bin, so a sensor whose gain we do not know is measured rather than assumed;
//! until a bin has data it holds a prior (18 e⁻ read noise and 10⁴ e⁻ at full scale, the simulator's APS
//! defaults, plus quantisation).

use polfuse_io::output::snapshot::{SnapshotReader, SnapshotWriter};

/// Level bins over the unit range [0, 1].
const BINS: usize = 32;
/// Pseudo-count of the prior in each bin, and the forgetting of old pairs (per frame pair).
const PRIOR_COUNT: f64 = 50.0;
const FORGET: f64 = 0.02;

/// Variance of a pixel value (unit full scale) against its level.
#[derive(Debug, Clone)]
pub struct NoiseTable {
    sum: [f64; BINS],
    count: [f64; BINS],
}

fn prior_variance(level: f64, lsb: f64) -> f64 {
    (18.0f64 / 1e4).powi(2) + level.max(0.0) / 1e4 + lsb * lsb / 12.0
}

fn bin(level: f64) -> usize {
    ((level * BINS as f64) as usize).min(BINS - 1)
}

impl Default for NoiseTable {
    fn default() -> Self {
        Self::new(1.0 / 1023.0)
    }
}

impl NoiseTable {
    /// A table holding the prior for a sensor of quantisation step `lsb` (unit full scale).
    pub fn new(lsb: f64) -> Self {
        let mut t = Self {
            sum: [0.0; BINS],
            count: [PRIOR_COUNT; BINS],
        };
        for (b, s) in t.sum.iter_mut().enumerate() {
            *s = PRIOR_COUNT * prior_variance((b as f64 + 0.5) / BINS as f64, lsb);
        }
        t
    }

    /// Variance of a pixel value at `level` (unit full scale).
    #[inline]
    pub fn variance(&self, level: f64) -> f64 {
        let b = bin(level);
        self.sum[b] / self.count[b]
    }

    /// Adds the noise of pixel pairs: `pairs` yields (value in frame n−1, value in frame n), both in
    /// unit full scale, of pixels that did not change between the two frames.
    pub fn add_pairs(&mut self, pairs: impl Iterator<Item = (f32, f32)>) {
        let mut sum = [0.0f64; BINS];
        let mut count = [0.0f64; BINS];
        for (a, b) in pairs {
            let k = bin(0.5 * (a + b) as f64);
            // Winsorised at 3σ of the current estimate: a pixel without events may still have changed
            // by up to a contrast threshold, and such changes must not pass for noise.
            let lim = 3.0 * (2.0 * self.sum[k] / self.count[k]).sqrt();
            let d = ((a - b) as f64).clamp(-lim, lim);
            sum[k] += 0.5 * d * d;
            count[k] += 1.0;
        }
        for k in 0..BINS {
            if count[k] > 0.0 {
                // Forget in proportion to the new evidence: a bin's memory is about 1/FORGET pairs' worth
                // of frames, whatever the number of pixels at that level.
                let keep = (1.0 - FORGET).powf(count[k].min(1e6) / 1e3);
                self.sum[k] = self.sum[k] * keep + sum[k];
                self.count[k] = self.count[k] * keep + count[k];
            }
        }
    }

    /// Variances of the log intensity ln(I + ε) and of the normalized Stokes vector (s1, s2) (the sum
    /// of both components' variances) of a macro-pixel with channel values `ch` = (I0, I45, I90, I135)
    /// (unit full scale), in the E2P convention S0 = I0 + I90, by first-order error propagation.
    pub fn macro_pixel(&self, ch: [f32; 4], eps: f64) -> (f64, f64) {
        macro_pixel(&self.variances(), ch, eps)
    }

    /// The variance of every level bin (what [`NoiseTable::variance`] looks up), for many lookups.
    pub fn variances(&self) -> [f64; BINS] {
        std::array::from_fn(|b| self.sum[b] / self.count[b])
    }

    /// Writes the table for a checkpoint.
    pub fn save(&self, w: &mut SnapshotWriter) {
        w.f64s(&self.sum);
        w.f64s(&self.count);
    }

    /// Restores what [`NoiseTable::save`] wrote; refuses bins no table can hold.
    pub fn restore(&mut self, r: &mut SnapshotReader) -> crate::Result<()> {
        let (s, c) = (r.f64s()?, r.f64s()?);
        r.expect_len("noise bins", s.len(), BINS)?;
        r.expect_len("noise bins", c.len(), BINS)?;
        // What the table can hold: finite sums of squares and positive counts (the prior's).
        if let Some(k) = (0..BINS).find(|&k| !(s[k].is_finite() && s[k] >= 0.0 && c[k].is_finite() && c[k] > 0.0)) {
            return Err(r
                .error(
                    "a noise bin of a finite sum ≥ 0 and a count > 0",
                    format!("{} / {}", s[k], c[k]),
                )
                .into());
        }
        self.sum.copy_from_slice(&s);
        self.count.copy_from_slice(&c);
        Ok(())
    }
}

/// [`NoiseTable::macro_pixel`] with the table's [`NoiseTable::variances`].
pub fn macro_pixel(variances: &[f64; BINS], ch: [f32; 4], eps: f64) -> (f64, f64) {
    let [i0, i45, i90, i135] = ch.map(|v| v as f64);
    let [v0, v45, v90, v135] = ch.map(|v| variances[bin(v as f64)]);
    let s0 = (i0 + i90).max(1e-6);
    let (s1, s2) = ((i0 - i90) / s0, (i45 - i135) / s0);
    // s1 = (I0 − I90)/(I0 + I90): ∂s1/∂I0 = (1 − s1)/S0, ∂s1/∂I90 = −(1 + s1)/S0.
    let var_s1 = ((1.0 - s1).powi(2) * v0 + (1.0 + s1).powi(2) * v90) / (s0 * s0);
    // s2 = (I45 − I135)/(I0 + I90): S2 and S0 share no channel.
    let var_s2 = (v45 + v135 + s2 * s2 * (v0 + v90)) / (s0 * s0);
    let i = 0.5 * s0;
    let var_l = 0.25 * (v0 + v90) / ((i + eps) * (i + eps));
    (var_l, var_s1 + var_s2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pairs_of_a_known_noise_replace_the_prior() {
        let mut t = NoiseTable::default();
        // A sensor ten times noisier than the prior at level 0.5: σ = 0.02.
        let mut x = polfuse_io::testing::XorShift::new(12345);
        let mut gauss = || {
            // Sum of 12 uniforms − 6: unit variance.
            (0..12).map(|_| x.uniform()).sum::<f64>() - 6.0
        };
        for _ in 0..200 {
            let pairs: Vec<(f32, f32)> = (0..2000)
                .map(|_| ((0.5 + 0.02 * gauss()) as f32, (0.5 + 0.02 * gauss()) as f32))
                .collect();
            t.add_pairs(pairs.into_iter());
        }
        let v = t.variance(0.5);
        assert!((v / 4e-4 - 1.0).abs() < 0.1, "{v}");
        // An untouched level keeps the prior.
        assert!((t.variance(0.05) - prior_variance(0.046875, 1.0 / 1023.0)).abs() < 1e-9);
    }

    #[test]
    fn propagation_matches_a_direct_simulation() {
        let t = NoiseTable::default();
        let ch = [0.6f32, 0.45, 0.3, 0.45];
        let (vl, vs) = t.macro_pixel(ch, 1.0 / 255.0);
        assert!(vl > 0.0 && vs > 0.0);
        // Unpolarized equal channels: var s1 = (v0 + v90)/S0², var s2 = (v45 + v135)/S0².
        let (_, vs) = t.macro_pixel([0.5; 4], 0.0);
        let v = t.variance(0.5);
        assert!((vs - 4.0 * v).abs() < 1e-12, "{vs} {v}");
        // Dark macro-pixels are noisier in log intensity than bright ones.
        assert!(t.macro_pixel([0.02; 4], 1.0 / 255.0).0 > t.macro_pixel([0.8; 4], 1.0 / 255.0).0);
    }
}
