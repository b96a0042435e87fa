//! Command-line definitions and dispatch. One module per subcommand; [`reader_args`] holds the flags
//! every command that reads a recording shares, validated into `polfuse_io::ReaderOptions`.

pub mod arbiter_args;
pub mod bench;
pub mod bench_plot;
pub mod bitmap_text;
pub mod calibrate;
pub mod checkpoint_args;
pub mod convert;
pub mod convert_weights;
pub mod e2p_args;
pub mod eval;
pub mod export;
pub mod export_video;
pub mod figure;
pub mod filter_args;
pub mod fuse;
pub mod info;
pub mod network_args;
pub mod out_dir;
pub mod progress;
pub mod reader_args;
pub mod reconstruct;
pub mod simulate;
pub mod values;

use clap::{Parser, Subcommand};

/// polfuse: intensity, AoLP and DoLP from PDAVIS events and frames.
#[derive(Debug, Parser)]
#[command(name = "polfuse", version, about, long_about = None)]
pub struct Cli {
    /// More log output (-v info, -vv debug, -vvv trace); RUST_LOG overrides.
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    pub verbose: u8,
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run time against error of every method on simulated presets with exact ground truth.
    Bench(bench::BenchArgs),
    /// Fuse a recording: frames, complementary filter, E2P and the arbiter, side by side.
    Fuse(fuse::FuseArgs),
    /// Describe a recording: format, size, counts, time span, frame rate, exposure, event rates.
    Info(info::InfoArgs),
    /// Estimate ON/OFF contrast thresholds per polarizer channel and save them for `--thresholds FILE`.
    Calibrate(calibrate::CalibrateArgs),
    /// Convert an upstream torch checkpoint (E2P, FireNet) to safetensors.
    ConvertWeights(convert_weights::ConvertArgs),
    /// Simulate a PDAVIS recording with exact ground truth (see --list for the scenes).
    Simulate(simulate::SimulateArgs),
    /// Score a method on a recording (real-data protocol: hold out every other frame).
    Eval(eval::EvalArgs),
    /// Polarization from the events of a recording with E2P (dense or sparse) or Polarization FireNet.
    Reconstruct(reconstruct::ReconstructArgs),
    /// PNG images (intensity, AoLP, DoLP side by side) of a folder written by `fuse` or `reconstruct`.
    Export(export::ExportArgs),
    /// Convert a recording to AEDAT 4, AEDAT 2.0 or E2PD HDF5 (by the output's extension).
    Convert(convert::ConvertArgs),
}

/// What to run to see a `fuse` or `reconstruct` folder.
pub(crate) fn print_how_to_look(out: &std::path::Path) {
    let d = out.display();
    println!("to look at it: polfuse export {d} (PNG images), or cargo run --release -p polfuse-app -- {d}");
}

/// A spinner with the elapsed time for a step of unknown length (cleared when dropped or finished).
pub(crate) fn spinner(msg: impl Into<std::borrow::Cow<'static, str>>) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new_spinner();
    bar.set_style(indicatif::ProgressStyle::with_template("{spinner} {msg} [{elapsed}]").expect("static template"));
    bar.set_message(msg);
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    bar
}

/// The AEDAT 4 compression named by `--compression`.
pub(crate) fn compression_flag(name: &str) -> anyhow::Result<polfuse_io::format::aedat4::Compression> {
    polfuse_io::format::aedat4::Compression::from_flag(name)
        .ok_or_else(|| anyhow::anyhow!("--compression {name}: expected lz4, zstd or none"))
}

/// Sets up `tracing` on stderr.
pub fn init_logging(verbose: u8) {
    let level = match verbose {
        0 => "warn",
        1 => "info",
        2 => "debug",
        _ => "trace",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(level));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Bench(a) => bench::run(&a),
        Command::Fuse(a) => fuse::run(&a),
        Command::Info(a) => info::run(&a),
        Command::Eval(a) => eval::run(&a),
        Command::Calibrate(a) => calibrate::run(&a),
        Command::Simulate(a) => simulate::run(&a),
        Command::ConvertWeights(a) => convert_weights::run(&a),
        Command::Reconstruct(a) => reconstruct::run(&a),
        Command::Export(a) => export::run(&a),
        Command::Convert(a) => convert::run(&a),
    }
}
