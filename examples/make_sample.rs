//! Writes `data/sample.aedat4`, the embedded default recording: `cargo run --release --example make_sample`.
//!
//! A deterministic 1 s PDAVIS-like scene on the 346x260 sensor with the E2P mosaic: a rotating linear
//! polarizer disk (DoLP 0.8, AoLP turning at π rad/s) and a bright unpolarized bar moving right over a
//! static, weakly textured unpolarized background. Each pixel sees its own polarizer; events come from an
//! ideal DVS (threshold 0.25 ln units, crossing times interpolated per pixel between 0.5 ms samples);
//! 8-bit frames at 25 Hz with a 2 ms exposure (integrated over 5 sub-samples). This is a stand-in until
//! the sensor models of `polfuse-sim` produce the sample.

use polfuse_io::format::aedat4::{Aedat4Writer, WriterOptions};
use polfuse_io::{Event, EventBatch, Frame, MosaicLayout, SensorGeometry, Stokes};
use std::f64::consts::PI;

const G: SensorGeometry = SensorGeometry::DAVIS346;
const THRESHOLD: f64 = 0.25;
const DT_US: i64 = 500;
const DURATION_US: i64 = 1_000_000;

/// Linear intensity (1.0 = APS full scale) seen by pixel (x, y) at time t.
fn intensity(x: usize, y: usize, t_us: i64, angle: f64) -> f64 {
    let t = t_us as f64 / 1e6;
    let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
    let bg = 0.25 + 0.1 * (px / 9.0).sin() * (py / 13.0).cos();
    let mut s = Stokes::from_polarization(bg, 0.0, 0.0);
    let (dx, dy) = (px - 110.0, py - 130.0);
    if dx * dx + dy * dy < 45.0 * 45.0 {
        s = Stokes::from_polarization(0.35, (PI * t).rem_euclid(PI) - PI / 2.0, 0.8);
    }
    let bar = 190.0 + 70.0 * t;
    if (px - bar).abs() < 8.0 {
        s = Stokes::from_polarization(0.45, 0.0, 0.0);
    }
    s.through_polarizer(angle)
}

fn main() -> polfuse_io::Result<()> {
    let mosaic = MosaicLayout::E2P;
    let (w, h) = (G.width as usize, G.height as usize);
    let angles: Vec<f64> = (0..w * h)
        .map(|i| {
            mosaic
                .angle_at((i % w) as u16, (i / w) as u16)
                .expect("polarized")
                .radians()
        })
        .collect();
    let log = |v: f64| (v + 1e-3).ln();
    let mut reference: Vec<f64> = (0..w * h).map(|i| log(intensity(i % w, i / w, 0, angles[i]))).collect();
    let mut last = reference.clone();
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/sample.aedat4");
    let opts = WriterOptions {
        source: "polfuse make_sample (ideal DVS, 1 s)".into(),
        mosaic: Some(mosaic),
        ..Default::default()
    };
    let mut out = Aedat4Writer::create(&path, G, opts)?;
    let (frame_period, exposure) = (40_000i64, 2_000i64);
    let mut next_frame = 20_000i64;
    let mut t = 0;
    while t < DURATION_US {
        let t1 = t + DT_US;
        let mut step: Vec<Event> = Vec::new();
        for i in 0..w * h {
            let now = log(intensity(i % w, i / w, t1, angles[i]));
            let before = last[i];
            loop {
                let d = now - reference[i];
                let sign = if d >= THRESHOLD {
                    1.0
                } else if d <= -THRESHOLD {
                    -1.0
                } else {
                    break;
                };
                reference[i] += sign * THRESHOLD;
                // Crossing time by linear interpolation of the log intensity within the sample interval.
                let frac = if (now - before).abs() > 1e-12 {
                    ((reference[i] - before) / (now - before)).clamp(0.0, 1.0)
                } else {
                    1.0
                };
                step.push(Event {
                    t: t + (frac * DT_US as f64).round() as i64,
                    x: (i % w) as u16,
                    y: (i / w) as u16,
                    polarity: sign > 0.0,
                });
            }
            last[i] = now;
        }
        step.sort_by_key(|e| e.t);
        let mut batch: EventBatch = step.into_iter().collect();
        // Frames are written once every event before their exposure midpoint has been written.
        while next_frame <= t1 {
            let head = batch.split_before(next_frame);
            out.write_events(&head)?;
            let start = next_frame - exposure / 2;
            let px: Vec<u16> = (0..w * h)
                .map(|i| {
                    let mean = (0..5)
                        .map(|k| intensity(i % w, i / w, start + k * exposure / 4, angles[i]))
                        .sum::<f64>()
                        / 5.0;
                    (mean * 255.0).round().clamp(0.0, 255.0) as u16
                })
                .collect();
            out.write_frame(&Frame::new(G.width, G.height, 8, start, start + exposure, px)?)?;
            next_frame += frame_period;
        }
        out.write_events(&batch)?;
        t = t1;
    }
    out.finish()?;
    println!("wrote {}", path.display());
    Ok(())
}
