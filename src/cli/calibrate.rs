//! `polfuse calibrate`: contrast thresholds per polarizer channel from frame pairs and events.

use super::reader_args::ReaderArgs;
use clap::Args;
use polfuse_fusion::calibration::{CalibrationOptions, Calibrator};
use polfuse_fusion::{LogDomain, Thresholds};
use std::path::PathBuf;

/// Arguments of `polfuse calibrate`.
#[derive(Debug, Args)]
pub struct CalibrateArgs {
    /// Recording with frames and events (default: the embedded sample).
    pub file: Option<PathBuf>,
    /// Where to save the thresholds (JSON, accepted by `--thresholds FILE`).
    #[arg(short, long, default_value = "thresholds.json")]
    pub out: PathBuf,
    /// Offset of the log domain ln(DN₈ + offset) − ln(exposure_ms) the thresholds are stated in.
    #[arg(long, default_value_t = 10.0)]
    pub log_offset: f64,
    /// Also fit a threshold pair for every pixel (shrunk toward its channel), saved as a per-pixel map.
    #[arg(long)]
    pub per_pixel: bool,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub reader: ReaderArgs,
}

/// Calibrates thresholds on a whole recording (every frame pair and the events between them).
pub fn calibrate_pass(
    r: &mut dyn polfuse_io::RecordingReader,
    opts: CalibrationOptions,
) -> anyhow::Result<polfuse_fusion::calibration::Calibration> {
    calibrate_pass_with(r, opts, false)
}

/// [`calibrate_pass`], and with `tolerant` a recording that turns bad after two frames is calibrated
/// on what came before (with a warning): the pass that follows reports the error where it is, after
/// it has kept what it could.
pub fn calibrate_pass_with(
    r: &mut dyn polfuse_io::RecordingReader,
    opts: CalibrationOptions,
    tolerant: bool,
) -> anyhow::Result<polfuse_fusion::calibration::Calibration> {
    let info = r.info().clone();
    let mut cal = Calibrator::new(info.geometry, info.mosaic, opts);
    let bar = super::spinner("calibrating");
    let mut frames = 0u64;
    loop {
        let item = match r.next_item() {
            Ok(Some(item)) => item,
            Ok(None) => break,
            Err(e) if tolerant && frames >= 2 => {
                tracing::warn!("calibrating on the {frames} frames before the error: {e}");
                break;
            }
            Err(e) => return Err(e.into()),
        };
        if matches!(item, polfuse_io::Item::Frame(_)) {
            frames += 1;
            bar.set_message(format!("calibrating: {frames} frames"));
        }
        cal.feed(&item);
    }
    bar.set_message("calibrating: fitting");
    let c = cal.finish();
    bar.finish_and_clear();
    anyhow::ensure!(
        c.frame_pairs > 0,
        "{}: calibration needs at least two frames",
        info.path.display()
    );
    Ok(c)
}

/// Runs `polfuse calibrate`.
pub fn run(args: &CalibrateArgs) -> anyhow::Result<()> {
    let mut r = args.reader.open(args.file.as_deref())?;
    let info = r.info().clone();
    let domain = LogDomain {
        offset: args.log_offset,
        ..LogDomain::default()
    };
    let opts = CalibrationOptions {
        domain,
        per_pixel: args.per_pixel,
        ..Default::default()
    };
    let c = calibrate_pass(r.as_mut(), opts)?;
    let fallback = Thresholds {
        domain,
        ..Thresholds::default()
    };
    let thresholds = c.thresholds(&fallback);
    let doc =
        serde_json::json!({ "source": info.path.display().to_string(), "calibration": c, "thresholds": thresholds });
    let text = serde_json::to_string_pretty(&doc)?;
    polfuse_io::output::atomic::write_atomic(&args.out, text.as_bytes())?;
    if args.json {
        println!("{text}");
        return Ok(());
    }
    println!(
        "{} frame pairs, log domain ln(DN8 + {}) - ln(exposure_ms)",
        c.frame_pairs, args.log_offset
    );
    let fmt = |e: &Option<polfuse_fusion::calibration::Estimate>| match e {
        Some(e) => format!(
            "{:.4} ± {:.4} stat ± {:.4} sys ({} px, {} rejected)",
            e.value, e.stderr, e.systematic, e.samples, e.rejected
        ),
        None => format!(
            "too few samples (default {})",
            polfuse_fusion::thresholds::DEFAULT_THRESHOLD
        ),
    };
    println!("the filter's thresholds (frame-rate ratios of gated pairs, what its integration needs):");
    let print = |channels: &[polfuse_fusion::calibration::ChannelCalibration]| {
        for ch in channels {
            let name = ch.angle_deg.map_or("all pixels".to_string(), |a| format!("{a:>3}°"));
            println!("{name:>10}  ON {}   OFF {}", fmt(&ch.on), fmt(&ch.off));
        }
    };
    print(&c.channels);
    let s = &c.sensor;
    println!(
        "the sensor's own thresholds, in ln(DN8 + {:.2}){}:",
        s.domain.offset,
        if s.offset_fitted {
            " (offset estimated)"
        } else {
            " (the data could not tell the offset)"
        }
    );
    print(&s.channels);
    let spread = |s: &Option<polfuse_fusion::calibration::pixel::PixelSpread>| match s {
        Some(s) => format!(
            "spread {:.4} (sample noise {:.4}, {} px with samples)",
            s.sigma_pixels, s.sigma_sample, s.pixels
        ),
        None => "channel value".into(),
    };
    if args.per_pixel {
        println!("per pixel: each pixel's samples shrunk toward its channel");
        for ch in &c.channels {
            let name = ch.angle_deg.map_or("all pixels".to_string(), |a| format!("{a:>3}°"));
            println!(
                "{name:>10}  ON {}   OFF {}",
                spread(&ch.on_pixels),
                spread(&ch.off_pixels)
            );
        }
    }
    let hot = polfuse_fusion::hot_pixels::HotPixelOptions::default();
    println!(
        "hot pixels: {} (at least {} Hz and {}x their busiest neighbour; `fuse --noise-filter-ms` drops their events)",
        c.hot_pixels.len(),
        hot.min_rate_hz,
        hot.ratio
    );
    println!("saved to {}", args.out.display());
    Ok(())
}
