//! `polfuse-app`: the polfuse viewer. It shows the frame baseline, the complementary filter, E2P and
//! the arbiter side by side (intensity, AoLP, DoLP), either fusing a recording live (the embedded
//! sample by default) or browsing a `polfuse fuse` output folder.
// The argument definitions' doc comments are clap's --help text: `<N>ms` there is literal, not HTML.
#![allow(rustdoc::invalid_html_tags)]

mod live;
mod render;
mod timeline;
mod viewer;

use clap::Parser;
use polfuse::cli::e2p_args::{E2pArgs, FireNetArgs};
use polfuse::cli::filter_args::FilterArgs;
use polfuse::cli::reader_args::ReaderArgs;
use polfuse_io::window::WindowSpec;
use std::path::PathBuf;

/// polfuse viewer: frames, complementary filter, E2P and arbiter side by side.
#[derive(Debug, Parser)]
#[command(name = "polfuse-app", version, about)]
struct Args {
    /// A recording to fuse live (default: the embedded sample), or a folder written by `polfuse fuse`.
    source: Option<PathBuf>,
    /// Live: readout interval (<N>ms or <N>us).
    #[arg(long, default_value = "50ms")]
    every: WindowSpec,
    /// Live: readouts kept for browsing (the oldest are dropped beyond; about 1 MB each).
    #[arg(long, default_value_t = 1200)]
    keep: usize,
    #[command(flatten)]
    e2p: E2pArgs,
    #[command(flatten)]
    firenet: FireNetArgs,
    #[command(flatten)]
    reader: ReaderArgs,
    /// Live: the complementary filter's settings, as for `polfuse fuse`.
    #[command(flatten)]
    filter: FilterArgs,
}

/// Expected failures (no display, a folder that is not a `fuse` output) end in one line, not in a
/// backtrace, whatever RUST_BACKTRACE says.
fn main() -> std::process::ExitCode {
    match run() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run() -> anyhow::Result<()> {
    let args = Args::parse();
    let folder = args
        .source
        .as_ref()
        .filter(|p| p.join("readouts.csv").is_file())
        .cloned();
    let title = args
        .source
        .as_ref()
        .map_or("embedded sample".to_string(), |p| p.display().to_string());
    let native = eframe::NativeOptions {
        viewport: eframe::egui::ViewportBuilder::default()
            .with_title(format!("polfuse: {title}"))
            .with_inner_size([1200.0, 900.0]),
        ..Default::default()
    };
    let timeline = match &folder {
        Some(dir) => Some(timeline::Timeline::load_folder(dir)?),
        None => None,
    };
    let WindowSpec::Duration(every_us) = args.every else {
        anyhow::bail!("--every must be a duration such as 50ms");
    };
    eframe::run_native(
        "polfuse",
        native,
        Box::new(move |cc| {
            let (timeline, live) = match timeline {
                Some(t) => (t, None),
                None => {
                    let ctx = cc.egui_ctx.clone();
                    let rx = live::start(
                        args.source,
                        args.reader,
                        args.e2p,
                        args.firenet,
                        args.filter,
                        every_us,
                        move || ctx.request_repaint(),
                    );
                    (timeline::Timeline::new(args.keep), Some(rx))
                }
            };
            Ok(Box::new(viewer::Viewer::new(title, timeline, live)))
        }),
    )
    .map_err(|e| anyhow::anyhow!("cannot open the window: {e}"))
}
