//! The simulation loop: samples the scene, drives the DVS and APS models, and hands time-ordered items
//! (events, frames at mid-exposure, ground truth) to a sink, so long runs stream with bounded memory.
//!
//! Sampling adapts so that no pixel's filtered log intensity moves by more than `max_change` thresholds
//! between samples and the image moves by at most `max_shift_px`; only the pixels in the regions the
//! scene reports as changing are re-evaluated (all of them when the camera moves). Each pixel sees the
//! polarizer of its mosaic cell, with an optional finite extinction ratio.

use crate::aps::{ApsConfig, ApsModel};
use crate::dvs::{DvsArray, DvsConfig, EventCause};
use crate::error::{Error, Result};
use crate::scene::Scene;
use crate::truth::ground_truth;
use polfuse_io::{Event, EventBatch, Frame, Item, MosaicLayout, SensorGeometry, Stokes, Truth};
use rayon::prelude::*;

/// Everything but the scene.
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    /// The sensor size.
    pub geometry: SensorGeometry,
    /// The polarizer mosaic.
    pub mosaic: MosaicLayout,
    /// The DVS model's settings.
    pub dvs: DvsConfig,
    /// The APS model's settings.
    pub aps: ApsConfig,
    /// Polarizer extinction ratio (None: ideal).
    pub extinction_ratio: Option<f64>,
    /// Polarizer transmission.
    pub transmission: f64,
    /// Ground truth also every this many µs (besides every frame time).
    pub truth_every_us: Option<i64>,
    /// Seed of every random draw (fixed pattern, noise, mismatch).
    pub seed: u64,
    /// Longest step any pixel takes, µs.
    pub max_step_us: i64,
    /// Steps are also kept short enough that the image moves by at most this many pixels.
    pub max_shift_px: f64,
    /// Shortest step a pixel is split into, µs.
    pub min_step_us: i64,
    /// A pixel step is split in two while its log irradiance changes by more than this many thresholds.
    pub max_change: f64,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            geometry: SensorGeometry::DAVIS346,
            mosaic: MosaicLayout::E2P,
            dvs: DvsConfig::default(),
            aps: ApsConfig::default(),
            extinction_ratio: None,
            transmission: 1.0,
            truth_every_us: None,
            seed: 0,
            max_step_us: 20_000,
            max_shift_px: 0.5,
            min_step_us: 5,
            max_change: 0.3,
        }
    }
}

/// Counters of a run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SimStats {
    /// Events emitted.
    pub events: u64,
    /// Frames emitted.
    pub frames: u64,
    /// Truth samples emitted.
    pub truth: u64,
    /// Time steps taken.
    pub steps: u64,
    /// Pixel evaluations of the scene.
    pub pixel_evaluations: u64,
}

/// A running simulation.
pub struct Simulator<'a> {
    scene: &'a dyn Scene,
    cfg: SimConfig,
    dvs: DvsArray,
    aps: ApsModel,
    angles: Vec<f64>,
    irradiance: Vec<f64>,
    t_us: i64,
    frame_index: u64,
    next_truth: Option<i64>,
    /// What the run has emitted so far.
    pub stats: SimStats,
}

impl<'a> Simulator<'a> {
    /// A simulation of `scene` seen with `cfg`; refuses settings out of range.
    pub fn new(scene: &'a dyn Scene, cfg: SimConfig) -> Result<Self> {
        if cfg.aps.fps.is_nan()
            || cfg.aps.fps <= 0.0
            || cfg.aps.exposure_us <= 0
            || cfg.aps.exposure_us as f64 > 1e6 / cfg.aps.fps
        {
            return Err(Error::Setting(format!(
                "frame rate {} Hz with exposure {} µs",
                cfg.aps.fps, cfg.aps.exposure_us
            )));
        }
        if cfg.min_step_us <= 0 || cfg.max_step_us < cfg.min_step_us {
            return Err(Error::Setting("step bounds must satisfy 0 < min <= max".into()));
        }
        let g = cfg.geometry;
        let w = g.width as usize;
        let angles = (0..g.pixels())
            .map(|i| {
                cfg.mosaic
                    .angle_at((i % w) as u16, (i / w) as u16)
                    .map_or(f64::NAN, |a| a.radians())
            })
            .collect();
        let dvs = DvsArray::new(g, cfg.dvs, cfg.seed);
        let aps = ApsModel::new(g, cfg.aps, cfg.seed);
        let mut s = Self {
            scene,
            dvs,
            aps,
            angles,
            irradiance: vec![0.0; g.pixels()],
            t_us: 0,
            frame_index: 0,
            next_truth: cfg.truth_every_us.map(|e| e.max(1)),
            stats: SimStats::default(),
            cfg,
        };
        let t0: Vec<f64> = (0..g.pixels()).map(|i| s.irradiance_at(i, 0.0)).collect();
        s.stats.pixel_evaluations += t0.len() as u64;
        s.dvs.reset(&t0.iter().map(|v| v * 255.0).collect::<Vec<_>>());
        s.irradiance = t0;
        Ok(s)
    }

    /// Irradiance seen by pixel `i` through its polarizer for scene radiance `s`.
    fn pixel_irradiance(&self, i: usize, s: Stokes) -> f64 {
        pixel_irradiance(&self.cfg, self.angles[i], s)
    }

    fn irradiance_at(&self, i: usize, t: f64) -> f64 {
        let w = self.cfg.geometry.width as usize;
        self.pixel_irradiance(i, self.scene.stokes((i % w) as f64 + 0.5, (i / w) as f64 + 0.5, t))
    }

    /// Which pixels may change during [t0, t1] s: those within one pixel of a region the scene reports,
    /// or None for all of them (camera motion).
    fn changing_mask(&self, t0: f64, t1: f64) -> Option<Vec<bool>> {
        let g = self.cfg.geometry;
        let (w, h) = (g.width as i64, g.height as i64);
        let rects = self.scene.changing(t0, t1)?;
        let mut m = vec![false; g.pixels()];
        for r in rects {
            let (x0, x1) = (
                (r.x0.floor() as i64 - 1).clamp(0, w) as usize,
                (r.x1.ceil() as i64 + 1).clamp(0, w) as usize,
            );
            let (y0, y1) = (
                (r.y0.floor() as i64 - 1).clamp(0, h) as usize,
                (r.y1.ceil() as i64 + 1).clamp(0, h) as usize,
            );
            for y in y0..y1 {
                m[y * w as usize + x0..y * w as usize + x1].fill(true);
            }
        }
        Some(m)
    }

    /// Advances every pixel from `t0` to `t1` (one chunk), each with its own adaptive steps, in parallel
    /// row bands; returns the chunk's events sorted by time (stably: the same order on any thread
    /// count), each with its cause.
    fn advance(&mut self, t0: i64, t1: i64) -> Vec<(Event, EventCause)> {
        let g = self.cfg.geometry;
        let w = g.width as usize;
        let (ft0, ft1) = (t0 as f64 * 1e-6, t1 as f64 * 1e-6);
        let dirty = self.changing_mask(ft0, ft1);
        let rows = 8;
        // Split a step while the log irradiance changes by more than max_change of the smallest likely threshold.
        let ratio =
            (self.cfg.max_change * (self.cfg.dvs.threshold - 2.0 * self.cfg.dvs.threshold_sigma).max(0.01)).exp();
        let scene = self.scene;
        let cfg = &self.cfg;
        let angles = &self.angles;
        let irr = &mut self.irradiance;
        let mut bands = self.dvs.bands(rows);
        let results: Vec<(Vec<(Event, EventCause)>, u64)> = bands
            .par_iter_mut()
            .zip(irr.par_chunks_mut(rows * w))
            .map(|(band, irr)| {
                let mut out = Vec::new();
                let mut evals = 0u64;
                for (k, irr_k) in irr.iter_mut().enumerate().take(band.len()) {
                    let i = band.first + k;
                    if dirty.as_ref().is_some_and(|d| !d[i]) {
                        band.update(k, t0, t1, *irr_k * 255.0, &mut out);
                        continue;
                    }
                    let at = |t_us: i64| {
                        let s = scene.stokes((i % w) as f64 + 0.5, (i / w) as f64 + 0.5, t_us as f64 * 1e-6);
                        pixel_irradiance(cfg, angles[i], s)
                    };
                    let v1 = at(t1);
                    evals += 1;
                    // Depth-first bisection: split while the log irradiance changes too much.
                    let mut stack = vec![(t0, *irr_k, t1, v1)];
                    while let Some((a, va, b, vb)) = stack.pop() {
                        // |Δ ln| > limit as a ratio test (the lin-log knee at 20 DN bounds the ratio below).
                        let (x, y) = ((va * 255.0).max(20.0), (vb * 255.0).max(20.0));
                        let big = x > y * ratio || y > x * ratio;
                        if big && b - a > cfg.min_step_us {
                            let m = a + (b - a) / 2;
                            let vm = at(m);
                            evals += 1;
                            stack.push((m, vm, b, vb));
                            stack.push((a, va, m, vm));
                        } else {
                            band.update(k, a, b, vb * 255.0, &mut out);
                        }
                    }
                    *irr_k = v1;
                }
                (out, evals)
            })
            .collect();
        drop(bands);
        let mut events: Vec<(Event, EventCause)> = Vec::with_capacity(results.iter().map(|r| r.0.len()).sum());
        for (e, n) in results {
            events.extend(e);
            self.stats.pixel_evaluations += n;
        }
        self.dvs.noise(t0, t1, &mut events);
        events.sort_by_key(|e| e.0.t);
        events
    }

    fn frame_mid(&self, k: u64) -> i64 {
        let period = 1e6 / self.cfg.aps.fps;
        (k as f64 * period + period / 2.0).round() as i64
    }

    fn render_frame(&mut self, mid: i64) -> Result<Frame> {
        let a = self.cfg.aps;
        let exposure = a.exposure_us;
        let start = mid - a.exposure_us / 2;
        let end = start + a.exposure_us;
        let speed = self.scene.max_speed(mid as f64 * 1e-6);
        let blur_px = speed * a.exposure_us as f64 * 1e-6;
        let k = (a.min_subsamples.max(1)).max(blur_px.ceil() as usize + 1).min(64);
        let g = self.cfg.geometry;
        let w = g.width as usize;
        let mut acc = vec![0.0; g.pixels()];
        let mask = self.changing_mask(start as f64 * 1e-6, end as f64 * 1e-6);
        let scene = self.scene;
        let cfg = &self.cfg;
        let angles = &self.angles;
        let irr = &self.irradiance;
        acc.par_iter_mut().enumerate().for_each(|(i, a)| {
            if mask.as_ref().is_some_and(|m| !m[i]) {
                *a = irr[i] * k as f64;
                return;
            }
            for j in 0..k {
                let t = (start as f64 + (j as f64 + 0.5) * exposure as f64 / k as f64) * 1e-6;
                *a += pixel_irradiance(
                    cfg,
                    angles[i],
                    scene.stokes((i % w) as f64 + 0.5, (i / w) as f64 + 0.5, t),
                );
            }
        });
        acc.iter_mut().for_each(|v| *v /= k as f64);
        let px = self.aps.quantise(&acc);
        Ok(Frame::new(g.width, g.height, a.bits, start, end, px)?)
    }

    /// Runs until `end_us`, handing items in time order to `sink`.
    pub fn run(&mut self, end_us: i64, sink: &mut dyn FnMut(Item) -> Result<()>) -> Result<()> {
        self.run_labelled(end_us, &mut |item, _| sink(item))
    }

    /// [`Simulator::run`], handing with every batch of events what made each of them (empty for
    /// frames and truth).
    pub fn run_labelled(&mut self, end_us: i64, sink: &mut dyn FnMut(Item, &[EventCause]) -> Result<()>) -> Result<()> {
        let mut causes = Vec::new();
        while self.t_us < end_us {
            let frame_t = self.frame_mid(self.frame_index);
            let speed = self.scene.max_speed(self.t_us as f64 * 1e-6);
            let mut step = self.cfg.max_step_us;
            if speed > 0.0 {
                step = step
                    .min(((self.cfg.max_shift_px / speed) * 1e6) as i64)
                    .max(self.cfg.min_step_us);
            }
            let mut t1 = (self.t_us + step).min(end_us);
            if frame_t > self.t_us {
                t1 = t1.min(frame_t);
            }
            if let Some(tt) = self.next_truth {
                if tt > self.t_us {
                    t1 = t1.min(tt);
                }
            }
            let events = self.advance(self.t_us, t1);
            self.stats.steps += 1;
            if !events.is_empty() {
                self.stats.events += events.len() as u64;
                causes.clear();
                causes.extend(events.iter().map(|e| e.1));
                let batch = events.into_iter().map(|e| e.0).collect::<EventBatch>();
                sink(Item::Events(batch), &causes)?;
            }
            self.t_us = t1;
            if t1 == frame_t {
                let f = self.render_frame(frame_t)?;
                sink(Item::Frame(f), &[])?;
                self.stats.frames += 1;
                let truth = Truth {
                    timestamp_us: frame_t,
                    image: ground_truth(self.scene, self.cfg.geometry, frame_t),
                };
                sink(Item::Truth(truth), &[])?;
                self.stats.truth += 1;
                self.frame_index += 1;
            }
            if let (Some(tt), Some(every)) = (self.next_truth, self.cfg.truth_every_us) {
                if t1 == tt {
                    if tt != frame_t {
                        let truth = Truth {
                            timestamp_us: tt,
                            image: ground_truth(self.scene, self.cfg.geometry, tt),
                        };
                        sink(Item::Truth(truth), &[])?;
                        self.stats.truth += 1;
                    }
                    self.next_truth = Some(tt + every.max(1));
                }
            }
        }
        Ok(())
    }
}

/// Irradiance through the polarizer at `angle` (NaN: no polarizer).
fn pixel_irradiance(cfg: &SimConfig, angle: f64, s: Stokes) -> f64 {
    if angle.is_nan() {
        return (s.intensity() * cfg.transmission).max(0.0);
    }
    match cfg.extinction_ratio {
        None => cfg.transmission * s.through_polarizer(angle),
        Some(er) => s.through_real_polarizer(angle, cfg.transmission, er),
    }
    .max(0.0)
}
