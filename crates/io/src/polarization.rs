//! Stokes parameters, AoLP and DoLP in the E2P conventions, and their encodings.
//!
//! S0 = I0 + I90 (E2P, default) or (I0 + I45 + I90 + I135)/2 (jAER), S1 = I0 − I90, S2 = I45 − I135.
//! Intensity = S0/2. AoLP = ½·atan2(S2, S1) ∈ (−π/2, π/2], measured from image +x toward the top row.
//! DoLP = √(S1² + S2²)/S0 clipped to [0, 1], and 0 where S0 ≤ ε. No function here returns NaN: non-finite
//! inputs are treated as 0. See `conventions.md`.

use crate::error::{Error, Result};
use crate::geometry::{MosaicLayout, PolarizerAngle, SensorGeometry};
use std::f64::consts::{FRAC_PI_2, PI};

/// S0 below this counts as "no light": DoLP 0, AoLP 0.
pub const S0_EPSILON: f64 = 1e-12;

/// How S0 is formed from the four channels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum StokesConvention {
    /// S0 = I0 + I90 (E2P, the default).
    #[default]
    E2p,
    /// S0 = (I0 + I45 + I90 + I135)/2 (jAER; less noisy, equal to E2P's for ideal polarizers).
    Jaer,
}

/// Linear Stokes parameters.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Stokes {
    /// S0, by the convention the parameters were formed with (see the module documentation).
    pub s0: f64,
    /// S1 = I0 − I90.
    pub s1: f64,
    /// S2 = I45 − I135.
    pub s2: f64,
}

#[inline]
fn finite_or_zero(v: f64) -> f64 {
    if v.is_finite() {
        v
    } else {
        0.0
    }
}

impl Stokes {
    /// Stokes parameters of the four channel intensities (linear, not log). Non-finite inputs count as 0.
    pub fn from_channels(i0: f64, i45: f64, i90: f64, i135: f64, convention: StokesConvention) -> Stokes {
        let (i0, i45, i90, i135) = (
            finite_or_zero(i0),
            finite_or_zero(i45),
            finite_or_zero(i90),
            finite_or_zero(i135),
        );
        let s0 = match convention {
            StokesConvention::E2p => i0 + i90,
            StokesConvention::Jaer => (i0 + i45 + i90 + i135) / 2.0,
        };
        Stokes {
            s0: finite_or_zero(s0),
            s1: finite_or_zero(i0 - i90),
            s2: finite_or_zero(i45 - i135),
        }
    }

    /// Stokes parameters of intensity I = S0/2, AoLP φ (radians) and DoLP p (clipped to [0, 1]).
    pub fn from_polarization(intensity: f64, aolp: f64, dolp: f64) -> Stokes {
        let s0 = 2.0 * finite_or_zero(intensity);
        let p = finite_or_zero(dolp).clamp(0.0, 1.0);
        let phi = finite_or_zero(aolp);
        Stokes {
            s0,
            s1: s0 * p * (2.0 * phi).cos(),
            s2: s0 * p * (2.0 * phi).sin(),
        }
    }

    /// Intensity S0/2, never NaN.
    #[inline]
    pub fn intensity(&self) -> f64 {
        finite_or_zero(self.s0) / 2.0
    }

    /// True when S0 > ε (false for NaN) and S1, S2 are finite: AoLP and DoLP are defined.
    #[inline]
    fn is_defined(&self) -> bool {
        self.s0 > S0_EPSILON && self.s1.is_finite() && self.s2.is_finite()
    }

    /// AoLP in (−π/2, π/2]; 0 where S0 ≤ ε or the input is not finite.
    #[inline]
    pub fn aolp(&self) -> f64 {
        if !self.is_defined() {
            return 0.0;
        }
        aolp_of(self.s1, self.s2)
    }

    /// DoLP in [0, 1]; 0 where S0 ≤ ε or the input is not finite.
    #[inline]
    pub fn dolp(&self) -> f64 {
        if !self.is_defined() {
            return 0.0;
        }
        // sqrt(S1² + S2²) is exact enough and several times cheaper than hypot, which only matters
        // where the squares would overflow.
        let m = self.s1.abs().max(self.s2.abs());
        let norm = if m < 1e150 {
            (self.s1 * self.s1 + self.s2 * self.s2).sqrt()
        } else {
            self.s1.hypot(self.s2)
        };
        let d = norm / self.s0;
        if d.is_finite() {
            d.clamp(0.0, 1.0)
        } else {
            0.0
        }
    }

    /// Intensity seen through an ideal linear polarizer at `theta` radians: ½(S0 + S1 cos 2θ + S2 sin 2θ).
    #[inline]
    pub fn through_polarizer(&self, theta: f64) -> f64 {
        0.5 * (self.s0 + self.s1 * (2.0 * theta).cos() + self.s2 * (2.0 * theta).sin())
    }

    /// Through a real polarizer with transmission `t` and extinction ratio `er` (≥ 1; infinite = ideal).
    #[inline]
    pub fn through_real_polarizer(&self, theta: f64, t: f64, er: f64) -> f64 {
        let eps = if er.is_infinite() { 1.0 } else { (er - 1.0) / (er + 1.0) };
        0.5 * t * (self.s0 + eps * (self.s1 * (2.0 * theta).cos() + self.s2 * (2.0 * theta).sin()))
    }
}

impl std::ops::Add for Stokes {
    type Output = Stokes;
    fn add(self, o: Stokes) -> Stokes {
        Stokes {
            s0: self.s0 + o.s0,
            s1: self.s1 + o.s1,
            s2: self.s2 + o.s2,
        }
    }
}

/// ½·atan2(s2, s1) folded into (−π/2, π/2]; atan2(0, 0) = 0.
#[inline]
pub fn aolp_of(s1: f64, s2: f64) -> f64 {
    let a = 0.5 * s2.atan2(s1);
    if a <= -FRAC_PI_2 {
        a + PI
    } else if a > FRAC_PI_2 {
        a - PI
    } else {
        a
    }
}

/// AoLP (radians) to the [0, 1] encoding a = AoLP/π + ½ (E2P network target).
#[inline]
pub fn aolp_to_unit(aolp: f64) -> f64 {
    finite_or_zero(aolp) / PI + 0.5
}

/// [0, 1] encoding back to AoLP, π·(a − ½).
#[inline]
pub fn unit_to_aolp(a: f64) -> f64 {
    PI * (finite_or_zero(a) - 0.5)
}

/// `u8(trunc(clip(v, 0, 1)·255))`, the `torch2cv2` display encoding; NaN maps to 0.
#[inline]
pub fn unit_to_u8(v: f64) -> u8 {
    (finite_or_zero(v).clamp(0.0, 1.0) * 255.0) as u8
}

/// E2PD ground-truth AoLP byte: `u8(trunc((½·atan2(S2,S1) + π/2)·(255/π)))`, evaluated in that order.
#[inline]
pub fn aolp_u8_from_stokes(s1: f64, s2: f64) -> u8 {
    let v = (0.5 * finite_or_zero(s2).atan2(finite_or_zero(s1)) + FRAC_PI_2) * (255.0 / PI);
    v.clamp(0.0, 255.0) as u8
}

/// E2PD ground-truth DoLP byte: `u8(trunc(clip(DoLP, 0, 1)·255))`.
#[inline]
pub fn dolp_to_u8(dolp: f64) -> u8 {
    unit_to_u8(dolp)
}

/// Intensity, AoLP and DoLP images on the macro-pixel grid.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PolarizationImage {
    /// Macro-pixel columns.
    pub width: usize,
    /// Macro-pixel rows.
    pub height: usize,
    /// S0/2, in the unit of the input channels.
    pub intensity: Vec<f32>,
    /// Radians, (−π/2, π/2].
    pub aolp: Vec<f32>,
    /// [0, 1].
    pub dolp: Vec<f32>,
}

impl PolarizationImage {
    /// An all-zero image of `width x height` macro-pixels.
    pub fn zeros(width: usize, height: usize) -> Self {
        let n = width * height;
        Self {
            width,
            height,
            intensity: vec![0.0; n],
            aolp: vec![0.0; n],
            dolp: vec![0.0; n],
        }
    }

    /// Polarization of a raw mosaic of linear intensities (row-major, `geometry` sized), without demosaicing:
    /// each non-overlapping 2x2 cell gives one macro-pixel.
    pub fn from_mosaic(
        values: &[f32],
        geometry: SensorGeometry,
        layout: MosaicLayout,
        convention: StokesConvention,
    ) -> Result<Self> {
        if values.len() != geometry.pixels() {
            return Err(Error::InvalidData(format!(
                "mosaic of {}x{} needs {} values, has {}",
                geometry.width,
                geometry.height,
                geometry.pixels(),
                values.len()
            )));
        }
        let MosaicLayout::Polarized(_) = layout else {
            return Err(Error::InvalidSetting(
                "polarization needs a polarized mosaic layout, not 'none'".into(),
            ));
        };
        let (mw, mh) = geometry.macro_size();
        let w = geometry.width as usize;
        let off = PolarizerAngle::ALL.map(|a| layout.offset_of(a).expect("valid layout"));
        let mut img = PolarizationImage::zeros(mw, mh);
        for v in 0..mh {
            for u in 0..mw {
                let ch = off.map(|(dx, dy)| values[(2 * v + dy) * w + 2 * u + dx] as f64);
                let s = Stokes::from_channels(ch[0], ch[1], ch[2], ch[3], convention);
                img.set(u, v, &s);
            }
        }
        Ok(img)
    }

    /// Writes macro-pixel (u, v) from Stokes parameters.
    #[inline]
    pub fn set(&mut self, u: usize, v: usize, s: &Stokes) {
        let i = v * self.width + u;
        self.intensity[i] = s.intensity() as f32;
        self.aolp[i] = s.aolp() as f32;
        self.dolp[i] = s.dolp() as f32;
    }

    /// Stokes parameters of macro-pixel `i`.
    #[inline]
    pub fn stokes(&self, i: usize) -> Stokes {
        Stokes::from_polarization(self.intensity[i] as f64, self.aolp[i] as f64, self.dolp[i] as f64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn known_states() {
        // Fully polarized along 0°: I0 = 1, I90 = 0, I45 = I135 = 0.5.
        let s = Stokes::from_channels(1.0, 0.5, 0.0, 0.5, StokesConvention::E2p);
        assert!((s.dolp() - 1.0).abs() < 1e-12);
        assert!(s.aolp().abs() < 1e-12);
        // Along 45°.
        let s = Stokes::from_channels(0.5, 1.0, 0.5, 0.0, StokesConvention::E2p);
        assert!((s.aolp() - PI / 4.0).abs() < 1e-12);
        // Along 90° gives +π/2 exactly (never −π/2).
        let s = Stokes::from_channels(0.0, 0.5, 1.0, 0.5, StokesConvention::E2p);
        assert!((s.aolp() - FRAC_PI_2).abs() < 1e-12);
        let s = Stokes {
            s0: 1.0,
            s1: -1.0,
            s2: -0.0,
        };
        assert!((s.aolp() - FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn dark_and_saturated_are_safe() {
        let dark = Stokes::from_channels(0.0, 0.0, 0.0, 0.0, StokesConvention::E2p);
        assert_eq!((dark.aolp(), dark.dolp(), dark.intensity()), (0.0, 0.0, 0.0));
        let sat = Stokes::from_channels(1.0, 1.0, 1.0, 1.0, StokesConvention::E2p);
        assert_eq!(sat.dolp(), 0.0);
        let neg = Stokes::from_channels(-1.0, 3.0, -1.0, 0.0, StokesConvention::E2p);
        assert_eq!(neg.dolp(), 0.0);
        let nan = Stokes::from_channels(f64::NAN, f64::INFINITY, 1.0, 0.0, StokesConvention::E2p);
        assert!(nan.aolp().is_finite() && nan.dolp().is_finite() && nan.intensity().is_finite());
    }

    #[test]
    fn encodings_follow_e2pd() {
        assert_eq!(aolp_to_unit(-FRAC_PI_2), 0.0);
        assert_eq!(aolp_to_unit(0.0), 0.5);
        assert!((unit_to_aolp(aolp_to_unit(0.3)) - 0.3).abs() < 1e-12);
        assert_eq!(unit_to_u8(1.5), 255);
        assert_eq!(unit_to_u8(-0.1), 0);
        assert_eq!(unit_to_u8(f64::NAN), 0);
        assert_eq!(aolp_u8_from_stokes(1.0, 0.0), 127);
        // numpy gives 254 here too: (π/2 + π/2)·(255/π) rounds to 254.99999999999997.
        assert_eq!(aolp_u8_from_stokes(-1.0, 1e-30), 254);
        assert_eq!(dolp_to_u8(0.5), 127);
    }

    #[test]
    fn mosaic_uses_layout_without_demosaic() {
        // One macro-pixel, E2P layout [[90, 45], [135, 0]], light polarized along 0°.
        let s = Stokes::from_polarization(0.5, 0.0, 1.0);
        let m = MosaicLayout::E2P;
        let g = SensorGeometry { width: 2, height: 2 };
        let mut v = vec![0f32; 4];
        for y in 0..2u16 {
            for x in 0..2u16 {
                v[(y * 2 + x) as usize] = s.through_polarizer(m.angle_at(x, y).unwrap().radians()) as f32;
            }
        }
        let img = PolarizationImage::from_mosaic(&v, g, m, StokesConvention::E2p).unwrap();
        assert!((img.dolp[0] - 1.0).abs() < 1e-6);
        assert!(img.aolp[0].abs() < 1e-6);
        assert!((img.intensity[0] - 0.5).abs() < 1e-6);
        assert!(PolarizationImage::from_mosaic(&v, g, MosaicLayout::None, StokesConvention::E2p).is_err());
    }

    proptest! {
        #[test]
        fn never_nan_and_dolp_in_unit_range(
            i0 in prop::num::f64::ANY, i45 in prop::num::f64::ANY,
            i90 in prop::num::f64::ANY, i135 in prop::num::f64::ANY, jaer in any::<bool>()) {
            let c = if jaer { StokesConvention::Jaer } else { StokesConvention::E2p };
            let s = Stokes::from_channels(i0, i45, i90, i135, c);
            let (a, d, i) = (s.aolp(), s.dolp(), s.intensity());
            prop_assert!(a.is_finite() && d.is_finite() && i.is_finite());
            prop_assert!((0.0..=1.0).contains(&d));
            prop_assert!(a > -FRAC_PI_2 - 1e-12 && a <= FRAC_PI_2 + 1e-12);
        }

        #[test]
        fn round_trip_through_ideal_polarizers(
            intensity in 1e-3f64..1e3, aolp in (-FRAC_PI_2 + 1e-4)..(FRAC_PI_2 - 1e-4), dolp in 0.0f64..1.0) {
            let s = Stokes::from_polarization(intensity, aolp, dolp);
            let ch = PolarizerAngle::ALL.map(|a| s.through_polarizer(a.radians()));
            for conv in [StokesConvention::E2p, StokesConvention::Jaer] {
                let r = Stokes::from_channels(ch[0], ch[1], ch[2], ch[3], conv);
                prop_assert!((r.intensity() - intensity).abs() < 1e-9 * intensity.max(1.0));
                prop_assert!((r.dolp() - dolp).abs() < 1e-9);
                if dolp > 1e-3 {
                    let mut d = (r.aolp() - aolp).abs();
                    d = d.min(PI - d);
                    prop_assert!(d < 1e-6);
                }
            }
        }
    }
}
