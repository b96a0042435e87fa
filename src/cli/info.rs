//! `polfuse info`: what a recording holds.

use super::reader_args::ReaderArgs;
use clap::Args;
use polfuse_io::summary::{summarize, Summary};
use polfuse_io::{MosaicLayout, RecordingInfo, RecordingReader};
use std::path::PathBuf;

/// Arguments of `polfuse info`.
#[derive(Debug, Args)]
pub struct InfoArgs {
    /// Recording (AEDAT 2.0/3.1/4, E2PD or event_cnn_minimal HDF5, RPG folder or events.txt).
    /// Without it, the embedded sample recording is described.
    pub file: Option<PathBuf>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub reader: ReaderArgs,
}

/// Runs `polfuse info`.
pub fn run(args: &InfoArgs) -> anyhow::Result<()> {
    let mut reader: Box<dyn RecordingReader> = args.reader.open(args.file.as_deref())?;
    let bar = super::spinner("");
    let mut items = 0u64;
    let summary = summarize(reader.as_mut(), |s| {
        items += 1;
        if items.is_multiple_of(64) {
            bar.set_message(format!("{} events, {} frames", s.events, s.frames));
        }
    })?;
    bar.finish_and_clear();
    let info = reader.info().clone();
    if args.json {
        println!("{}", serde_json::to_string_pretty(&to_json(&info, &summary))?);
    } else {
        print_text(&info, &summary);
    }
    Ok(())
}

fn channel_json(mosaic: MosaicLayout, s: &Summary) -> serde_json::Value {
    match s.channel_events {
        Some(c) if mosaic != MosaicLayout::None => {
            let total = c.iter().sum::<u64>().max(1) as f64;
            serde_json::json!({
                "events": {"0": c[0], "45": c[1], "90": c[2], "135": c[3]},
                "fraction": {"0": c[0] as f64 / total, "45": c[1] as f64 / total, "90": c[2] as f64 / total, "135": c[3] as f64 / total},
            })
        }
        _ => serde_json::Value::Null,
    }
}

/// The JSON object of `info --json`.
pub fn to_json(info: &RecordingInfo, s: &Summary) -> serde_json::Value {
    serde_json::json!({
        "path": info.path.display().to_string(),
        "format": info.format.name(),
        "source": info.source,
        "size_bytes": info.size_bytes,
        "width": info.geometry.width,
        "height": info.geometry.height,
        "mosaic": info.mosaic.to_string(),
        "events": s.events,
        "on_events": s.on_events,
        "off_events": s.off_events,
        "on_fraction": if s.events > 0 { s.on_events as f64 / s.events as f64 } else { 0.0 },
        "frames": s.frames,
        "truth_samples": s.truth_samples,
        "t_start_us": s.t_start_us,
        "t_end_us": s.t_end_us,
        "duration_s": s.duration_s(),
        "frame_rate_hz": s.frame_rate_hz,
        "exposure_us": s.exposure_us,
        "frame_bit_depth": s.frame_bit_depth,
        "mean_event_rate_hz": s.mean_event_rate_hz,
        "median_event_rate_hz": s.median_event_rate_hz,
        "peak_event_rate_hz": s.peak_event_rate_hz,
        "event_rate_bin_us": polfuse_io::summary::RATE_BIN_US,
        "channels": channel_json(info.mosaic, s),
    })
}

fn print_text(info: &RecordingInfo, s: &Summary) {
    let opt = |v: Option<f64>, unit: &str| v.map_or("-".to_string(), |v| format!("{v:.3} {unit}"));
    println!("file        {}", info.path.display());
    println!(
        "format      {} ({} bytes){}",
        info.format,
        info.size_bytes,
        if info.source.is_empty() {
            String::new()
        } else {
            format!(", source {}", info.source)
        }
    );
    println!(
        "sensor      {}x{}, mosaic {}",
        info.geometry.width, info.geometry.height, info.mosaic
    );
    println!(
        "events      {} ({} ON, {} OFF, {:.1} % ON)",
        s.events,
        s.on_events,
        s.off_events,
        if s.events > 0 {
            100.0 * s.on_events as f64 / s.events as f64
        } else {
            0.0
        }
    );
    println!(
        "frames      {}{}",
        s.frames,
        s.frame_bit_depth.map_or(String::new(), |b| format!(", {b}-bit"))
    );
    if s.truth_samples > 0 {
        println!("truth       {} ground-truth samples", s.truth_samples);
    }
    match (s.t_start_us, s.t_end_us) {
        (Some(a), Some(b)) => println!("time        {a} .. {b} µs ({:.3} s)", s.duration_s()),
        _ => println!("time        (empty)"),
    }
    println!("frame rate  {}", opt(s.frame_rate_hz, "Hz"));
    println!(
        "exposure    {}",
        s.exposure_us.map_or("-".into(), |e| format!("{e} µs"))
    );
    println!(
        "event rate  mean {:.0} ev/s, median {:.0} ev/s, peak {:.0} ev/s (10 ms bins)",
        s.mean_event_rate_hz, s.median_event_rate_hz, s.peak_event_rate_hz
    );
    if let (Some(c), MosaicLayout::Polarized(_)) = (s.channel_events, info.mosaic) {
        let total = c.iter().sum::<u64>().max(1) as f64;
        println!(
            "channels    0°: {:.1} %, 45°: {:.1} %, 90°: {:.1} %, 135°: {:.1} %",
            100.0 * c[0] as f64 / total,
            100.0 * c[1] as f64 / total,
            100.0 * c[2] as f64 / total,
            100.0 * c[3] as f64 / total
        );
    }
}
