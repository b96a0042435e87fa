//! How well `calibrate` recovers a sensor's contrast thresholds: recordings of a known sensor over a
//! grid of conditions (light level, photoreceptor bandwidth, speed, threshold mean), each scored by
//! its error against the sensor's true per-channel mean thresholds and by whether the reported
//! interval (statistical and systematic uncertainty together) covers the truth.
//!
//! The scene is a smooth polarized texture drifting across the sensor; at speed 0 the camera is still
//! and the light varies instead (its log by ±0.8 at 1 Hz), the way a still camera is calibrated. The truth is the
//! mean of the pixels' drawn thresholds per channel.

use polfuse_fusion::calibration::{CalibrationOptions, Calibrator, Estimate};
use polfuse_io::{Item, MosaicLayout, SensorGeometry, Stokes};
use polfuse_sim::dvs::{DvsArray, DvsConfig};
use polfuse_sim::scene::{Rect, Scene};
use polfuse_sim::{SimConfig, Simulator};

/// One recording condition.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Condition {
    /// Median light level of the frames, 8-bit DN (DN₈).
    pub level_dn: f64,
    /// Photoreceptor bandwidth, Hz.
    pub cutoff_hz: f64,
    /// Image speed, px/s (0: still camera under a varying light).
    pub speed_px_s: f64,
    /// Mean ON and OFF threshold (each pixel draws its own with a spread of 16 % of it).
    pub threshold: f64,
}

/// A drifting texture of smooth log-intensity blobs with a slowly turning polarization.
#[derive(Debug, Clone, Copy)]
pub struct DriftingTexture {
    /// Median irradiance, full scale 1.0.
    pub level: f64,
    /// Drift, px/s.
    pub speed: f64,
    /// Amplitude of the light's log variation at 1 Hz.
    pub flicker: f64,
}

impl DriftingTexture {
    /// The scene of condition `c`: at speed 0 the light varies instead (its log by ±0.8 at 1 Hz).
    pub fn of(c: &Condition) -> Self {
        Self {
            level: c.level_dn / 255.0,
            speed: c.speed_px_s,
            flicker: if c.speed_px_s == 0.0 { 0.8 } else { 0.0 },
        }
    }
}

impl Scene for DriftingTexture {
    fn stokes(&self, x: f64, y: f64, t: f64) -> Stokes {
        let u = x - self.speed * t;
        let g = (u / 7.3).sin() * (y / 5.1).cos() + 0.6 * ((u + 0.7 * y) / 11.7).sin();
        let light = (self.flicker * (2.0 * std::f64::consts::PI * t).sin()).exp();
        let i = 2.0 * self.level * (0.55 * g).exp() * light;
        let (dolp, aolp) = (0.25 + 0.15 * (y / 23.0).sin(), u / 40.0 + y / 60.0);
        Stokes {
            s0: i,
            s1: i * dolp * (2.0 * aolp).cos(),
            s2: i * dolp * (2.0 * aolp).sin(),
        }
    }

    fn changing(&self, _t0: f64, _t1: f64) -> Option<Vec<Rect>> {
        None
    }

    fn max_speed(&self, _t: f64) -> f64 {
        self.speed + 1.0
    }
}

/// The sensor of a condition: thresholds `threshold` ± 16 %, the given bandwidth, 0.5 Hz shot noise.
pub fn sensor(c: &Condition) -> DvsConfig {
    DvsConfig {
        threshold: c.threshold,
        threshold_sigma: 0.16 * c.threshold,
        cutoff_hz: c.cutoff_hz,
        shot_noise_hz: 0.5,
        ..DvsConfig::default()
    }
}

/// The sensor's true mean (ON, OFF) threshold per channel (0°, 45°, 90°, 135°).
pub fn true_thresholds(g: SensorGeometry, mosaic: MosaicLayout, dvs: DvsConfig, seed: u64) -> [[f64; 2]; 4] {
    let array = DvsArray::new(g, dvs, seed);
    channel_means(g, mosaic, |i| {
        let (on, off) = array.thresholds(i);
        [on, off]
    })
}

/// The mean of `of(pixel)` over each channel's pixels (pixels without a polarizer left out).
fn channel_means(g: SensorGeometry, mosaic: MosaicLayout, of: impl Fn(usize) -> [f64; 2]) -> [[f64; 2]; 4] {
    let w = g.width as usize;
    let mut sum = [[0.0; 2]; 4];
    let mut n = [0usize; 4];
    for i in 0..g.pixels() {
        let Some(a) = mosaic.angle_at((i % w) as u16, (i / w) as u16) else {
            continue;
        };
        let (c, v) = (a.channel(), of(i));
        sum[c][0] += v[0];
        sum[c][1] += v[1];
        n[c] += 1;
    }
    std::array::from_fn(|c| [sum[c][0] / n[c].max(1) as f64, sum[c][1] / n[c].max(1) as f64])
}

/// How long a recording runs before what is kept, s: the simulator starts every pixel's reference at
/// its level, so that the first events of all pixels sit at exact multiples of their thresholds from
/// the start; a real sensor's references sit anywhere, as they do here after a few events.
pub const WARM_UP_S: f64 = 0.5;

/// A recording of condition `c`: 20 frames/s with 8 ms exposures on sensor `seed`, `seconds` long
/// after [`WARM_UP_S`], on a `g`-sized E2P mosaic.
pub fn record(c: &Condition, g: SensorGeometry, seed: u64, seconds: f64) -> polfuse_sim::Result<Vec<Item>> {
    record_with(c, sensor(c), g, seed, seconds)
}

/// [`record`] on the sensor `dvs` (for example [`sensor`] with a pixel log offset).
pub fn record_with(
    c: &Condition,
    dvs: DvsConfig,
    g: SensorGeometry,
    seed: u64,
    seconds: f64,
) -> polfuse_sim::Result<Vec<Item>> {
    let scene = DriftingTexture::of(c);
    let mut cfg = SimConfig {
        geometry: g,
        mosaic: MosaicLayout::E2P,
        dvs,
        seed,
        ..SimConfig::default()
    };
    cfg.aps.fps = 20.0;
    cfg.aps.exposure_us = 8_000;
    let mut sim = Simulator::new(&scene, cfg)?;
    let mut items = Vec::new();
    let from = (WARM_UP_S * 1e6) as i64;
    sim.run(((WARM_UP_S + seconds) * 1e6) as i64, &mut |item| {
        let keep = match &item {
            Item::Frame(f) => f.timestamp_us >= from,
            Item::Events(b) => b.last_t().is_some_and(|t| t >= from),
            _ => false,
        };
        if keep {
            items.push(item);
        }
        Ok(())
    })?;
    Ok(items)
}

/// A second event model, simpler than the simulator's and written apart from it, so that the
/// calibration is not tuned to one model: each pixel fires at the exact crossings of its own ON and
/// OFF thresholds by ln(irradiance) (no photoreceptor, no refractory period, no noise; its reference
/// starts anywhere within a threshold), sampled every `step_us`; the frames are the exact exposure
/// average of the irradiance, rounded to 10 bits. Returns the items and the true mean thresholds per
/// channel. Thresholds are drawn as the simulator's are (`threshold` ± 16 %), from this model's own
/// generator.
pub fn record_ideal(
    c: &Condition,
    g: SensorGeometry,
    seed: u64,
    seconds: f64,
    step_us: i64,
) -> (Vec<Item>, [[f64; 2]; 4]) {
    use polfuse_io::{Event, EventBatch, Frame};
    use rayon::prelude::*;
    let scene = DriftingTexture::of(c);
    let mosaic = MosaicLayout::E2P;
    let (w, n) = (g.width as usize, g.pixels());
    let mut rng = polfuse_io::testing::XorShift::new(seed ^ 0x0001_DEA1);
    let angle = |i: usize| {
        mosaic
            .angle_at((i % w) as u16, (i / w) as u16)
            .map_or(0.0, |a| a.radians())
    };
    let irradiance = |i: usize, t: f64| {
        scene
            .stokes((i % w) as f64 + 0.5, (i / w) as f64 + 0.5, t)
            .through_polarizer(angle(i))
            .max(1e-9)
    };
    let th: Vec<[f64; 2]> = (0..n)
        .map(|_| {
            let mut t = || (c.threshold * (1.0 + 0.16 * rng.gauss())).max(0.01);
            [t(), t()]
        })
        .collect();
    let truth = channel_means(g, mosaic, |i| th[i]);
    let mut reference: Vec<f64> = (0..n)
        .map(|i| irradiance(i, 0.0).ln() - th[i][0] * rng.uniform())
        .collect();
    let (period, exposure) = (50_000i64, 8_000i64);
    let end = ((WARM_UP_S + seconds) * 1e6) as i64;
    let from = (WARM_UP_S * 1e6) as i64;
    let mut items = Vec::new();
    let mut next_frame = period / 2;
    let mut t = 0i64;
    // Rows of pixels run in parallel, each through a frame interval's steps at a time; their events are
    // merged in time order (stable, so the same seed gives the same stream).
    let band = 8 * w;
    while t < end {
        let stop = next_frame.min(end);
        let steps: Vec<i64> = (1..).map(|k| t + k * step_us).take_while(|&s| s <= stop).collect();
        let bands: Vec<Vec<Event>> = reference
            .par_chunks_mut(band)
            .enumerate()
            .map(|(b, refs)| {
                let mut out = Vec::new();
                for &s in &steps {
                    let ts = s as f64 * 1e-6;
                    for (k, r) in refs.iter_mut().enumerate() {
                        let i = b * band + k;
                        let l = irradiance(i, ts).ln();
                        let (x, y) = ((i % w) as u16, (i / w) as u16);
                        while l - *r >= th[i][0] {
                            *r += th[i][0];
                            out.push(Event {
                                t: s,
                                x,
                                y,
                                polarity: true,
                            });
                        }
                        while *r - l >= th[i][1] {
                            *r -= th[i][1];
                            out.push(Event {
                                t: s,
                                x,
                                y,
                                polarity: false,
                            });
                        }
                    }
                }
                out
            })
            .collect();
        t = steps.last().copied().unwrap_or(stop).max(t + 1);
        let mut events: Vec<Event> = bands.into_iter().flatten().collect();
        events.sort_by_key(|e| e.t);
        if next_frame >= from {
            items.push(Item::Events(events.into_iter().collect::<EventBatch>()));
        }
        if t >= next_frame {
            if next_frame >= from {
                let (a, b) = (next_frame - exposure / 2, next_frame + exposure / 2);
                let px = (0..n)
                    .into_par_iter()
                    .map(|i| {
                        let mean = (0..8)
                            .map(|k| irradiance(i, (a as f64 + (k as f64 + 0.5) * exposure as f64 / 8.0) * 1e-6))
                            .sum::<f64>()
                            / 8.0;
                        (mean * 1023.0).round().clamp(0.0, 1023.0) as u16
                    })
                    .collect();
                items.push(Item::Frame(Frame::new(g.width, g.height, 10, a, b, px).expect("sized")));
            }
            next_frame += period;
        }
    }
    (items, truth)
}

/// One channel and polarity's result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Score {
    /// The true mean threshold.
    pub truth: f64,
    /// The estimate, if the calibration gave one.
    pub estimate: Option<Estimate>,
}

impl Score {
    /// (estimate − truth) / truth.
    pub fn relative_error(&self) -> Option<f64> {
        self.estimate.map(|e| (e.value - self.truth) / self.truth)
    }

    /// Whether the reported interval, ± the total uncertainty, holds the truth.
    pub fn covered(&self) -> Option<bool> {
        self.estimate
            .map(|e| (e.value - self.truth).abs() <= e.total_uncertainty())
    }
}

/// Calibrates on `items` with `opts` and scores each channel's ON and OFF estimate of the sensor's
/// thresholds (or, with `filter`, the filter's) against `truth`; also gives the log offset the
/// estimates are stated in.
pub fn score(
    items: &[Item],
    g: SensorGeometry,
    mosaic: MosaicLayout,
    opts: CalibrationOptions,
    truth: [[f64; 2]; 4],
    filter: bool,
) -> ([[Score; 2]; 4], f64) {
    let mut cal = Calibrator::new(g, mosaic, opts);
    for item in items {
        cal.feed(item);
    }
    let c = cal.finish();
    let (offset, channels) = if filter {
        (c.domain.offset, &c.channels)
    } else {
        (c.sensor.domain.offset, &c.sensor.channels)
    };
    let scores = std::array::from_fn(|ch| {
        let channel = channels.get(ch);
        std::array::from_fn(|sign| Score {
            truth: truth[ch][sign],
            estimate: channel.and_then(|c| if sign == 0 { c.on } else { c.off }),
        })
    });
    (scores, offset)
}
