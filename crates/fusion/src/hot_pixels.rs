//! Hot pixels: pixels that fire on their own, far more often than anything around them, as a few of a
//! real DVS's do (jAER's hot-pixel filter, DV's noise filter learn them the same way). Found from a
//! calibration pass's per-pixel event counts; the background-activity filter then drops their events,
//! which carry no signal and would otherwise support their neighbours' noise.
//!
//! A pixel is hot when it fired at least `min_rate_hz` and at least `ratio` times (1 + its reference),
//! the reference being the largest count among its 8 neighbours. The largest, not the median, so that a
//! pixel on a thin line or edge is not taken for hot, even at the line's end or at the sensor's border
//! where one neighbour along it fires as much as it does. The price: two hot pixels side by side hide
//! each other (at the usual 10⁻⁴ of the pixels, one hot pixel in about 1,000 has a hot neighbour). Shot noise
//! of rate r leaves a pixel over the bar with a Poisson tail's odds: at r = 0.5 Hz over 1 s, P(N ≥ 10)
//! ≈ 2·10⁻¹⁰ per pixel.

use polfuse_io::SensorGeometry;
use serde::{Deserialize, Serialize};

/// How far above its neighbours a pixel must fire to be taken for hot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HotPixelOptions {
    /// The least event rate of a hot pixel, Hz.
    pub min_rate_hz: f64,
    /// How many times (1 + its neighbours' reference count) a hot pixel fires at least.
    pub ratio: f64,
}

impl Default for HotPixelOptions {
    fn default() -> Self {
        Self {
            min_rate_hz: 5.0,
            ratio: 10.0,
        }
    }
}

/// The hot pixels (row-major indices y·width + x, ascending) of a recording whose pixels fired
/// `counts` events (row-major, `geometry.pixels()` of them) over `seconds`. Nothing is hot with counts
/// of the wrong size or a span that is not positive.
pub fn detect(counts: &[u32], geometry: SensorGeometry, seconds: f64, opts: HotPixelOptions) -> Vec<u32> {
    let (w, h) = (geometry.width as usize, geometry.height as usize);
    if counts.len() != w * h || !(seconds > 0.0 && seconds.is_finite()) {
        return Vec::new();
    }
    let least = (opts.min_rate_hz * seconds).max(1.0);
    let mut hot = Vec::new();
    for y in 0..h {
        for x in 0..w {
            let c = counts[y * w + x] as f64;
            if c < least {
                continue;
            }
            let mut largest = 0u32;
            for dy in -1i64..=1 {
                for dx in -1i64..=1 {
                    let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                    if (dx, dy) == (0, 0) || nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                        continue;
                    }
                    largest = largest.max(counts[ny as usize * w + nx as usize]);
                }
            }
            if c >= opts.ratio * (1.0 + largest as f64) {
                hot.push((y * w + x) as u32);
            }
        }
    }
    hot
}

#[cfg(test)]
mod tests {
    use super::*;
    use polfuse_io::testing::XorShift;

    const G: SensorGeometry = SensorGeometry { width: 40, height: 30 };

    /// Poisson-ish counts: `rate` events per pixel on average (sums of coin flips).
    fn noise(rate: f64, seed: u64) -> Vec<u32> {
        let mut r = XorShift::new(seed);
        (0..G.pixels())
            .map(|_| (0..100).filter(|_| (r.below(1_000_000) as f64) < rate * 1e4).count() as u32)
            .collect()
    }

    #[test]
    fn finds_hot_pixels_in_noise_and_nothing_else() {
        let mut counts = noise(0.5, 1);
        let hot = [5 * 40 + 7, 5 * 40 + 9, 29 * 40 + 39, 0];
        for &i in &hot {
            counts[i] = 100;
        }
        let mut want = hot.map(|i| i as u32).to_vec();
        want.sort();
        assert_eq!(detect(&counts, G, 1.0, HotPixelOptions::default()), want);
        // Side by side, two hot pixels hide each other (the documented price).
        counts[5 * 40 + 8] = 100;
        assert_eq!(
            detect(&counts, G, 1.0, HotPixelOptions::default()),
            vec![0, 29 * 40 + 39]
        );
        // Below the least rate: not hot, however quiet the neighbours.
        assert!(detect(&counts, G, 30.0, HotPixelOptions::default()).is_empty());
    }

    #[test]
    fn busy_lines_and_regions_are_not_hot() {
        let mut counts = noise(2.0, 2);
        // A thin vertical line that fires 80 times (a texture edge moving along it), and a busy block.
        for y in 0..30 {
            counts[y * 40 + 20] = 80;
        }
        for y in 10..20 {
            for x in 2..10 {
                counts[y * 40 + x] = 60 + (x * y % 7) as u32;
            }
        }
        assert!(detect(&counts, G, 1.0, HotPixelOptions::default()).is_empty());
    }

    #[test]
    fn wrong_sizes_and_spans_find_nothing() {
        let counts = vec![1000; G.pixels()];
        assert!(detect(&counts[1..], G, 1.0, HotPixelOptions::default()).is_empty());
        for s in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(detect(&counts, G, s, HotPixelOptions::default()).is_empty());
        }
    }
}
