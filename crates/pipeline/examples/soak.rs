//! The soak run of `docs/reliability.md`: SECONDS of simulated PDAVIS data (a preset, simulated on the
//! fly and never stored) streamed through the noise filter, the complementary filter, E2P and the
//! arbiter, by two fusers in lockstep: one runs uninterrupted, the other is cut into chunks, each ending
//! in a checkpoint that a fresh fuser restores (what `fuse --resume` does after a kill), taken where
//! `fuse` takes them (`Fuser::resumes_exactly_here`: under the E2P mask, before an exploring step).
//! Readouts every 50 ms. It prints the events, frames and readouts, the peak resident memory (and its
//! growth after the first tenth), every non-finite or out-of-range value, and how far the resumed
//! readouts are from the uninterrupted ones, and exits non-zero when any value is bad or any resumed
//! readout is not bit-identical.
//!
//!     cargo run --release -p polfuse-pipeline --example soak -- [SECONDS] [--scene NAME] [--seed N]
//!         [--e2p dense|mask|none] [--chunk-s S]
//!
//! Defaults: 60 s of `fast-motion`, seed 7, the arbiter's E2P mask, chunks of 10 s.

use polfuse_io::output::snapshot::{SnapshotReader, SnapshotWriter};
use polfuse_io::{EventBatch, Frame, Item, MosaicLayout, SensorGeometry};
use polfuse_pipeline::fuse::{E2pMask, Fuser, FuserConfig, Method, Readout};
use polfuse_pipeline::Error;
use polfuse_sim::{preset, Simulator};
use std::time::Instant;

const READOUT_US: i64 = 50_000;
const NOISE_WINDOW_US: i64 = 20_000;

struct Args {
    seconds: f64,
    scene: String,
    seed: u64,
    e2p: String,
    chunk_s: f64,
}

fn args() -> Result<Args, String> {
    let mut a = Args {
        seconds: 60.0,
        scene: "fast-motion".into(),
        seed: 7,
        e2p: "mask".into(),
        chunk_s: 10.0,
    };
    let mut it = std::env::args().skip(1);
    while let Some(s) = it.next() {
        let mut value = |name: &str| it.next().ok_or(format!("{name} needs a value"));
        match s.as_str() {
            "--scene" => a.scene = value("--scene")?,
            "--seed" => a.seed = value("--seed")?.parse().map_err(|e| format!("--seed: {e}"))?,
            "--e2p" => a.e2p = value("--e2p")?,
            "--chunk-s" => a.chunk_s = value("--chunk-s")?.parse().map_err(|e| format!("--chunk-s: {e}"))?,
            s => a.seconds = s.parse().map_err(|e| format!("SECONDS '{s}': {e}"))?,
        }
    }
    if !["dense", "mask", "none"].contains(&a.e2p.as_str()) {
        return Err(format!("--e2p {}: expected dense, mask or none", a.e2p));
    }
    if !(a.seconds > 0.0 && a.chunk_s > 0.0) {
        return Err("SECONDS and --chunk-s must be positive".into());
    }
    Ok(a)
}

fn fuser(a: &Args) -> polfuse_pipeline::Result<Fuser> {
    let with_e2p = a.e2p != "none";
    let config = FuserConfig {
        methods: if with_e2p {
            Method::DEFAULT.to_vec()
        } else {
            vec![Method::Frames, Method::Cf]
        },
        e2p: if with_e2p {
            Some(polfuse_pipeline::reconstruct::shipped_e2p()?)
        } else {
            None
        },
        noise_window_us: Some(NOISE_WINDOW_US),
        e2p_mask: (a.e2p == "mask").then(E2pMask::default),
        ..FuserConfig::default()
    };
    Fuser::new(SensorGeometry::DAVIS346, MosaicLayout::E2P, config)
}

/// Peak and current resident memory of this process, kB (Linux).
fn rss_kb() -> (u64, u64) {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let field = |name: &str| {
        s.lines()
            .find(|l| l.starts_with(name))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse().ok())
            .unwrap_or(0)
    };
    (field("VmHWM:"), field("VmRSS:"))
}

/// What the checks found over the run.
#[derive(Default)]
struct Checks {
    readouts: u64,
    bad_values: u64,
    /// Largest |difference| between the resumed and the uninterrupted readouts, and how many values
    /// differed at all.
    resume_max_diff: f32,
    resume_differing: u64,
}

impl Checks {
    fn compare(&mut self, a: &Readout, b: &Readout) {
        self.readouts += 1;
        assert_eq!(a.images.len(), b.images.len(), "both fusers run the same methods");
        for ((ma, ia), (_, ib)) in a.images.iter().zip(&b.images) {
            for (k, (va, vb)) in [
                (&ia.intensity, &ib.intensity),
                (&ia.aolp, &ib.aolp),
                (&ia.dolp, &ib.dolp),
            ]
            .into_iter()
            .enumerate()
            {
                for (&x, &y) in va.iter().zip(vb) {
                    if x.to_bits() != y.to_bits() {
                        self.resume_differing += 1;
                        // AoLP differences modulo π (−90° and +90° are one angle).
                        let d = if k == 1 {
                            let d = (x - y).abs() % std::f32::consts::PI;
                            d.min(std::f32::consts::PI - d)
                        } else {
                            (x - y).abs()
                        };
                        self.resume_max_diff = self.resume_max_diff.max(d);
                    }
                }
            }
            let half_pi = std::f32::consts::FRAC_PI_2 + 1e-6;
            let bad = ia.intensity.iter().filter(|v| !v.is_finite()).count()
                + ia.aolp.iter().filter(|v| !(-half_pi..=half_pi).contains(*v)).count()
                + ia.dolp.iter().filter(|v| !(0.0..=1.0).contains(*v)).count();
            if bad > 0 {
                eprintln!("{} µs {}: {bad} values out of range or not finite", a.t_us, ma.name());
            }
            self.bad_values += bad as u64;
        }
    }
}

/// Two fusers fed the same stream; `resumed` is replaced by a restored copy at every chunk end.
struct Lockstep<'a> {
    a: &'a Args,
    plain: Fuser,
    resumed: Fuser,
    next_readout: i64,
    next_chunk: i64,
    checks: Checks,
    events: u64,
    frames: u64,
    resumes: u64,
}

impl Lockstep<'_> {
    fn readouts_before(&mut self, t: i64) -> polfuse_pipeline::Result<()> {
        while self.next_readout <= t {
            let r = self.next_readout;
            let (x, y) = (self.plain.readout(r, true)?, self.resumed.readout(r, true)?);
            self.checks.compare(&x, &y);
            self.next_readout += READOUT_US;
            // Where `fuse` would checkpoint: the first readout of a new chunk after which a resume
            // is exact (under the E2P mask, when its next step explores).
            if r >= self.next_chunk && self.resumed.resumes_exactly_here() {
                // A checkpoint after this readout, and a fresh fuser that resumes from it.
                let mut w = SnapshotWriter::new();
                self.resumed.save(&mut w);
                let bytes = w.into_bytes();
                let mut fresh = fuser(self.a)?;
                fresh.restore(&mut SnapshotReader::new(
                    std::path::Path::new("<soak checkpoint>"),
                    &bytes,
                )?)?;
                self.resumed = fresh;
                self.resumes += 1;
                self.next_chunk = r + (self.a.chunk_s * 1e6).round() as i64;
            }
        }
        Ok(())
    }

    fn events(&mut self, mut b: EventBatch) -> polfuse_pipeline::Result<()> {
        self.events += b.len() as u64;
        while let Some(t) = b.first_t() {
            if t >= self.next_readout {
                self.readouts_before(t)?;
            }
            let part = b.split_before(self.next_readout);
            self.plain.events(&part)?;
            self.resumed.events(&part)?;
        }
        Ok(())
    }

    fn frame(&mut self, f: Frame) -> polfuse_pipeline::Result<()> {
        self.frames += 1;
        self.readouts_before(f.timestamp_us)?;
        self.plain.frame(f.clone())?;
        self.resumed.frame(f)
    }
}

fn main() {
    let a = match args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("soak: {e}");
            std::process::exit(2);
        }
    };
    if let Err(e) = run(&a) {
        eprintln!("soak: {e}");
        std::process::exit(1);
    }
}

fn run(a: &Args) -> polfuse_pipeline::Result<()> {
    let p = preset(&a.scene, a.seed, SensorGeometry::DAVIS346)?;
    let mut sim = Simulator::new(p.scene.as_ref(), p.sim_config(a.seed))?;
    let mut ls = Lockstep {
        a,
        plain: fuser(a)?,
        resumed: fuser(a)?,
        next_readout: READOUT_US,
        next_chunk: (a.chunk_s * 1e6).round() as i64,
        checks: Checks::default(),
        events: 0,
        frames: 0,
        resumes: 0,
    };
    let end = (a.seconds * 1e6).round() as i64;
    let started = Instant::now();
    let mut rss_tenth = None;
    // Progress every tenth of the run, in whole seconds.
    let tenth = (end / 10).div_euclid(1_000_000).max(1) * 1_000_000;
    let mut t = 0;
    while t < end {
        // A second of simulation at a time, so that nothing but the fusers' state grows.
        t = (t + 1_000_000).min(end);
        let mut failed = None;
        sim.run(t, &mut |item| {
            if failed.is_some() {
                return Ok(());
            }
            let r = match item {
                Item::Events(b) => ls.events(b),
                Item::Frame(f) => ls.frame(f),
                Item::Truth(_) => Ok(()),
            };
            if let Err(e) = r {
                failed = Some(e);
            }
            Ok(())
        })?;
        if let Some(e) = failed {
            return Err(e);
        }
        if rss_tenth.is_none() && t * 10 >= end {
            rss_tenth = Some(rss_kb().1);
        }
        if t % tenth == 0 || t == end {
            let (peak, now) = rss_kb();
            eprintln!(
                "{:.0} s of data in {:.0} s: {} events, {} readouts, RSS {} MB (peak {} MB)",
                t as f64 * 1e-6,
                started.elapsed().as_secs_f64(),
                ls.events,
                ls.checks.readouts,
                now / 1024,
                peak / 1024
            );
        }
    }
    ls.readouts_before(end)?;
    let wall = started.elapsed().as_secs_f64();
    let (peak, now) = rss_kb();
    let c = &ls.checks;
    println!(
        "soak: {} s of {} (seed {}), E2P {}, noise filter {} ms, readouts every {} ms",
        a.seconds,
        a.scene,
        a.seed,
        a.e2p,
        NOISE_WINDOW_US / 1000,
        READOUT_US / 1000
    );
    println!(
        "  {} events ({:.0} per s), {} frames, {} readouts, {} resumes, in {wall:.1} s wall ({:.2} s per s of data)",
        ls.events,
        ls.events as f64 / a.seconds,
        ls.frames,
        c.readouts,
        ls.resumes,
        wall / a.seconds
    );
    println!(
        "  peak RSS {} MB; RSS {} MB at the end, {} MB after the first tenth",
        peak / 1024,
        now / 1024,
        rss_tenth.unwrap_or(0) / 1024
    );
    println!("  values not finite or out of range: {}", c.bad_values);
    println!(
        "  resumed against uninterrupted: {} values differ, largest |difference| {:.3e} (AoLP modulo π)",
        c.resume_differing, c.resume_max_diff
    );
    if c.bad_values > 0 {
        return Err(Error::Invalid(format!(
            "{} values out of range or not finite",
            c.bad_values
        )));
    }
    if c.resume_differing > 0 {
        return Err(Error::Invalid(format!(
            "the resumed run differs from the uninterrupted one ({} values)",
            c.resume_differing
        )));
    }
    Ok(())
}
