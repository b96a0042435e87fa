//! What the viewer draws for one estimate: intensity grey, AoLP through HSV with low-DoLP pixels black,
//! DoLP through HOT (`polfuse_io::display`), as RGB bytes ready for a texture.

use polfuse_io::display::{aolp_rgb, dolp_rgb, intensity_rgb};
use polfuse_io::PolarizationImage;

/// Display settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// Intensity is multiplied by this before clipping to [0, 1].
    pub gain: f64,
    /// AoLP pixels whose DoLP is below this are black.
    pub mask: f64,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            gain: 1.0,
            mask: polfuse_io::display::AOLP_MASK,
        }
    }
}

/// The quantities shown for each method, in column order.
pub const QUANTITIES: [&str; 3] = ["intensity", "AoLP", "DoLP"];

/// Intensity, AoLP and DoLP of `img` as packed RGB bytes (width·height·3 each).
pub fn render(img: &PolarizationImage, s: &Settings) -> [Vec<u8>; 3] {
    let pack = |v: Vec<[u8; 3]>| v.into_iter().flatten().collect::<Vec<u8>>();
    [
        pack(intensity_rgb(img, s.gain)),
        pack(aolp_rgb(img, s.mask)),
        pack(dolp_rgb(img)),
    ]
}

/// The arbiter's E2P weight (0 to 1) through HOT: black where the frames and the filter decide, white where E2P does.
pub fn render_weights(w: &[f32]) -> Vec<u8> {
    let lut = polfuse_io::display::hot();
    w.iter()
        .flat_map(|&v| lut[polfuse_io::polarization::unit_to_u8(v as f64) as usize])
        .collect()
}

/// The arbiter's candidates in the order of [`polfuse::fuse::Readout::candidate_weights`].
pub const CANDIDATES: [&str; 4] = ["frames", "cf", "e2p", "firenet"];

/// Every candidate's weight in one colour per macro-pixel: red the frames, green the filter, blue E2P,
/// FireNet magenta (red and blue); `w` holds `n`-value planes in the order of [`CANDIDATES`]. The
/// weights sum to 1, so the colour is a convex mix of the four.
pub fn render_candidate_weights(w: &[f32], n: usize) -> Vec<u8> {
    const COLOUR: [[f32; 3]; 4] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 1.0]];
    let k = w.len().checked_div(n).unwrap_or(0).min(COLOUR.len());
    (0..n)
        .flat_map(|m| {
            let mut rgb = [0.0f32; 3];
            for (c, colour) in COLOUR.iter().enumerate().take(k) {
                let v = w[c * n + m];
                let v = if v.is_finite() { v.clamp(0.0, 1.0) } else { 0.0 };
                for (x, &col) in rgb.iter_mut().zip(colour) {
                    *x += v * col;
                }
            }
            rgb.map(|x| (x.min(1.0) * 255.0).round() as u8)
        })
        .collect()
}

/// The mean weight of each candidate over the macro grid, in the order of [`CANDIDATES`].
pub fn mean_weights(w: &[f32], n: usize) -> Vec<f32> {
    if n == 0 {
        return Vec::new();
    }
    w.chunks(n)
        .map(|p| p.iter().filter(|v| v.is_finite()).sum::<f32>() / n as f32)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn three_rgb_images_of_the_macro_grid() {
        let mut img = PolarizationImage::zeros(4, 2);
        img.intensity[0] = 0.5;
        img.dolp[1] = 1.0;
        let out = render(&img, &Settings { gain: 2.0, mask: 0.35 });
        for o in &out {
            assert_eq!(o.len(), 4 * 2 * 3);
        }
        assert_eq!(&out[0][..3], &[255, 255, 255], "gain 2 saturates 0.5");
        assert_eq!(&out[1][..3], &[0, 0, 0], "DoLP 0 masks the AoLP");
        assert_ne!(&out[1][3..6], &[0, 0, 0], "DoLP 1 shows it");
        assert_eq!(&out[2][3..6], &[255, 255, 255], "DoLP 1 is white in HOT");
        assert_eq!(render_weights(&[0.0, 1.0]), vec![0, 0, 0, 255, 255, 255]);
    }

    #[test]
    fn candidate_weights_mix_one_colour_each() {
        // Two macro-pixels: all frames, then half filter and half E2P; a NaN counts as 0.
        let w = [1.0, 0.0, 0.0, 0.5, 0.0, 0.5];
        assert_eq!(render_candidate_weights(&w, 2), vec![255, 0, 0, 0, 128, 128]);
        assert_eq!(mean_weights(&w, 2), vec![0.5, 0.25, 0.25]);
        // Four planes (FireNet last): FireNet alone is magenta, the filter alone green.
        let w = [f32::NAN, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0];
        assert_eq!(render_candidate_weights(&w, 2), vec![255, 0, 255, 0, 255, 0]);
        assert!(render_candidate_weights(&[], 0).is_empty());
    }
}
