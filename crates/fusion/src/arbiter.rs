//! The arbiter: a per-macro-pixel blend of an event-driven estimate (E2P) with a frame-anchored one
//! (the complementary filter, or the latest frame).
//!
//! A recurrent network driven by events alone slowly forgets regions that stop producing events: its
//! state drifts toward what it has learnt to expect. Frames do not forget, but they are stale where the
//! scene moved since their exposure, and blind where they are saturated or dark. So the arbiter gives the
//! event side the weight
//!
//! w = 1 − e^(−a / (a₀·max(q, 0.05))),
//!
//! where a is the macro-pixel's recent event activity (events in its 2×2 pixels, each decaying with the
//! time constant `memory_us`: O(1) per event, nothing per idle pixel), a₀ is `events_scale`, and q ∈ \[0, 1\]
//! is the frame quality: 1 for well-exposed pixels, falling linearly to 0 within `exposure_margin` of
//! saturation (of the brightest of the four channels) or of black (of their mean: a single dark channel
//! is what a strongly polarized region looks like, not a bad exposure). Static regions (a = 0) always
//! fall back to the frame side, where the network would forget; moving ones follow the events, and
//! where the frame is saturated or dark a twentieth of the activity suffices.
//!
//! The intensity is the frame side's: events carry changes, not the absolute level, which only the
//! frames anchor. The polarization is blended as normalized Stokes vectors, (s1, s2) = w·(S1, S2)/S0 of
//! the event side + (1 − w)·(S1, S2)/S0 of the frame side: a convex combination of vectors of length at
//! most 1, so DoLP stays in [0, 1]; AoLP and DoLP are never averaged directly.

use crate::error::{Error, Result};
use polfuse_io::format::snapshot::{SnapshotReader, SnapshotWriter};
use polfuse_io::{EventBatch, Frame, PolarizationImage, SensorGeometry, Stokes};

/// Settings of the [`Arbiter`].
#[derive(Debug, Clone, PartialEq)]
pub struct ArbiterConfig {
    /// Time constant of the activity trace, µs.
    pub memory_us: i64,
    /// Activity (decayed events per macro-pixel) at which the event side reaches weight 1 − 1/e on a
    /// well-exposed frame.
    pub events_scale: f64,
    /// Fraction of the DN range next to black and to saturation over which frame quality falls to 0.
    pub exposure_margin: f64,
}

impl Default for ArbiterConfig {
    fn default() -> Self {
        Self {
            memory_us: 200_000,
            events_scale: 4.0,
            exposure_margin: 0.05,
        }
    }
}

impl ArbiterConfig {
    fn validate(&self) -> Result<()> {
        if self.memory_us <= 0 {
            return Err(Error::Setting(format!(
                "arbiter memory {} µs must be positive",
                self.memory_us
            )));
        }
        if !(self.events_scale.is_finite() && self.events_scale > 0.0) {
            return Err(Error::Setting(format!(
                "arbiter events scale {} must be positive",
                self.events_scale
            )));
        }
        if !(0.0..0.5).contains(&self.exposure_margin) {
            return Err(Error::Setting(format!(
                "arbiter exposure margin {} must be in [0, 0.5)",
                self.exposure_margin
            )));
        }
        Ok(())
    }
}

/// Activity traces per macro-pixel and the quality of the latest frame.
#[derive(Debug, Clone)]
pub struct Arbiter {
    config: ArbiterConfig,
    geometry: SensorGeometry,
    /// Decayed event count at `t_last` of each macro-pixel.
    activity: Vec<f32>,
    t_last: Vec<i64>,
    /// Frame quality per macro-pixel; 0 until a frame arrives (everything follows the events).
    quality: Vec<f32>,
    has_frame: bool,
    t_latest: i64,
}

/// Frame quality below which activity counts no more (a badly exposed cell needs 1/20 of the events).
const MIN_QUALITY: f32 = 0.05;

impl Arbiter {
    pub fn new(geometry: SensorGeometry, config: ArbiterConfig) -> Result<Self> {
        config.validate()?;
        let (mw, mh) = geometry.macro_size();
        Ok(Self {
            config,
            geometry,
            activity: vec![0.0; mw * mh],
            t_last: vec![i64::MIN; mw * mh],
            quality: vec![0.0; mw * mh],
            has_frame: false,
            t_latest: i64::MIN,
        })
    }

    pub fn config(&self) -> &ArbiterConfig {
        &self.config
    }

    /// e^(−Δt / memory), with the filter's branch-free exponential (an event's Δt is unpredictable).
    fn decay(&self, dt: i64) -> f32 {
        crate::complementary_filter::decay(dt.max(0) as f64 / self.config.memory_us as f64) as f32
    }

    fn check_time(&self, t: i64, what: &'static str) -> Result<()> {
        crate::error::ensure_forward(what, t, self.t_latest)
    }

    /// Adds a batch of events (time-ordered, after everything seen so far) to the activity traces.
    pub fn events(&mut self, batch: &EventBatch) -> Result<()> {
        let Some(first) = batch.first_t() else { return Ok(()) };
        self.check_time(first, "event")?;
        let (mw, mh) = self.geometry.macro_size();
        let (w, h) = (self.geometry.width, self.geometry.height);
        let mut prev = first;
        for i in 0..batch.len() {
            let (t, x, y) = (batch.t[i], batch.x[i], batch.y[i]);
            crate::error::ensure_forward("event", t, prev)?;
            prev = t;
            if x >= w || y >= h {
                return Err(Error::Size(format!("event at ({x}, {y}) outside the {w}x{h} sensor")));
            }
            let (u, v) = (x as usize / 2, y as usize / 2);
            if u >= mw || v >= mh {
                continue; // the odd last row or column belongs to no macro-pixel
            }
            let k = v * mw + u;
            let d = if self.t_last[k] == i64::MIN {
                0.0
            } else {
                self.decay(t - self.t_last[k])
            };
            self.activity[k] = self.activity[k] * d + 1.0;
            self.t_last[k] = t;
        }
        self.t_latest = prev;
        Ok(())
    }

    /// Takes the quality of a new frame; its timestamp must not precede the events seen so far.
    pub fn frame(&mut self, frame: &Frame) -> Result<()> {
        self.check_time(frame.timestamp_us, "frame")?;
        if (frame.width, frame.height) != (self.geometry.width, self.geometry.height) {
            return Err(Error::Size(format!(
                "frame of {}x{} for a {}x{} sensor",
                frame.width, frame.height, self.geometry.width, self.geometry.height
            )));
        }
        let (mw, mh) = self.geometry.macro_size();
        let (w, max) = (frame.width as usize, frame.max_value() as f64);
        let margin = self.config.exposure_margin * max;
        let q = |dn: f64| {
            let room = dn.min(max - dn);
            if margin > 0.0 {
                (room / margin).clamp(0.0, 1.0)
            } else if room > 0.0 {
                1.0
            } else {
                0.0
            }
        };
        for v in 0..mh {
            for u in 0..mw {
                let (mut hi, mut sum) = (0.0f64, 0.0f64);
                for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                    let dn = frame.pixels[(2 * v + dy) * w + 2 * u + dx] as f64;
                    (hi, sum) = (hi.max(dn), sum + dn);
                }
                // One clipped channel corrupts the Stokes vector; one dark channel is what a strongly
                // polarized region looks like, so only a dark mean (S0) counts against the frame.
                self.quality[v * mw + u] = q(hi).min(q(sum / 4.0)) as f32;
            }
        }
        self.t_latest = frame.timestamp_us;
        self.has_frame = true;
        Ok(())
    }

    /// Writes the activity traces and frame quality for a checkpoint.
    pub fn save(&self, w: &mut SnapshotWriter) {
        w.f32s(&self.activity);
        w.i64s(&self.t_last);
        w.f32s(&self.quality);
        w.bool(self.has_frame);
        w.i64(self.t_latest);
    }

    /// Restores what [`Arbiter::save`] wrote into an arbiter of the same geometry.
    pub fn restore(&mut self, r: &mut SnapshotReader) -> Result<()> {
        let (a, t, q) = (r.f32s()?, r.i64s()?, r.f32s()?);
        for len in [a.len(), t.len(), q.len()] {
            r.expect_len("arbiter cells", len, self.activity.len())?;
        }
        (self.activity, self.t_last, self.quality) = (a, t, q);
        self.has_frame = r.bool()?;
        self.t_latest = r.i64()?;
        Ok(())
    }

    /// The event side's weight per macro-pixel at `t` (row-major, macro grid), each in [0, 1].
    pub fn weights(&self, t: i64, out: &mut Vec<f32>) -> Result<()> {
        self.check_time(t, "readout")?;
        let a0 = self.config.events_scale as f32;
        out.clear();
        out.extend((0..self.activity.len()).map(|k| {
            let a = if self.t_last[k] == i64::MIN {
                0.0
            } else {
                self.activity[k] * self.decay(t - self.t_last[k])
            };
            if !self.has_frame {
                return 1.0;
            }
            1.0 - (-a / (a0 * self.quality[k].max(MIN_QUALITY))).exp()
        }));
        Ok(())
    }

    /// Blends the two estimates at `t` into `out`; `weights` is scratch.
    pub fn blend(
        &self,
        t: i64,
        event_side: &PolarizationImage,
        frame_side: &PolarizationImage,
        weights: &mut Vec<f32>,
        out: &mut PolarizationImage,
    ) -> Result<()> {
        let (mw, mh) = self.geometry.macro_size();
        for (name, img) in [("event", event_side), ("frame", frame_side)] {
            if (img.width, img.height) != (mw, mh) {
                return Err(Error::Size(format!(
                    "{name}-side estimate of {}x{} for a {mw}x{mh} macro-pixel grid",
                    img.width, img.height
                )));
            }
        }
        self.weights(t, weights)?;
        if (out.width, out.height) != (mw, mh) {
            *out = PolarizationImage::zeros(mw, mh);
        }
        for (k, &w) in weights.iter().enumerate() {
            let (e, f) = (event_side.stokes(k), frame_side.stokes(k));
            let w = w as f64;
            // Intensity from the frame side; the polarization ratios blended.
            let norm = |s: &Stokes| {
                if s.s0 > 0.0 {
                    (s.s1 / s.s0, s.s2 / s.s0)
                } else {
                    (0.0, 0.0)
                }
            };
            let ((e1, e2), (f1, f2)) = (norm(&e), norm(&f));
            let s = Stokes {
                s0: f.s0,
                s1: f.s0 * (w * e1 + (1.0 - w) * f1),
                s2: f.s0 * (w * e2 + (1.0 - w) * f2),
            };
            out.set(k % mw, k / mw, &s);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use polfuse_io::Event;
    use proptest::prelude::*;

    const G: SensorGeometry = SensorGeometry { width: 8, height: 6 };

    fn frame(dn: u16, t: i64) -> Frame {
        Frame::new(8, 6, 8, t - 500, t + 500, vec![dn; 48]).unwrap()
    }

    fn uniform(i: f32, a: f32, d: f32) -> PolarizationImage {
        let mut p = PolarizationImage::zeros(4, 3);
        p.intensity.fill(i);
        p.aolp.fill(a);
        p.dolp.fill(d);
        p
    }

    fn burst(x: u16, y: u16, n: usize, t0: i64) -> EventBatch {
        let mut b = EventBatch::new();
        for i in 0..n {
            b.push(Event {
                t: t0 + i as i64,
                x,
                y,
                polarity: true,
            });
        }
        b
    }

    #[test]
    fn static_well_exposed_regions_take_the_frame_side_moving_ones_the_events() {
        let mut a = Arbiter::new(G, ArbiterConfig::default()).unwrap();
        a.frame(&frame(128, 0)).unwrap();
        a.events(&burst(2, 2, 40, 1000)).unwrap(); // macro-pixel (1, 1)
        let mut w = Vec::new();
        a.weights(2000, &mut w).unwrap();
        assert!(w[4 + 1] > 0.99, "{w:?}");
        assert_eq!(w[0], 0.0);
        let (e, f) = (uniform(0.8, 0.5, 0.6), uniform(0.2, -0.3, 0.1));
        let mut out = PolarizationImage::zeros(0, 0);
        a.blend(2000, &e, &f, &mut w, &mut out).unwrap();
        assert!((out.intensity[0] - 0.2).abs() < 1e-6 && (out.dolp[0] - 0.1).abs() < 1e-6);
        // The intensity stays the frame side's; the polarization follows the events.
        assert!((out.intensity[5] - 0.2).abs() < 1e-6);
        assert!((out.aolp[5] - 0.5).abs() < 0.01 && (out.dolp[5] - 0.6).abs() < 0.01);
        // Ten memory constants later the region is static again.
        a.weights(2000 + 10 * a.config().memory_us, &mut w).unwrap();
        assert!(w[5] < 1e-3, "{}", w[5]);
    }

    #[test]
    fn saturated_and_dark_frames_defer_to_the_events() {
        let mut a = Arbiter::new(G, ArbiterConfig::default()).unwrap();
        let mut w = Vec::new();
        a.weights(0, &mut w).unwrap();
        assert!(w.iter().all(|&v| v == 1.0), "before any frame the events decide");
        // One event in macro-pixels 0 and 1.
        a.events(&burst(0, 0, 1, 1)).unwrap();
        a.events(&burst(2, 0, 1, 2)).unwrap();
        let well = 1.0 - (-0.25f32).exp(); // one event on a good frame
        for dn in [0, 255] {
            a.frame(&frame(dn, 10)).unwrap();
            a.weights(10, &mut w).unwrap();
            assert!(
                w[0] > 0.99 && w[1] > 0.99,
                "DN {dn}: one event suffices on a bad frame: {w:?}"
            );
            assert_eq!(
                w[2], 0.0,
                "DN {dn}: a static cell keeps the frame side even on a bad frame"
            );
        }
        let mut f = frame(128, 20);
        f.pixels[1] = 250; // within 5 % of saturation: macro-pixel 0 is half trusted
        a.frame(&f).unwrap();
        a.weights(20, &mut w).unwrap();
        assert!(w[0] > 1.5 * well && w[0] < 0.9 && (w[1] - well).abs() < 1e-3, "{w:?}");
        // A crossed polarizer darkens one channel of a well-exposed macro-pixel: still a good frame.
        let mut f = frame(128, 30);
        f.pixels[2] = 0;
        a.frame(&f).unwrap();
        a.weights(30, &mut w).unwrap();
        assert!((w[1] - well).abs() < 1e-3, "{w:?}");
    }

    #[test]
    fn bad_input_is_a_clear_error() {
        let mut a = Arbiter::new(G, ArbiterConfig::default()).unwrap();
        a.events(&burst(1, 1, 3, 100)).unwrap();
        let e = a.events(&burst(1, 1, 1, 50)).unwrap_err().to_string();
        assert!(e.contains("backwards") && e.contains("50"), "{e}");
        assert!(a.frame(&frame(10, 99)).is_err());
        assert!(a
            .events(&burst(8, 0, 1, 200))
            .unwrap_err()
            .to_string()
            .contains("outside"));
        let mut w = Vec::new();
        assert!(a.weights(10, &mut w).is_err());
        let wrong = PolarizationImage::zeros(3, 3);
        let mut out = PolarizationImage::zeros(4, 3);
        assert!(a.blend(300, &wrong, &uniform(0.1, 0.0, 0.0), &mut w, &mut out).is_err());
        for bad in [
            ArbiterConfig {
                memory_us: 0,
                ..Default::default()
            },
            ArbiterConfig {
                events_scale: f64::NAN,
                ..Default::default()
            },
            ArbiterConfig {
                exposure_margin: 0.5,
                ..Default::default()
            },
        ] {
            assert!(Arbiter::new(G, bad).is_err());
        }
    }

    #[test]
    fn hours_of_events_keep_the_trace_bounded() {
        let mut a = Arbiter::new(G, ArbiterConfig::default()).unwrap();
        // One event every 10 µs for an hour of stream time, in batches: the trace settles at
        // 1 / (1 − e^(−10/τ)) ≈ 20,000 events, never growing beyond.
        let mut t = 0i64;
        let mut b = EventBatch::new();
        for _ in 0..3600 {
            b.clear();
            for _ in 0..1000 {
                b.push(Event {
                    t,
                    x: 0,
                    y: 0,
                    polarity: false,
                });
                t += 10;
            }
            a.events(&b).unwrap();
        }
        let bound = 1.0 / (1.0 - (-10.0f64 / 200_000.0).exp());
        assert!(
            a.activity[0].is_finite() && (a.activity[0] as f64) <= bound * 1.001,
            "{}",
            a.activity[0]
        );
    }

    proptest! {
        #[test]
        fn blends_are_physical(w_i in 0.0f32..10.0, w_d in -1.0f32..2.0, f_d in 0.0f32..1.0,
                               a_e in -3.0f32..3.0, a_f in -3.0f32..3.0, n in 0usize..50, dt in 0i64..1_000_000) {
            let mut a = Arbiter::new(G, ArbiterConfig::default()).unwrap();
            a.frame(&frame(100, 0)).unwrap();
            a.events(&burst(3, 3, n, 10)).unwrap();
            let (e, f) = (uniform(w_i, a_e, w_d), uniform(0.3, a_f, f_d));
            let (mut w, mut out) = (Vec::new(), PolarizationImage::zeros(4, 3));
            a.blend(10 + n as i64 + dt, &e, &f, &mut w, &mut out).unwrap();
            prop_assert!(w.iter().all(|v| (0.0..=1.0).contains(v)));
            for k in 0..12 {
                prop_assert!(out.intensity[k].is_finite() && out.aolp[k].is_finite());
                prop_assert!((0.0..=1.0).contains(&out.dolp[k]));
            }
        }
    }
}
