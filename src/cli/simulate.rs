//! `polfuse simulate`: PDAVIS recordings with exact ground truth.

use anyhow::Context;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use polfuse_io::format::aedat4::{Aedat4Writer, WriterOptions};
use polfuse_io::format::e2pd::E2pdWriter;
use polfuse_io::{Item, MosaicLayout, SensorGeometry};
use polfuse_sim::presets::{IMAGE_FAMILIES, RANDOM_FAMILIES};
use polfuse_sim::{preset, SimConfig, Simulator, PRESETS};
use std::path::PathBuf;

/// Arguments of `polfuse simulate`.
#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// Scene preset (see --list), or image:PATH / dark-pan:PATH over a raw IMX250MZR-layout
    /// polarization mosaic.
    #[arg(long, default_value = "mixed")]
    pub scene: String,
    /// Simulated duration in seconds.
    #[arg(long, default_value_t = 2.0, allow_negative_numbers = true, value_parser = super::values::positive)]
    pub seconds: f64,
    /// Seed of the scene and the sensor (the same seed gives the same bytes).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output: .aedat4 (events and frames, streamed) or .h5 (E2PD layout with ground truth).
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    /// Ground truth also every this many milliseconds (E2PD output keeps the frame-time samples).
    #[arg(long, allow_negative_numbers = true, value_parser = super::values::positive)]
    pub truth_every_ms: Option<f64>,
    /// Polarizer extinction ratio (default: ideal polarizers).
    #[arg(long)]
    pub extinction_ratio: Option<f64>,
    /// Sensor noise: shot-noise events per pixel and second (default: the preset's).
    #[arg(long, value_parser = super::values::non_negative)]
    pub shot_noise_hz: Option<f64>,
    /// Sensor noise: leak events per pixel and second (default: the preset's).
    #[arg(long, value_parser = super::values::non_negative)]
    pub leak_hz: Option<f64>,
    /// Sensor noise: the share of hot pixels, each firing ON events at 100 Hz (default: the preset's).
    #[arg(long, value_parser = super::values::non_negative)]
    pub hot_pixel_fraction: Option<f64>,
    /// AEDAT 4 packet compression: lz4, zstd or none.
    #[arg(long, default_value = "lz4")]
    pub compression: String,
    /// List the presets and exit.
    #[arg(long)]
    pub list: bool,
}

/// Runs `polfuse simulate`.
pub fn run(args: &SimulateArgs) -> anyhow::Result<()> {
    if args.list {
        for (name, d) in PRESETS.iter().chain(RANDOM_FAMILIES).chain(IMAGE_FAMILIES) {
            println!("{name:<18} {d}");
        }
        return Ok(());
    }
    let out = args.out.clone().context("--out FILE is required (or --list)")?;
    anyhow::ensure!(
        args.seconds > 0.0 && args.seconds.is_finite(),
        "--seconds must be positive"
    );
    let g = SensorGeometry::DAVIS346;
    let p = preset(&args.scene, args.seed, g)?;
    let mut cfg = SimConfig {
        extinction_ratio: args.extinction_ratio,
        truth_every_us: args.truth_every_ms.map(|ms| (ms * 1000.0).round() as i64),
        ..p.sim_config(args.seed)
    };
    anyhow::ensure!(
        args.hot_pixel_fraction.is_none_or(|f| f <= 1.0),
        "--hot-pixel-fraction must be in [0, 1]"
    );
    let mut noise = String::new();
    for (flag, value, field) in [
        ("shot-noise-hz", args.shot_noise_hz, &mut cfg.dvs.shot_noise_hz),
        ("leak-hz", args.leak_hz, &mut cfg.dvs.leak_hz),
        (
            "hot-pixel-fraction",
            args.hot_pixel_fraction,
            &mut cfg.dvs.hot_pixel_fraction,
        ),
    ] {
        if let Some(v) = value {
            *field = v;
            noise.push_str(&format!(" --{flag} {v}"));
        }
    }
    let end = (args.seconds * 1e6).round() as i64;
    let mut sim = Simulator::new(p.scene.as_ref(), cfg)?;
    let bar = ProgressBar::new(end as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {percent}% of simulated time, {msg} [{elapsed} / ~{eta}]")
            .expect("static template"),
    );
    let source = format!("polfuse simulate --scene {} --seed {}{noise}", args.scene, args.seed);
    let ext = out
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    let mut events = 0u64;
    let mut progress = |t: i64, n: usize| {
        events += n as u64;
        bar.set_position(t.max(0) as u64);
        bar.set_message(format!("{events} events"));
    };
    let map = |e: polfuse_io::Error| polfuse_sim::Error::Sink(e.to_string());
    match ext.as_str() {
        "h5" | "hdf5" => {
            let mut w = E2pdWriter::new(&out, g, Some(0), &source);
            // E2PD stores truth per frame only: keep the sample the simulator emits right after each
            // frame, and do not hold the extra --truth-every-ms samples in memory.
            // Each event's cause goes into /event_label, for scoring noise filters (`polfuse info`).
            let mut last_frame = None;
            sim.run_labelled(end, &mut |item, causes| {
                match &item {
                    Item::Events(b) => {
                        progress(b.last_t().unwrap_or(0), b.len());
                        w.write_events(b).map_err(map)?;
                        w.write_event_labels(&causes.iter().map(|&c| c as u8).collect::<Vec<u8>>());
                    }
                    Item::Frame(f) => {
                        last_frame = Some(f.timestamp_us);
                        w.write_frame(f).map_err(map)?
                    }
                    Item::Truth(t) if last_frame == Some(t.timestamp_us) => w.write_truth(t).map_err(map)?,
                    Item::Truth(_) => {}
                }
                Ok(())
            })?;
            w.finish().with_context(|| format!("writing {}", out.display()))?;
        }
        "aedat4" => {
            let compression = super::compression_flag(&args.compression)?;
            let opts = WriterOptions {
                source,
                mosaic: Some(MosaicLayout::E2P),
                frame_bit_depth: Some(p.aps.bits),
                compression,
                ..Default::default()
            };
            let mut w = Aedat4Writer::create(&out, g, opts)?;
            sim.run(end, &mut |item| {
                match &item {
                    Item::Events(b) => {
                        progress(b.last_t().unwrap_or(0), b.len());
                        w.write_events(b).map_err(map)?
                    }
                    Item::Frame(f) => w.write_frame(f).map_err(map)?,
                    Item::Truth(_) => {}
                }
                Ok(())
            })?;
            w.finish().with_context(|| format!("writing {}", out.display()))?;
        }
        other => anyhow::bail!("{}: output must end in .aedat4 or .h5, not '.{other}'", out.display()),
    }
    bar.finish_and_clear();
    let s = &sim.stats;
    eprintln!(
        "{}: {} events, {} frames, {} truth samples, {} steps",
        out.display(),
        s.events,
        s.frames,
        s.truth,
        s.steps
    );
    Ok(())
}
