//! `polfuse fuse`: offline fusion of a recording with the frame baseline, the complementary filter, E2P
//! and the arbiter, read out on a regular time grid and streamed to one .npy stack per method and
//! quantity.

use super::arbiter_args::ArbiterArgs;
use super::checkpoint_args::{Checkpoint, CheckpointArgs};
use super::e2p_args::{E2pArgs, FireNetArgs};
use super::filter_args::FilterArgs;
use super::reader_args::ReaderArgs;
use crate::fuse::{Fuser, FuserConfig, GridState, Method, Readouts};
use anyhow::Context;
use clap::Args;
use polfuse_io::format::Recording;
use polfuse_io::output::atomic::AtomicFile;
use polfuse_io::output::npy::NpyWriter;
use polfuse_io::window::WindowSpec;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `polfuse fuse`.
#[derive(Debug, Args)]
pub struct FuseArgs {
    /// Recording (default: the embedded sample).
    pub file: Option<PathBuf>,
    /// Output folder: METHOD/intensity.npy, METHOD/aolp.npy (radians), METHOD/dolp.npy (F x H/2 x W/2
    /// float32) for each method, arbiter/weight.npy (E2P's weight) with the arbiter, readouts.csv and
    /// settings.json (what made them, calibrated thresholds included); each file written atomically.
    #[arg(long, short)]
    pub out: PathBuf,
    /// Methods, comma-separated: frames, cf, e2p, arbiter, firenet (with --firenet-weights).
    #[arg(long, value_delimiter = ',', default_value = "frames,cf,e2p,arbiter")]
    pub method: Vec<Method>,
    /// Readout interval (<N>ms or <N>us), or `frames`: at every frame's timestamp, before the frame is
    /// taken (each method predicts it; E2P on the events between frames). E2P takes one step per
    /// readout on the events since the last.
    #[arg(long, default_value = "50ms", allow_hyphen_values = true)]
    pub every: WindowSpec,
    /// The grid's origin, µs: readouts at this time plus whole multiples of --every (those at or after
    /// the recording's first item). Without it the grid starts at the first item: the first readout is
    /// one interval after it, so that every readout has a full interval of events behind it.
    #[arg(long = "start", value_name = "US", allow_negative_numbers = true)]
    pub start_us: Option<i64>,
    /// Read out at the times in this file instead (µs, one per line, increasing; the first field of a
    /// CSV line; `#` comments and a header line are skipped), each before anything at its time.
    #[arg(long, value_name = "FILE")]
    pub at: Option<PathBuf>,
    /// Stop after this many seconds of recording.
    #[arg(long, allow_negative_numbers = true, value_parser = super::values::positive)]
    pub seconds: Option<f64>,
    /// Background-activity filter for E2P, FireNet and the arbiter's activity: an event counts when
    /// two of its 24 neighbours (5x5) fired events of the same polarity within this many ms (sensor
    /// noise is isolated and takes either sign); the filter sees every event. Calibrated hot pixels are
    /// dropped too. `auto` takes the window from the noise rate the calibration measured (0.03 s /
    /// rate, 2 to 100 ms: a still pixel's noise then passes about 5 % of the time). Off by default.
    #[arg(long, value_name = "MS|auto", allow_negative_numbers = true, value_parser = noise_window)]
    pub noise_filter_ms: Option<NoiseWindow>,
    #[command(flatten)]
    pub arbiter: ArbiterArgs,
    #[command(flatten)]
    pub filter: FilterArgs,
    #[command(flatten)]
    pub e2p: E2pArgs,
    #[command(flatten)]
    pub firenet: FireNetArgs,
    #[command(flatten)]
    pub reader: ReaderArgs,
    #[command(flatten)]
    pub checkpoint: CheckpointArgs,
}

/// What a fuse run is made of, from its arguments (shared by the CLI and the Python bindings, so that
/// both compute the same).
pub struct Setup {
    /// The methods asked for, each once, in the order given.
    pub methods: Vec<Method>,
    /// When the methods are read out.
    pub readouts: Readouts,
    pub reader: Box<dyn polfuse_io::RecordingReader>,
    pub info: polfuse_io::RecordingInfo,
    pub fuser: Fuser,
    /// What settings.json records of the filter (None when no method runs it).
    pub filter_settings: Option<crate::settings::FilterSettings>,
    pub noise_filter_us: Option<i64>,
}

/// Opens the recording and builds the fuser that `args` ask for (thresholds calibrated on a first pass
/// with `--thresholds auto`).
pub fn setup(args: &FuseArgs) -> anyhow::Result<Setup> {
    let readouts = readouts(args)?;
    let reader = args.reader.open(args.file.as_deref())?;
    let info = reader.info().clone();
    let cf = args
        .filter
        .config_for(info.mosaic, || args.reader.open(args.file.as_deref()))?;
    let filter_settings = args
        .method
        .iter()
        .any(|m| m.needs_filter())
        .then(|| crate::settings::FilterSettings::from(&cf));
    let (fuser, methods, noise_filter_us) =
        build_fuser(args, info.geometry, info.mosaic, cf).with_context(|| info.path.display().to_string())?;
    Ok(Setup {
        methods,
        readouts,
        reader,
        info,
        fuser,
        filter_settings,
        noise_filter_us,
    })
}

/// When `args` ask to read out: `--at FILE`, else `--every`.
fn readouts(args: &FuseArgs) -> anyhow::Result<Readouts> {
    let Some(p) = &args.at else {
        return match (Readouts::from_spec(args.every)?, args.start_us) {
            (Readouts::Every { every_us, .. }, start_us) => Ok(Readouts::Every { every_us, start_us }),
            (_, Some(_)) => {
                anyhow::bail!("--start sets the origin of a duration grid (--every 50ms), not of --every frames")
            }
            (r, None) => Ok(r),
        };
    };
    anyhow::ensure!(
        args.start_us.is_none(),
        "--start sets the origin of a duration grid, not of --at"
    );
    let text = std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?;
    let mut times = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let field = line.split([',', ' ', '\t']).find(|f| !f.is_empty()).unwrap_or("");
        if field.is_empty() || field.starts_with('#') {
            continue;
        }
        match field.parse::<i64>() {
            Ok(t) => times.push(t),
            Err(_) if times.is_empty() && k == 0 => {} // a header
            Err(_) => anyhow::bail!(
                "{} line {}: expected a time in µs (an integer), found '{field}'",
                p.display(),
                k + 1
            ),
        }
    }
    anyhow::ensure!(!times.is_empty(), "{}: no readout time in it", p.display());
    if let Some(k) = (1..times.len()).find(|&k| times[k] <= times[k - 1]) {
        anyhow::bail!(
            "{}: readout times must increase: {} after {}",
            p.display(),
            times[k],
            times[k - 1]
        );
    }
    Ok(Readouts::At(times.into()))
}

/// `--noise-filter-ms`: a window in ms, or `auto`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NoiseWindow {
    /// This many ms.
    Ms(f64),
    /// From the calibrated noise rate ([`auto_noise_window_us`]).
    Auto,
}

fn noise_window(s: &str) -> Result<NoiseWindow, String> {
    if s == "auto" {
        return Ok(NoiseWindow::Auto);
    }
    super::values::positive(s).map(NoiseWindow::Ms)
}

/// The noise filter's window for a noise rate of `rate_hz` per pixel: a still pixel's noise event
/// finds two of 24 same-polarity neighbours within W with probability P(Poisson(λ) ≥ 2), λ =
/// 24·(rate/2)·W, about 5 % at λ = 0.36, W = 0.03 s / rate; kept within 2 to 100 ms.
pub fn auto_noise_window_us(rate_hz: f64) -> i64 {
    let w = if rate_hz > 0.0 { 0.03 / rate_hz } else { f64::INFINITY };
    (w.clamp(2e-3, 100e-3) * 1e6).round() as i64
}

/// The fuser that `args` ask for on a sensor of `geometry` and `mosaic`, with the filter settings `cf`;
/// also the methods (each once, in the order given) and the noise filter's window (µs).
pub fn build_fuser(
    args: &FuseArgs,
    geometry: polfuse_io::SensorGeometry,
    mosaic: polfuse_io::MosaicLayout,
    cf: polfuse_fusion::CfConfig,
) -> anyhow::Result<(Fuser, Vec<Method>, Option<i64>)> {
    let mut methods: Vec<Method> = Vec::new();
    for m in &args.method {
        if !methods.contains(m) {
            methods.push(*m);
        }
    }
    let needs_net = methods.iter().any(|m| m.needs_network());
    let net = if needs_net { Some(args.e2p.e2p()?) } else { None };
    let firenet = if methods.contains(&Method::FireNet) {
        args.firenet.load(mosaic, geometry, args.e2p.kernels()?)?
    } else {
        None
    };
    let noise_filter_us = match args.noise_filter_ms {
        None => None,
        Some(NoiseWindow::Ms(ms)) => Some((ms * 1000.0).round().max(1.0) as i64),
        Some(NoiseWindow::Auto) => {
            let rate = cf.thresholds.noise_rate_hz.context(
                "--noise-filter-ms auto needs the noise rate a calibration measures: --thresholds auto (the \
                 default) or a JSON file from `polfuse calibrate`",
            )?;
            let window = auto_noise_window_us(rate);
            tracing::info!("noise rate {rate:.3} Hz per pixel: noise filter window {} µs", window);
            Some(window)
        }
    };
    let config = FuserConfig {
        methods: methods.clone(),
        filter: cf,
        arbiter: args.arbiter.config(),
        e2p: net,
        firenet,
        noise_window_us: noise_filter_us,
        e2p_mask: args.arbiter.e2p_mask(),
    };
    let fuser = Fuser::new(geometry, mosaic, config)?;
    Ok((fuser, methods, noise_filter_us))
}

/// Runs `polfuse fuse`.
pub fn run(args: &FuseArgs) -> anyhow::Result<()> {
    // Refused before the output folder is touched.
    readouts(args)?;
    let outputs = super::out_dir::Outputs::fuse();
    outputs.prepare(&args.out, args.checkpoint.resume, args.checkpoint.overwrite)?;
    let Setup {
        methods,
        readouts,
        reader,
        info,
        mut fuser,
        filter_settings,
        noise_filter_us,
    } = setup(args)?;
    let g = info.geometry;
    let needs_net = methods.iter().any(|m| m.needs_network());
    let (mw, mh) = (g.width as usize / 2, g.height as usize / 2);
    let checkpoint = Checkpoint::new(
        &args.checkpoint,
        &args.out,
        ".fuse-checkpoint",
        &info.path,
        (
            &methods,
            &readouts,
            args.seconds,
            &args.arbiter,
            &args.filter,
            &args.e2p,
            &args.firenet,
            &args.reader,
            noise_filter_us,
            // What the checkpoint holds; a checkpoint of another layout is refused, not misread.
            "csv-length-v2",
        ),
    );
    let (mut resume, mut csv_len) = (None, None);
    if let Some(bytes) = checkpoint.saved()? {
        let mut r = checkpoint.reader(&bytes)?;
        let state = GridState::restore(&mut r)?;
        csv_len = Some(r.u64()?);
        fuser.restore(&mut r)?; // snapshot errors name the file and the offset
        resume = Some(state);
    }
    let after = resume.map(|g| g.written as u64);
    std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    crate::settings::write(
        &args.out,
        "fuse",
        &info,
        serde_json::json!({
            "methods": methods.iter().map(|m| m.name()).collect::<Vec<_>>(),
            "every_us": match &readouts {
                Readouts::Every { every_us, .. } => Some(*every_us),
                _ => None,
            },
            "readouts": match &readouts {
                Readouts::Every { start_us: None, .. } => "grid from the first item".to_string(),
                Readouts::Every { start_us: Some(s), .. } => format!("grid through {s} µs"),
                Readouts::AtFrames => "at every frame, before it is taken".to_string(),
                Readouts::At(t) => format!("at the {} times of {}", t.len(), args.at.as_ref().expect("--at").display()),
            },
            "seconds": args.seconds,
            "noise_filter_us": noise_filter_us,
            "filter": filter_settings,
            "arbiter": methods.contains(&Method::Arbiter).then(|| crate::settings::ArbiterSettings {
                e2p_mask: args.arbiter.e2p_mask(),
                ..crate::settings::ArbiterSettings::from(&args.arbiter.config())
            }),
            "e2p": needs_net.then(|| crate::settings::NetworkSettings::from(&args.e2p)),
            "firenet_weights": args.firenet.firenet_weights.as_ref().map(|p| p.display().to_string()),
        }),
    )?;
    let mut stacks = Vec::new();
    for m in &methods {
        let dir = args.out.join(m.name());
        std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
        for q in ["intensity", "aolp", "dolp"] {
            let path = dir.join(format!("{q}.npy"));
            stacks.push(NpyWriter::resumable(&path, mh, mw, after)?);
        }
    }
    if let Some(g) = resume {
        eprintln!("resuming after readout {} ({:.3} s)", g.written, g.at as f64 * 1e-6);
    }
    // The arbiter's weights, beside its estimate: E2P's (weight.npy, what the viewer shows) and every
    // candidate's (weight_frames.npy, weight_cf.npy, weight_e2p.npy, weight_firenet.npy).
    let mut weight_stack = methods
        .contains(&Method::Arbiter)
        .then(|| NpyWriter::resumable(&args.out.join("arbiter/weight.npy"), mh, mw, after))
        .transpose()?;
    let mut candidate_stacks = Vec::new();
    for c in fuser.arbiter_candidates() {
        let path = args.out.join(format!("arbiter/weight_{}.npy", c.name()));
        candidate_stacks.push(NpyWriter::resumable(&path, mh, mw, after)?);
    }
    // Rows are appended as they come (a checkpoint records the length), not rewritten at each one.
    let mut csv = AtomicFile::resumable(
        &args.out.join("readouts.csv"),
        csv_len,
        b"index,t_us,events,tiles_computed,tiles_total\n",
    )?;
    let mut written = resume.map_or(0, |g| g.written);
    let span = super::progress::span(&args.reader, args.file.as_deref());
    let t0 = span.map(|s| s.0);
    let steps = match &readouts {
        Readouts::Every { every_us, .. } => super::progress::steps(span, args.seconds, *every_us),
        Readouts::AtFrames => None,
        Readouts::At(t) => Some(t.len() as u64),
    };
    let bar = super::progress::bar(steps);
    let started = Instant::now();
    let mut rec = Recording::new(reader);
    // A due checkpoint waits for a readout after which a resume is exact (the E2P mask's next
    // exploring step; at once without the mask).
    let mut checkpoint_wanted = false;
    let run: anyhow::Result<usize> = crate::fuse::run(
        &mut rec,
        &mut fuser,
        readouts.clone(),
        args.seconds,
        resume,
        |r, fuser, state| {
            for ((_, img), s) in r.images.iter().zip(stacks.chunks_mut(3)) {
                s[0].push(&img.intensity)?;
                s[1].push(&img.aolp)?;
                s[2].push(&img.dolp)?;
            }
            if let (Some(s), Some(w)) = (&mut weight_stack, &r.arbiter_weights) {
                s.push(w)?;
            }
            if let Some(w) = &r.candidate_weights {
                for (s, plane) in candidate_stacks.iter_mut().zip(w.chunks_exact(mw * mh)) {
                    s.push(plane)?;
                }
            }
            csv.write_all(format!("{},{},{},{},{}\n", r.index, r.t_us, r.events, r.tiles.0, r.tiles.1).as_bytes())?;
            written = state.written;
            // Time from the start of the recording (jAER's timestamps are absolute).
            let t = (r.t_us - t0.unwrap_or(r.t_us.min(0))) as f64 * 1e-6;
            bar.set_position(r.index as u64 + 1);
            bar.set_message(format!("readouts, up to {t:.2} s"));
            checkpoint_wanted |= checkpoint.due(state.written);
            if checkpoint_wanted && fuser.resumes_exactly_here() {
                checkpoint_wanted = false;
                for s in stacks
                    .iter_mut()
                    .chain(weight_stack.as_mut())
                    .chain(candidate_stacks.iter_mut())
                {
                    s.sync()?;
                }
                let mut w = checkpoint.writer();
                state.save(&mut w);
                w.u64(csv.sync()?);
                fuser.save(&mut w);
                checkpoint.save(w, state.written)?;
            }
            checkpoint.abort_if_asked(state.written);
            Ok(())
        },
    );
    bar.finish_and_clear();
    // Whatever happened, the readouts made so far are good: keep them.
    if written > 0 {
        for s in stacks.into_iter().chain(weight_stack).chain(candidate_stacks) {
            s.finish()?;
        }
        csv.commit()?;
        checkpoint.remove();
    } else {
        for s in stacks.into_iter().chain(weight_stack).chain(candidate_stacks) {
            s.discard();
        }
        csv.discard();
        outputs.clean(&args.out);
    }
    if let Err(e) = run {
        return Err(e.context(super::out_dir::stopped(&info.path, written, "readout", &args.out)));
    }
    anyhow::ensure!(
        written > 0,
        "{}: no readout{}",
        info.path.display(),
        if fuser.needs_frames() && !fuser.has_frame() {
            " (no APS frame for frames, cf and arbiter: try --method e2p)"
        } else {
            ""
        }
    );
    println!(
        "{}: {written} readouts {} -> {} ({}; {mw}x{mh}); {:.1} ms per readout",
        info.path.display(),
        match &readouts {
            Readouts::Every { every_us, .. } => format!("every {:.1} ms", *every_us as f64 / 1e3),
            Readouts::AtFrames => "at the frames".to_string(),
            Readouts::At(_) => "at the given times".to_string(),
        },
        args.out.display(),
        methods.iter().map(|m| m.name()).collect::<Vec<_>>().join(", "),
        started.elapsed().as_secs_f64() * 1e3 / (written - resume.map_or(0, |g| g.written)).max(1) as f64
    );
    if let Some((passed, dropped)) = fuser.noise_counts() {
        println!(
            "noise filter: {dropped} of {} events dropped ({:.1} %, {} hot pixels among them) before E2P, \
             FireNet and the arbiter",
            passed + dropped,
            100.0 * dropped as f64 / (passed + dropped).max(1) as f64,
            fuser.hot_pixel_count()
        );
    }
    super::print_how_to_look(&args.out);
    Ok(())
}
