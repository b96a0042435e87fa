//! Per-image scores of an estimate against ground truth (`metrics.md`).
//!
//! Two families, both on the macro-pixel grid:
//! - **Physical**: intensity as mean |ln(I + 1/255) − ln(I_gt + 1/255)| (full-scale units, robust across
//!   HDR), AoLP as the DoLP-weighted circular π-periodic mean absolute error in degrees, DoLP as mean
//!   absolute error.
//! - **The E2P paper's**: MSE and SSIM of the [0, 1] encodings (intensity = S0/2 clipped, AoLP/π + ½
//!   linear with no wrap-around, DoLP clipped), each side first truncated to u8 as upstream's
//!   `torch2cv2` does; SSIM is scikit-image's `structural_similarity` with its defaults and the
//!   data_range of 2 that upstream's scikit-image 0.19 inferred for float input (7 × 7 uniform window,
//!   sample covariance, K1 = 0.01, K2 = 0.03, the mean over the pixels at least 3 from the border).
//!   LPIPS needs a pretrained backbone that is not available here and is not reported.

use polfuse_io::polarization::{aolp_to_unit, unit_to_u8};
use polfuse_io::PolarizationImage;
use serde::Serialize;
use std::f64::consts::PI;

/// Scores of one method, averaged over the truth samples. In JSON the DoLP-weighted AoLP error is
/// written twice: as `aolp_weighted_mae_deg` (its name here) and as `aolp_err_deg` (the name the
/// evaluation's key list gives it).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Errors {
    /// Mean |ln(I + 1/255) − ln(I_gt + 1/255)|, full-scale units.
    pub intensity_log_mae: f64,
    /// DoLP-weighted circular (π-periodic) mean absolute AoLP error, degrees.
    pub aolp_weighted_mae_deg: f64,
    /// Mean absolute DoLP error.
    pub dolp_mae: f64,
    /// The E2P paper's MSE of the [0, 1] encodings of intensity, AoLP and DoLP.
    pub mse_i: f64,
    /// MSE of the AoLP encoding.
    pub mse_a: f64,
    /// MSE of the DoLP encoding.
    pub mse_d: f64,
    /// The E2P paper's SSIM of the same encodings.
    pub ssim_i: f64,
    /// SSIM of the AoLP encoding.
    pub ssim_a: f64,
    /// SSIM of the DoLP encoding.
    pub ssim_d: f64,
}

impl Serialize for Errors {
    fn serialize<S: serde::Serializer>(&self, ser: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeStruct;
        let mut st = ser.serialize_struct("Errors", 10)?;
        st.serialize_field("intensity_log_mae", &self.intensity_log_mae)?;
        st.serialize_field("aolp_weighted_mae_deg", &self.aolp_weighted_mae_deg)?;
        st.serialize_field("aolp_err_deg", &self.aolp_weighted_mae_deg)?;
        st.serialize_field("dolp_mae", &self.dolp_mae)?;
        st.serialize_field("mse_i", &self.mse_i)?;
        st.serialize_field("mse_a", &self.mse_a)?;
        st.serialize_field("mse_d", &self.mse_d)?;
        st.serialize_field("ssim_i", &self.ssim_i)?;
        st.serialize_field("ssim_a", &self.ssim_a)?;
        st.serialize_field("ssim_d", &self.ssim_d)?;
        st.end()
    }
}

impl Errors {
    /// The fields in a fixed order (for sums and means).
    fn fields(&mut self) -> [&mut f64; 9] {
        [
            &mut self.intensity_log_mae,
            &mut self.aolp_weighted_mae_deg,
            &mut self.dolp_mae,
            &mut self.mse_i,
            &mut self.mse_a,
            &mut self.mse_d,
            &mut self.ssim_i,
            &mut self.ssim_a,
            &mut self.ssim_d,
        ]
    }
}

/// A running mean of [`Errors`].
#[derive(Debug, Clone, Default)]
pub struct Mean {
    sum: Errors,
    /// Samples added.
    pub n: usize,
}

impl Mean {
    /// Adds one sample's scores.
    pub fn add(&mut self, mut e: Errors) {
        for (s, v) in self.sum.fields().into_iter().zip(e.fields()) {
            *s += *v;
        }
        self.n += 1;
    }

    /// The mean of the samples added (zeros before any).
    pub fn mean(&self) -> Errors {
        let n = self.n.max(1) as f64;
        let mut m = self.sum;
        m.fields().into_iter().for_each(|v| *v /= n);
        m
    }
}

/// SSIM settings (`metrics.md` section 3, the `e2p` preset).
const SSIM_WIN: usize = 7;
const SSIM_DATA_RANGE: f64 = 2.0;

/// The scores of `est` against `gt` (same size).
pub fn errors(est: &PolarizationImage, gt: &PolarizationImage) -> Errors {
    let eps = 1.0 / 255.0;
    let n = gt.intensity.len() as f64;
    let (mut ei, mut ed, mut ea, mut wsum) = (0.0, 0.0, 0.0, 0.0);
    for i in 0..gt.intensity.len() {
        // Negative intensities (not physical) score as 0.
        let lg = |v: f32| ((v as f64).max(0.0) + eps).ln();
        ei += (lg(est.intensity[i]) - lg(gt.intensity[i])).abs();
        ed += (est.dolp[i] as f64 - gt.dolp[i] as f64).abs();
        let d = (est.aolp[i] as f64 - gt.aolp[i] as f64 + PI / 2.0).rem_euclid(PI) - PI / 2.0;
        let w = gt.dolp[i] as f64;
        ea += w * d.abs();
        wsum += w;
    }
    let (w, h) = (gt.width, gt.height);
    let [pi, pa, pd] = encodings(est);
    let [gi, ga, gd] = encodings(gt);
    Errors {
        intensity_log_mae: ei / n,
        aolp_weighted_mae_deg: if wsum > 0.0 { (ea / wsum).to_degrees() } else { 0.0 },
        dolp_mae: ed / n,
        mse_i: mse(&pi, &gi),
        mse_a: mse(&pa, &ga),
        mse_d: mse(&pd, &gd),
        ssim_i: ssim(&gi, &pi, w, h),
        ssim_a: ssim(&ga, &pa, w, h),
        ssim_d: ssim(&gd, &pd, w, h),
    }
}

/// The u8-quantised [0, 1] encodings of intensity, AoLP and DoLP, as upstream scores them.
fn encodings(img: &PolarizationImage) -> [Vec<f64>; 3] {
    let q = |v: f64| unit_to_u8(v) as f64 / 255.0;
    [
        img.intensity.iter().map(|&v| q(v as f64)).collect(),
        img.aolp.iter().map(|&v| q(aolp_to_unit(v as f64))).collect(),
        img.dolp.iter().map(|&v| q(v as f64)).collect(),
    ]
}

/// Mean squared difference.
pub fn mse(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().max(1) as f64;
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>() / n
}

/// Sums of `v` over every `SSIM_WIN` × `SSIM_WIN` window that lies inside the w × h image, as a
/// (w − 6) × (h − 6) image (separable running sums).
fn window_sums(v: &[f64], w: usize, h: usize) -> Vec<f64> {
    let (ow, oh) = (w + 1 - SSIM_WIN, h + 1 - SSIM_WIN);
    let mut rows = vec![0.0; ow * h];
    for y in 0..h {
        let r = &v[y * w..(y + 1) * w];
        for x in 0..ow {
            rows[y * ow + x] = r[x..x + SSIM_WIN].iter().sum();
        }
    }
    let mut out = vec![0.0; ow * oh];
    for y in 0..oh {
        for x in 0..ow {
            out[y * ow + x] = (0..SSIM_WIN).map(|j| rows[(y + j) * ow + x]).sum();
        }
    }
    out
}

/// scikit-image's `structural_similarity(gt, est, data_range=2)` with its other defaults (see the
/// module documentation); 1 for images smaller than the window.
pub fn ssim(gt: &[f64], est: &[f64], w: usize, h: usize) -> f64 {
    if w < SSIM_WIN || h < SSIM_WIN {
        return 1.0;
    }
    let np = (SSIM_WIN * SSIM_WIN) as f64;
    let cov_norm = np / (np - 1.0);
    let prod = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).collect::<Vec<_>>();
    let (sx, sy) = (window_sums(gt, w, h), window_sums(est, w, h));
    let (sxx, syy, sxy) = (
        window_sums(&prod(gt, gt), w, h),
        window_sums(&prod(est, est), w, h),
        window_sums(&prod(gt, est), w, h),
    );
    let c1 = (0.01 * SSIM_DATA_RANGE).powi(2);
    let c2 = (0.03 * SSIM_DATA_RANGE).powi(2);
    let mut total = 0.0;
    for i in 0..sx.len() {
        let (ux, uy) = (sx[i] / np, sy[i] / np);
        let vx = cov_norm * (sxx[i] / np - ux * ux);
        let vy = cov_norm * (syy[i] / np - uy * uy);
        let vxy = cov_norm * (sxy[i] / np - ux * uy);
        total += (2.0 * ux * uy + c1) * (2.0 * vxy + c2) / ((ux * ux + uy * uy + c1) * (vx + vy + c2));
    }
    total / sx.len() as f64
}

#[cfg(test)]
mod tests {
    #[test]
    fn json_names_the_aolp_error_both_ways() {
        let e = super::Errors {
            aolp_weighted_mae_deg: 3.5,
            dolp_mae: 0.25,
            ..Default::default()
        };
        let v = serde_json::to_value(e).unwrap();
        assert_eq!(v["aolp_err_deg"], 3.5);
        assert_eq!(v["aolp_weighted_mae_deg"], 3.5);
        assert_eq!(v["dolp_mae"], 0.25);
        assert_eq!(v.as_object().unwrap().len(), 10);
    }

    use super::*;

    /// Fixed image pairs and what scikit-image 0.26 `structural_similarity(a, b, data_range=2)` gives
    /// for them, computed once by `crates/pipeline/tests/data/ssim_reference.py` (kept with its output).
    #[test]
    fn ssim_matches_scikit_image() {
        let text = include_str!("../../tests/data/ssim_reference.txt");
        let mut cases = 0;
        for block in text
            .split("\n\n")
            .filter(|b| !b.trim().is_empty() && !b.starts_with('#'))
        {
            let mut lines = block.lines();
            let dims: Vec<usize> = lines
                .next()
                .unwrap()
                .split_whitespace()
                .map(|v| v.parse().unwrap())
                .collect();
            let (w, h) = (dims[0], dims[1]);
            let mut row = |n: usize| -> Vec<f64> {
                let v: Vec<f64> = lines
                    .next()
                    .unwrap()
                    .split_whitespace()
                    .map(|v| v.parse().unwrap())
                    .collect();
                assert_eq!(v.len(), n);
                v
            };
            let (a, b) = (row(w * h), row(w * h));
            let expected = row(1)[0];
            let got = ssim(&a, &b, w, h);
            assert!(
                (got - expected).abs() < 1e-4,
                "{w}x{h}: {got} against scikit-image's {expected}"
            );
            cases += 1;
        }
        assert!(cases >= 3, "{cases} reference cases");
    }

    #[test]
    fn identical_images_score_perfectly() {
        let mut img = PolarizationImage::zeros(9, 8);
        for i in 0..72 {
            img.intensity[i] = (i as f32 * 0.37).sin().abs();
            img.aolp[i] = (i as f32 * 0.11).cos() * 1.5;
            img.dolp[i] = (i as f32 * 0.05) % 1.0;
        }
        let e = errors(&img, &img);
        assert_eq!(
            (e.intensity_log_mae, e.aolp_weighted_mae_deg, e.dolp_mae),
            (0.0, 0.0, 0.0)
        );
        assert_eq!((e.mse_i, e.mse_a, e.mse_d), (0.0, 0.0, 0.0));
        assert!((e.ssim_i - 1.0).abs() < 1e-12 && (e.ssim_a - 1.0).abs() < 1e-12);
    }

    #[test]
    fn aolp_mse_is_linear_and_the_circular_error_is_not() {
        // Truth at −89°, estimate at +89°: 2° apart on the circle, nearly the whole range apart in the
        // linear encoding.
        let mut gt = PolarizationImage::zeros(8, 8);
        let mut est = gt.clone();
        gt.aolp.fill((-89f32).to_radians());
        est.aolp.fill(89f32.to_radians());
        gt.dolp.fill(0.5);
        est.dolp.fill(0.5);
        let e = errors(&est, &gt);
        assert!(
            (e.aolp_weighted_mae_deg - 2.0).abs() < 1e-3,
            "{}",
            e.aolp_weighted_mae_deg
        );
        let (qg, qe) = (
            unit_to_u8(aolp_to_unit((-89f64).to_radians())) as f64 / 255.0,
            unit_to_u8(aolp_to_unit(89f64.to_radians())) as f64 / 255.0,
        );
        assert!((e.mse_a - (qe - qg).powi(2)).abs() < 1e-12 && e.mse_a > 0.9);
    }
}
