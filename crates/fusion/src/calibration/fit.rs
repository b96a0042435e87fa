//! The ON or OFF threshold of one channel from its frame-pair samples, and the log offset that makes
//! the thresholds agree across brightness.
//!
//! **The relation.** A pixel's reference follows its log level L within a band: h = L − reference
//! lies in [0, θ_on) after an ON event and in (−θ_off, 0] after an OFF one. Between two frames,
//! θ_on·N_on − θ_off·N_off = ΔL − Δh whatever the path, so the count measures the change up to the
//! change of h, which is bounded by a threshold. Where the pixel kept moving one way since its latest
//! event before the first frame and until after the second, h sits anywhere in the same half of the
//! band at both frames, and Δh averages zero: θ̂ = Σ|ΔL| / ΣN over such pairs is consistent. Such
//! pairs are found by the frames (the pixel's level moved the same way over the pair and over the
//! pairs before and after it) and the pixel's past (its latest event before the pair had that sign),
//! never by the pair's own events ([`super::sensor`]). What is left: a pixel that turned within the
//! band, without an event, looks like one that kept moving, and where a pair's change is small against
//! the threshold (slow scenes, high thresholds) that reads θ high; a photoreceptor slower than the
//! motion sees less change than the frames, which reads it high too.
//!
//! **Why not other choices.** Choosing pairs by their events conditions on where the reference sat:
//! asking for N ≥ 2 (the old gate) kept the pixels whose reference sat near a crossing and read 46 %
//! low on slow scenes. Choosing them by the sign of their own change only keeps the pairs in which a
//! pixel turned, and the first event after a turn needs the threshold plus the band's width: θ_on read
//! 19 % high at 400 px/s on a texture whose log has sharp troughs. Least squares of ΔL on both counts
//! reads low by the share of the counts' variance that h is; timing the change between a pair's first
//! and last event assumes L linear in time within the pair, which an edge passing is not (it read 10
//! to 85 % low).
//!
//! **The estimator.** Ratio of sums per sign (net count N of the sign), outliers (residual beyond
//! twice θ̂) removed over three rounds, with the statistical error √Σr²/ΣN.
//!
//! **The log offset.** The frames are read in ln(DN₈ + c) and the pixels fire in their own log domain;
//! a wrong c shrinks (c too large) or stretches dark pixels' changes, so their θ parts from the bright
//! pixels'. [`best_offset`] picks the c on a log-spaced grid where the darker and the brighter half of
//! every channel's samples agree best, refined by a parabola in ln c.

use super::Estimate;

/// One frame-pair sample of a pixel: its levels (DN₈) in the two frames, the exposure term's change
/// ln(e₁) − ln(e₀) (0 when the domain does not normalise), and its net events of the sample's sign.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sample {
    /// Level in the first frame, DN₈.
    pub d0: f32,
    /// Level in the second frame.
    pub d1: f32,
    /// ln(exposure₁) − ln(exposure₀) when the domain normalises the exposure, else 0.
    pub de: f32,
    /// Events of the sample's sign less those of the other sign.
    pub events: f32,
}

impl Sample {
    /// The change in ln(DN₈ + c).
    #[inline]
    pub fn delta(&self, c: f64) -> f64 {
        ((self.d1 as f64 + c) / (self.d0 as f64 + c)).ln() - self.de as f64
    }

    /// The change of sign `sign` (0 rising, 1 falling: a sample whose frames moved the other way gives
    /// a negative value).
    #[inline]
    pub fn along(&self, c: f64, sign: usize) -> f64 {
        let d = self.delta(c);
        if sign == 0 {
            d
        } else {
            -d
        }
    }

    /// The mean level of the two frames.
    pub fn level(&self) -> f32 {
        0.5 * (self.d0 + self.d1)
    }
}

/// Fewest samples, and steps in them, for an estimate.
const MIN_SAMPLES: usize = 10;

/// θ̂ = Σ|ΔL|/ΣN over `samples` of `sign` in ln(DN₈ + c), outliers removed (module doc); the indices
/// of the kept samples go to `kept` when given. None with fewer than 10 samples or events.
pub fn fit(samples: &[Sample], c: f64, sign: usize, mut kept: Option<&mut Vec<usize>>) -> Option<Estimate> {
    let y: Vec<f64> = samples.iter().map(|s| s.along(c, sign)).collect();
    let mut keep: Vec<bool> = y.iter().map(|v| v.is_finite()).collect();
    let mut theta = f64::NAN;
    for _ in 0..4 {
        let (mut sy, mut sx) = (0.0, 0.0);
        for ((s, v), k) in samples.iter().zip(&y).zip(&keep) {
            if *k {
                sy += v;
                sx += s.events as f64;
            }
        }
        if sx < MIN_SAMPLES as f64 || sy <= 0.0 {
            return None;
        }
        let next = sy / sx;
        if next == theta {
            break;
        }
        theta = next;
        for ((s, v), k) in samples.iter().zip(&y).zip(keep.iter_mut()) {
            *k = v.is_finite() && (v - theta * s.events as f64).abs() <= 2.0 * theta;
        }
    }
    let (mut r2, mut sx, mut count) = (0.0, 0.0, 0usize);
    for (i, ((s, v), k)) in samples.iter().zip(&y).zip(&keep).enumerate() {
        if *k {
            r2 += (v - theta * s.events as f64).powi(2);
            sx += s.events as f64;
            count += 1;
            if let Some(kept) = kept.as_deref_mut() {
                kept.push(i);
            }
        }
    }
    (count >= MIN_SAMPLES && sx >= MIN_SAMPLES as f64).then(|| Estimate {
        value: theta,
        stderr: r2.sqrt() / sx,
        samples: count,
        rejected: samples.len() - count,
        systematic: 0.0,
    })
}

/// Splits `samples` in two at the median of `key`.
fn halves(samples: &[Sample], key: impl Fn(&Sample) -> f32) -> (Vec<Sample>, Vec<Sample>) {
    let mut k: Vec<f32> = samples.iter().map(&key).collect();
    if k.is_empty() {
        return (Vec::new(), Vec::new());
    }
    let mid = k.len() / 2;
    let split = *k.select_nth_unstable_by(mid, f32::total_cmp).1;
    samples.iter().partition(|s| key(s) < split)
}

/// Half the difference between the estimates of the darker and the brighter half of the samples, in
/// ln(DN₈ + c) (a model that fitted would give the same from either half).
pub fn level_split(samples: &[Sample], c: f64, sign: usize) -> f64 {
    split(samples, c, sign, Sample::level)
}

/// Half the difference between the estimates of the samples that changed less and more than their
/// median: where a pair's change is small against the threshold, where the reference sat matters
/// most, so a remaining bias shows as a difference here.
pub fn change_split(samples: &[Sample], c: f64, sign: usize) -> f64 {
    split(samples, c, sign, |s| s.delta(c).abs() as f32)
}

fn split(samples: &[Sample], c: f64, sign: usize, key: impl Fn(&Sample) -> f32) -> f64 {
    let (lo, hi) = halves(samples, key);
    match (fit(&lo, c, sign, None), fit(&hi, c, sign, None)) {
        (Some(a), Some(b)) => (a.value - b.value).abs() / 2.0,
        _ => 0.0,
    }
}

/// The offsets tried: 0.5 · 2^(k/2) DN₈, 0.5 to 64.
pub const OFFSETS: [f64; 15] = {
    let mut v = [0.0; 15];
    let mut k = 0;
    let mut c = 0.5;
    while k < 15 {
        v[k] = c;
        c *= std::f64::consts::SQRT_2;
        k += 1;
    }
    v
};

/// Samples used per channel and sign in the offset search (a uniform subset beyond).
const SEARCH_SAMPLES: usize = 40_000;

/// How far apart the darker and brighter halves' estimates are at offset c, summed over `sets` (each
/// a channel and sign's halves): Σ (θ_dark − θ_bright)² / (σ²_dark + σ²_bright).
fn disagreement(sets: &[(Vec<Sample>, Vec<Sample>, usize)], c: f64) -> f64 {
    let mut z2 = 0.0;
    for (dark, bright, sign) in sets {
        if let (Some(a), Some(b)) = (fit(dark, c, *sign, None), fit(bright, c, *sign, None)) {
            let var = a.stderr.powi(2) + b.stderr.powi(2);
            if var > 0.0 {
                z2 += (a.value - b.value).powi(2) / var;
            }
        }
    }
    z2
}

/// The log offset at which the thresholds of the darker and brighter samples agree best over `sets`
/// (each a channel and sign's samples, with the sign); None when the data cannot tell.
pub fn best_offset(sets: &[(&[Sample], usize)]) -> Option<f64> {
    let split: Vec<(Vec<Sample>, Vec<Sample>, usize)> = sets
        .iter()
        .filter(|(s, _)| s.len() >= 4 * MIN_SAMPLES)
        .map(|&(s, sign)| {
            let step = s.len().div_ceil(SEARCH_SAMPLES).max(1);
            let sub: Vec<Sample> = s.iter().step_by(step).copied().collect();
            let (dark, bright) = halves(&sub, Sample::level);
            (dark, bright, sign)
        })
        .collect();
    if split.is_empty() {
        return None;
    }
    let scores: Vec<f64> = OFFSETS.iter().map(|&c| disagreement(&split, c)).collect();
    if scores.iter().all(|&s| s == 0.0) {
        return None;
    }
    let k = (0..OFFSETS.len()).min_by(|&a, &b| scores[a].total_cmp(&scores[b]))?;
    if k == 0 || k == OFFSETS.len() - 1 {
        return Some(OFFSETS[k]);
    }
    // A parabola through the three scores around the minimum, in ln c (a grid step is ln √2).
    let (a, b, c) = (scores[k - 1], scores[k], scores[k + 1]);
    let curv = a - 2.0 * b + c;
    let shift = if curv > 0.0 {
        (0.5 * (a - c) / curv).clamp(-0.5, 0.5)
    } else {
        0.0
    };
    Some(OFFSETS[k] * std::f64::consts::SQRT_2.powf(shift))
}

#[cfg(test)]
mod tests {
    use super::*;
    use polfuse_io::testing::XorShift;

    /// Pixels whose ln(DN₈ + c_true) walks within 3–250 DN₈ in pairs of 20 steps, each step a drift
    /// of ±`rate`/20 with a wobble of ±`wobble`, the drift turning at random one pair in four (and at
    /// the band's edges), firing the crossings of θ_on and θ_off. Returns per pair its two levels,
    /// counts and change, after 10 pairs of warm-up.
    fn walks(
        theta: [f64; 2],
        c_true: f64,
        pixels: usize,
        rate: f64,
        wobble: f64,
        seed: u64,
    ) -> Vec<Vec<(f32, f32, u32, u32)>> {
        let mut r = XorShift::new(seed);
        let (lo, hi) = ((3.0 + c_true).ln(), (250.0 + c_true).ln());
        let level = |l: f64| (l.exp() - c_true) as f32;
        (0..pixels)
            .map(|_| {
                let mut l = (5.0 * 40f64.powf(r.uniform()) + c_true).ln();
                let mut reference = l - theta[0] * r.uniform();
                let mut drift = rate / 20.0;
                let mut out = Vec::new();
                for pair in 0..40 {
                    let l0 = l;
                    let (mut on, mut off) = (0, 0);
                    if r.uniform() < 0.25 {
                        drift = -drift;
                    }
                    if l + 20.0 * drift > hi || l + 20.0 * drift < lo {
                        drift = -drift;
                    }
                    for _ in 0..20 {
                        l += drift + wobble * (2.0 * r.uniform() - 1.0);
                        while l - reference >= theta[0] {
                            reference += theta[0];
                            on += 1;
                        }
                        while reference - l >= theta[1] {
                            reference -= theta[1];
                            off += 1;
                        }
                    }
                    if pair >= 10 {
                        out.push((level(l0), level(l), on, off));
                    }
                }
                out
            })
            .collect()
    }

    /// The samples the calibrator takes from `walks` in ln(DN₈ + c): pairs whose neighbours moved the
    /// same way (by at least 0.03 each step), and per sign the old ratios ΔL/N of pairs with N ≥ 2 of
    /// one sign and |ΔL| ≥ 0.15.
    fn samples(walks: &[Vec<(f32, f32, u32, u32)>], c: f64) -> ([Vec<Sample>; 2], [Vec<f64>; 2]) {
        let (mut out, mut old) = ([Vec::new(), Vec::new()], [Vec::new(), Vec::new()]);
        for w in walks {
            let dl = |p: &(f32, f32, u32, u32)| ((p.1 as f64 + c) / (p.0 as f64 + c)).ln();
            for k in 1..w.len() - 1 {
                let d = [dl(&w[k - 1]), dl(&w[k]), dl(&w[k + 1])];
                let (on, off) = (w[k].2 as f32, w[k].3 as f32);
                let sign = if d.iter().all(|&x| x >= 0.03) {
                    0
                } else if d.iter().all(|&x| x <= -0.03) {
                    1
                } else {
                    continue;
                };
                out[sign].push(Sample {
                    d0: w[k].0,
                    d1: w[k].1,
                    de: 0.0,
                    events: if sign == 0 { on - off } else { off - on },
                });
            }
            for p in w {
                let d = dl(p);
                match (p.2, p.3) {
                    (n, 0) if n >= 2 && d >= 0.15 => old[0].push(d / n as f64),
                    (0, n) if n >= 2 && d <= -0.15 => old[1].push(-d / n as f64),
                    _ => {}
                }
            }
        }
        (out, old)
    }

    fn median(mut v: Vec<f64>) -> f64 {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    }

    #[test]
    fn pairs_of_steady_motion_give_each_threshold() {
        let w = walks([0.2, 0.3], 10.0, 3000, 0.6, 0.02, 1);
        let (s, old) = samples(&w, 10.0);
        let on = fit(&s[0], 10.0, 0, None).unwrap();
        let off = fit(&s[1], 10.0, 1, None).unwrap();
        assert!(
            (on.value / 0.2 - 1.0).abs() < 0.02 && (off.value / 0.3 - 1.0).abs() < 0.02,
            "{on:?} {off:?}"
        );
        assert!(on.stderr > 1e-5 && on.stderr < 5e-3, "{on:?}");
        // The old ratios of gated pairs miss by more than 5 %.
        let (old_on, old_off) = (median(old[0].clone()), median(old[1].clone()));
        assert!(
            (old_on / 0.2 - 1.0).abs() > 0.05 || (old_off / 0.3 - 1.0).abs() > 0.05,
            "{old_on} {old_off}"
        );
        // A falling sample read as rising counts against the fit.
        assert!(s[1].iter().all(|x| x.along(10.0, 0) < 0.0));
    }

    #[test]
    fn outliers_are_dropped_and_too_few_samples_give_nothing() {
        let w = walks([0.25, 0.25], 10.0, 1000, 0.6, 0.02, 2);
        let (mut s, _) = samples(&w, 10.0);
        s[0].extend((0..40).map(|_| Sample {
            d0: 20.0,
            d1: 200.0,
            de: 0.0,
            events: 1.0,
        }));
        let on = fit(&s[0], 10.0, 0, None).unwrap();
        assert!((on.value / 0.25 - 1.0).abs() < 0.02, "{on:?}");
        assert!(on.rejected >= 40, "{on:?}");
        assert!(fit(&s[0][..5], 10.0, 0, None).is_none());
        assert!(fit(&[], 10.0, 0, None).is_none());
    }

    #[test]
    fn the_offset_is_found_where_dark_and_bright_pixels_agree() {
        for c_true in [2.0, 10.0, 30.0] {
            let w = walks([0.25, 0.25], c_true, 3000, 0.6, 0.02, 3);
            // The samples are chosen in the default domain, as the calibrator chooses them.
            let (s, _) = samples(&w, 10.0);
            let c = best_offset(&[(&s[0], 0), (&s[1], 1)]).unwrap();
            assert!((c / c_true - 1.0).abs() < 0.2, "found {c} for {c_true}");
            let on = fit(&s[0], c, 0, None).unwrap();
            assert!((on.value / 0.25 - 1.0).abs() < 0.03, "{on:?} at {c}");
            // With the wrong offset the halves disagree, and the level split says so.
            let wrong = if c_true < 10.0 { 30.0 } else { 1.0 };
            assert!(
                level_split(&s[0], wrong, 0) > 2.0 * level_split(&s[0], c, 0),
                "{c_true}"
            );
        }
        assert_eq!(best_offset(&[]), None);
    }
}
