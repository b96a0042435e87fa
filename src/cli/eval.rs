//! `polfuse eval`: score a method on a recording with a protocol.

use super::filter_args::FilterArgs;
use super::network_args::NetworkArgs;
use super::reader_args::ReaderArgs;
use crate::eval::holdout::{self, HoldoutSettings};
use crate::eval::truth::ScoreAt;
use clap::{Args, ValueEnum};
use std::path::PathBuf;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Protocol {
    /// Hold out every other frame and predict it from the events (real data without ground truth).
    HoldoutFrames,
    /// Score against ground truth: that of FILE when given (E2PD truth at the frame times, or a file
    /// `polfuse simulate` wrote), else simulate a preset (--scene) and score against its exact truth.
    Truth,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Method {
    /// The complementary filter (the baseline is always reported beside it).
    Cf,
}

/// Arguments of `polfuse eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Recording to evaluate on (default: the embedded sample).
    pub file: Option<PathBuf>,
    #[arg(long, value_enum, default_value = "holdout-frames")]
    pub protocol: Protocol,
    #[arg(long, value_enum, default_value = "cf")]
    pub method: Method,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Truth protocol without FILE: the simulator preset, duration, seed and truth sampling interval.
    #[arg(long, default_value = "mixed")]
    pub scene: String,
    /// Truth protocol: seconds simulated.
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true, value_parser = super::values::positive)]
    pub seconds: f64,
    /// Truth protocol: simulator seed (scene and sensor; 11 and 12 are kept for validation).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Truth protocol without FILE: the methods are read out and scored every this many ms [default:
    /// 5]. A FILE is scored at its truth samples (E2PD keeps truth at the frame times only).
    #[arg(long, allow_negative_numbers = true, value_parser = super::values::positive)]
    pub truth_every_ms: Option<f64>,
    /// Truth protocol: also score E2P (one step every --e2p-every-ms on the events since the last) and
    /// the arbiter, at the samples where E2P steps.
    #[arg(long)]
    pub with_e2p: bool,
    /// Truth protocol without FILE: score at the frame times instead of every --truth-every-ms, before
    /// each frame is taken (as `eval FILE.h5 --protocol truth` scores what `simulate` wrote; E2P then
    /// steps at every frame).
    #[arg(long)]
    pub at_frames: bool,
    /// Truth protocol with --with-e2p: E2P steps (and E2P and the arbiter are scored) every this many ms.
    #[arg(long, default_value_t = 50.0, allow_negative_numbers = true, value_parser = super::values::positive)]
    pub e2p_every_ms: f64,
    #[command(flatten)]
    pub network: NetworkArgs,
    #[command(flatten)]
    pub filter: FilterArgs,
    #[command(flatten)]
    pub reader: ReaderArgs,
}

/// `eval FILE --protocol truth`: the methods scored at the recording's own truth samples.
fn truth_of_recording(args: &EvalArgs) -> anyhow::Result<()> {
    let open = || args.reader.open(args.file.as_deref());
    let reader = open()?;
    let (mosaic, geometry) = (reader.info().mosaic, reader.info().geometry);
    let filter = args.filter.config_for(mosaic, open)?;
    let network = if args.with_e2p {
        // One step per truth sample, on the events since the previous one (the E2P paper's windows).
        Some(args.network.setup(1, geometry)?)
    } else {
        None
    };
    let name = reader.info().path.display().to_string();
    // A bar over the span the file's index states, else a spinner.
    let span = reader.indexed_span();
    let bar = super::progress::bar(span.map(|(a, b)| (b - a).max(1) as u64));
    bar.set_message(format!("µs of {name} scored at its truth samples"));
    let progress = {
        let bar = bar.clone();
        Box::new(move |t: i64| bar.set_position(span.map_or(0, |(a, _)| (t - a).max(0) as u64)))
    };
    let r = crate::eval::truth::run_recording(reader, &filter, network, Some(progress))?;
    bar.finish_and_clear();
    if args.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
        return Ok(());
    }
    println!(
        "{}: {:.3} s, {} truth samples scored, {} events",
        r.scene, r.seconds, r.samples, r.events
    );
    println!(
        "(scored {}: every method predicts each sample's frame from what came before; lower is better \
         but for SSIM, where 1 is perfect; intensity |Δ ln|, AoLP (w) = DoLP-weighted AoLP error, the \
         E2P paper's MSE and SSIM of the [0, 1] encodings; LPIPS needs a pretrained network that is not \
         available and is not reported)",
        r.protocol
    );
    print_full_table(&r);
    Ok(())
}

/// A method's compute per second of recording as printed (empty when it was not timed).
fn cost_of(r: &crate::eval::truth::TruthResult, name: &str) -> String {
    r.compute_ms_per_s
        .get(name)
        .map_or(String::new(), |c| format!("{c:.1}"))
}

/// One row per method with every metric.
fn print_full_table(r: &crate::eval::truth::TruthResult) {
    println!(
        "{:<8} {:>9} {:>8} {:>8} {:>8} {:>8} {:>8} {:>7} {:>7} {:>7} {:>10}",
        "method", "I |Δln|", "AoLP(w)", "DoLP", "MSE i", "MSE a", "MSE d", "SSIM i", "SSIM a", "SSIM d", "ms / s"
    );
    let row = |name: &str, e: &crate::eval::truth::Errors| {
        let cost = cost_of(r, name);
        println!(
            "{name:<8} {:>9.4} {:>8.2} {:>8.4} {:>8.5} {:>8.5} {:>8.5} {:>7.4} {:>7.4} {:>7.4} {cost:>10}",
            e.intensity_log_mae,
            e.aolp_weighted_mae_deg,
            e.dolp_mae,
            e.mse_i,
            e.mse_a,
            e.mse_d,
            e.ssim_i,
            e.ssim_a,
            e.ssim_d
        );
    };
    match &r.network {
        Some(n) => {
            for (name, e) in [
                ("frames", &n.frames),
                ("cf", &n.cf),
                ("e2p", &n.e2p),
                ("arbiter", &n.arbiter),
            ] {
                row(name, e);
            }
            if let Some(e) = &n.firenet {
                row("firenet", e);
            }
        }
        None => {
            row("frames", &r.frames);
            row("cf", &r.cf);
        }
    }
}

/// Runs `polfuse eval`.
pub fn run(args: &EvalArgs) -> anyhow::Result<()> {
    let open = || args.reader.open(args.file.as_deref());
    if args.protocol == Protocol::Truth && args.file.is_some() {
        if let (Some(ms), Some(file)) = (args.truth_every_ms, &args.file) {
            anyhow::bail!(
                "{}: a recording is scored at its truth samples (E2PD keeps truth at the frame times only), \
                 so --truth-every-ms {ms} has nothing to score; it sets the grid of a simulated preset \
                 (--scene, without FILE)",
                file.display()
            );
        }
        return truth_of_recording(args);
    }
    let truth_every_ms = args.truth_every_ms.unwrap_or(5.0);
    if args.protocol == Protocol::Truth {
        let (mut filter, calibrate) = args.filter.config(polfuse_io::MosaicLayout::E2P)?;
        let mut calibration = None;
        if let Some(opts) = calibrate {
            let bar = super::spinner(format!("calibrating on the simulated {} frames and events", args.scene));
            let (t, c) = crate::eval::truth::calibrate(&args.scene, args.seconds, args.seed, opts, &filter.thresholds)?;
            bar.finish_and_clear();
            filter.thresholds = t;
            calibration = Some(c);
        }
        let network = if args.with_e2p {
            let every_us = (args.e2p_every_ms * 1000.0).round() as i64;
            anyhow::ensure!(every_us > 0, "--e2p-every-ms must be positive");
            Some(args.network.setup(every_us, polfuse_io::SensorGeometry::DAVIS346)?)
        } else {
            None
        };
        let total = (args.seconds * 1e6).round() as u64;
        let bar = super::progress::bar(Some(total.max(1)));
        bar.set_message(format!("µs of {} simulated and scored", args.scene));
        let progress = {
            let bar = bar.clone();
            Box::new(move |t: i64| bar.set_position(t.max(0) as u64))
        };
        let at = if args.at_frames {
            ScoreAt::Samples
        } else {
            ScoreAt::Grid((truth_every_ms * 1000.0).round() as i64)
        };
        let p = polfuse_sim::preset(&args.scene, args.seed, polfuse_io::SensorGeometry::DAVIS346)?;
        let mut r =
            crate::eval::truth::run_preset_with(p, args.seconds, args.seed, &filter, at, network, Some(progress))?;
        bar.finish_and_clear();
        r.calibration = calibration;
        if args.json {
            println!("{}", serde_json::to_string_pretty(&r)?);
        } else if args.at_frames {
            println!(
                "scene {} ({} s, seed {}), {} truth samples at the frame times, {} events",
                r.scene,
                r.seconds,
                r.seed.unwrap_or_default(),
                r.samples,
                r.events
            );
            print_full_table(&r);
        } else {
            println!(
                "scene {} ({} s, seed {}), {} truth samples, {} events",
                r.scene,
                r.seconds,
                r.seed.unwrap_or_default(),
                r.samples,
                r.events
            );
            println!(
                "{:<8} {:>16} {:>16} {:>10} {:>16}",
                "method", "intensity |Δln|", "AoLP (w) deg", "DoLP MAE", "compute ms / s"
            );
            println!(
                "(errors against exact truth, lower is better: intensity |Δ ln|, AoLP (w) = DoLP-weighted \
                 AoLP error, DoLP mean absolute error; compute: ms per second of recording, with readouts \
                 every {} ms{})",
                truth_every_ms,
                if args.with_e2p {
                    format!(" and E2P every {} ms", args.e2p_every_ms)
                } else {
                    String::new()
                }
            );
            let row = |name: &str, e: crate::eval::truth::Errors| {
                let cost = cost_of(&r, name);
                println!(
                    "{name:<8} {:>16.4} {:>16.2} {:>10.4} {cost:>16}",
                    e.intensity_log_mae, e.aolp_weighted_mae_deg, e.dolp_mae
                )
            };
            row("cf", r.cf);
            row("frames", r.frames);
            let f = &r.filter;
            println!(
                "(filter: α {:.3} rad/s{}, polarization deadband {}{})",
                f.alpha_rad_s,
                if f.adaptive_gain { " with the adaptive gain" } else { "" },
                f.polarization_deadband,
                if r.calibration.is_some() {
                    String::new()
                } else {
                    format!(", thresholds ON {:?} OFF {:?}", f.thresholds_on, f.thresholds_off)
                }
            );
            if let Some(c) = &r.calibration {
                // The channel values in use; `*` marks a channel left at the default (too few samples).
                let mark = |calibrated: bool, v: f64| format!("{v:.4}{}", if calibrated { "" } else { "*" });
                let chans = c.channels.iter().zip(&filter.thresholds.channels);
                let on: Vec<String> = chans.clone().map(|(ch, t)| mark(ch.on.is_some(), t.on)).collect();
                let off: Vec<String> = chans.map(|(ch, t)| mark(ch.off.is_some(), t.off)).collect();
                let starred = on.iter().chain(&off).any(|v| v.ends_with('*'));
                println!(
                    "(thresholds calibrated on the simulated frames and events{}: ON {} OFF {}{})",
                    if c.pixel_map.is_empty() {
                        ""
                    } else {
                        ", with a per-pixel map"
                    },
                    on.join(" "),
                    off.join(" "),
                    if starred {
                        "; * too few samples, default kept"
                    } else {
                        ""
                    }
                );
            }
            if let Some(n) = &r.network {
                println!(
                    "at the {} E2P steps (every {:.1} ms):",
                    n.samples,
                    n.every_us as f64 / 1e3
                );
                for (name, e) in [
                    ("e2p", n.e2p),
                    ("arbiter", n.arbiter),
                    ("cf", n.cf),
                    ("frames", n.frames),
                ] {
                    row(name, e);
                }
                if let Some(e) = n.firenet {
                    row("firenet", e);
                }
            }
        }
        return Ok(());
    }
    let mosaic = open()?.info().mosaic;
    let (filter, calibrate) = args.filter.config(mosaic)?;
    let Method::Cf = args.method;
    let settings = HoldoutSettings {
        filter,
        calibrate,
        ..Default::default()
    };
    let bar = super::spinner("scoring the held-out frames");
    let r = holdout::run(open, &settings)?;
    bar.finish_and_clear();
    if args.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
    } else {
        println!(
            "protocol    holdout-frames ({} fed, {} held out and scored)",
            r.frames_fed, r.frames_evaluated
        );
        println!(
            "cf error    {:.4} (mean |Δ ln| on changed pixels; lower is better)",
            r.cf_error
        );
        println!("zoh error   {:.4} (zoh = the previous fed frame kept)", r.zoh_error);
        println!(
            "ratio       {:.3} (cf / zoh; below 1: the filter predicts the held-out frames better)",
            r.ratio
        );
        let three = |v: &[f64]| v.iter().map(|x| format!("{x:.3}")).collect::<Vec<_>>().join(", ");
        println!(
            "thresholds  on [{}] off [{}] (ln units)",
            three(&r.filter.thresholds_on),
            three(&r.filter.thresholds_off)
        );
    }
    Ok(())
}
