//! Which sensor imperfection costs the complementary filter how much: one preset scored against exact
//! truth (`polfuse eval --protocol truth`, nominal thresholds) with the simulator's DVS model as it is,
//! ideal, and with one imperfection removed at a time.
//!
//! `cargo run --release --example dvs_ablation -- [SCENE] [SECONDS]` (default fast-motion, 0.5 s).

use polfuse::eval::truth::run_preset;
use polfuse_fusion::{CfConfig, Thresholds};
use polfuse_sim::dvs::DvsConfig;
use polfuse_sim::preset;

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let scene = args.next().unwrap_or_else(|| "fast-motion".into());
    let seconds: f64 = args.next().map_or(Ok(0.5), |s| s.parse())?;
    type Variant = (&'static str, f64, fn(&mut DvsConfig));
    let variants: [Variant; 6] = [
        ("as simulated", 0.2, |_| {}),
        ("ideal", 0.2, |d| *d = DvsConfig::ideal(0.2)),
        ("no mismatch", 0.2, |d| d.threshold_sigma = 0.0),
        ("no refractory", 0.2, |d| d.refractory_us = 0),
        ("no low-pass", 0.2, |d| d.cutoff_hz = 0.0),
        ("ideal, c = 0.05", 0.05, |d| *d = DvsConfig::ideal(0.05)),
    ];
    println!("{scene}, {seconds} s, seed 0 (intensity |Δln| / weighted AoLP ° / DoLP MAE)");
    for (name, c, change) in variants {
        let mut p = preset(&scene, 0, polfuse_io::SensorGeometry::DAVIS346)?;
        change(&mut p.dvs);
        let cf = CfConfig {
            thresholds: Thresholds::uniform(c, c),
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
