//! `polfuse reconstruct`: polarization from the events of a recording with E2P (dense or sparse) or the
//! Polarization FireNet baseline, streamed to .npy stacks.

use super::checkpoint_args::{Checkpoint, CheckpointArgs};
use super::e2p_args::E2pArgs;
use super::reader_args::ReaderArgs;
use crate::reconstruct::Reconstructor;
use anyhow::Context;
use clap::{Args, ValueEnum};
use polfuse_e2p::nets::firenet::PolarizationFireNet;
use polfuse_fusion::background_activity::BackgroundActivityFilter;
use polfuse_io::format::Recording;
use polfuse_io::output::atomic::AtomicFile;
use polfuse_io::output::npy::NpyWriter;
use polfuse_io::window::{Position, WindowSpec, Windows};
use polfuse_io::EventBatch;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Method {
    /// E2P V16 or E2PSC (Mei et al., CVPR 2023).
    E2p,
    /// Polarization FireNet: FireNet per polarizer channel, then Stokes (needs --weights).
    Firenet,
}

/// Arguments of `polfuse reconstruct`.
#[derive(Debug, Args)]
pub struct ReconstructArgs {
    /// Recording (default: the embedded sample).
    pub file: Option<PathBuf>,
    /// Output folder: intensity.npy, aolp.npy (radians), dolp.npy (F x H/2 x W/2 float32),
    /// windows.csv and settings.json (what made them), each written atomically.
    #[arg(long, short)]
    pub out: PathBuf,
    #[arg(long, value_enum, default_value_t = Method::E2p)]
    pub method: Method,
    /// Windows: <N>ms, <N>us, <N>ev or between-frames.
    #[arg(long, default_value = "50ms", allow_hyphen_values = true)]
    pub window: WindowSpec,
    /// With between-frames windows: leave out the last window, the events after the last frame (which
    /// no frame closes), so that the windows are upstream's, one per frame.
    #[arg(long)]
    pub no_trailing_window: bool,
    #[command(flatten)]
    pub e2p: E2pArgs,
    /// Start a new sequence (reset the recurrent state) every this many windows; 0 = never.
    #[arg(long, default_value_t = 0)]
    pub reset_every: usize,
    /// Stop after this many seconds of recording.
    #[arg(long, allow_negative_numbers = true, value_parser = super::values::positive)]
    pub seconds: Option<f64>,
    /// Background-activity filter on each window's events before the network: an event counts when
    /// two of its 24 neighbours (5x5) fired events of the same polarity within this many ms (sensor
    /// noise is isolated). The windows are cut from all events. Off by default.
    #[arg(long, value_name = "MS", allow_negative_numbers = true, value_parser = super::values::positive)]
    pub noise_filter_ms: Option<f64>,
    #[command(flatten)]
    pub reader: ReaderArgs,
    /// Checkpoints (windows of every kind resume exactly where they stopped).
    #[command(flatten)]
    pub checkpoint: CheckpointArgs,
}

/// Runs `polfuse reconstruct`.
pub fn run(args: &ReconstructArgs) -> anyhow::Result<()> {
    let outputs = super::out_dir::Outputs::reconstruct();
    outputs.prepare(&args.out, args.checkpoint.resume, args.checkpoint.overwrite)?;
    let reader = args.reader.open(args.file.as_deref())?;
    let mut rec = Recording::new(reader);
    let info = rec.info().clone();
    let g = info.geometry;
    anyhow::ensure!(
        matches!(info.mosaic, polfuse_io::MosaicLayout::Polarized(_)),
        "{}: {}",
        info.path.display(),
        crate::fuse::NO_MOSAIC
    );
    anyhow::ensure!(
        g.width >= 32 && g.height >= 32,
        "{}: the networks need at least 32x32 pixels, the sensor is {}x{}",
        info.path.display(),
        g.width,
        g.height
    );
    let mut net = match args.method {
        Method::E2p => Reconstructor::e2p(args.e2p.e2p()?),
        Method::Firenet => {
            let sd = args
                .e2p
                .state_dict()?
                .context("--method firenet needs --weights (firenet_1000.pth.tar)")?;
            Reconstructor::firenet(PolarizationFireNet::with_kernels(
                &sd,
                info.mosaic,
                g,
                args.e2p.kernels()?,
            )?)
        }
    };
    let noise_filter_us = args.noise_filter_ms.map(|ms| (ms * 1000.0).round().max(1.0) as i64);
    let mut noise = noise_filter_us.map(|us| BackgroundActivityFilter::new(g, us));
    let mut denoised = EventBatch::new();
    std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    crate::settings::write(
        &args.out,
        "reconstruct",
        &info,
        serde_json::json!({
            "method": format!("{:?}", args.method).to_lowercase(),
            "window": args.window.to_string(),
            "trailing_window": !args.no_trailing_window,
            "reset_every": args.reset_every,
            "seconds": args.seconds,
            "noise_filter_us": noise_filter_us,
            "network": crate::settings::NetworkSettings::from(&args.e2p),
        }),
    )?;
    let (mw, mh) = (g.width as usize / 2, g.height as usize / 2);
    let checkpoint = Checkpoint::new(
        &args.checkpoint,
        &args.out,
        ".reconstruct-checkpoint",
        &info.path,
        (
            args.method,
            args.window,
            args.no_trailing_window,
            &args.e2p,
            args.reset_every,
            args.seconds,
            noise_filter_us,
            &args.reader,
            // What the checkpoint holds; a checkpoint of another layout is refused, not misread.
            "window-position-csv-length-noise-v4",
        ),
    );
    let (mut t_end, mut csv_len) = (None, None);
    let (mut n, mut computed, mut total, started) = (0usize, 0usize, 0usize, Instant::now());
    let mut resume_at = None;
    if let Some(bytes) = checkpoint.saved()? {
        let mut r = checkpoint.reader(&bytes)?;
        n = r.u64()? as usize;
        let at = Position::load(&mut r)?;
        t_end = Some(r.i64()?);
        (computed, total) = (r.u64()? as usize, r.u64()? as usize);
        csv_len = Some(r.u64()?);
        net.restore(&mut r)?; // snapshot errors name the file and the offset
        if let Some(f) = &mut noise {
            f.restore(&mut r)?;
        }
        eprintln!("resuming after window {n} ({:.3} s)", at.t as f64 * 1e-6);
        resume_at = Some(at);
    }
    let mut stacks = Vec::with_capacity(3);
    for name in ["intensity", "aolp", "dolp"] {
        let path = args.out.join(format!("{name}.npy"));
        stacks.push(NpyWriter::resumable(&path, mh, mw, resume_at.map(|_| n as u64))?);
    }
    // Rows are appended as they come (a checkpoint records the length), not rewritten at each one.
    let mut csv = AtomicFile::resumable(
        &args.out.join("windows.csv"),
        csv_len,
        b"index,t_start_us,t_end_us,events,tiles_computed,tiles_total\n",
    )?;
    let span = super::progress::span(&args.reader, args.file.as_deref());
    let t0 = span.map(|s| s.0);
    let windows_total = match args.window {
        WindowSpec::Duration(us) => super::progress::steps(span, args.seconds, us),
        _ => None,
    };
    let bar = super::progress::bar(windows_total);
    let made_before = n;
    let mut windows = match resume_at {
        Some(at) => Windows::resume(&mut rec, args.window, &at)?,
        None => Windows::new(&mut rec, args.window)?,
    };
    let mut failure = None;
    while let Some(w) = windows.next() {
        let w = match w {
            Ok(w) => w,
            Err(e) => {
                failure = Some(e);
                break;
            }
        };
        let end = *t_end.get_or_insert_with(|| args.seconds.map_or(i64::MAX, |s| w.t_start + (s * 1e6) as i64));
        if w.t_start >= end {
            break;
        }
        // The trailing window is the only between-frames window that no frame closes.
        if args.no_trailing_window && args.window == WindowSpec::BetweenFrames && w.frames.is_empty() {
            break;
        }
        if args.reset_every > 0 && n > 0 && n % args.reset_every == 0 {
            net.reset();
        }
        let events = match &mut noise {
            Some(f) => {
                denoised.clear();
                f.filter_into(&w.events, &mut denoised);
                &denoised
            }
            None => &w.events,
        };
        let r = net.step(events, g)?;
        for (s, img) in stacks
            .iter_mut()
            .zip([&r.image.intensity, &r.image.aolp, &r.image.dolp])
        {
            s.push(img)?;
        }
        csv.write_all(
            format!(
                "{},{},{},{},{},{}\n",
                w.index,
                w.t_start,
                w.t_end,
                w.events.len(),
                r.tiles.0,
                r.tiles.1
            )
            .as_bytes(),
        )?;
        (n, computed, total) = (n + 1, computed + r.tiles.0, total + r.tiles.1);
        // Time from the start of the recording (jAER's timestamps are absolute).
        let t = (w.t_end - t0.unwrap_or(w.t_end.min(0))) as f64 * 1e-6;
        if windows_total.is_some() {
            bar.set_position(n as u64);
            bar.set_message(format!("windows, up to {t:.2} s"));
        } else {
            bar.set_message(format!("{n} windows, up to {t:.2} s"));
            bar.tick();
        }
        if checkpoint.due(n) {
            for s in stacks.iter_mut() {
                s.sync()?;
            }
            let mut snap = checkpoint.writer();
            snap.u64(n as u64);
            windows.position().save(&mut snap);
            snap.i64(end);
            snap.u64(computed as u64);
            snap.u64(total as u64);
            snap.u64(csv.sync()?);
            net.save(&mut snap);
            if let Some(f) = &noise {
                f.save(&mut snap);
            }
            checkpoint.save(snap, n)?;
        }
        checkpoint.abort_if_asked(n);
    }
    bar.finish_and_clear();
    // The windows made before bad input are good: keep them, then report where it stopped.
    if n > 0 {
        for s in stacks {
            s.finish()?;
        }
        csv.commit()?;
        checkpoint.remove();
    } else {
        for s in stacks {
            s.discard();
        }
        csv.discard();
        outputs.clean(&args.out);
    }
    if let Some(e) = failure {
        return Err(anyhow::Error::new(e).context(super::out_dir::stopped(&info.path, n, "window", &args.out)));
    }
    anyhow::ensure!(
        n > 0,
        "{}: no window: the recording (or --seconds of it) holds fewer events than one {} window",
        info.path.display(),
        args.window
    );
    let n_new = n - made_before;
    let secs = started.elapsed().as_secs_f64();
    println!(
        "{}: {n} windows -> {} ({mw}x{mh}); {:.1} ms per window; {:.1} % of tiles computed",
        info.path.display(),
        args.out.display(),
        secs * 1e3 / n_new.max(1) as f64,
        100.0 * computed as f64 / total.max(1) as f64
    );
    if let Some(f) = &noise {
        let (passed, dropped) = f.counts();
        println!(
            "noise filter: {dropped} of {} events dropped ({:.1} %) before the network",
            passed + dropped,
            100.0 * dropped as f64 / (passed + dropped).max(1) as f64
        );
    }
    super::print_how_to_look(&args.out);
    Ok(())
}
