//! `polfuse info`: what a recording holds.

use super::reader_args::ReaderArgs;
use clap::Args;
use polfuse_fusion::background_activity::BackgroundActivityFilter;
use polfuse_fusion::calibration::{CalibrationOptions, Calibrator};
use polfuse_fusion::hot_pixels::HotPixelOptions;
use polfuse_io::format::Format;
use polfuse_io::summary::{summarize, Summary};
use polfuse_io::{Item, MosaicLayout, RecordingInfo, RecordingReader};
use polfuse_sim::dvs::EventCause;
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
    /// The background-activity filter's window for the noise estimate (and the labels' score), ms: an
    /// event without two same-polarity neighbours (5x5) within it counts as isolated, as `fuse
    /// --noise-filter-ms` drops it.
    #[arg(long, default_value_t = 5.0, value_parser = super::values::positive)]
    pub noise_filter_ms: f64,
    #[command(flatten)]
    pub reader: ReaderArgs,
}

/// A reader that also passes its events through a background-activity filter, to count the isolated
/// ones in the same pass as the summary, feeds a calibration pass (hot pixels, noise rate) and, where the
/// file labels its events (a simulation's `/event_label`), scores the filter's decisions by cause.
struct Isolated<'a> {
    inner: &'a mut dyn RecordingReader,
    filter: Option<BackgroundActivityFilter>,
    keep: Vec<bool>,
    /// A calibration pass (no threshold fits kept) for the hot pixels and the quiet pixels' noise rate.
    cal: Option<Calibrator>,
    labels: Option<Vec<u8>>,
    /// Events seen, the index of the next one's label.
    seen: usize,
    /// Per cause code (signal, shot, leak, hot): events, and those the filter kept.
    scored: [[u64; 2]; 4],
}

impl RecordingReader for Isolated<'_> {
    fn info(&self) -> &RecordingInfo {
        self.inner.info()
    }

    fn next_item(&mut self) -> polfuse_io::Result<Option<Item>> {
        let item = self.inner.next_item()?;
        if let (Some(it), Some(cal)) = (&item, &mut self.cal) {
            cal.feed(it);
        }
        if let (Some(Item::Events(b)), Some(f)) = (&item, &mut self.filter) {
            self.keep.clear();
            f.decide_into(b, &mut self.keep);
            if let Some(labels) = &self.labels {
                for (&k, &code) in self.keep.iter().zip(labels.iter().skip(self.seen)) {
                    if let Some(s) = self.scored.get_mut(code as usize) {
                        s[0] += 1;
                        s[1] += k as u64;
                    }
                }
            }
            self.seen += b.len();
        }
        Ok(item)
    }
}

/// A calibration pass that keeps no threshold samples: what `info` takes from it is the hot pixels and
/// the quiet pixels' noise rate.
fn counting_pass(g: polfuse_io::SensorGeometry, mosaic: MosaicLayout) -> Calibrator {
    let opts = CalibrationOptions {
        max_samples: 1,
        ..Default::default()
    };
    Calibrator::new(g, mosaic, opts)
}

/// The hot pixels of a recording, from a calibration pass over it.
fn hot_pixels_of(r: &mut dyn RecordingReader) -> anyhow::Result<Vec<u32>> {
    let mut cal = counting_pass(r.info().geometry, r.info().mosaic);
    while let Some(item) = r.next_item()? {
        cal.feed(&item);
    }
    Ok(cal.finish().hot_pixels)
}

/// The noise causes' (shot, leak, hot) sums of `scored`: events, and those kept.
fn noise_of(scored: &[[u64; 2]; 4]) -> [u64; 2] {
    scored[1..].iter().fold([0, 0], |a, c| [a[0] + c[0], a[1] + c[1]])
}

/// The noise filter's decisions on labelled events: per cause, (events, kept).
fn scored_json(scored: &[[u64; 2]; 4]) -> serde_json::Value {
    let mut j = serde_json::Map::new();
    for c in EventCause::ALL {
        let [n, kept] = scored[c as usize];
        j.insert(c.name().into(), serde_json::json!({"events": n, "kept": kept}));
    }
    let noise = noise_of(scored);
    j.insert(
        "noise".into(),
        serde_json::json!({"events": noise[0], "kept": noise[1]}),
    );
    serde_json::Value::Object(j)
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
    let window_us = (args.noise_filter_ms * 1000.0).round().max(1.0) as i64;
    let mut opened: Box<dyn RecordingReader> = args.reader.open(args.file.as_deref())?;
    let geometry = opened.info().geometry;
    let opened_mosaic = opened.info().mosaic;
    let labels = match (opened.info().format, args.file.as_deref()) {
        (Format::E2pd, Some(path)) => polfuse_io::format::e2pd::read_event_labels(path)?,
        _ => None,
    };
    // Labelled (a simulation): the filter is scored as `fuse` runs it after a calibration, with the hot
    // pixels that a first pass over the events finds dropped.
    let hot_first = match &labels {
        Some(_) => hot_pixels_of(args.reader.open(args.file.as_deref())?.as_mut())?,
        None => Vec::new(),
    };
    let mut reader = Isolated {
        inner: opened.as_mut(),
        filter: Some(BackgroundActivityFilter::new(geometry, window_us).with_hot_pixels(&hot_first)),
        keep: Vec::new(),
        cal: Some(counting_pass(geometry, opened_mosaic)),
        labels,
        seen: 0,
        scored: [[0; 2]; 4],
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
    let cal = reader.cal.take().expect("made above").finish();
    let hot = cal.hot_pixels;
    let scored = reader.labels.is_some().then_some(reader.scored);
    if args.json {
        let mut j = to_json(&info, &summary);
        j["isolated_events"] = serde_json::json!({
            "window_us": window_us,
            "count": noise.isolated,
            "fraction": noise.fraction,
            "rate_per_pixel_hz": noise.rate_per_pixel_hz,
        });
        j["hot_pixels"] = serde_json::json!(hot.len());
        j["noise_rate_hz"] = serde_json::json!(cal.noise_rate_hz);
        if let Some(s) = &scored {
            j["noise_filter_on_labels"] = scored_json(s);
        }
        println!("{}", serde_json::to_string_pretty(&j)?);
    } else {
        print_text(&info, &summary);
        println!(
            "noise       {} isolated events ({:.1} %, {:.3} Hz per pixel): not two neighbours within {} ms, as \
             sensor noise is (`fuse --noise-filter-ms {}` drops them before E2P)",
            noise.isolated,
            100.0 * noise.fraction,
            noise.rate_per_pixel_hz,
            args.noise_filter_ms,
            args.noise_filter_ms
        );
        match cal.noise_rate_hz {
            Some(r) => println!(
                "            {r:.3} Hz per pixel where the frames saw no change (the noise rate; `fuse \
                 --noise-filter-ms auto` takes its window from it)"
            ),
            None => println!("            no pixel where two frames saw no change: no noise rate"),
        }
        println!(
            "hot pixels  {} (at least {} Hz and {}x their busiest neighbour)",
            hot.len(),
            HotPixelOptions::default().min_rate_hz,
            HotPixelOptions::default().ratio
        );
        if let Some(s) = &scored {
            let share = |c: &[u64; 2]| 100.0 * c[1] as f64 / c[0].max(1) as f64;
            let noise = noise_of(s);
            println!(
                "labels      the {} ms filter (hot pixels dropped) keeps {:.1} % of {} signal events and {:.1} % of {} noise events \
                 (shot {:.1} %, leak {:.1} %, hot {:.1} %)",
                args.noise_filter_ms,
                share(&s[0]),
                s[0][0],
                share(&noise),
                noise[0],
                share(&s[1]),
                share(&s[2]),
                share(&s[3])
            );
        }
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
