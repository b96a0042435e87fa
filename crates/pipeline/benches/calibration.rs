//! The calibration's error and coverage over a grid of conditions (`polfuse_pipeline::eval::calibration`):
//! light level × photoreceptor bandwidth × speed × threshold mean (108 conditions), a 160x120 sensor,
//! 1 s each after a warm-up, on held-out sensor seeds. Prints one row per condition (the relative error
//! of each channel's ON and OFF estimate, in %) and the totals.
//!
//! `cargo bench -p polfuse-pipeline --bench calibration -- [SEED] [--simple] [--filter] [--every N]`
//!
//! `--simple` records with the second, simpler event model (exact crossings, no photoreceptor, no
//! noise) instead of the simulator; `--filter` scores the filter's thresholds (the frame-rate ratios)
//! instead of the sensor's; `--every N` runs every Nth condition only.

use polfuse_fusion::calibration::CalibrationOptions;
use polfuse_io::{MosaicLayout, SensorGeometry};
use polfuse_pipeline::eval::calibration::{record, record_ideal, score, sensor, true_thresholds, Condition};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let flag = |f: &str| args.iter().any(|a| a == f);
    let value = |f: &str| {
        args.iter()
            .position(|a| a == f)
            .and_then(|k| args.get(k + 1)?.parse().ok())
    };
    // The seed is the first argument, when it is a number.
    let seed: u64 = args.first().and_then(|a| a.parse().ok()).unwrap_or(0);
    let every: usize = value("--every").unwrap_or(1).max(1);
    let (simple, filter) = (flag("--simple"), flag("--filter"));
    let g = SensorGeometry {
        width: 160,
        height: 120,
    };
    let mut conditions = Vec::new();
    for level_dn in [15.0, 60.0, 180.0] {
        for cutoff_hz in [50.0, 200.0, 1000.0] {
            for speed_px_s in [0.0, 30.0, 150.0, 400.0] {
                for threshold in [0.15, 0.25, 0.4] {
                    conditions.push(Condition {
                        level_dn,
                        cutoff_hz,
                        speed_px_s,
                        threshold,
                    });
                }
            }
        }
    }
    println!(
        "seed {seed}, {} model, the {}'s thresholds",
        if simple { "simple" } else { "simulator" },
        if filter { "filter" } else { "sensor" }
    );
    println!("level_dn cutoff_hz speed thr | offset | worst_% mean_abs_% covered  [ON OFF per channel, %]");
    let (mut within, mut covered, mut total, mut errors) = (0usize, 0usize, 0usize, Vec::new());
    for (k, c) in conditions.iter().enumerate().step_by(every) {
        let case_seed = seed * 1000 + k as u64;
        let (items, truth) = if simple {
            record_ideal(c, g, case_seed, 1.0, 250)
        } else {
            let items = record(c, g, case_seed, 1.0).expect("simulated");
            (items, true_thresholds(g, MosaicLayout::E2P, sensor(c), case_seed))
        };
        let (scores, offset) = score(
            &items,
            g,
            MosaicLayout::E2P,
            CalibrationOptions::default(),
            truth,
            filter,
        );
        let (mut worst, mut sum, mut n, mut cov) = (0f64, 0f64, 0usize, 0usize);
        for s in scores.iter().flatten() {
            total += 1;
            match s.relative_error() {
                Some(e) => {
                    worst = worst.max(e.abs());
                    sum += e.abs();
                    n += 1;
                    within += (e.abs() <= 0.05) as usize;
                    errors.push(e.abs());
                }
                None => worst = f64::INFINITY,
            }
            let c = s.covered().unwrap_or(false) as usize;
            cov += c;
            covered += c;
        }
        let signed: Vec<String> = scores
            .iter()
            .flatten()
            .map(|s| s.relative_error().map_or("--".into(), |e| format!("{:+.0}", 100.0 * e)))
            .collect();
        println!(
            "{:>6} {:>6} {:>5} {:.2} | {offset:5.2} | {:6.1} {:5.1} {cov}/8  [{}]",
            c.level_dn,
            c.cutoff_hz,
            c.speed_px_s,
            c.threshold,
            100.0 * worst,
            100.0 * sum / n.max(1) as f64,
            signed.join(" ")
        );
    }
    errors.sort_by(f64::total_cmp);
    let median = errors.get(errors.len() / 2).map_or(f64::NAN, |e| 100.0 * e);
    let share = |x: f64| errors.iter().filter(|&&e| e <= x).count();
    println!(
        "seed {seed}: {} of {total} channel thresholds estimated; {within} within 5 %, {} within 10 %, {} within 20 %; \
         median |error| {median:.1} %; {covered} of {total} intervals cover the truth",
        errors.len(),
        share(0.10),
        share(0.20)
    );
}
