//! Contrast-threshold calibration per polarizer channel from frame pairs and the events between them.
//!
//! For each pair of consecutive frames, a pixel gives an ON sample θ = ΔL / (N_on − N_off) when both
//! frames are well exposed, ΔL ≥ `min_delta`, the net count is at least `min_net_events` and ON events
//! dominate OFF ones by `dominance`; OFF samples mirror this. Per channel, samples beyond 3 scaled MADs
//! of the median are rejected and the estimate is the median of the rest, with the standard error of a
//! median (1.2533·σ/√n, σ = 1.4826·MAD). ΔL is in the filter's log domain, so the thresholds absorb
//! bandwidth and refractory effects as seen at frame rate. See `cf.md`.
//!
//! These are the filter's thresholds: what its integration of events needs to reproduce the next
//! frame. The same pass also estimates the sensor's own thresholds and its pixels' log offset
//! ([`sensor`]), which these read a median 45 % off (`cargo bench -p polfuse-pipeline --bench
//! calibration -- 12 --filter`), reported beside them.
//!
//! With [`CalibrationOptions::per_pixel`], each pixel's own samples are also shrunk toward its channel's
//! estimate ([`pixel`]), and the result carries a per-pixel map next to the channel values.
//!
//! The same pass measures the sensor's noise: the events of well-exposed pixels whose frames did not
//! change between the two frames of a pair (|ΔL| < [`QUIET_DELTA`], a tenth of a typical threshold)
//! are noise, apart from the few such pixels whose reference sat near a threshold; their rate per
//! pixel, the hot pixels left out, is [`Calibration::noise_rate_hz`]. Where the scene moves, the
//! quiet pixels' rate also holds such signal events, so the estimate errs high.

pub mod fit;
pub mod pixel;
pub mod sensor;

use crate::log_domain::LogDomain;
use crate::thresholds::{OnOff, Thresholds};
use pixel::PixelSpread;
use polfuse_io::{EventBatch, Frame, Item, MosaicLayout, PolarizerAngle, SensorGeometry};
use serde::Serialize;

/// Gating of the calibration samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibrationOptions {
    /// The log domain the thresholds are estimated in.
    pub domain: LogDomain,
    /// Well-exposed range in 8-bit-scaled DN.
    pub min_dn8: f64,
    /// The upper end of that range.
    pub max_dn8: f64,
    /// Smallest |ΔL| between the frames of a pair.
    pub min_delta: f64,
    /// Smallest net event count.
    pub min_net_events: u32,
    /// The sign's events must outnumber the other sign's by this factor.
    pub dominance: f64,
    /// Also estimate a per-pixel map from each pixel's own samples.
    pub per_pixel: bool,
    /// Estimate the sensor's log offset with its thresholds ([`sensor`]); else they are stated in
    /// `domain`.
    pub fit_offset: bool,
    /// Samples kept per channel and polarity: past this many, a uniform random subset of all of them
    /// is kept (reservoir sampling), so that hours of recording take bounded memory.
    pub max_samples: usize,
}

impl Default for CalibrationOptions {
    fn default() -> Self {
        Self {
            domain: LogDomain::default(),
            min_dn8: 15.0,
            max_dn8: 240.0,
            min_delta: 0.15,
            min_net_events: 2,
            dominance: 2.0,
            per_pixel: false,
            fit_offset: true,
            max_samples: 1 << 21,
        }
    }
}

/// A robust estimate with its uncertainty.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Estimate {
    /// The estimate (the median of the kept samples).
    pub value: f64,
    /// The statistical uncertainty (standard error of the median).
    pub stderr: f64,
    /// Samples kept.
    pub samples: usize,
    /// Samples rejected as outliers.
    pub rejected: usize,
    /// A systematic uncertainty from the data itself: half the larger of the differences between the
    /// estimates from the darker and the brighter half of the samples and from the smaller and the
    /// larger half of their log changes (a model that fitted would give the same value from either
    /// half; 0 where no split could be estimated). Not included in `stderr`.
    pub systematic: f64,
}

impl Estimate {
    /// The statistical and systematic uncertainties together, √(stderr² + systematic²).
    pub fn total_uncertainty(&self) -> f64 {
        self.stderr.hypot(self.systematic)
    }
}

/// ON and OFF estimates of one channel (`angle` None for a plain sensor).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ChannelCalibration {
    /// The channel's polarizer angle, degrees.
    pub angle_deg: Option<u16>,
    /// The ON threshold.
    pub on: Option<Estimate>,
    /// The OFF threshold.
    pub off: Option<Estimate>,
    /// With a per-pixel map: how the ON and OFF thresholds spread over the channel's pixels.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub on_pixels: Option<PixelSpread>,
    #[serde(skip_serializing_if = "Option::is_none")]
    /// The same for the OFF thresholds.
    pub off_pixels: Option<PixelSpread>,
}

/// The result of a calibration run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Calibration {
    /// The log domain of the estimates.
    pub domain: LogDomain,
    /// The mosaic the channels come from.
    pub mosaic: String,
    /// Frame pairs used.
    pub frame_pairs: usize,
    /// One entry per channel.
    pub channels: Vec<ChannelCalibration>,
    /// Row-major per-pixel (on, off), when asked for (saved with the thresholds, not here).
    #[serde(skip)]
    pub pixel_map: Vec<(f32, f32)>,
    /// Events per pixel and second where the frames saw no change (the noise rate; module doc), or
    /// None without a quiet pixel in a frame pair.
    pub noise_rate_hz: Option<f64>,
    /// The hot pixels among those counted ([`crate::hot_pixels::detect`] over the span of the events),
    /// saved with the thresholds.
    pub hot_pixels: Vec<u32>,
    /// The sensor's own thresholds and log offset ([`sensor`]), which the filter does not use.
    pub sensor: sensor::SensorThresholds,
}

impl Calibration {
    /// Thresholds for the filter; channels without enough samples take `fallback`'s values. With a
    /// per-pixel fit, its map replaces `fallback`'s.
    pub fn thresholds(&self, fallback: &Thresholds) -> Thresholds {
        let mut t = fallback.clone();
        t.domain = self.domain;
        if !self.pixel_map.is_empty() {
            t.per_pixel = self.pixel_map.clone();
        }
        t.hot_pixels = self.hot_pixels.clone();
        t.noise_rate_hz = self.noise_rate_hz;
        let all = self.channels.len() == 1;
        for (i, c) in self.channels.iter().enumerate() {
            let targets: Vec<usize> = if all { (0..4).collect() } else { vec![i] };
            for k in targets {
                let f = fallback.channels[k];
                t.channels[k] = OnOff {
                    on: c.on.map_or(f.on, |e| e.value),
                    off: c.off.map_or(f.off, |e| e.value),
                };
            }
        }
        t
    }
}

/// Streaming calibrator: feed it time-ordered events and the frames to use, then [`finish`](Self::finish).
pub struct Calibrator {
    geometry: SensorGeometry,
    mosaic: MosaicLayout,
    opts: CalibrationOptions,
    on: Vec<u32>,
    off: Vec<u32>,
    prev: Option<(Vec<f32>, Vec<f32>)>,
    samples: Vec<[Vec<f32>; 2]>,
    /// Per sample: the pair's mean level (DN₈) and its |Δ log|, for the systematic term.
    sample_conditions: Vec<[Vec<(f32, f32)>; 2]>,
    /// With a per-pixel map: the pixel of each sample.
    sample_pixels: Vec<[Vec<u32>; 2]>,
    pairs: usize,
    /// Each pixel's channel (0 on a plain sensor).
    channel: Vec<u8>,
    /// Samples offered per channel and polarity, kept or not, and the reservoir's generator.
    offered: Vec<[u64; 2]>,
    rng: polfuse_io::testing::XorShift,
    /// Events per pixel over the whole pass, and the first and last event time: for the hot pixels.
    total: Vec<u32>,
    span: Option<(i64, i64)>,
    /// Per pixel: events, and seconds, of the frame pairs in which it was quiet; the latest frame time.
    quiet_events: Vec<u32>,
    quiet_s: Vec<f64>,
    prev_t: Option<i64>,
    sensor: sensor::SensorPass,
}

/// Frames changed by less than this (|ΔL|, ln units) leave a pixel quiet: what it fired is noise.
pub const QUIET_DELTA: f64 = 0.02;

impl Calibrator {
    /// A calibrator of a sensor of `geometry` behind `mosaic`.
    pub fn new(geometry: SensorGeometry, mosaic: MosaicLayout, opts: CalibrationOptions) -> Self {
        let n = if mosaic == MosaicLayout::None { 1 } else { 4 };
        let w = geometry.width as usize;
        let channel = (0..geometry.pixels())
            .map(|i| {
                mosaic
                    .angle_at((i % w) as u16, (i / w) as u16)
                    .map_or(0, |a| a.channel() as u8)
            })
            .collect();
        Self {
            geometry,
            mosaic,
            opts,
            on: vec![0; geometry.pixels()],
            off: vec![0; geometry.pixels()],
            prev: None,
            samples: (0..n).map(|_| [Vec::new(), Vec::new()]).collect(),
            sample_conditions: (0..n).map(|_| [Vec::new(), Vec::new()]).collect(),
            sample_pixels: (0..n).map(|_| [Vec::new(), Vec::new()]).collect(),
            pairs: 0,
            channel,
            offered: vec![[0; 2]; n],
            rng: polfuse_io::testing::XorShift::new(1),
            total: vec![0; geometry.pixels()],
            span: None,
            quiet_events: vec![0; geometry.pixels()],
            quiet_s: vec![0.0; geometry.pixels()],
            prev_t: None,
            sensor: sensor::SensorPass::new(geometry.pixels(), n),
        }
    }

    /// Counts events (coordinates outside the sensor are ignored).
    pub fn events(&mut self, b: &EventBatch) {
        let w = self.geometry.width as usize;
        if let (Some(first), Some(last)) = (b.first_t(), b.last_t()) {
            let (a, z) = self.span.get_or_insert((first, last));
            (*a, *z) = ((*a).min(first), (*z).max(last));
        }
        for i in 0..b.len() {
            if b.x[i] >= self.geometry.width || b.y[i] >= self.geometry.height {
                continue;
            }
            let idx = b.y[i] as usize * w + b.x[i] as usize;
            self.total[idx] = self.total[idx].saturating_add(1);
            self.sensor.event(idx, b.polarity[i]);
            let n = if b.polarity[i] {
                &mut self.on[idx]
            } else {
                &mut self.off[idx]
            };
            *n = n.saturating_add(1);
        }
    }

    /// One item of a recording: events are counted, each frame closes a pair (events before the first
    /// frame belong to no pair and are dropped there), anything else is ignored.
    pub fn feed(&mut self, item: &Item) {
        match item {
            Item::Events(b) => self.events(b),
            Item::Frame(f) => self.frame(f),
            _ => {}
        }
    }

    /// Closes the pair ending at `frame` and starts the next one.
    pub fn frame(&mut self, frame: &Frame) {
        if frame.width != self.geometry.width || frame.height != self.geometry.height {
            return;
        }
        let mut log = Vec::new();
        self.opts.domain.log_frame(frame, &mut log);
        let s = LogDomain::dn8_scale(frame);
        let dn8: Vec<f32> = frame.pixels.iter().map(|&v| (v as f64 * s) as f32).collect();
        let dt_s = self
            .prev_t
            .map_or(0.0, |p| (frame.timestamp_us - p).max(0) as f64 * 1e-6);
        if let Some((plog, pdn)) = &self.prev {
            self.pairs += 1;
            let o = &self.opts;
            for i in 0..log.len() {
                let ok = |d: f32| (o.min_dn8..=o.max_dn8).contains(&(d as f64));
                if !ok(pdn[i]) || !ok(dn8[i]) {
                    continue;
                }
                let dl = (log[i] - plog[i]) as f64;
                if dl.abs() < QUIET_DELTA {
                    let fired = self.on[i].saturating_add(self.off[i]);
                    self.quiet_events[i] = self.quiet_events[i].saturating_add(fired);
                    self.quiet_s[i] += dt_s;
                }
                let (n_on, n_off) = (self.on[i] as f64, self.off[i] as f64);
                let ch = self.channel[i] as usize;
                let sample = if dl >= o.min_delta
                    && n_on - n_off >= o.min_net_events as f64
                    && n_on > o.dominance * n_off
                {
                    Some((0, dl / (n_on - n_off)))
                } else if -dl >= o.min_delta && n_off - n_on >= o.min_net_events as f64 && n_off > o.dominance * n_on {
                    Some((1, -dl / (n_off - n_on)))
                } else {
                    None
                };
                if let Some((sign, v)) = sample {
                    let seen = self.offered[ch][sign];
                    self.offered[ch][sign] += 1;
                    let slot = if (seen as usize) < o.max_samples {
                        self.samples[ch][sign].push(0.0);
                        self.sample_conditions[ch][sign].push((0.0, 0.0));
                        if o.per_pixel {
                            self.sample_pixels[ch][sign].push(0);
                        }
                        seen as usize
                    } else {
                        // Algorithm R: the new sample replaces a random one with probability max/seen.
                        match self.rng.below(seen + 1) as usize {
                            j if j < o.max_samples => j,
                            _ => continue,
                        }
                    };
                    self.samples[ch][sign][slot] = v as f32;
                    self.sample_conditions[ch][sign][slot] = (0.5 * (pdn[i] + dn8[i]), dl.abs() as f32);
                    if o.per_pixel {
                        self.sample_pixels[ch][sign][slot] = i as u32;
                    }
                }
            }
        }
        let o = self.opts;
        self.sensor.frame(
            &log,
            &dn8,
            o.domain.exposure_term(frame),
            (&self.on, &self.off),
            &self.channel,
            |d| (o.min_dn8..=o.max_dn8).contains(&(d as f64)),
            o.max_samples.min(sensor::MAX_SAMPLES),
        );
        self.on.iter_mut().for_each(|v| *v = 0);
        self.off.iter_mut().for_each(|v| *v = 0);
        self.prev = Some((log, dn8));
        self.prev_t = Some(frame.timestamp_us);
    }

    /// The estimates. With a per-pixel map, a channel and polarity without its own estimate leaves
    /// its pixels at `DEFAULT_THRESHOLD`, as [`Calibration::thresholds`] does with its fallback.
    pub fn finish(self) -> Calibration {
        let per_pixel = self.opts.per_pixel;
        let n = if per_pixel { self.geometry.pixels() } else { 0 };
        // The ON and OFF maps: each channel's value, then each pixel's own where it has samples.
        let mut maps = [vec![0f32; n], vec![0f32; n]];
        let mut channels = Vec::new();
        for (i, s) in self.samples.iter().enumerate() {
            let mut fits = [None, None];
            let mut spreads = [None, None];
            for (sign, map) in maps.iter_mut().enumerate() {
                let fit = robust_fit(&s[sign]).map(|(mut e, keep)| {
                    e.systematic = systematic(&s[sign], &self.sample_conditions[i][sign]);
                    (e, keep)
                });
                if per_pixel {
                    let value = fit.map_or(crate::thresholds::DEFAULT_THRESHOLD, |f| f.0.value);
                    for (m, &ch) in map.iter_mut().zip(&self.channel) {
                        if ch as usize == i {
                            *m = value as f32;
                        }
                    }
                    spreads[sign] = fit.map(|(e, keep)| {
                        let pixels = &self.sample_pixels[i][sign];
                        pixel::shrink(&s[sign], pixels, keep, e.value, |p, v| map[p as usize] = v as f32)
                    });
                }
                fits[sign] = fit.map(|f| f.0);
            }
            channels.push(ChannelCalibration {
                angle_deg: (self.mosaic != MosaicLayout::None).then(|| PolarizerAngle::ALL[i].degrees()),
                on: fits[0],
                off: fits[1],
                on_pixels: spreads[0],
                off_pixels: spreads[1],
            });
        }
        let [on, off] = maps;
        let seconds = self.span.map_or(0.0, |(a, z)| (z - a) as f64 * 1e-6);
        let hot_pixels = crate::hot_pixels::detect(&self.total, self.geometry, seconds, Default::default());
        let (mut events, mut quiet) = (0.0, 0.0);
        let mut hot = hot_pixels.iter().peekable();
        for i in 0..self.quiet_s.len() {
            if hot.next_if(|&&h| h as usize == i).is_some() {
                continue;
            }
            events += self.quiet_events[i] as f64;
            quiet += self.quiet_s[i];
        }
        let noise_rate_hz = (quiet > 0.0).then(|| events / quiet);
        let angles: Vec<Option<u16>> = channels.iter().map(|c: &ChannelCalibration| c.angle_deg).collect();
        let sensor = self.sensor.finish(self.opts.domain, !self.opts.fit_offset, &angles);
        Calibration {
            sensor,
            domain: self.opts.domain,
            mosaic: self.mosaic.to_string(),
            frame_pairs: self.pairs,
            channels,
            pixel_map: on.into_iter().zip(off).collect(),
            hot_pixels,
            noise_rate_hz,
        }
    }
}

fn median(v: &mut [f32]) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2] as f64
    } else {
        (v[n / 2 - 1] as f64 + v[n / 2] as f64) / 2.0
    }
}

/// Half the larger difference between the estimates of complementary halves of `samples`: split at
/// the median level, then at the median |Δ log| of `conditions` (one per sample).
fn systematic(samples: &[f32], conditions: &[(f32, f32)]) -> f64 {
    let mut worst = 0f64;
    for key in [|c: &(f32, f32)| c.0, |c: &(f32, f32)| c.1] {
        let mut k: Vec<f32> = conditions.iter().map(key).collect();
        let split = median(&mut k) as f32;
        let (mut lo, mut hi) = (Vec::new(), Vec::new());
        for (v, c) in samples.iter().zip(conditions) {
            if key(c) < split {
                lo.push(*v);
            } else {
                hi.push(*v);
            }
        }
        if let (Some(a), Some(b)) = (robust(&lo), robust(&hi)) {
            worst = worst.max((a.value - b.value).abs() / 2.0);
        }
    }
    worst
}

/// Median with 3-MAD outlier rejection; None below 10 samples.
pub fn robust(samples: &[f32]) -> Option<Estimate> {
    robust_fit(samples).map(|f| f.0)
}

/// [`robust`], and the range of the samples it kept.
fn robust_fit(samples: &[f32]) -> Option<(Estimate, (f64, f64))> {
    let mut v: Vec<f32> = samples.iter().copied().filter(|x| x.is_finite()).collect();
    if v.len() < 10 {
        return None;
    }
    let m = median(&mut v);
    let mut dev: Vec<f32> = v.iter().map(|&x| (x as f64 - m).abs() as f32).collect();
    let mad = median(&mut dev).max(1e-12);
    let mut kept: Vec<f32> = v
        .iter()
        .copied()
        .filter(|&x| (x as f64 - m).abs() <= 3.0 * 1.4826 * mad)
        .collect();
    let rejected = v.len() - kept.len();
    let value = median(&mut kept);
    let mut dev: Vec<f32> = kept.iter().map(|&x| (x as f64 - value).abs() as f32).collect();
    let sigma = 1.4826 * median(&mut dev);
    let estimate = Estimate {
        value,
        stderr: 1.2533 * sigma / (kept.len() as f64).sqrt(),
        samples: kept.len(),
        rejected,
        systematic: 0.0,
    };
    let r = 3.0 * 1.4826 * mad;
    Some((estimate, (m - r, m + r)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_systematic_term_is_half_the_split_between_halves() {
        // Dark samples read 0.18, bright ones 0.22; the change sizes do not matter.
        let (mut v, mut c) = (Vec::new(), Vec::new());
        for k in 0..200 {
            let bright = k % 2 == 1;
            v.push(if bright { 0.22 } else { 0.18 } + 1e-4 * (k % 7) as f32);
            c.push((if bright { 150.0 } else { 20.0 }, 0.2 + 0.001 * (k % 5) as f32));
        }
        let s = systematic(&v, &c);
        assert!((s - 0.02).abs() < 1e-3, "{s}");
        // Samples that agree across both splits give (nearly) nothing.
        let flat: Vec<f32> = (0..200).map(|k| 0.2 + 1e-4 * (k % 7) as f32).collect();
        assert!(systematic(&flat, &c) < 1e-3);
        let e = Estimate {
            value: 0.2,
            stderr: 0.003,
            samples: 200,
            rejected: 0,
            systematic: 0.004,
        };
        assert!((e.total_uncertainty() - 0.005).abs() < 1e-12);
    }

    #[test]
    fn robust_ignores_outliers() {
        let mut v: Vec<f32> = (0..100).map(|i| 0.3 + 0.001 * (i % 7) as f32).collect();
        v.extend([10.0, 50.0, -3.0]);
        let e = robust(&v).unwrap();
        assert!((e.value - 0.303).abs() < 0.002, "{e:?}");
        assert_eq!(e.rejected, 3);
        assert!(e.stderr < 0.001);
        assert!(robust(&v[..5]).is_none());
    }

    #[test]
    fn recovers_a_known_threshold_per_channel() {
        // Each pixel brightens by a known ΔL between two frames and fires ΔL/c events of its channel's c.
        let g = SensorGeometry { width: 40, height: 40 };
        let mosaic = MosaicLayout::E2P;
        let opts = CalibrationOptions::default();
        let c = [0.2, 0.25, 0.3, 0.35];
        let mut cal = Calibrator::new(g, mosaic, opts);
        // Dark enough that even 4 steps of the largest threshold stay below saturation.
        let dn0 = 30.0f64;
        let f0 = Frame::new(40, 40, 8, 0, 1000, vec![dn0 as u16; 1600]).unwrap();
        // Events before the first frame belong to no pair: five OFF events on every pixel, which would
        // turn every ON sample negative if they were counted.
        let early: EventBatch = (0..1600u16)
            .flat_map(|i| {
                (0..5).map(move |_| polfuse_io::Event {
                    t: 0,
                    x: i % 40,
                    y: i / 40,
                    polarity: false,
                })
            })
            .collect();
        cal.feed(&Item::Events(early));
        cal.feed(&Item::Frame(f0));
        let mut px = vec![0u16; 1600];
        let mut ev = EventBatch::new();
        for y in 0..40u16 {
            for x in 0..40u16 {
                let ch = mosaic.angle_at(x, y).unwrap().channel();
                let n = 2 + ((x + 2 * y) % 3) as i32;
                let l1 = (dn0 + 10.0).ln() + n as f64 * c[ch];
                px[y as usize * 40 + x as usize] = ((l1.exp() - 10.0).round()).min(255.0) as u16;
                for k in 0..n {
                    ev.push(polfuse_io::Event {
                        t: 100 + k as i64,
                        x,
                        y,
                        polarity: true,
                    });
                }
            }
        }
        ev.t.sort_unstable();
        cal.events(&ev);
        cal.frame(&Frame::new(40, 40, 8, 40_000, 41_000, px).unwrap());
        let r = cal.finish();
        for (ch, want) in c.iter().enumerate() {
            let on = r.channels[ch].on.unwrap();
            assert!((on.value - want).abs() < 0.01, "channel {ch}: {on:?} vs {want}");
        }
    }

    #[test]
    fn kept_samples_are_bounded_and_still_give_the_threshold() {
        // A plain 20x20 sensor brightening and darkening by 3 steps of c = 0.25 over 40 frame pairs:
        // 8000 ON and 8000 OFF samples offered, 50 of each kept.
        let g = SensorGeometry { width: 20, height: 20 };
        let opts = CalibrationOptions {
            per_pixel: true,
            max_samples: 50,
            ..Default::default()
        };
        let mut cal = Calibrator::new(g, MosaicLayout::None, opts);
        let (dn0, c) = (40.0f64, 0.25);
        let dn1 = (((dn0 + 10.0).ln() + 3.0 * c).exp() - 10.0).round();
        for k in 0..41u16 {
            let up = k % 2 == 1;
            let t = k as i64 * 40_000;
            if k > 0 {
                let ev: EventBatch = (0..400u16)
                    .flat_map(|i| {
                        (0..3).map(move |_| polfuse_io::Event {
                            t: t - 100,
                            x: i % 20,
                            y: i / 20,
                            polarity: up,
                        })
                    })
                    .collect();
                cal.feed(&Item::Events(ev));
            }
            let dn = if up { dn1 } else { dn0 };
            cal.feed(&Item::Frame(
                Frame::new(20, 20, 8, t, t + 1000, vec![dn as u16; 400]).unwrap(),
            ));
        }
        let r = cal.finish();
        for e in [r.channels[0].on.unwrap(), r.channels[0].off.unwrap()] {
            assert_eq!(e.samples + e.rejected, 50, "{e:?}");
            assert!((e.value - c).abs() < 0.01, "{e:?}");
        }
        let spread = r.channels[0].on_pixels.unwrap();
        assert_eq!(spread.samples, 50);
        assert!(r
            .pixel_map
            .iter()
            .all(|&(on, off)| (on as f64 - c).abs() < 0.01 && (off as f64 - c).abs() < 0.01));
    }

    #[test]
    fn the_noise_rate_counts_the_quiet_pixels_only() {
        // A 20x20 sensor over 10 frame pairs 50 ms apart: the left half still (2 events per pixel per
        // pair: 40 Hz), the right half brightening by about 0.08 in the log domain per pair with 4
        // events per pair, and one hot pixel in the still half at 10,000 events per pair. The noise
        // rate is the still half's alone (counting the right half would give 60 Hz), the hot pixel
        // left out.
        let g = SensorGeometry { width: 20, height: 20 };
        let mut cal = Calibrator::new(g, MosaicLayout::None, CalibrationOptions::default());
        let hot = (5, 5);
        for k in 0..11i64 {
            let t = k * 50_000;
            if k > 0 {
                let mut ev: Vec<polfuse_io::Event> = (0..400u16)
                    .flat_map(|i| {
                        (0..if i % 20 >= 10 { 4 } else { 2 }).map(move |j| polfuse_io::Event {
                            t: t - 1_000 + j,
                            x: i % 20,
                            y: i / 20,
                            polarity: true,
                        })
                    })
                    .collect();
                ev.extend((0..10_000).map(|j| polfuse_io::Event {
                    t: t - 40_000 + j,
                    x: hot.0,
                    y: hot.1,
                    polarity: true,
                }));
                ev.sort_by_key(|e| e.t);
                cal.feed(&Item::Events(ev.into_iter().collect()));
            }
            let px = (0..400)
                .map(|i| {
                    let right = i % 20 >= 10;
                    let dn = if right { 40.0 * (0.1 * k as f64).exp() } else { 60.0 };
                    dn.round() as u16
                })
                .collect();
            cal.feed(&Item::Frame(Frame::new(20, 20, 8, t, t + 1000, px).unwrap()));
        }
        let r = cal.finish();
        assert_eq!(r.hot_pixels, vec![5 * 20 + 5]);
        let rate = r.noise_rate_hz.unwrap();
        assert!((rate - 40.0).abs() < 1e-6, "noise rate {rate} Hz");
        // Without two frames there is no rate.
        let mut one = Calibrator::new(g, MosaicLayout::None, CalibrationOptions::default());
        one.feed(&Item::Frame(Frame::new(20, 20, 8, 0, 1000, vec![60; 400]).unwrap()));
        assert_eq!(one.finish().noise_rate_hz, None);
    }
}
