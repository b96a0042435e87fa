//! Per-pixel ON/OFF thresholds: each pixel's own calibration samples, shrunk toward its channel.
//!
//! The samples are the gated frame-pair ratios ΔL / (N_on − N_off) that the channel estimate pools,
//! kept where the channel's outlier rejection keeps them. Per channel and polarity the model is
//! Gaussian: pixel thresholds θ_p ~ N(μ, τ²) and samples ~ N(θ_p, σ²), with μ the robust channel
//! estimate, σ² the pooled within-pixel variance and τ² what the total variance has beyond it. Each
//! pixel gets its posterior mean (n·x̄/σ² + μ/τ²) / (n/σ² + 1/τ²): a pixel without samples keeps μ, a
//! pixel with many gets close to its own mean. The pooled samples, not a regression over all pairs, are
//! used because few events per pair make the event counts noisy regressors, which biases least squares
//! toward zero; the gated ratios are what the channel values already rest on.

use serde::Serialize;

/// How the thresholds of one channel and polarity spread over its pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PixelSpread {
    /// Estimated pixel-to-pixel standard deviation (τ), ln units.
    pub sigma_pixels: f64,
    /// Standard deviation of one sample around its pixel's threshold (σ).
    pub sigma_sample: f64,
    /// Pixels with at least one kept sample, and the kept samples.
    pub pixels: usize,
    /// Samples kept in all.
    pub samples: usize,
}

/// Shrinks the samples `values` (of pixels `pixels`, the same length) inside `keep` toward `mu`;
/// calls `out(pixel, posterior mean)` once for every pixel with a kept sample.
pub fn shrink(values: &[f32], pixels: &[u32], keep: (f64, f64), mu: f64, mut out: impl FnMut(u32, f64)) -> PixelSpread {
    let mut kept: Vec<(u32, f64)> = pixels
        .iter()
        .zip(values)
        .map(|(&p, &v)| (p, v as f64))
        .filter(|&(_, v)| v.is_finite() && v >= keep.0 && v <= keep.1)
        .collect();
    kept.sort_unstable_by_key(|s| s.0);
    // Per pixel: count, mean and the sum of squared deviations from that mean.
    let mut groups: Vec<(u32, usize, f64, f64)> = Vec::new();
    for (p, run) in kept.chunk_by(|a, b| a.0 == b.0).map(|r| (r[0].0, r)) {
        let n = run.len();
        let mean = run.iter().map(|s| s.1).sum::<f64>() / n as f64;
        let ss = run.iter().map(|s| (s.1 - mean).powi(2)).sum::<f64>();
        groups.push((p, n, mean, ss));
    }
    let total = kept.len();
    let spread = |tau2: f64, s2: f64| PixelSpread {
        sigma_pixels: tau2.sqrt(),
        sigma_sample: s2.sqrt(),
        pixels: groups.len(),
        samples: total,
    };
    if total == 0 {
        return spread(0.0, 0.0);
    }
    let var_total = kept.iter().map(|s| (s.1 - mu).powi(2)).sum::<f64>() / total as f64;
    let dof: usize = groups.iter().map(|g| g.1 - 1).sum();
    let s2 = if dof > 0 {
        groups.iter().map(|g| g.3).sum::<f64>() / dof as f64
    } else {
        var_total
    };
    let tau2 = (var_total - s2).max(0.0);
    for &(p, n, mean, _) in &groups {
        let v = if tau2 > 0.0 && s2 > 0.0 {
            (n as f64 * mean / s2 + mu / tau2) / (n as f64 / s2 + 1.0 / tau2)
        } else if s2 == 0.0 {
            mean
        } else {
            mu
        };
        out(p, v);
    }
    spread(tau2, s2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use polfuse_io::testing::XorShift;

    /// `n` pixels of threshold 0.2 ± 0.03, each with `per_pixel` samples of noise 0.05.
    fn samples(n: usize, per_pixel: usize, seed: u64) -> (Vec<f64>, Vec<f32>, Vec<u32>) {
        let mut r = XorShift::new(seed);
        let truth: Vec<f64> = (0..n).map(|_| 0.2 + 0.03 * r.gauss()).collect();
        let (mut v, mut p) = (Vec::new(), Vec::new());
        for (i, &t) in truth.iter().enumerate() {
            for _ in 0..per_pixel {
                v.push((t + 0.05 * r.gauss()) as f32);
                p.push(i as u32);
            }
        }
        (truth, v, p)
    }

    fn rms(a: &[f64], b: &[f64]) -> f64 {
        (a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / a.len() as f64).sqrt()
    }

    #[test]
    fn recovers_pixel_thresholds_and_their_spread() {
        let (truth, v, p) = samples(2000, 12, 1);
        let mut map = vec![f64::NAN; truth.len()];
        let s = shrink(&v, &p, (-1.0, 1.0), 0.2, |i, x| map[i as usize] = x);
        assert_eq!((s.pixels, s.samples), (2000, 24000));
        assert!((s.sigma_pixels - 0.03).abs() < 0.003, "{s:?}");
        assert!((s.sigma_sample - 0.05).abs() < 0.003, "{s:?}");
        // The channel value misses by the 0.03 spread, the raw pixel means by 0.05 / √12 ≈ 0.0144, the
        // shrunk means by the posterior spread, sqrt(1 / (12 / 0.05² + 1 / 0.03²)) ≈ 0.0130.
        let flat = vec![0.2; truth.len()];
        let raw: Vec<f64> = v
            .chunks(12)
            .map(|c| c.iter().map(|&x| x as f64).sum::<f64>() / 12.0)
            .collect();
        let (e, e_raw, e_flat) = (rms(&map, &truth), rms(&raw, &truth), rms(&flat, &truth));
        assert!(
            e < 0.0136 && e < e_raw && e_raw < e_flat,
            "{e} raw {e_raw} channel {e_flat}"
        );
    }

    #[test]
    fn few_samples_stay_near_the_channel_and_outliers_are_dropped() {
        let (truth, mut v, mut p) = samples(500, 1, 2);
        v.push(50.0);
        p.push(7);
        let mut map = vec![f64::NAN; truth.len()];
        let s = shrink(&v, &p, (-1.0, 1.0), 0.2, |i, x| map[i as usize] = x);
        assert_eq!((s.pixels, s.samples), (500, 500));
        // One sample each: no within-pixel variance to pool, so every pixel keeps the channel value.
        assert!(map.iter().all(|&x| x == 0.2), "{:?}", &map[..4]);
        let mut seen = 0;
        let s = shrink(&[], &[], (0.0, 1.0), 0.2, |_, _| seen += 1);
        assert_eq!((seen, s.pixels, s.samples), (0, 0, 0));
    }

    #[test]
    fn identical_samples_give_the_pixel_its_own_value() {
        let v = [0.25f32, 0.25, 0.15, 0.15];
        let p = [0u32, 0, 1, 1];
        let mut map = [0.0; 2];
        shrink(&v, &p, (-1.0, 1.0), 0.2, |i, x| map[i as usize] = x);
        assert_eq!(map, [0.25f32 as f64, 0.15f32 as f64]);
    }
}
