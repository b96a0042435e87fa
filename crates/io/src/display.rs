//! Display encodings of polarization images, as the upstream E2P renderer shows them
//! (`conventions.md`, "Display"): intensity grey, AoLP through the OpenCV HSV colormap with low-DoLP
//! pixels masked black, DoLP through the OpenCV HOT colormap, every value first encoded as
//! `u8(trunc(clip(v, 0, 1)·255))`.
//!
//! OpenCV builds both colormaps as 64-entry tables linearly interpolated to 256 entries; they are
//! computed the same way here (HSV: hue k/63 at full saturation and value; HOT: red, green and blue
//! ramps over [0, 0.4], [0.4, 0.8] and [0.8, 1]), and the tests compare them with lookup tables dumped
//! from OpenCV.

use crate::polarization::{aolp_to_unit, unit_to_u8, PolarizationImage};
use std::sync::OnceLock;

/// A 256-entry RGB lookup table.
pub type Lut = [[u8; 3]; 256];

/// Default AoLP mask level: pixels whose DoLP byte is below 0.35·255 are shown black.
pub const AOLP_MASK: f64 = 0.35;

/// `table(x)` for x = k/63, k = 0..64, interpolated linearly to 256 entries, as `cv::applyColorMap`.
fn interpolated(table: impl Fn(f64) -> [f64; 3]) -> Lut {
    let knots: Vec<[f64; 3]> = (0..64).map(|k| table(k as f64 / 63.0)).collect();
    let mut lut = [[0u8; 3]; 256];
    for (i, entry) in lut.iter_mut().enumerate() {
        let p = i as f64 / 255.0 * 63.0;
        let k = (p.floor() as usize).min(62);
        let f = p - k as f64;
        for c in 0..3 {
            let v = knots[k][c] * (1.0 - f) + knots[k + 1][c] * f;
            entry[c] = (v * 255.0).round().clamp(0.0, 255.0) as u8;
        }
    }
    lut
}

/// The OpenCV HSV colormap (cyclic: red, yellow, green, cyan, blue, magenta, red).
pub fn hsv() -> &'static Lut {
    static LUT: OnceLock<Lut> = OnceLock::new();
    LUT.get_or_init(|| {
        interpolated(|h| {
            let s = h * 6.0;
            let k = (s.floor() as usize).min(5);
            let f = s - k as f64;
            match k {
                0 => [1.0, f, 0.0],
                1 => [1.0 - f, 1.0, 0.0],
                2 => [0.0, 1.0, f],
                3 => [0.0, 1.0 - f, 1.0],
                4 => [f, 0.0, 1.0],
                _ => [1.0, 0.0, 1.0 - f],
            }
        })
    })
}

/// The OpenCV HOT colormap (black, red, yellow, white).
pub fn hot() -> &'static Lut {
    static LUT: OnceLock<Lut> = OnceLock::new();
    let ramp = |x: f64, a: f64, b: f64| ((x - a) / (b - a)).clamp(0.0, 1.0);
    LUT.get_or_init(|| interpolated(|x| [ramp(x, 0.0, 0.4), ramp(x, 0.4, 0.8), ramp(x, 0.8, 1.0)]))
}

/// Intensity as grey RGB, times `gain` before clipping.
pub fn intensity_rgb(img: &PolarizationImage, gain: f64) -> Vec<[u8; 3]> {
    img.intensity
        .iter()
        .map(|&v| {
            let g = unit_to_u8(v as f64 * gain);
            [g, g, g]
        })
        .collect()
}

/// AoLP through HSV; pixels whose DoLP byte is below `mask`·255 are black.
pub fn aolp_rgb(img: &PolarizationImage, mask: f64) -> Vec<[u8; 3]> {
    let lut = hsv();
    img.aolp
        .iter()
        .zip(&img.dolp)
        .map(|(&a, &d)| {
            if (unit_to_u8(d as f64) as f64) < mask * 255.0 {
                [0, 0, 0]
            } else {
                lut[unit_to_u8(aolp_to_unit(a as f64)) as usize]
            }
        })
        .collect()
}

/// DoLP through HOT.
pub fn dolp_rgb(img: &PolarizationImage) -> Vec<[u8; 3]> {
    let lut = hot();
    img.dolp.iter().map(|&d| lut[unit_to_u8(d as f64) as usize]).collect()
}

/// A weight map (values in [0, 1], such as the arbiter's E2P weight) through HOT.
pub fn weight_rgb(weights: &[f32]) -> Vec<[u8; 3]> {
    let lut = hot();
    weights.iter().map(|&v| lut[unit_to_u8(v as f64) as usize]).collect()
}

/// Intensity, AoLP and DoLP of `img` side by side (as the viewer shows them), and `weight` (values in
/// [0, 1], one per macro-pixel, such as the arbiter's E2P weight) through HOT as a fourth panel when
/// given, encoded as an RGB PNG of 3·width (or 4·width) × height.
pub fn panels_png(img: &PolarizationImage, gain: f64, mask: f64, weight: Option<&[f32]>) -> crate::Result<Vec<u8>> {
    let (w, h) = (img.width, img.height);
    let mut panels = vec![intensity_rgb(img, gain), aolp_rgb(img, mask), dolp_rgb(img)];
    if let Some(wt) = weight {
        if wt.len() != w * h {
            return Err(crate::Error::InvalidData(format!(
                "a weight map of {} values for {w}x{h} macro-pixels",
                wt.len()
            )));
        }
        panels.push(weight_rgb(wt));
    }
    let n = panels.len();
    let mut rgb = Vec::with_capacity(n * w * h * 3);
    for y in 0..h {
        for p in &panels {
            rgb.extend(p[y * w..(y + 1) * w].iter().flatten());
        }
    }
    rgb_png(n * w, h, &rgb)
}

/// Row-major RGB samples (3 bytes a pixel) of `width` x `height` as an 8-bit RGB PNG.
pub fn rgb_png(width: usize, height: usize, rgb: &[u8]) -> crate::Result<Vec<u8>> {
    let bad = |e: png::EncodingError| crate::Error::InvalidData(format!("PNG of {width}x{height}: {e}"));
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, width as u32, height as u32);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut writer = enc.write_header().map_err(bad)?;
    writer.write_image_data(rgb).map_err(bad)?;
    writer.finish().map_err(bad)?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn opencv(name: &str) -> Option<Vec<[u8; 3]>> {
        let fx = crate::testing::shared_fixtures(env!("CARGO_MANIFEST_DIR"))?;
        let (shape, v) = crate::testing::read_npy(&fx.join(format!("parity/small/opencv_colormap_{name}_bgr_lut.npy")));
        assert_eq!(shape, [256, 3]);
        // BGR to RGB.
        Some(v.chunks(3).map(|c| [c[2] as u8, c[1] as u8, c[0] as u8]).collect())
    }

    #[test]
    fn colormaps_match_opencv() {
        for (name, lut) in [("hsv", hsv()), ("hot", hot())] {
            let Some(want) = opencv(name) else { return };
            for (i, (a, b)) in lut.iter().zip(&want).enumerate() {
                // OpenCV interpolates in f32, so a tie at .5 may round either way.
                let off = (0..3).map(|c| (a[c] as i32 - b[c] as i32).abs()).max().unwrap();
                assert!(off <= 1, "{name}[{i}]: {a:?} against OpenCV {b:?}");
            }
        }
    }

    #[test]
    fn shapes_of_the_colormaps() {
        let (h, t) = (hsv(), hot());
        assert_eq!(
            (h[0], h[255], h[85], h[170]),
            ([255, 0, 0], [255, 0, 0], [0, 255, 0], [0, 0, 255])
        );
        assert_eq!((t[0], t[255]), ([0, 0, 0], [255, 255, 255]));
        assert!(
            t.windows(2).all(|w| (0..3).all(|c| w[1][c] >= w[0][c])),
            "HOT only brightens"
        );
    }

    #[test]
    fn low_dolp_masks_the_aolp() {
        let mut img = PolarizationImage::zeros(3, 1);
        img.aolp = vec![0.0, 0.0, f32::NAN];
        img.dolp = vec![0.34, 0.36, 0.9];
        let rgb = aolp_rgb(&img, AOLP_MASK);
        assert_eq!(rgb[0], [0, 0, 0]);
        assert_eq!(rgb[1], hsv()[127], "AoLP 0 is the middle of the wheel");
        assert_eq!(rgb[2], hsv()[127], "NaN AoLP shows as 0");
        assert_eq!(dolp_rgb(&img)[2], hot()[229]);
        img.intensity = vec![0.5, 2.0, -1.0];
        assert_eq!(intensity_rgb(&img, 1.0), vec![[127; 3], [255; 3], [0; 3]]);
    }
}
