//! The DVS pixel model, per pixel (after v2e, `simulation.md` §2): lin-log photoreceptor, an
//! intensity-dependent first-order low-pass, ON/OFF thresholds with per-pixel mismatch, refractory
//! period, leak and shot noise, hot pixels. Unlike v2e, event times are interpolated per pixel between
//! samples (no global time quantisation), and the low-pass is updated with its exact exponential step, so
//! it is stable at any sampling interval.
//!
//! Input is irradiance in 8-bit DN units at the reference exposure (I·255). Log values are natural logs;
//! thresholds are ln units.

use crate::rng::Rng;
use polfuse_io::{Event, SensorGeometry};

/// Settings of the DVS model (defaults: the v2e command-line defaults).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DvsConfig {
    /// Mean ON and OFF threshold, ln units.
    pub threshold: f64,
    /// Per-pixel threshold standard deviation.
    pub threshold_sigma: f64,
    /// Photoreceptor bandwidth at full intensity, Hz (0: no low-pass).
    pub cutoff_hz: f64,
    /// Leak event rate, Hz.
    pub leak_hz: f64,
    /// Shot-noise event rate per pixel, Hz.
    pub shot_noise_hz: f64,
    /// Refractory period after an event, µs.
    pub refractory_us: i64,
    /// Fraction of hot pixels and their ON event rate.
    pub hot_pixel_fraction: f64,
    /// The hot pixels' ON event rate, Hz.
    pub hot_pixel_hz: f64,
    /// Added to the irradiance (8-bit DN units) before the photoreceptor's log: the dark current and
    /// offset of a real pixel, which make it log(I + o). 0 by default (the lin-log knee alone).
    pub log_offset_dn: f64,
}

impl Default for DvsConfig {
    fn default() -> Self {
        Self {
            threshold: 0.2,
            threshold_sigma: 0.03,
            cutoff_hz: 300.0,
            leak_hz: 0.01,
            shot_noise_hz: 0.001,
            refractory_us: 500,
            hot_pixel_fraction: 0.0,
            hot_pixel_hz: 100.0,
            log_offset_dn: 0.0,
        }
    }
}

impl DvsConfig {
    /// Ideal pixels: no mismatch, no low-pass, no noise, no refractory period.
    pub fn ideal(threshold: f64) -> Self {
        Self {
            threshold,
            threshold_sigma: 0.0,
            cutoff_hz: 0.0,
            leak_hz: 0.0,
            shot_noise_hz: 0.0,
            refractory_us: 0,
            hot_pixel_fraction: 0.0,
            hot_pixel_hz: 0.0,
            log_offset_dn: 0.0,
        }
    }
}

/// v2e's lin-log: linear below 20 DN (continuous in value with ln at 20 DN, not in slope), ln above.
#[inline]
pub fn lin_log(dn: f64) -> f64 {
    const KNEE: f64 = 20.0;
    if dn <= KNEE {
        dn * (KNEE.ln() / KNEE)
    } else {
        dn.ln()
    }
}

/// What made a simulated event, so that noise filters can be scored against the truth. Stored as its
/// code (`as u8`) in polfuse's own `.h5` (`event_label`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum EventCause {
    /// A change of the scene's irradiance crossed a threshold.
    Signal = 0,
    /// Shot noise: a random event anywhere, at `shot_noise_hz` per pixel.
    Shot = 1,
    /// Leak: an ON event that the reference's slow drift made, where the irradiance rose by less than
    /// half a threshold since the pixel's previous event.
    Leak = 2,
    /// A hot pixel's own ON events.
    Hot = 3,
}

impl EventCause {
    /// Every cause, by code.
    pub const ALL: [EventCause; 4] = [EventCause::Signal, EventCause::Shot, EventCause::Leak, EventCause::Hot];

    /// The cause of a code (`None` for codes no cause has).
    pub fn from_code(code: u8) -> Option<Self> {
        Self::ALL.get(code as usize).copied()
    }

    /// Its name in tables (`signal`, `shot`, `leak`, `hot`).
    pub fn name(self) -> &'static str {
        match self {
            EventCause::Signal => "signal",
            EventCause::Shot => "shot",
            EventCause::Leak => "leak",
            EventCause::Hot => "hot",
        }
    }

    /// Whether it is sensor noise (anything but signal).
    pub fn is_noise(self) -> bool {
        self != EventCause::Signal
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct Pixel {
    lp: f64,
    reference: f64,
    th_on: f32,
    th_off: f32,
    leak: f32,
    /// How far the leak has lowered the reference since the pixel's previous event (ln units).
    leaked: f32,
    last_event: i64,
}

/// A band of consecutive pixels, updated independently of the others.
pub struct PixelBand<'a> {
    /// Index of the band's first pixel.
    pub first: usize,
    width: usize,
    px: &'a mut [Pixel],
    tau: f64,
    refractory: i64,
    log_offset: f64,
}

impl PixelBand<'_> {
    /// Number of pixels in the band.
    pub fn len(&self) -> usize {
        self.px.len()
    }

    /// True for an empty band.
    pub fn is_empty(&self) -> bool {
        self.px.is_empty()
    }

    /// Smaller of pixel `k`'s ON and OFF thresholds.
    pub fn min_threshold(&self, k: usize) -> f64 {
        self.px[k].th_on.min(self.px[k].th_off) as f64
    }

    /// Advances pixel `k` of the band from `t0` to `t1` µs, the irradiance going linearly to `dn` (8-bit
    /// DN units) at `t1`; appends its events to `out`, each with its cause (signal or leak).
    pub fn update(&mut self, k: usize, t0: i64, t1: i64, dn: f64, out: &mut Vec<(Event, EventCause)>) {
        let p = &mut self.px[k];
        let i = self.first + k;
        let dt_us = (t1 - t0).max(0);
        let dt = dt_us as f64 * 1e-6;
        let y = lin_log(dn + self.log_offset);
        let before = p.lp;
        p.lp = if self.tau > 0.0 {
            let i01 = ((dn + 20.0) / 275.0).min(1.0);
            before + (1.0 - (-i01 * dt / self.tau).exp()) * (y - before)
        } else {
            y
        };
        let change = p.lp - before;
        let leak = dt * p.leak as f64 * p.th_on as f64;
        p.reference -= leak;
        p.leaked += leak as f32;
        loop {
            let d = p.lp - p.reference;
            let (on, th) = if d >= p.th_on as f64 {
                (true, p.th_on as f64)
            } else if -d >= p.th_off as f64 {
                (false, p.th_off as f64)
            } else {
                break;
            };
            let level = if on { p.reference + th } else { p.reference - th };
            // The crossing time, interpolated linearly in log intensity within the step.
            let frac = if change.abs() > 1e-12 {
                ((level - before) / change).clamp(0.0, 1.0)
            } else {
                1.0
            };
            let t = t0 + (frac * dt_us as f64).round() as i64;
            if t - p.last_event < self.refractory {
                break;
            }
            // A leak event: the irradiance rose by less than half a threshold since the previous event
            // (d − leaked is that rise), the leak's drift of the reference did the rest. An event that
            // the leak only brought forward a little, where the irradiance crossed the threshold about
            // now anyway, is signal.
            let cause = if on && d - (p.leaked as f64) < 0.5 * th {
                EventCause::Leak
            } else {
                EventCause::Signal
            };
            p.last_event = t;
            p.reference = level;
            p.leaked = 0.0;
            out.push((
                Event {
                    t,
                    x: (i % self.width) as u16,
                    y: (i / self.width) as u16,
                    polarity: on,
                },
                cause,
            ));
        }
    }
}

/// The pixel array.
pub struct DvsArray {
    cfg: DvsConfig,
    geometry: SensorGeometry,
    px: Vec<Pixel>,
    hot: Vec<u32>,
    noise: Rng,
    initialised: bool,
}

impl DvsArray {
    /// Draws the per-pixel thresholds, leak rates and hot pixels from `seed`.
    pub fn new(geometry: SensorGeometry, cfg: DvsConfig, seed: u64) -> Self {
        let mut r = Rng::new(seed, 1);
        let px = (0..geometry.pixels())
            .map(|_| {
                let mut th = || (cfg.threshold + cfg.threshold_sigma * r.normal()).max(0.01) as f32;
                let (on, off) = (th(), th());
                let leak = (cfg.leak_hz * 10f64.powf(0.1 * r.normal())) as f32;
                Pixel {
                    th_on: on,
                    th_off: off,
                    leak,
                    last_event: i64::MIN / 2,
                    ..Default::default()
                }
            })
            .collect();
        let n_hot = (cfg.hot_pixel_fraction * geometry.pixels() as f64).round() as usize;
        let hot = (0..n_hot).map(|_| r.below(geometry.pixels() as u64) as u32).collect();
        Self {
            cfg,
            geometry,
            px,
            hot,
            noise: Rng::new(seed, 2),
            initialised: false,
        }
    }

    /// The settings.
    pub fn config(&self) -> &DvsConfig {
        &self.cfg
    }

    /// Per-pixel ON and OFF thresholds (tests and calibration checks).
    pub fn thresholds(&self, i: usize) -> (f64, f64) {
        (self.px[i].th_on as f64, self.px[i].th_off as f64)
    }

    /// Sets every pixel's state to the irradiances `dn` (no events).
    pub fn reset(&mut self, dn: &[f64]) {
        for (p, &v) in self.px.iter_mut().zip(dn) {
            let l = lin_log(v + self.cfg.log_offset_dn);
            p.lp = l;
            p.reference = l;
        }
        self.initialised = true;
    }

    /// Split the pixel states into row bands for parallel updates.
    pub fn bands(&mut self, rows: usize) -> Vec<PixelBand<'_>> {
        let w = self.geometry.width as usize;
        let tau = if self.cfg.cutoff_hz > 0.0 {
            1.0 / (2.0 * std::f64::consts::PI * self.cfg.cutoff_hz)
        } else {
            0.0
        };
        let refractory = self.cfg.refractory_us;
        self.px
            .chunks_mut(rows * w)
            .enumerate()
            .map(|(k, px)| PixelBand {
                first: k * rows * w,
                width: w,
                px,
                tau,
                refractory,
                log_offset: self.cfg.log_offset_dn,
            })
            .collect()
    }

    /// Sensor-wide noise events (shot noise, hot pixels) for [t0, t1), unsorted, with their causes.
    pub fn noise(&mut self, t0: i64, t1: i64, out: &mut Vec<(Event, EventCause)>) {
        self.noise_events(t0, t1, out);
    }

    fn noise_events(&mut self, t0: i64, t1: i64, out: &mut Vec<(Event, EventCause)>) {
        let dt = (t1 - t0) as f64 * 1e-6;
        let n = self.px.len() as u64;
        let w = self.geometry.width as u64;
        let shots = self.noise.poisson(self.cfg.shot_noise_hz * dt * n as f64);
        for _ in 0..shots {
            let i = self.noise.below(n);
            let t = t0 + self.noise.below((t1 - t0).max(1) as u64) as i64;
            let e = Event {
                t,
                x: (i % w) as u16,
                y: (i / w) as u16,
                polarity: self.noise.below(2) == 1,
            };
            out.push((e, EventCause::Shot));
        }
        for k in 0..self.hot.len() {
            let i = self.hot[k] as u64;
            for _ in 0..self.noise.poisson(self.cfg.hot_pixel_hz * dt) {
                let t = t0 + self.noise.below((t1 - t0).max(1) as u64) as i64;
                let e = Event {
                    t,
                    x: (i % w) as u16,
                    y: (i / w) as u16,
                    polarity: true,
                };
                out.push((e, EventCause::Hot));
            }
        }
    }
}
