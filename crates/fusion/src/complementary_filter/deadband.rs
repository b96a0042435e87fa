//! The polarization deadband of the readout.
//!
//! Between frames the filter is linear, so each pixel's estimate splits exactly into a frame part (the
//! estimate had no event come since the first frame, kept as the anchor) and an events part (the rest).
//! Over one macro-pixel the events part has a common mode, the change of intensity, and a differential
//! mode, the change of polarization. Each channel counts its own threshold crossings, so the
//! differential mode carries up to about one threshold of quantisation noise, plus the mismatch of the
//! thresholds, even where the polarization did not change; in fast motion this noise, not the motion,
//! dominates the filter's DoLP error. The deadband shrinks the differential mode's length toward zero
//! by `polarization_deadband` times the macro-pixel's mean threshold (a group soft threshold): a
//! change of polarization smaller than that is read as noise and the frames' polarization holds, and a
//! larger one passes less that amount. The common mode passes whole. Where a pixel's frame value is
//! near the ends of its range the adaptive gain trusts the frame less, and the deadband narrows in the
//! same ratio, since the frame's polarization there is clipped and the events carry it.

use super::{decay, exp_fast, Clock, ComplementaryFilter, Level};
use crate::error::Result;
use polfuse_io::MosaicLayout;

impl ComplementaryFilter {
    /// [`ComplementaryFilter::readout_linear_scaled`] with the polarization deadband of the settings
    /// applied per macro-pixel (see the module). Without a deadband, without a frame (the events-only
    /// variant has no frame polarization to hold) or without a polarized mosaic it is the plain readout.
    pub fn readout_linear_deadband(&self, t: i64, scale: f64, out: &mut Vec<f32>) -> Result<()> {
        let k = self.config.polarization_deadband;
        if k == 0.0 || !self.has_frame || !matches!(self.config.mosaic, MosaicLayout::Polarized(_)) {
            return self.readout_linear_scaled(t, scale, out);
        }
        self.check_time(t, "readout")?;
        let (w, h) = (self.geometry.width as usize, self.geometry.height as usize);
        if w % 2 == 1 || h % 2 == 1 {
            // The last row or column belongs to no macro-pixel: it keeps the plain readout.
            self.readout(t, Some(scale), out)?;
        } else {
            out.resize(w * h, 0.0);
        }
        let rows = Deadband {
            clock: &self.clock,
            level: &self.level,
            anchor: &self.anchor,
            width: w,
            t,
            since_frame: t.saturating_sub(self.t_frame).max(0) as f64,
            // The α a well-exposed pixel holds, as stored (so that its ratio to it is exactly 1).
            // Under the Kalman gain no pixel decays, and the deadband keeps its full width.
            alpha: if self.kalman.is_some() {
                0.0
            } else {
                (self.config.alpha_rad_s * 1e-6) as f32 as f64
            },
            k,
            offset: self.config.thresholds.domain.offset,
            exposure: self.exposure_term,
            scale,
            shift: self.shift,
        };
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx512f") {
                // SAFETY: the CPU has AVX-512F, checked just above.
                unsafe { rows.run_avx512(h / 2, out) };
                return Ok(());
            }
            if std::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU has AVX2, checked just above.
                unsafe { rows.run_avx2(h / 2, out) };
                return Ok(());
            }
        }
        rows.run(h / 2, out);
        Ok(())
    }
}

/// The deadband readout, one pair of rows (one row of macro-pixels) at a time: the per-pixel parts in
/// one pass that runs in vector registers, the shrinkage per macro-pixel, then the exponential.
struct Deadband<'a> {
    clock: &'a [Clock],
    level: &'a [Level],
    anchor: &'a [f32],
    width: usize,
    t: i64,
    since_frame: f64,
    alpha: f64,
    k: f64,
    offset: f64,
    exposure: f64,
    scale: f64,
    shift: f64,
}

impl Deadband<'_> {
    #[inline(always)]
    fn run(&self, macro_rows: usize, out: &mut [f32]) {
        let (w, n) = (self.width, 2 * self.width);
        // Per pixel of the row pair: the frame part, then the estimate to read out; the events part.
        let (mut frame_part, mut events_part) = (vec![0f64; n], vec![0f64; n]);
        for v in 0..macro_rows {
            let base = 2 * v * w;
            let (clock, level) = (&self.clock[base..base + n], &self.level[base..base + n]);
            let anchor = &self.anchor[base..base + n];
            for ((((c, p), &a), f), e) in clock
                .iter()
                .zip(level)
                .zip(anchor)
                .zip(&mut frame_part)
                .zip(&mut events_part)
            {
                let beta = decay(c.alpha as f64 * self.since_frame);
                *f = beta * a as f64 + (1.0 - beta) * c.lf as f64;
                *e = c.estimate(p, self.t, self.shift) - *f;
            }
            for u in 0..w / 2 {
                let px = [2 * u, 2 * u + 1, w + 2 * u, w + 2 * u + 1];
                let (mut thresholds, mut trust) = (0f64, 1f64);
                for &q in &px {
                    thresholds += (level[q].step[1] - level[q].step[0]) as f64;
                    if self.alpha > 0.0 {
                        trust = trust.min(clock[q].alpha as f64 / self.alpha);
                    }
                }
                let tau = self.k * trust.clamp(0.0, 1.0) * thresholds / 8.0;
                let e = px.map(|q| events_part[q]);
                let common = (e[0] + e[1] + e[2] + e[3]) / 4.0;
                let diff = e.map(|x| x - common);
                let norm = diff.iter().map(|d| d * d).sum::<f64>().sqrt();
                // 1 − τ/‖d‖ rather than (‖d‖ − τ)/‖d‖, which would be NaN for an infinite length.
                let keep = if norm > tau { 1.0 - tau / norm } else { 0.0 };
                for (&q, d) in px.iter().zip(diff) {
                    frame_part[q] += common + keep * d;
                }
            }
            if w % 2 == 1 {
                // The last column belongs to no macro-pixel: its estimate is the whole of L̂.
                for q in [w - 1, n - 1] {
                    frame_part[q] += events_part[q];
                }
            }
            for (o, &l) in out[base..base + n].iter_mut().zip(&frame_part) {
                *o = ((exp_fast(l + self.exposure) - self.offset).max(0.0) * self.scale) as f32;
            }
        }
    }

    /// The safe code compiled for AVX-512F and AVX-512DQ, so that the compiler vectorises it.
    ///
    /// # Safety
    /// The CPU must have AVX-512F and AVX-512DQ; the body is safe code.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn run_avx512(&self, macro_rows: usize, out: &mut [f32]) {
        self.run(macro_rows, out)
    }

    /// The safe code compiled for AVX2, so that the compiler vectorises it.
    ///
    /// # Safety
    /// The CPU must have AVX2; the body is safe code.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn run_avx2(&self, macro_rows: usize, out: &mut [f32]) {
        self.run(macro_rows, out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::complementary_filter::CfConfig;
    use crate::thresholds::Thresholds;
    use polfuse_io::{Event, EventBatch, Frame, SensorGeometry};

    fn filter(g: SensorGeometry, alpha: f64, adaptive: bool, k: f64, on: f64, off: f64) -> ComplementaryFilter {
        let cfg = CfConfig {
            alpha_rad_s: alpha,
            adaptive: if adaptive { CfConfig::default().adaptive } else { None },
            thresholds: Thresholds::uniform(on, off),
            mosaic: MosaicLayout::E2P,
            polarization_deadband: k,
            ..Default::default()
        };
        ComplementaryFilter::new(g, cfg).unwrap()
    }

    fn events(t: i64, xy: &[(u16, u16)]) -> EventBatch {
        xy.iter()
            .map(|&(x, y)| Event {
                t,
                x,
                y,
                polarity: true,
            })
            .collect()
    }

    /// Plain and deadband readouts at `t`.
    fn both(cf: &ComplementaryFilter, t: i64) -> (Vec<f32>, Vec<f32>) {
        let (mut plain, mut held) = (Vec::new(), Vec::new());
        cf.readout_linear_scaled(t, 1.0, &mut plain).unwrap();
        cf.readout_linear_deadband(t, 1.0, &mut held).unwrap();
        (plain, held)
    }

    /// With no event, the anchor carried through frames of different content (and so different α per
    /// pixel under the adaptive gain) is the whole estimate: the deadband has nothing to act on. An
    /// anchor propagated with the new frame's α, or over the wrong interval, would differ from L̂.
    #[test]
    fn without_events_the_deadband_changes_nothing() {
        let g = SensorGeometry { width: 6, height: 4 };
        let mut cf = filter(g, 30.0, true, 1.0, 0.2, 0.2);
        for (k, t) in [20_000i64, 60_000, 100_000, 140_000].into_iter().enumerate() {
            let pixels = (0..g.pixels()).map(|i| ((i * 37 + k * 101) % 256) as u16).collect();
            let f = Frame::new(6, 4, 8, t - 5000, t + 5000, pixels).unwrap();
            cf.frame(&f).unwrap();
            for dt in [0, 1, 7_000, 39_999] {
                let (plain, held) = both(&cf, t + dt);
                for (i, (a, b)) in plain.iter().zip(&held).enumerate() {
                    assert!(
                        (a - b).abs() <= 1e-5 * a.abs().max(1.0),
                        "frame {k}, +{dt} µs, pixel {i}: {a} vs {b}"
                    );
                }
            }
        }
    }

    /// One macro-pixel, α = 0 (no decay: the parts are exact sums). An intensity change passes whole;
    /// a change of polarization under the deadband is held at the frame's, one above it passes less the
    /// deadband, which is `k` times the mean of the ON and OFF thresholds.
    #[test]
    fn the_deadband_holds_small_polarization_changes_and_shrinks_large_ones() {
        let g = SensorGeometry { width: 2, height: 2 };
        let all = [(0, 0), (1, 0), (0, 1), (1, 1)];
        let f = Frame::new(2, 2, 8, 0, 10, vec![100; 4]).unwrap();
        let lf = ((100.0f64 + 10.0).ln()) as f32 as f64;
        let dn = |l: f64| (l.exp() - 10.0) as f32;
        for k in [1.5, 0.5] {
            let mut cf = filter(g, 0.0, false, k, 0.3, 0.1);
            // Before any frame there is no frame polarization to hold.
            cf.events(&events(1, &[(0, 0)])).unwrap();
            let (plain, held) = both(&cf, 2);
            assert_eq!(plain, held);
            cf.frame(&f).unwrap();
            cf.events(&events(10, &all)).unwrap();
            let (plain, held) = both(&cf, 20);
            assert!(
                held.iter().all(|&v| v == held[0] && (v - dn(lf + 0.3)).abs() < 1e-4),
                "{held:?}"
            );
            for (a, b) in plain.iter().zip(&held) {
                assert!((a - b).abs() < 1e-4, "{plain:?} vs {held:?}");
            }
            // One more ON at (0, 0): events part (0.6, 0.3, 0.3, 0.3), common 0.375, differential
            // 0.075·(3, −1, −1, −1) of length 0.075·√12 ≈ 0.26, against a deadband of k·0.2 (0.3: held;
            // 0.1: passed less 0.1).
            cf.events(&events(30, &[(0, 0)])).unwrap();
            let (_, held) = both(&cf, 40);
            let norm = 0.075 * 12f64.sqrt();
            let keep = ((norm - k * 0.2) / norm).max(0.0);
            let want = [3.0, -1.0, -1.0, -1.0].map(|d| dn(lf + 0.375 + keep * 0.075 * d));
            for (a, b) in held.iter().zip(&want) {
                assert!((a - b).abs() < 1e-4 * b, "k {k}: {held:?} vs {want:?}");
            }
            if k == 1.5 {
                assert!(held.iter().all(|&v| v == held[0]), "held: {held:?}");
            } else {
                assert!(held[0] > held[1] && held[1] == held[2], "{held:?}");
            }
        }
    }

    /// A sensor of odd width and height: the last column and row belong to no macro-pixel and read as
    /// without the deadband, events included.
    #[test]
    fn pixels_outside_the_macro_pixels_read_as_without_the_deadband() {
        let g = SensorGeometry { width: 5, height: 3 };
        let mut cf = filter(g, 6.0, false, 1.0, 0.2, 0.2);
        cf.frame(&Frame::new(5, 3, 8, 0, 10, vec![120; 15]).unwrap()).unwrap();
        cf.events(&events(10, &[(4, 0), (4, 1), (4, 1), (0, 2), (2, 2), (4, 2), (0, 0)]))
            .unwrap();
        let (plain, held) = both(&cf, 20);
        for q in [4, 9, 10, 11, 12, 13, 14] {
            assert!((plain[q] - held[q]).abs() < 1e-4, "pixel {q}: {plain:?} vs {held:?}");
        }
        // Inside, the one event at (0, 0) is a change of polarization under the deadband: held.
        assert!(
            (held[0] - held[1]).abs() < 1e-4 && plain[0] > plain[1] + 1.0,
            "{plain:?} vs {held:?}"
        );
    }

    /// Where the frame is clipped the adaptive gain trusts it less, and the deadband narrows in the same
    /// ratio (λ = 0.1 at the ends of the range), so the events carry the polarization.
    #[test]
    fn the_deadband_narrows_where_the_frame_is_clipped() {
        let g = SensorGeometry { width: 2, height: 2 };
        let mut cf = filter(g, 6.0, true, 1.0, 0.2, 0.2);
        cf.frame(&Frame::new(2, 2, 8, 0, 10, vec![255; 4]).unwrap()).unwrap();
        cf.events(&events(10, &[(0, 0), (0, 0)])).unwrap();
        let (plain, held) = both(&cf, 10);
        // Events part (0.4, 0, 0, 0): differential 0.1·(3, −1, −1, −1), length 0.1·√12, deadband 0.02.
        let norm = 0.1 * 12f64.sqrt();
        let keep = (norm - 0.02) / norm;
        let lf = (255.0f64 + 10.0).ln();
        let want = [3.0, -1.0, -1.0, -1.0].map(|d| ((lf + 0.1 + keep * 0.1 * d).exp() - 10.0) as f32);
        for (a, b) in held.iter().zip(&want) {
            assert!((a - b).abs() < 1e-3 * b, "{held:?} vs {want:?} (plain {plain:?})");
        }
    }
}
