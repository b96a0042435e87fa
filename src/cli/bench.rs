//! `polfuse bench`: run time against error for every method on simulated presets with exact ground
//! truth. Every method is read out at the same times (every E2P step), so errors and compute are
//! comparable; compute is per second of recording.

use super::filter_args::FilterArgs;
use super::network_args::NetworkArgs;
use crate::eval::truth::{self, Errors};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;

/// Arguments of `polfuse bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Simulator presets, comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "static,slow-pan,fast-motion,hdr,polarized-objects,mixed"
    )]
    pub scenes: Vec<String>,
    /// Seconds simulated per scene.
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true, value_parser = super::values::positive)]
    pub seconds: f64,
    /// Simulator seed (scene and sensor; seeds 11 and 12 are kept for validation).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Readout (and E2P step) interval, ms.
    #[arg(long, default_value_t = 50.0, allow_negative_numbers = true, value_parser = super::values::positive)]
    pub every_ms: f64,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Also draw run time against error (SVG or PNG, by the name): a panel per error, a point per
    /// method and scene.
    #[arg(long, value_name = "FILE.svg|FILE.png")]
    pub plot: Option<std::path::PathBuf>,
    /// Also run sparse E2P at each of these tolerances (and the arbiter on it), as extra methods
    /// `e2p@T` and `arbiter@T`: a point per tolerance in the table, the JSON and the plot.
    #[arg(long, value_delimiter = ',', value_name = "T,...", value_parser = super::values::non_negative_f32)]
    pub sweep_tolerance: Vec<f32>,
    #[command(flatten)]
    pub network: NetworkArgs,
    #[command(flatten)]
    pub filter: FilterArgs,
}

/// One method on one scene.
#[derive(Debug, Serialize)]
struct Row {
    scene: String,
    method: String,
    #[serde(flatten)]
    errors: Errors,
    compute_ms_per_s: f64,
    /// The arbiter's own work (without the filter and the network it needs), ms per second.
    #[serde(skip_serializing_if = "Option::is_none")]
    own_ms_per_s: Option<f64>,
    /// E2P: the share of its tiles computed (1 dense; less with --tolerance or --e2p-mask).
    #[serde(skip_serializing_if = "Option::is_none")]
    tile_share: Option<f64>,
}

impl Row {
    /// `method`'s errors on `scene` from the run `r`, listed as `name`, with its compute, the
    /// arbiter's own and E2P's tile share from the same run.
    fn of(scene: &str, name: String, method: &str, errors: Errors, r: &truth::TruthResult) -> Row {
        let cost = |key: &str| r.compute_ms_per_s.get(key).copied();
        Row {
            scene: scene.to_string(),
            method: name,
            errors,
            compute_ms_per_s: cost(method).unwrap_or(f64::NAN),
            own_ms_per_s: (method == "arbiter").then(|| cost("arbiter_own")).flatten(),
            tile_share: (method == "e2p")
                .then(|| r.network.as_ref().map(|n| n.e2p_tile_share))
                .flatten(),
        }
    }
}

/// Runs `polfuse bench`.
pub fn run(args: &BenchArgs) -> anyhow::Result<()> {
    let (filter, auto) = args.filter.config(polfuse_io::MosaicLayout::E2P)?;
    if let Some(p) = &args.plot {
        // Refused before minutes of benchmarking, not after.
        super::bench_plot::check_path(p)?;
    }
    let every_us = (args.every_ms * 1000.0).round() as i64;
    anyhow::ensure!(every_us > 0, "--every-ms must be positive");
    // One step per simulated run: each scene once, and once more per swept tolerance.
    let runs = args.scenes.len() * (1 + args.sweep_tolerance.len());
    let bar = ProgressBar::new(runs as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} runs: {msg} [{elapsed} < {eta}]").expect("template"),
    );
    let mut rows = Vec::new();
    for scene in &args.scenes {
        bar.set_message(scene.clone());
        let network = args.network.setup(every_us, polfuse_io::SensorGeometry::DAVIS346)?;
        // `auto`: thresholds calibrated on each scene's own frames and events.
        let mut filter = filter.clone();
        if let Some(opts) = auto {
            filter.thresholds = truth::calibrate(scene, args.seconds, args.seed, opts, &filter.thresholds)?.0;
        }
        let r = truth::run(scene, args.seconds, args.seed, &filter, every_us, Some(network))?;
        let n = r.network.as_ref().expect("a network was given");
        let mut scored = vec![
            ("frames", n.frames),
            ("cf", n.cf),
            ("e2p", n.e2p),
            ("arbiter", n.arbiter),
        ];
        scored.extend(n.firenet.map(|e| ("firenet", e)));
        for (method, errors) in scored {
            rows.push(Row::of(scene, method.into(), method, errors, &r));
        }
        bar.inc(1);
        for &t in &args.sweep_tolerance {
            bar.set_message(format!("{scene}, sparse E2P at tolerance {t}"));
            let mut sparse = args.network.clone();
            sparse.e2p.tolerance = t;
            let r = truth::run(
                scene,
                args.seconds,
                args.seed,
                &filter,
                every_us,
                Some(sparse.setup(every_us, polfuse_io::SensorGeometry::DAVIS346)?),
            )?;
            let n = r.network.as_ref().expect("a network was given");
            for (method, errors) in [("e2p", n.e2p), ("arbiter", n.arbiter)] {
                rows.push(Row::of(scene, format!("{method}@{t}"), method, errors, &r));
            }
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    if let Some(p) = &args.plot {
        let points: Vec<super::bench_plot::Point> = rows
            .iter()
            .map(|r| super::bench_plot::Point {
                scene: &r.scene,
                method: &r.method,
                errors: [
                    r.errors.intensity_log_mae,
                    r.errors.aolp_weighted_mae_deg,
                    r.errors.dolp_mae,
                ],
                compute_ms_per_s: r.compute_ms_per_s,
            })
            .collect();
        let title = format!(
            "polfuse bench: {} s per scene, seed {}, readouts every {} ms",
            args.seconds, args.seed, args.every_ms
        );
        super::bench_plot::write(p, &title, &points)?;
        eprintln!("wrote {}", p.display());
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
        return Ok(());
    }
    println!(
        "{} s per scene, seed {}, readouts every {} ms (E2P steps at each); errors against exact truth, \
         lower is better; tiles: the share of E2P's tiles computed",
        args.seconds, args.seed, args.every_ms
    );
    println!(
        "{:<18} {:<12} {:>16} {:>14} {:>10} {:>16} {:>12} {:>7}",
        "scene", "method", "intensity |Δln|", "AoLP (w) deg", "DoLP MAE", "compute ms / s", "own ms / s", "tiles"
    );
    for r in &rows {
        let own = r.own_ms_per_s.map_or(String::new(), |v| format!("{v:.1}"));
        let tiles = r.tile_share.map_or(String::new(), |v| format!("{v:.3}"));
        println!(
            "{:<18} {:<12} {:>16.4} {:>14.2} {:>10.4} {:>16.1} {:>12} {:>7}",
            r.scene,
            r.method,
            r.errors.intensity_log_mae,
            r.errors.aolp_weighted_mae_deg,
            r.errors.dolp_mae,
            r.compute_ms_per_s,
            own,
            tiles
        );
    }
    Ok(())
}
