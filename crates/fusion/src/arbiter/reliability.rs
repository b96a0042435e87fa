//! Running error statistics of the candidates, per region and motion regime, and the blend weights
//! they imply.
//!
//! For each cell (a tile of macro-pixels × a regime: an activity bin and a DoLP class) and each quantity (log intensity, or the
//! normalized Stokes vector) the cell keeps exponentially forgetting sums over the frames of
//! r_i·r_j (the residuals of candidates i and j against the new frame, dot products for vectors), of
//! σ² (the new frame's own noise variance) and of the sample count. Every candidate's residual contains
//! the same frame error (its noise, and its blur under motion), so E[r_i·r_j] = C_ij + c, where C is the
//! covariance of the candidates' own errors and c the variance of that shared part. Adding c·11ᵀ to C
//! does not change the minimum-variance weights below (Sherman–Morrison: (C + c·11ᵀ)⁻¹·1 ∝ C⁻¹·1), so
//! they are computed from the second moments M = Σ r·rᵀ / N themselves, which are positive
//! semi-definite by construction, rather than from a difference that noise estimates can make
//! negative. The frame noise σ² is needed only for the frame baseline's phase (below).
//!
//! A cell with little evidence is shrunk toward its bin over the whole sensor, and that toward a prior
//! (frames trusted where still, the filter elsewhere, networks last), each with [`PRIOR_COUNT`]
//! samples' weight. The weights minimise the variance of the blend Σ w_k x_k subject to Σ w_k = 1
//! (the best linear unbiased combination of correlated estimates): w = Ĉ⁻¹·1 / (1ᵀ·Ĉ⁻¹·1), then
//! clipped to w ≥ 0 and renormalised, so that the blend is convex (DoLP stays in [0, 1]).
//!
//! Those weights are then pulled toward a reference (the filter, unless another single candidate is
//! significantly better) as far as their estimated gain over it is not significant: see
//! `significant` for the standard error of the gain and the rule.
//!
//! The frame baseline is special: measured at a frame time it is one whole frame interval old, and its
//! residual holds two frames' noise and the motion D² of an interval: M_FF = 2σ² + D². At a readout a
//! fraction φ of the interval after its frame it has moved for φ of it, so its moment is read as
//! 2σ² + φ·max(M_FF − 2σ², 0) (σ²: the cell's mean frame noise), and its moments with the others as σ²
//! plus their covariance part scaled with its own error's standard deviation (the σ² every residual
//! shares does not age). So right after a frame, where the fresh frame is nearly the truth, the frame baseline
//! weighs more than at the end of the interval (in the polarization: the arbiter does not age it in the
//! intensity, where the filter has taken in the same frame).

// Candidate and quantity indices address several small arrays at once (weights, moments, images).
#![allow(clippy::needless_range_loop)]

use polfuse_io::output::snapshot::{SnapshotReader, SnapshotWriter};

/// Most candidates an arbiter blends.
pub const MAX_CANDIDATES: usize = 4;
/// Activity bins: bin b holds activity a with log2(max(a, 1)) near b (a in decayed events per
/// macro-pixel).
pub const BINS: usize = 8;
/// DoLP classes of the latest frame: below and above [`DOLP_CLASS`] (the AoLP error counts where the
/// light is polarized, and there the candidates rank otherwise than on the weakly polarized rest).
pub const CLASSES: usize = 2;
/// The DoLP that separates the two classes.
pub const DOLP_CLASS: f32 = 0.15;
/// Regimes of a tile: activity bin b of DoLP class c is regime c·BINS + b.
pub const REGIMES: usize = BINS * CLASSES;
/// Weight of the prior (and of the sensor-wide bin) in samples.
pub const PRIOR_COUNT: f64 = 32.0;
/// Quantities: 0 = log intensity, 1 = normalized Stokes.
pub const QUANTITIES: usize = 2;

const KK: usize = MAX_CANDIDATES * MAX_CANDIDATES;

/// Sums of one cell and quantity.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Moments {
    /// Weighted sums of the residuals' products r_i·r_j (i ≤ j), candidate-major.
    pub rr: [f64; KK],
    /// Weighted sum of the frames' noise variance at the samples.
    pub noise: f64,
    /// Sum of the samples' weights.
    pub n: f64,
}

impl Moments {
    fn scale(&mut self, k: f64) {
        self.rr.iter_mut().for_each(|v| *v *= k);
        self.noise *= k;
        self.n *= k;
    }

    fn add(&mut self, o: &Moments, k: f64) {
        for (a, b) in self.rr.iter_mut().zip(&o.rr) {
            *a += k * b;
        }
        self.noise += k * o.noise;
        self.n += k * o.n;
    }

    /// One sample: residuals r (per candidate, `dims` components each, laid out candidate-major) and
    /// the frame noise variance of the sample, with weight `w`.
    #[inline]
    pub fn push(&mut self, r: &[[f32; 2]; MAX_CANDIDATES], k: usize, noise: f64, w: f64) {
        for i in 0..k {
            for j in i..k {
                let d = (r[i][0] * r[j][0] + r[i][1] * r[j][1]) as f64 * w;
                self.rr[i * MAX_CANDIDATES + j] += d;
            }
        }
        self.noise += noise * w;
        self.n += w;
    }
}

/// The error statistics of K candidates over a grid of tiles.
#[derive(Debug, Clone)]
pub struct Reliability {
    k: usize,
    tiles: usize,
    /// Per tile, bin and quantity.
    cells: Vec<Moments>,
    /// Scratch: this frame's sums, same layout.
    fresh: Vec<Moments>,
    /// The prior per bin and quantity.
    prior: Vec<Moments>,
    /// Forgetting per frame of a cell that got new samples: its old sums are kept with 1 − forget.
    forget: f64,
}

impl Reliability {
    /// `prior_var[q]` is the prior error variance scale of quantity q; `frames` and `filter` are the
    /// candidate positions of the frame baseline and the filter (if present).
    pub fn new(
        k: usize,
        tiles: usize,
        forget: f64,
        prior_var: [f64; QUANTITIES],
        frames: Option<usize>,
        filter: Option<usize>,
    ) -> Self {
        assert!((1..=MAX_CANDIDATES).contains(&k));
        let mut prior = vec![Moments::default(); REGIMES * QUANTITIES];
        for r in 0..REGIMES {
            let b = r % BINS;
            for (q, &v) in prior_var.iter().enumerate() {
                let m = &mut prior[r * QUANTITIES + q];
                for i in 0..k {
                    // Frames: good where still, worse with activity; the filter: steady; the
                    // networks (anything else): four times the filter's.
                    let var = if Some(i) == frames {
                        v * (0.5 + b as f64)
                    } else if Some(i) == filter {
                        v * 2.0
                    } else {
                        v * 8.0
                    };
                    m.rr[i * MAX_CANDIDATES + i] = var * PRIOR_COUNT;
                }
                m.n = PRIOR_COUNT;
            }
        }
        Self {
            k,
            tiles,
            cells: vec![Moments::default(); tiles * REGIMES * QUANTITIES],
            fresh: vec![Moments::default(); tiles * REGIMES * QUANTITIES],
            prior,
            forget,
        }
    }

    /// Candidates held.
    pub fn candidates(&self) -> usize {
        self.k
    }

    #[inline]
    fn at(tile: usize, bin: usize, q: usize) -> usize {
        (tile * REGIMES + bin) * QUANTITIES + q
    }

    /// This frame's sums, to fill with [`Moments::push`] before [`Reliability::commit`].
    #[inline]
    pub fn fresh(&mut self, tile: usize, bin: usize, q: usize) -> &mut Moments {
        &mut self.fresh[Self::at(tile, bin, q)]
    }

    /// Folds this frame's sums into the running statistics.
    pub fn commit(&mut self) {
        let keep = 1.0 - self.forget;
        for (c, f) in self.cells.iter_mut().zip(self.fresh.iter_mut()) {
            if f.n > 0.0 {
                c.scale(keep);
                c.add(f, 1.0);
            }
            *f = Moments::default();
        }
    }

    /// The shrunk second moments E[r_i·r_j] of (tile, bin, q) (the error covariance plus the frame
    /// noise that every residual shares), the cell's mean frame noise, and how many independent
    /// samples of evidence their precision is worth.
    pub fn moments(&self, tile: usize, bin: usize, q: usize, global: &[Moments]) -> ([f64; KK], f64, f64) {
        let c = &self.cells[Self::at(tile, bin, q)];
        let g = &global[bin * QUANTITIES + q];
        let p = &self.prior[bin * QUANTITIES + q];
        let gn = g.n + PRIOR_COUNT;
        // Sensor-wide bin shrunk to the prior (whose noise is that of the bin), then the cell to that.
        let gnoise = g.noise / g.n.max(1e-12);
        let cn = c.n + PRIOR_COUNT;
        let mut out = [0.0; KK];
        for i in 0..self.k {
            for j in i..self.k {
                let ij = i * MAX_CANDIDATES + j;
                let gij = (g.rr[ij] + p.rr[ij] + PRIOR_COUNT * gnoise) / gn;
                let v = (c.rr[ij] + PRIOR_COUNT * gij) / cn;
                out[ij] = v;
                out[j * MAX_CANDIDATES + i] = v;
            }
        }
        let noise = (c.noise + PRIOR_COUNT * gnoise) / cn;
        // The cell's mean over c.n samples, shrunk with weight P toward the sensor-wide mean over g.n
        // samples (nearly exact beside it), has the variance of a mean over (c.n + P)² / (c.n + P²/g.n)
        // samples; with no sensor-wide evidence the moments are the prior's, resting on none.
        let p2 = PRIOR_COUNT * PRIOR_COUNT;
        let samples = if g.n > 0.0 { cn * cn / (c.n + p2 / g.n) } else { 0.0 };
        (out, noise, samples)
    }

    /// The sensor-wide sums per bin and quantity (the cells summed over tiles).
    pub fn global(&self) -> Vec<Moments> {
        let mut g = vec![Moments::default(); REGIMES * QUANTITIES];
        for t in 0..self.tiles {
            for b in 0..REGIMES {
                for q in 0..QUANTITIES {
                    g[b * QUANTITIES + q].add(&self.cells[Self::at(t, b, q)], 1.0);
                }
            }
        }
        g
    }

    /// Writes every cell's sums for a checkpoint.
    pub fn save(&self, w: &mut SnapshotWriter) {
        let mut flat = Vec::with_capacity(self.cells.len() * (KK + 2));
        for c in &self.cells {
            flat.extend_from_slice(&c.rr);
            flat.push(c.noise);
            flat.push(c.n);
        }
        w.f64s(&flat);
    }

    /// Restores what `save` wrote.
    pub fn restore(&mut self, r: &mut SnapshotReader) -> crate::Result<()> {
        let flat = r.f64s()?;
        r.expect_len("arbiter statistics", flat.len(), self.cells.len() * (KK + 2))?;
        for (c, v) in self.cells.iter_mut().zip(flat.chunks_exact(KK + 2)) {
            c.rr.copy_from_slice(&v[..KK]);
            c.noise = v[KK];
            c.n = v[KK + 1];
        }
        Ok(())
    }
}

/// What the moments given to [`weights`] rest on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Evidence {
    /// Independent samples.
    pub samples: f64,
    /// The candidate read where the evidence shows no significant gain over it (present or not:
    /// absent, the present candidate of least second moment).
    pub default: Option<usize>,
}

impl Evidence {
    /// Moments known exactly: the minimum-variance blend itself.
    pub const CERTAIN: Evidence = Evidence {
        samples: f64::INFINITY,
        default: None,
    };
}

/// How many standard errors the estimated gain of a blend over the best single candidate must
/// exceed before the arbiter departs from that candidate (one-sided, about 98 %).
pub const SIGNIFICANCE: f64 = 2.0;

/// Minimum-variance convex weights of `k` candidates with error second moments `c` (row-major, stride
/// [`MAX_CANDIDATES`]); `present[i]` false leaves candidate i out (weight 0). `frames` with phase φ
/// rescales the frame baseline's row and column as the module doc says, with `noise` the frame noise.
/// The blend is pulled toward a reference candidate as far as its estimated gain over it is not
/// significant on the `evidence` (`significant`): [`Evidence::CERTAIN`] gives the minimum-variance
/// blend itself.
pub fn weights(
    c: &[f64; KK],
    k: usize,
    present: &[bool; MAX_CANDIDATES],
    frames: Option<(usize, f64, f64)>,
    evidence: Evidence,
) -> [f32; MAX_CANDIDATES] {
    let mut m = *c;
    if let Some((f, phi, noise)) = frames {
        // Every moment holds the new frame's noise σ² once, shared; only the frame baseline's own
        // error (the previous frame's noise and the motion, σ² + D²) ages with the phase, and its
        // covariances with the others scale with its standard deviation. Scaling the shared part
        // too would, where the frames are noisy, make the frame baseline look uncorrelated with the
        // rest and buy it weight it has not earned.
        let old = m[f * MAX_CANDIDATES + f].max(1e-12);
        let own = (old - noise).max(1e-12);
        let motion = (old - 2.0 * noise).max(0.0);
        let aged = (own - (1.0 - phi.min(1.0)) * motion).max(1e-12);
        let s = (aged / own).sqrt();
        for j in 0..k {
            if j != f {
                let c = noise + (m[f * MAX_CANDIDATES + j] - noise) * s;
                m[f * MAX_CANDIDATES + j] = c;
                m[j * MAX_CANDIDATES + f] = c;
            }
        }
        m[f * MAX_CANDIDATES + f] = noise + aged;
    }
    // Only the present candidates, each variance kept positive and a small ridge for a
    // well-conditioned solve.
    let mut idx = [0usize; MAX_CANDIDATES];
    let mut n = 0;
    for i in 0..k {
        if present[i] {
            idx[n] = i;
            n += 1;
        }
    }
    let idx = &idx[..n];
    let mut out = [0.0f32; MAX_CANDIDATES];
    match n {
        0 => return out,
        1 => {
            out[idx[0]] = 1.0;
            return out;
        }
        _ => {}
    }
    let diag_max = idx
        .iter()
        .map(|&i| m[i * MAX_CANDIDATES + i])
        .fold(0.0f64, f64::max)
        .max(1e-12);
    let floor = 1e-4 * diag_max;
    let mut a = [[0.0f64; MAX_CANDIDATES + 1]; MAX_CANDIDATES];
    for (r, &i) in idx.iter().enumerate() {
        for (s, &j) in idx.iter().enumerate() {
            a[r][s] = m[i * MAX_CANDIDATES + j];
        }
        a[r][r] = a[r][r].max(floor) + 1e-3 * floor;
        a[r][n] = 1.0;
    }
    // Correlations above 0.999 in magnitude are clipped (a near-singular pair would swing the weights).
    for r in 0..n {
        for s in 0..n {
            if r != s {
                let lim = 0.999 * (a[r][r] * a[s][s]).sqrt();
                a[r][s] = a[r][s].clamp(-lim, lim);
            }
        }
    }
    let diag: [f64; MAX_CANDIDATES] = std::array::from_fn(|r| a[r][r]);
    let mut w = [0.0f64; MAX_CANDIDATES];
    if !(solve(&mut a, n, &mut w) && w[..n].iter().all(|v| v.is_finite())) {
        // Inverse variances if the system is singular.
        for r in 0..n {
            w[r] = 1.0 / diag[r];
        }
    }
    w[..n].iter_mut().for_each(|v| *v = v.max(0.0));
    let sum: f64 = w[..n].iter().sum();
    if sum > 0.0 && sum.is_finite() {
        for (r, &i) in idx.iter().enumerate() {
            out[i] = (w[r] / sum) as f32;
        }
    } else {
        // All clipped: the candidate of least variance.
        let best = (0..n).min_by(|&x, &y| diag[x].total_cmp(&diag[y])).unwrap_or(0);
        out[idx[best]] = 1.0;
    }
    significant(&m, idx, &mut out, evidence);
    out
}

/// Pulls the convex weights `w` toward a reference candidate as far as the blend's estimated gain
/// over it is not significant. The reference is the evidence's default (the filter) where present,
/// unless another single candidate is significantly better than it (then that one, the present
/// candidate of least second moment, as also where the default is absent).
///
/// With r the residual vector of a frame sample, e the unit vector of the reference candidate and
/// w the blend, the gain G = E[(eᵀr)²] − E[(wᵀr)²] = E[d·s] with d = (e − w)ᵀr and s = (e + w)ᵀr.
/// The frame noise cancels in d (its weights sum to 0), not in s. For Gaussian residuals one sample
/// of d·s has variance E[d²]·E[s²] + G², all three read off the second moments M, so the mean over N
/// independent samples estimates G with standard error √((E[d²]·E[s²] + G²) / N). The weights move
/// from e toward w by λ = max(0, 1 − z·SE / G) (z = [`SIGNIFICANCE`]): the variance along that segment
/// is convex in λ, so every λ in [0, 1] is at least as good as e by the estimate, and a gain within
/// the noise of its own estimate (two nearly equal candidates, or residuals dominated by the frames'
/// noise) buys nothing. Without this a blend drifts to the side its estimation noise favours:
/// the weights are clipped to be non-negative, so noise pushes a candidate that deserves weight 0
/// (the frame baseline beside a filter that has already weighed the same frame) only upward.
fn significant(m: &[f64; KK], idx: &[usize], w: &mut [f32; MAX_CANDIDATES], evidence: Evidence) {
    let n = evidence.samples;
    let unit = |c: usize| -> [f64; MAX_CANDIDATES] { std::array::from_fn(|i| (i == c) as u8 as f64) };
    let Some(least) = idx
        .iter()
        .copied()
        .min_by(|&x, &y| m[x * MAX_CANDIDATES + x].total_cmp(&m[y * MAX_CANDIDATES + y]))
    else {
        return;
    };
    let reference = match evidence.default.filter(|d| idx.contains(d)) {
        // Another single candidate replaces the default only when significantly better.
        Some(d) if d == least || shrink(m, idx, &unit(d), &unit(least), n) == 0.0 => d,
        _ => least,
    };
    let e = unit(reference);
    let wv: [f64; MAX_CANDIDATES] = std::array::from_fn(|i| w[i] as f64);
    if idx.iter().all(|&i| (wv[i] - e[i]).abs() < 1e-9) {
        return;
    }
    let lambda = shrink(m, idx, &e, &wv, n);
    for &i in idx {
        w[i] = (e[i] + lambda * (wv[i] - e[i])) as f32;
    }
}

/// How far (λ in [0, 1]) to move from the weights `e` toward `w` on `n` samples of the moments `m`
/// ([`significant`]).
fn shrink(m: &[f64; KK], idx: &[usize], e: &[f64; MAX_CANDIDATES], w: &[f64; MAX_CANDIDATES], n: f64) -> f64 {
    let form = |a: &[f64; MAX_CANDIDATES], b: &[f64; MAX_CANDIDATES]| -> f64 {
        let mut s = 0.0;
        for &i in idx {
            for &j in idx {
                s += a[i] * m[i * MAX_CANDIDATES + j] * b[j];
            }
        }
        s
    };
    let gain = form(e, e) - form(w, w);
    if !(gain > 0.0 && n > 0.0) {
        return 0.0;
    }
    let d: [f64; MAX_CANDIDATES] = std::array::from_fn(|i| e[i] - w[i]);
    let s: [f64; MAX_CANDIDATES] = std::array::from_fn(|i| e[i] + w[i]);
    let var = form(&d, &d).max(0.0) * form(&s, &s).max(0.0) + gain * gain;
    let lambda = 1.0 - SIGNIFICANCE * (var / n).sqrt() / gain;
    if lambda.is_finite() {
        lambda.clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// Gaussian elimination with partial pivoting on the augmented `n x (n+1)` system; false if singular.
fn solve(a: &mut [[f64; MAX_CANDIDATES + 1]; MAX_CANDIDATES], n: usize, x: &mut [f64; MAX_CANDIDATES]) -> bool {
    for col in 0..n {
        let Some(p) = (col..n).max_by(|&x, &y| a[x][col].abs().total_cmp(&a[y][col].abs())) else {
            return false;
        };
        if a[p][col].abs() < 1e-300 {
            return false;
        }
        a.swap(col, p);
        for r in col + 1..n {
            let f = a[r][col] / a[col][col];
            for c in col..=n {
                a[r][c] -= f * a[col][c];
            }
        }
    }
    for r in (0..n).rev() {
        let mut s = a[r][n];
        for c in r + 1..n {
            s -= a[r][c] * x[c];
        }
        x[r] = s / a[r][r];
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cov(d: &[f64], k: usize) -> [f64; KK] {
        let mut c = [0.0; KK];
        for i in 0..k {
            c[i * MAX_CANDIDATES + i] = d[i];
        }
        c
    }

    /// Two candidates of second moments `d` whose residuals share `shared`.
    fn pair(d: [f64; 2], shared: f64) -> [f64; KK] {
        let mut c = cov(&d, 2);
        c[1] = shared;
        c[MAX_CANDIDATES] = shared;
        c
    }

    #[test]
    fn independent_errors_take_inverse_variance_weights() {
        let w = weights(&cov(&[1.0, 3.0], 2), 2, &[true; 4], None, Evidence::CERTAIN);
        assert!((w[0] - 0.75).abs() < 1e-4 && (w[1] - 0.25).abs() < 1e-4, "{w:?}");
        // A missing candidate gets nothing.
        let w = weights(
            &cov(&[1.0, 3.0, 0.5], 3),
            3,
            &[true, true, false, false],
            None,
            Evidence::CERTAIN,
        );
        assert_eq!(w[2], 0.0);
    }

    #[test]
    fn correlated_errors_never_extrapolate() {
        // Strongly correlated, the second worse: the BLUE would put a negative weight on it.
        let c = pair([1.0, 4.0], 1.9);
        let w = weights(&c, 2, &[true; 4], None, Evidence::CERTAIN);
        assert!(
            w.iter().all(|&v| v >= 0.0) && (w.iter().sum::<f32>() - 1.0).abs() < 1e-6,
            "{w:?}"
        );
        assert!(w[0] > 0.99, "{w:?}");
    }

    #[test]
    fn the_frames_weigh_more_right_after_their_frame() {
        let c = cov(&[0.04, 0.01], 2);
        let early = weights(&c, 2, &[true; 4], Some((0, 0.0, 0.001)), Evidence::CERTAIN);
        let late = weights(&c, 2, &[true; 4], Some((0, 1.0, 0.001)), Evidence::CERTAIN);
        assert!(early[0] > 0.7 && late[0] < 0.3, "{early:?} {late:?}");
    }

    fn few_samples(samples: f64) -> Evidence {
        Evidence { samples, default: None }
    }

    #[test]
    fn the_default_candidate_is_left_only_on_significant_evidence() {
        // Candidate 1 is the default; candidate 0 is slightly better (errors 1 and 1.05 under a
        // shared frame noise of 4).
        let mut c = pair([5.0, 5.05], 4.0);
        let stay = Evidence {
            samples: 50.0,
            default: Some(1),
        };
        assert_eq!(weights(&c, 2, &[true; 4], None, stay)[..2], [0.0, 1.0]);
        // Five times better, it takes over on more evidence.
        c[0] = 4.2;
        let more = Evidence {
            samples: 2000.0,
            ..stay
        };
        let w = weights(&c, 2, &[true; 4], None, more);
        assert!(w[0] > 0.5, "{w:?}");
        // An absent default: the best present candidate.
        let w = weights(
            &c,
            2,
            &[true, true, false, false],
            None,
            Evidence {
                default: Some(2),
                ..more
            },
        );
        assert!(w[0] > 0.5, "{w:?}");
    }

    #[test]
    fn a_blend_within_its_estimation_noise_stays_on_the_best_candidate() {
        // Two candidates of nearly equal error (1.0 and 1.05) under a frame noise of 4 that both
        // residuals share: the blend's gain is tiny against the noise of its estimate.
        let c = pair([5.0, 5.05], 4.0);
        let free = weights(&c, 2, &[true; 4], None, Evidence::CERTAIN);
        assert!(free[1] > 0.4, "{free:?}");
        let few = weights(&c, 2, &[true; 4], None, few_samples(50.0));
        assert_eq!(few[..2], [1.0, 0.0], "{few:?}");
        // Errors of 1 and 0.25 (the blend 0.2 / 0.8 gains 0.05): on little evidence the better
        // candidate alone, then more of the blend as the evidence grows, all of it when certain.
        let c = pair([5.0, 4.25], 4.0);
        let few = weights(&c, 2, &[true; 4], None, few_samples(50.0));
        assert_eq!(few[..2], [0.0, 1.0], "{few:?}");
        let more = weights(&c, 2, &[true; 4], None, few_samples(5000.0));
        let all = weights(&c, 2, &[true; 4], None, Evidence::CERTAIN);
        assert!((all[0] - 0.2).abs() < 1e-4, "{all:?}");
        assert!(
            more[0] > 0.01 && more[0] < all[0] && (more[0] + more[1] - 1.0).abs() < 1e-6,
            "{more:?}"
        );
    }

    proptest::proptest! {
        #[test]
        fn gated_weights_are_convex_for_any_moments(
            a in proptest::collection::vec(-1e3f64..1e3, 16),
            scale in -30i32..30,
            samples in proptest::prop_oneof![proptest::strategy::Just(0.0), 0.0f64..1e6, proptest::strategy::Just(f64::INFINITY)],
            default in 0usize..5,
            present in proptest::collection::vec(proptest::bool::ANY, 4),
        ) {
            // M = AᵀA·10^scale: any positive semi-definite second moments, from tiny to huge.
            let mut c = [0.0; KK];
            for i in 0..4 {
                for j in 0..4 {
                    c[i * MAX_CANDIDATES + j] =
                        (0..4).map(|r| a[r * 4 + i] * a[r * 4 + j]).sum::<f64>() * 10f64.powi(scale);
                }
            }
            let mask: [bool; MAX_CANDIDATES] = std::array::from_fn(|i| present[i]);
            let ev = Evidence { samples, default: (default < 4).then_some(default) };
            let w = weights(&c, 4, &mask, Some((0, 0.5, 1e-3 * c[0])), ev);
            let sum: f32 = w.iter().sum();
            if mask.iter().any(|&p| p) {
                proptest::prop_assert!((sum - 1.0).abs() < 1e-4, "{:?}", w);
            }
            for i in 0..4 {
                proptest::prop_assert!(w[i].is_finite() && (0.0..=1.0 + 1e-6).contains(&w[i]), "{:?}", w);
                proptest::prop_assert!(mask[i] || w[i] == 0.0, "{:?}", w);
            }
        }
    }

    #[test]
    fn residual_statistics_recover_the_second_moments() {
        // Candidate 0 has error variance 1, candidate 1 is 2; both see frame noise of variance 0.5.
        let mut rel = Reliability::new(2, 1, 0.0, [1.0, 1.0], None, None);
        let mut x = polfuse_io::testing::XorShift::new(7);
        let mut u = || x.uniform() * 2.0 - 1.0;
        // Uniform on [−1, 1] has variance 1/3.
        for _ in 0..200_000 {
            let noise = u() * (1.5f64).sqrt();
            let e0 = u() * 3f64.sqrt();
            let e1 = u() * 6f64.sqrt();
            let r = [
                [(e0 - noise) as f32, 0.0],
                [(e1 - noise) as f32, 0.0],
                [0.0; 2],
                [0.0; 2],
            ];
            rel.fresh(0, 0, 0).push(&r, 2, 0.5, 1.0);
        }
        rel.commit();
        let g = rel.global();
        let (m, noise, n) = rel.moments(0, 0, 0, &g);
        // The cell is the sensor: (N + 32)² / (N + 32²/N) samples.
        let want = 200_032.0f64.powi(2) / (200_000.0 + 1024.0 / 200_000.0);
        assert!((n - want).abs() < 1.0, "{n} against {want}");
        // Second moments: the errors' covariance plus the shared frame noise.
        assert!(
            (m[0] - 1.5).abs() < 0.03 && (m[MAX_CANDIDATES + 1] - 2.5).abs() < 0.05,
            "{m:?}"
        );
        assert!((m[1] - 0.5).abs() < 0.03 && (noise - 0.5).abs() < 1e-3, "{m:?}");
    }
}
