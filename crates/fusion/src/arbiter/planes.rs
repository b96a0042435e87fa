//! A candidate's estimate in the terms the arbiter scores and blends, computed once per estimate (a
//! frame's polarization changes once per frame, a network's once per step) rather than once per use.

use super::fast;
use polfuse_io::PolarizationImage;

/// Per macro-pixel: ln(I + ε), the normalized Stokes vector DoLP·(cos 2·AoLP, sin 2·AoLP), and whether
/// the estimate is finite and in range there (intensity ≥ 0, AoLP in [−π/2, π/2], DoLP in [0, 1]), so
/// that it can be copied as it is. Non-finite values count as 0.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Planes {
    pub(super) l: Vec<f32>,
    pub(super) z1: Vec<f32>,
    pub(super) z2: Vec<f32>,
    pub(super) physical: Vec<bool>,
}

impl Planes {
    /// The planes of `img`.
    pub fn of(img: &PolarizationImage) -> Self {
        let mut p = Self::default();
        p.set(img);
        p
    }

    /// Recomputes the planes for `img`, reusing the buffers.
    pub fn set(&mut self, img: &PolarizationImage) {
        let n = img.intensity.len();
        for v in [&mut self.l, &mut self.z1, &mut self.z2] {
            v.resize(n, 0.0);
        }
        self.physical.resize(n, false);
        let h = std::f32::consts::FRAC_PI_2;
        let eps = super::EPS;
        // One pass without branches, so that it vectorises.
        for m in 0..n {
            let (i, a, d) = (img.intensity[m], img.aolp[m], img.dolp[m]);
            let i_ok = i.is_finite();
            let d_ok = d.is_finite();
            let a_ok = a.is_finite();
            self.l[m] = fast::ln(if i_ok { i.max(0.0) } else { 0.0 } + eps);
            let d = if d_ok { d.clamp(0.0, 1.0) } else { 0.0 };
            // AoLP is π-periodic: wrap it into [−π/2, π/2] for the sine's domain (beyond 10⁶ rad an f32
            // angle holds no direction and counts as 0).
            let a = if a_ok && a.abs() <= 1e6 { a } else { 0.0 };
            let a = a - std::f32::consts::PI * fast::round(a * std::f32::consts::FRAC_1_PI);
            let (sn, cs) = fast::sin_cos(2.0 * a);
            self.z1[m] = d * cs;
            self.z2[m] = d * sn;
            self.physical[m] =
                i_ok && i >= 0.0 && (-h..=h).contains(&img.aolp[m]) && (0.0..=1.0).contains(&img.dolp[m]);
        }
    }

    /// Recomputes the planes from a raw mosaic of linear intensities in unit full scale (`values`,
    /// row-major over `geometry`, the E2P Stokes convention S0 = I0 + I90), as
    /// [`PolarizationImage::from_mosaic`] would give them but without its angles: the normalized
    /// Stokes vector is (S1, S2)/S0 directly, shortened to length 1 where it is longer.
    pub fn set_from_mosaic(
        &mut self,
        values: &[f32],
        geometry: polfuse_io::SensorGeometry,
        mosaic: polfuse_io::MosaicLayout,
    ) -> crate::Result<()> {
        let polfuse_io::MosaicLayout::Polarized(_) = mosaic else {
            return Err(crate::Error::Setting("the arbiter needs a polarized mosaic".into()));
        };
        if values.len() != geometry.pixels() {
            return Err(crate::Error::Size(format!(
                "a mosaic of {} values for a {}x{} sensor",
                values.len(),
                geometry.width,
                geometry.height
            )));
        }
        let (mw, mh) = geometry.macro_size();
        let n = mw * mh;
        for v in [&mut self.l, &mut self.z1, &mut self.z2] {
            v.resize(n, 0.0);
        }
        self.physical.resize(n, false);
        let w = geometry.width as usize;
        let off = polfuse_io::PolarizerAngle::ALL.map(|a| mosaic.offset_of(a).expect("polarized"));
        let eps = super::EPS;
        for v in 0..mh {
            for u in 0..mw {
                // Non-finite channels count as 0, as in Stokes::from_channels.
                let [i0, i45, i90, i135] = off.map(|(dx, dy)| {
                    let x = values[(2 * v + dy) * w + 2 * u + dx];
                    if x.is_finite() {
                        x
                    } else {
                        0.0
                    }
                });
                let m = v * mw + u;
                let s0 = i0 + i90;
                let (s1, s2) = (i0 - i90, i45 - i135);
                let defined = s0 > 1e-12 && s1.is_finite() && s2.is_finite();
                let norm = (s1 * s1 + s2 * s2).sqrt();
                // 1/S0, or 1/|S| where the DoLP would exceed 1 (clipped to 1, as from_mosaic does).
                let k = if defined { 1.0 / s0.max(norm) } else { 0.0 };
                let (z1, z2) = (s1 * k, s2 * k);
                let ok = z1.is_finite() && z2.is_finite();
                self.z1[m] = if ok { z1 } else { 0.0 };
                self.z2[m] = if ok { z2 } else { 0.0 };
                let i = 0.5 * s0;
                self.l[m] = fast::ln(if i.is_finite() { i.max(0.0) } else { 0.0 } + eps);
                self.physical[m] = i.is_finite() && i >= 0.0;
            }
        }
        Ok(())
    }

    /// Macro-pixels held.
    pub fn len(&self) -> usize {
        self.l.len()
    }

    /// Whether no macro-pixel is held.
    pub fn is_empty(&self) -> bool {
        self.l.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn planes_hold_the_log_and_the_normalized_stokes_vector() {
        let mut img = PolarizationImage::zeros(3, 2);
        img.intensity = vec![0.5, 0.0, -1.0, f32::NAN, 1.0, 0.2];
        img.aolp = vec![0.3, -1.5, 0.0, 0.1, f32::INFINITY, 2.0];
        img.dolp = vec![0.4, 1.0, 0.5, f32::NAN, 0.2, 0.3];
        let p = Planes::of(&img);
        let eps = super::super::EPS;
        assert!((p.l[0] - (0.5 + eps).ln()).abs() < 1e-6);
        assert!((p.z1[0] - 0.4 * 0.6f32.cos()).abs() < 1e-6 && (p.z2[0] - 0.4 * 0.6f32.sin()).abs() < 1e-6);
        assert!((p.l[2] - eps.ln()).abs() < 1e-5, "negative intensity counts as 0");
        assert!((p.l[3] - eps.ln()).abs() < 1e-5 && (p.z1[3], p.z2[3]) == (0.0, 0.0));
        assert!((p.z1[5] - 0.3 * 4f32.cos()).abs() < 1e-5, "AoLP 2 rad is AoLP 2 − π");
        assert_eq!(p.physical, vec![true, true, false, false, false, false]);
    }

    #[test]
    fn planes_from_a_mosaic_match_those_of_its_polarization_image() {
        let g = polfuse_io::SensorGeometry { width: 12, height: 8 };
        let mosaic = polfuse_io::MosaicLayout::E2P;
        let mut values: Vec<f32> = (0..96).map(|i| ((i * 37 % 101) as f32 / 100.0).powi(2)).collect();
        values[0] = 0.0; // S0 = 0 in one macro-pixel
        values[1] = f32::NAN;
        let img = PolarizationImage::from_mosaic(&values, g, mosaic, polfuse_io::StokesConvention::E2p).unwrap();
        let mut direct = Planes::default();
        direct.set_from_mosaic(&values, g, mosaic).unwrap();
        let via = Planes::of(&img);
        for m in 0..direct.len() {
            for (a, b) in [
                (direct.l[m], via.l[m]),
                (direct.z1[m], via.z1[m]),
                (direct.z2[m], via.z2[m]),
            ] {
                assert!((a - b).abs() < 2e-6, "macro-pixel {m}: {a} against {b}");
            }
        }
        assert!(direct.set_from_mosaic(&values[..95], g, mosaic).is_err());
    }
}
