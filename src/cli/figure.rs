//! Figures a person can read without the code: each panel of intensity, AoLP, DoLP (and the arbiter's
//! E2P weight) under a caption naming its method and quantity, enlarged by nearest neighbour, with a
//! legend: the AoLP colour wheel (hue = angle, counter-clockwise from +x as displayed; radius = DoLP,
//! black inside the mask level, as the AoLP panel masks), the DoLP scale bar (HOT) and the intensity
//! bar (grey, with the gain). Text is drawn with the 8x8 bitmap font of `font8x8`.

use font8x8::UnicodeFonts;
use polfuse_io::display::{aolp_rgb, dolp_rgb, hot, hsv, intensity_rgb, weight_rgb};
use polfuse_io::polarization::{aolp_to_unit, unit_to_u8};
use polfuse_io::PolarizationImage;

/// The colour behind panels and text.
pub const BACKGROUND: [u8; 3] = [40, 40, 40];
/// The colour of text.
pub const INK: [u8; 3] = [235, 235, 235];

/// The 8x8 bitmap of `ch` (rows top down, bit 0 leftmost): ASCII, Latin-1 and Greek, else '?'.
pub fn glyph(ch: char) -> [u8; 8] {
    font8x8::BASIC_FONTS
        .get(ch)
        .or_else(|| font8x8::LATIN_FONTS.get(ch))
        .or_else(|| font8x8::GREEK_FONTS.get(ch))
        .or_else(|| font8x8::BASIC_FONTS.get('?'))
        .unwrap_or([0; 8])
}

/// The lit pixels of `text` in the bitmap font, each font pixel a `scale` x `scale` square, as
/// offsets (right, down) from the text's top-left corner.
pub fn text_pixels(text: &str, scale: usize) -> impl Iterator<Item = (usize, usize)> + '_ {
    text.chars().enumerate().flat_map(move |(i, ch)| {
        let g = glyph(ch);
        (0..64)
            .filter(move |&k| g[k / 8] >> (k % 8) & 1 == 1)
            .flat_map(move |k| {
                let (row, col) = (k / 8, k % 8);
                (0..scale * scale).map(move |d| ((i * 8 + col) * scale + d % scale, row * scale + d / scale))
            })
    })
}

/// An RGB image being drawn.
#[derive(Clone, Debug, PartialEq)]
pub struct Canvas {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Row-major RGB, 3 bytes per pixel.
    pub rgb: Vec<u8>,
}

impl Canvas {
    /// A canvas filled with the background colour.
    pub fn new(width: usize, height: usize) -> Self {
        Self {
            width,
            height,
            rgb: BACKGROUND.repeat(width * height),
        }
    }

    fn put(&mut self, x: usize, y: usize, c: [u8; 3]) {
        if x < self.width && y < self.height {
            let at = (y * self.width + x) * 3;
            self.rgb[at..at + 3].copy_from_slice(&c);
        }
    }

    /// `pixels` (w x h) at (x, y), each enlarged to a `zoom` x `zoom` square (clipped to the canvas).
    fn blit(&mut self, x: usize, y: usize, w: usize, pixels: &[[u8; 3]], zoom: usize) {
        if x >= self.width || w == 0 {
            return;
        }
        let n = (w * zoom).min(self.width - x);
        let mut row = Vec::with_capacity(3 * w * zoom);
        for (r, src) in pixels.chunks(w).enumerate() {
            row.clear();
            for c in src {
                for _ in 0..zoom {
                    row.extend_from_slice(c);
                }
            }
            for dy in 0..zoom {
                let py = y + r * zoom + dy;
                if py < self.height {
                    let at = (py * self.width + x) * 3;
                    self.rgb[at..at + 3 * n].copy_from_slice(&row[..3 * n]);
                }
            }
        }
    }

    /// `other` with its top-left corner at (x, y).
    fn paste(&mut self, x: usize, y: usize, other: &Canvas) {
        for row in 0..other.height.min(self.height.saturating_sub(y)) {
            let n = other.width.min(self.width.saturating_sub(x));
            let (to, from) = (((y + row) * self.width + x) * 3, row * other.width * 3);
            self.rgb[to..to + 3 * n].copy_from_slice(&other.rgb[from..from + 3 * n]);
        }
    }

    /// `text` with its top-left corner at (x, y), each font pixel a `scale` x `scale` square; glyphs
    /// the font lacks are drawn as '?'. Returns the width drawn.
    pub fn text(&mut self, x: usize, y: usize, text: &str, scale: usize) -> usize {
        for (dx, dy) in text_pixels(text, scale) {
            self.put(x + dx, y + dy, INK);
        }
        text.chars().count() * 8 * scale
    }

    /// Side by side, top-aligned.
    pub fn hstack(parts: &[Canvas]) -> Canvas {
        let width = parts.iter().map(|c| c.width).sum();
        let height = parts.iter().map(|c| c.height).max().unwrap_or(0);
        let mut out = Canvas::new(width, height);
        let mut x = 0;
        for p in parts {
            out.paste(x, 0, p);
            x += p.width;
        }
        out
    }

    /// One above the other, left-aligned.
    pub fn vstack(parts: &[Canvas]) -> Canvas {
        let width = parts.iter().map(|c| c.width).max().unwrap_or(0);
        let height = parts.iter().map(|c| c.height).sum();
        let mut out = Canvas::new(width, height);
        let mut y = 0;
        for p in parts {
            out.paste(0, y, p);
            y += p.height;
        }
        out
    }

    /// As an RGB PNG.
    pub fn png(&self) -> anyhow::Result<Vec<u8>> {
        Ok(polfuse_io::display::rgb_png(self.width, self.height, &self.rgb)?)
    }
}

/// How a figure is drawn.
#[derive(Clone, Copy, Debug)]
pub struct Style {
    /// Each macro-pixel becomes a `zoom` x `zoom` square.
    pub zoom: usize,
    /// Intensity gain before clipping.
    pub gain: f64,
    /// AoLP is black where DoLP is below this.
    pub mask: f64,
}

impl Style {
    /// The font scale: 8 px text on 1x panels, 16 px from 2x on.
    fn scale(&self) -> usize {
        self.zoom.clamp(1, 2)
    }

    fn caption_height(&self) -> usize {
        10 * self.scale()
    }
}

/// Where panel `k` of a row of `width`-macro-pixel panels starts (its top-left image pixel; the
/// caption is above it).
pub fn panel_origin(k: usize, width: usize, style: &Style) -> (usize, usize) {
    (k * (width * style.zoom + 2 * style.scale()), style.caption_height())
}

/// One method's row: a captioned panel per quantity (and the weight map when given).
pub fn panels(method: &str, img: &PolarizationImage, weight: Option<&[f32]>, style: &Style) -> Canvas {
    let (w, h, z, s) = (img.width, img.height, style.zoom, style.scale());
    let mut maps = vec![
        ("intensity", intensity_rgb(img, style.gain)),
        ("AoLP", aolp_rgb(img, style.mask)),
        ("DoLP", dolp_rgb(img)),
    ];
    if let Some(wt) = weight {
        maps.push(("E2P weight", weight_rgb(wt)));
    }
    let (pw, top) = panel_origin(1, w, style);
    let mut c = Canvas::new(maps.len() * pw, top + h * z);
    for (k, (quantity, rgb)) in maps.iter().enumerate() {
        let mut caption = format!("{method} {quantity}");
        // Cut what does not fit the panel's width.
        let fit = (w * z / (8 * s)).max(1);
        if caption.chars().count() > fit {
            caption = caption.chars().take(fit).collect();
        }
        let (x, y) = panel_origin(k, w, style);
        c.text(x, s, &caption, s);
        c.blit(x, y, w, rgb, z);
    }
    c
}

/// The legend column, `height` pixels tall at least.
pub fn legend(style: &Style, height: usize) -> Canvas {
    let s = style.scale();
    let line = 10 * s;
    let width = 19 * 8 * s + 4 * s;
    let d = 64 * s;
    let bar = (16 * 8 * s, 8 * s);
    let needed = 2 * line + d + line + 2 * (line + bar.1 + line + line / 2);
    let mut c = Canvas::new(width, height.max(needed));
    let x0 = 2 * s;
    let mut y = s;
    c.text(x0, y, "AoLP (hue)", s);
    y += line;
    // The wheel: direction = AoLP (counter-clockwise from +x, period 180 deg), radius = DoLP.
    let (cx, cy, r) = (x0 + d / 2, y + d / 2, d as f64 / 2.0);
    for py in 0..d {
        for px in 0..d {
            let (dx, dy) = (px as f64 + 0.5 - r, r - (py as f64 + 0.5));
            let rho = (dx * dx + dy * dy).sqrt() / r;
            if rho > 1.0 {
                continue;
            }
            let mut a = dy.atan2(dx);
            // Into (-pi/2, pi/2]: a line's angle.
            if a > std::f64::consts::FRAC_PI_2 {
                a -= std::f64::consts::PI;
            } else if a <= -std::f64::consts::FRAC_PI_2 {
                a += std::f64::consts::PI;
            }
            let colour = if (unit_to_u8(rho) as f64) < style.mask * 255.0 {
                [0, 0, 0]
            } else {
                hsv()[unit_to_u8(aolp_to_unit(a)) as usize]
            };
            c.put(cx - d / 2 + px, cy - d / 2 + py, colour);
        }
    }
    c.text(x0 + d + 2 * s, cy - 4 * s, "0°", s);
    c.text(x0 + d + 2 * s, y, "+90°", s);
    y += d + s;
    c.text(x0, y, &format!("black: DoLP<{:.2}", style.mask), s);
    y += line + line / 2;
    let bar_row = |c: &mut Canvas, y: &mut usize, title: &str, lut: &dyn Fn(usize) -> [u8; 3], ends: (&str, &str)| {
        c.text(x0, *y, title, s);
        *y += line;
        for px in 0..bar.0 {
            let colour = lut(px * 255 / (bar.0 - 1));
            for py in 0..bar.1 {
                c.put(x0 + px, *y + py, colour);
            }
        }
        *y += bar.1 + s;
        c.text(x0, *y, ends.0, s);
        let right = ends.1.chars().count() * 8 * s;
        c.text(x0 + bar.0 - right, *y, ends.1, s);
        *y += line + line / 2;
    };
    bar_row(&mut c, &mut y, "DoLP (HOT)", &|k| hot()[k], ("0", "1"));
    let g = style.gain;
    let top = if g == 1.0 {
        "1".to_string()
    } else {
        format!("{:.3}", 1.0 / g)
    };
    let title = if g == 1.0 {
        "intensity".to_string()
    } else {
        format!("intensity x{g}")
    };
    bar_row(&mut c, &mut y, &title, &|k| [k as u8; 3], ("0", &top));
    c
}

/// Figures of readouts one after another: a row per method, the legend beside them. The legend is
/// drawn once and reused while the rows keep their height (every readout of a folder).
pub struct Figures {
    style: Style,
    legend: Option<(usize, Canvas)>,
}

impl Figures {
    /// Figures drawn in `style`.
    pub fn new(style: Style) -> Self {
        Self { style, legend: None }
    }

    /// The figure of one readout from its method rows.
    pub fn compose(&mut self, rows: &[Canvas]) -> Canvas {
        let body = Canvas::vstack(rows);
        if self.legend.as_ref().is_none_or(|(h, _)| *h != body.height) {
            self.legend = Some((body.height, legend(&self.style, body.height)));
        }
        let legend = &self.legend.as_ref().expect("drawn above").1;
        Canvas::hstack(&[body, legend.clone()])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image() -> PolarizationImage {
        let mut img = PolarizationImage::zeros(20, 10);
        for k in 0..200 {
            img.intensity[k] = k as f32 / 200.0;
            img.aolp[k] = (k as f32 / 200.0 - 0.5) * 3.0;
            img.dolp[k] = (k % 20) as f32 / 20.0;
        }
        img
    }

    /// Each panel holds its map enlarged below its caption; the caption is drawn (text pixels where
    /// the background was) and the rest of the strip is background.
    #[test]
    fn panels_hold_their_maps_below_their_captions() {
        let style = Style {
            zoom: 2,
            gain: 1.0,
            mask: 0.35,
        };
        let img = image();
        let c = panels("cf", &img, None, &style);
        let top = style.caption_height();
        assert_eq!((c.width, c.height), (3 * (40 + 4), top + 20));
        let dolp = dolp_rgb(&img);
        let px = |x: usize, y: usize| {
            let at = (y * c.width + x) * 3;
            [c.rgb[at], c.rgb[at + 1], c.rgb[at + 2]]
        };
        for (k, &want) in dolp.iter().enumerate() {
            let (x, y) = (2 * 44 + 2 * (k % 20), top + 2 * (k / 20));
            assert_eq!([px(x, y), px(x + 1, y + 1)], [want, want], "DoLP macro-pixel {k}");
        }
        let ink = (0..top)
            .flat_map(|y| (0..40).map(move |x| (x, y)))
            .filter(|&(x, y)| px(x, y) == INK);
        assert!(ink.count() > 20, "the caption is drawn");
    }

    /// The wheel's colour at a direction is the AoLP panel's colour for that angle, and the centre is
    /// black (DoLP 0 is below the mask).
    #[test]
    fn the_wheel_maps_direction_to_the_aolp_colour() {
        let style = Style {
            zoom: 1,
            gain: 1.0,
            mask: 0.35,
        };
        let c = legend(&style, 0);
        let (x0, y0, d) = (2, 1 + 10, 64);
        let px = |x: usize, y: usize| {
            let at = (y * c.width + x) * 3;
            [c.rgb[at], c.rgb[at + 1], c.rgb[at + 2]]
        };
        let (cx, cy) = (x0 + d / 2, y0 + d / 2);
        assert_eq!(px(cx, cy), [0, 0, 0]);
        // Straight up near the rim is +90 deg, straight right 0 deg (to the pixel's offset from the
        // exact direction: within 2 of the 256 table entries).
        let near = |got: [u8; 3], angle: f64| {
            let want = unit_to_u8(aolp_to_unit(angle)) as i32;
            let k = (0..256).filter(|&k| hsv()[k] == got).map(|k| k as i32);
            let cyclic = |k: i32| ((k - want).rem_euclid(256)).min((want - k).rem_euclid(256));
            k.map(cyclic).min().is_some_and(|e| e <= 2)
        };
        assert!(near(px(cx, y0 + 2), std::f64::consts::FRAC_PI_2), "up");
        assert!(near(px(x0 + d - 3, cy), 0.0), "right");
        assert!(near(px(x0 + 2, cy), 0.0), "left: the same line");
    }
}
