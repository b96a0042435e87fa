//! `polfuse info`: what a recording holds.

use super::reader_args::ReaderArgs;
use clap::Args;
use polfuse_fusion::background_activity::BackgroundActivityFilter;
use polfuse_io::summary::{summarize, Summary};
use polfuse_io::{EventBatch, Item, MosaicLayout, RecordingInfo, RecordingReader};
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

/// The background-activity filter's window for the noise estimate: an event with no neighbour within
/// this long is counted as isolated (what sensor noise gives), as `fuse --noise-filter-ms 5` drops it.
const NOISE_WINDOW_US: i64 = 5_000;

/// A reader that also passes its events through a background-activity filter, to count the isolated
/// ones in the same pass as the summary.
struct Isolated<'a> {
    inner: &'a mut dyn RecordingReader,
    filter: Option<BackgroundActivityFilter>,
    scratch: EventBatch,
}

impl RecordingReader for Isolated<'_> {
    fn info(&self) -> &RecordingInfo {
        self.inner.info()
    }

    fn next_item(&mut self) -> polfuse_io::Result<Option<Item>> {
        let item = self.inner.next_item()?;
        if let (Some(Item::Events(b)), Some(f)) = (&item, &mut self.filter) {
            self.scratch.clear();
            f.filter_into(b, &mut self.scratch);
        }
        Ok(item)
    }
}

/// Isolated events: their count, their share of all events and their rate per pixel (Hz).
#[derive(Debug, Clone, Copy)]
pub struct Noise {
    pub isolated: u64,
    pub fraction: f64,
    pub rate_per_pixel_hz: f64,
}

fn noise(filter: &BackgroundActivityFilter, info: &RecordingInfo, s: &Summary) -> Noise {
    let (passed, dropped) = filter.counts();
    let seconds = s.duration_s().max(1e-6);
    Noise {
        isolated: dropped,
        fraction: dropped as f64 / (passed + dropped).max(1) as f64,
        rate_per_pixel_hz: dropped as f64 / info.geometry.pixels().max(1) as f64 / seconds,
    }
}

/// Runs `polfuse info`.
pub fn run(args: &InfoArgs) -> anyhow::Result<()> {
    let mut opened: Box<dyn RecordingReader> = args.reader.open(args.file.as_deref())?;
    let geometry = opened.info().geometry;
    let mut reader = Isolated {
        inner: opened.as_mut(),
        filter: Some(BackgroundActivityFilter::new(geometry, NOISE_WINDOW_US)),
        scratch: EventBatch::new(),
    };
    let bar = super::spinner("");
    let mut items = 0u64;
    let summary = summarize(&mut reader, |s| {
        items += 1;
        if items.is_multiple_of(64) {
            bar.set_message(format!("{} events, {} frames", s.events, s.frames));
        }
    })?;
    bar.finish_and_clear();
    let info = reader.info().clone();
    let noise = noise(reader.filter.as_ref().expect("made above"), &info, &summary);
    if args.json {
        let mut j = to_json(&info, &summary);
        j["isolated_events"] = serde_json::json!({
            "window_us": NOISE_WINDOW_US,
            "count": noise.isolated,
            "fraction": noise.fraction,
            "rate_per_pixel_hz": noise.rate_per_pixel_hz,
        });
        println!("{}", serde_json::to_string_pretty(&j)?);
    } else {
        print_text(&info, &summary);
        println!(
            "noise       {} isolated events ({:.1} %, {:.3} Hz per pixel): no neighbour within {} ms, as \
             sensor noise is (`fuse --noise-filter-ms {}` drops them before E2P)",
            noise.isolated,
            100.0 * noise.fraction,
            noise.rate_per_pixel_hz,
            NOISE_WINDOW_US / 1000,
            NOISE_WINDOW_US / 1000
        );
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
