//! Which sensor imperfection costs the complementary filter how much: one preset scored against exact
//! truth (`polfuse eval --protocol truth`, nominal thresholds, no polarization deadband) with the
//! simulator's DVS model as it is, ideal, and with one imperfection removed at a time; and the sensor
//! as it is with each pixel's own thresholds given to the filter (what a perfect per-pixel calibration
//! could give).
//!
//! `cargo run --release --example dvs_ablation -- [SCENE] [SECONDS]` (default fast-motion, 0.5 s).

use polfuse::eval::truth::run_preset;
use polfuse_fusion::{CfConfig, Thresholds};
use polfuse_sim::dvs::{DvsArray, DvsConfig};
use polfuse_sim::preset;

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let scene = args.next().unwrap_or_else(|| "fast-motion".into());
    let seconds: f64 = args.next().map_or(Ok(0.5), |s| s.parse())?;
    type Variant = (&'static str, f64, fn(&mut DvsConfig));
    let g = polfuse_io::SensorGeometry::DAVIS346;
    let variants: [Variant; 7] = [
        ("as simulated", 0.2, |_| {}),
        ("pixel c known", 0.2, |_| {}),
        ("ideal", 0.2, |d| *d = DvsConfig::ideal(0.2)),
        ("no mismatch", 0.2, |d| d.threshold_sigma = 0.0),
        ("no refractory", 0.2, |d| d.refractory_us = 0),
        ("no low-pass", 0.2, |d| d.cutoff_hz = 0.0),
        ("ideal, c = 0.05", 0.05, |d| *d = DvsConfig::ideal(0.05)),
    ];
    println!("{scene}, {seconds} s, seed 0 (intensity |Δln| / weighted AoLP ° / DoLP MAE)");
    for (name, c, change) in variants {
        let mut p = preset(&scene, 0, g)?;
        change(&mut p.dvs);
        let mut thresholds = Thresholds::uniform(c, c);
        if name == "pixel c known" {
            // The simulator draws the pixel thresholds from the seed alone.
            let dvs = DvsArray::new(g, p.dvs, 0);
            thresholds.per_pixel = (0..g.pixels())
                .map(|i| {
                    let (on, off) = dvs.thresholds(i);
                    (on as f32, off as f32)
                })
                .collect();
        }
        // The filter's own estimate: the readout's polarization deadband would hide part of what each
        // imperfection costs.
        let cf = CfConfig {
            thresholds,
            polarization_deadband: 0.0,
            ..CfConfig::default()
        };
        let r = run_preset(p, seconds, 0, &cf, 5000, None)?;
        let f = |e: polfuse::eval::truth::Errors| {
            format!(
                "{:.4} / {:5.2} / {:.4}",
                e.intensity_log_mae, e.aolp_weighted_mae_deg, e.dolp_mae
            )
        };
        println!(
            "{name:<16} {:>9} events  cf {}  frames {}",
            r.events,
            f(r.cf),
            f(r.frames)
        );
    }
    Ok(())
}
