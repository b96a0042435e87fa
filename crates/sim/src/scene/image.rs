//! Image-based scenes from real polarization mosaics (fixtures/polarization/, Sony IMX250MZR, layout
//! [[90, 45], [135, 0]]): each 2x2 cell gives a Stokes texel, the texture is downsampled 2x per channel,
//! and the camera pans and rolls over it. Resampling is bilinear on S0, S1 and S2 (never on AoLP), and
//! the roll rotates (S1, S2) by −2·roll.

use super::{Camera, Rect, Scene};
use crate::error::{Error, Result};
use polfuse_io::{MosaicLayout, PolarizerAngle, Stokes, StokesConvention};
use std::path::Path;

/// A Stokes texture with a camera.
#[derive(Debug, Clone)]
pub struct ImageScene {
    w: usize,
    h: usize,
    s: [Vec<f32>; 3],
    /// Scene px per texel.
    pub scale: f64,
    /// Multiplies the radiance (1.0: DN 255 of the source = APS full scale).
    pub gain: f64,
    /// The camera's motion over the texture.
    pub camera: Camera,
    /// Image size, for speed bounds.
    pub size: (f64, f64),
    /// Scene position of the texture's top-left corner.
    pub origin: (f64, f64),
}

impl ImageScene {
    /// Loads a raw mosaic PNG with the given layout, downsampled `2 * factor` times per axis.
    pub fn from_mosaic_png(path: &Path, layout: MosaicLayout, factor: usize) -> Result<Self> {
        let (w, h, (bits, px)) = polfuse_io::format::rpg_text::read_png(path).map_err(Error::Io)?;
        let MosaicLayout::Polarized(_) = layout else {
            return Err(Error::Setting("image scenes need a polarized mosaic layout".into()));
        };
        let max = ((1u32 << bits) - 1) as f32;
        let f = factor.max(1);
        let (tw, th) = (w as usize / (2 * f), h as usize / (2 * f));
        if tw < 2 || th < 2 {
            return Err(Error::Setting(format!(
                "{}: image too small for a texture",
                path.display()
            )));
        }
        let off = PolarizerAngle::ALL.map(|a| layout.offset_of(a).expect("polarized"));
        let mut s = [vec![0f32; tw * th], vec![0f32; tw * th], vec![0f32; tw * th]];
        for v in 0..th {
            for u in 0..tw {
                let mut acc = Stokes::default();
                for j in 0..f {
                    for i in 0..f {
                        let (mx, my) = (2 * (u * f + i), 2 * (v * f + j));
                        let ch = off.map(|(dx, dy)| px[(my + dy) * w as usize + mx + dx] as f64 / max as f64);
                        acc = acc + Stokes::from_channels(ch[0], ch[1], ch[2], ch[3], StokesConvention::E2p);
                    }
                }
                let n = (f * f) as f64;
                s[0][v * tw + u] = (acc.s0 / n) as f32;
                s[1][v * tw + u] = (acc.s1 / n) as f32;
                s[2][v * tw + u] = (acc.s2 / n) as f32;
            }
        }
        Ok(Self {
            w: tw,
            h: th,
            s,
            scale: 1.0,
            gain: 1.0,
            camera: Camera::default(),
            size: (346.0, 260.0),
            origin: (0.0, 0.0),
        })
    }

    /// The median texel S0 (before the gain): how bright the texture is.
    pub fn median_s0(&self) -> f64 {
        let mut v: Vec<f32> = self.s[0].iter().copied().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return 0.0;
        }
        let k = v.len() / 2;
        *v.select_nth_unstable_by(k, f32::total_cmp).1 as f64
    }

    /// Texture size in texels.
    pub fn texture_size(&self) -> (usize, usize) {
        (self.w, self.h)
    }

    fn sample(&self, x: f64, y: f64) -> Stokes {
        let (tx, ty) = (
            ((x - self.origin.0) / self.scale - 0.5).clamp(0.0, (self.w - 1) as f64),
            ((y - self.origin.1) / self.scale - 0.5).clamp(0.0, (self.h - 1) as f64),
        );
        let (x0, y0) = (tx.floor() as usize, ty.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(self.w - 1), (y0 + 1).min(self.h - 1));
        let (fx, fy) = (tx - x0 as f64, ty - y0 as f64);
        let at = |c: usize| {
            let v = |xx: usize, yy: usize| self.s[c][yy * self.w + xx] as f64;
            (v(x0, y0) * (1.0 - fx) + v(x1, y0) * fx) * (1.0 - fy) + (v(x0, y1) * (1.0 - fx) + v(x1, y1) * fx) * fy
        };
        Stokes {
            s0: self.gain * at(0),
            s1: self.gain * at(1),
            s2: self.gain * at(2),
        }
    }
}

impl Scene for ImageScene {
    fn stokes(&self, x: f64, y: f64, t: f64) -> Stokes {
        let (sx, sy) = self.camera.to_scene(x, y, t);
        self.camera.to_image_stokes(self.sample(sx, sy), t)
    }

    fn changing(&self, t0: f64, t1: f64) -> Option<Vec<Rect>> {
        if self.camera.is_still_during(t0, t1) {
            Some(Vec::new())
        } else {
            None
        }
    }

    fn max_speed(&self, t: f64) -> f64 {
        self.camera.speed_at(t, 0.5 * self.size.0.hypot(self.size.1))
    }
}
