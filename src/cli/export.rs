//! `polfuse export`: PNG images of what `polfuse fuse` or `polfuse reconstruct` wrote, one per readout
//! or window, with intensity (grey), AoLP (HSV, black where DoLP is low) and DoLP (HOT) side by side as
//! the viewer draws them; the arbiter's images add its E2P weight (HOT) when `weight.npy` is there. The stacks are read frame by frame, so any length fits in memory; each PNG is
//! written atomically, so a rerun after an interruption only rewrites what it reaches.

use anyhow::Context;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use polfuse_io::display::{panels_png, AOLP_MASK};
use polfuse_io::format::atomic::write_atomic;
use polfuse_io::format::npy::StackReader;
use polfuse_io::PolarizationImage;
use std::path::{Path, PathBuf};

/// Arguments of `polfuse export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// A folder written by `polfuse fuse` (one subfolder per method) or `polfuse reconstruct`.
    pub dir: PathBuf,
    /// Where the PNGs go: OUT/METHOD/NNNNN.png (default: DIR/png).
    #[arg(short, long)]
    pub out: Option<PathBuf>,
    /// Intensity is multiplied by this before clipping to [0, 1].
    #[arg(long, default_value_t = 1.0)]
    pub gain: f64,
    /// AoLP pixels whose DoLP is below this are black.
    #[arg(long, default_value_t = AOLP_MASK)]
    pub mask: f64,
}

const QUANTITIES: [&str; 3] = ["intensity", "aolp", "dolp"];

/// The folders holding the three stacks: `dir` itself (reconstruct), else its subfolders (fuse), with
/// the name their images go under.
fn sets(dir: &Path) -> anyhow::Result<Vec<(String, PathBuf)>> {
    let has = |d: &Path| QUANTITIES.iter().all(|q| d.join(format!("{q}.npy")).is_file());
    if has(dir) {
        return Ok(vec![(String::new(), dir.to_path_buf())]);
    }
    let mut found = Vec::new();
    let entries = std::fs::read_dir(dir).with_context(|| format!("{}: cannot list the folder", dir.display()))?;
    for e in entries {
        let p = e
            .with_context(|| format!("{}: cannot list the folder", dir.display()))?
            .path();
        if p.is_dir() && has(&p) {
            let name = p
                .file_name()
                .map_or(String::new(), |n| n.to_string_lossy().into_owned());
            found.push((name, p));
        }
    }
    found.sort();
    anyhow::ensure!(
        !found.is_empty(),
        "{}: no intensity.npy, aolp.npy and dolp.npy here or in a subfolder (expected a folder written by \
         polfuse fuse or polfuse reconstruct)",
        dir.display()
    );
    Ok(found)
}

/// Runs `polfuse export`.
pub fn run(args: &ExportArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.gain.is_finite() && args.gain > 0.0, "--gain must be positive");
    anyhow::ensure!((0.0..=1.0).contains(&args.mask), "--mask must be in [0, 1]");
    let sets = sets(&args.dir)?;
    let out = args.out.clone().unwrap_or_else(|| args.dir.join("png"));
    let mut readers = Vec::new();
    for (name, d) in &sets {
        // Each stack, checked against intensity.npy's (frames, rows, columns).
        let mut first: Option<(usize, usize, usize)> = None;
        let mut open = |q: &str| -> anyhow::Result<StackReader> {
            let r = StackReader::open(&d.join(format!("{q}.npy")))?;
            let shape = (r.frames, r.h, r.w);
            let want = *first.get_or_insert(shape);
            anyhow::ensure!(
                shape == want,
                "{}: {q}.npy holds {shape:?} (frames, rows, columns), intensity.npy {want:?}",
                d.display()
            );
            Ok(r)
        };
        let r = [open("intensity")?, open("aolp")?, open("dolp")?];
        let weight = if d.join("weight.npy").is_file() {
            Some(open("weight")?)
        } else {
            None
        };
        readers.push((name.clone(), r, weight));
    }
    let total: usize = readers.iter().map(|(_, r, _)| r[0].frames).sum();
    let bar = ProgressBar::new(total as u64);
    bar.set_style(ProgressStyle::with_template("{bar:30} {pos}/{len} images [{elapsed}]").expect("template"));
    let mut frames = [Vec::new(), Vec::new(), Vec::new()];
    let mut weight_frame = Vec::new();
    for (name, mut r, mut weight) in readers {
        let dst = out.join(&name);
        std::fs::create_dir_all(&dst).with_context(|| format!("{}: cannot create the folder", dst.display()))?;
        let (h, w) = (r[0].h, r[0].w);
        for k in 0..r[0].frames {
            for (reader, f) in r.iter_mut().zip(&mut frames) {
                anyhow::ensure!(reader.next_frame(f)?, "a stack ended before its stated frame count");
            }
            if let Some(wr) = &mut weight {
                anyhow::ensure!(
                    wr.next_frame(&mut weight_frame)?,
                    "a stack ended before its stated frame count"
                );
            }
            let img = PolarizationImage {
                width: w,
                height: h,
                intensity: std::mem::take(&mut frames[0]),
                aolp: std::mem::take(&mut frames[1]),
                dolp: std::mem::take(&mut frames[2]),
            };
            write_atomic(
                &dst.join(format!("{k:05}.png")),
                &panels_png(
                    &img,
                    args.gain,
                    args.mask,
                    weight.as_ref().map(|_| weight_frame.as_slice()),
                )?,
            )?;
            frames = [img.intensity, img.aolp, img.dolp];
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    println!(
        "{} images ({}) -> {}",
        total,
        sets.iter()
            .map(|s| if s.0.is_empty() { "." } else { s.0.as_str() })
            .collect::<Vec<_>>()
            .join(", "),
        out.display()
    );
    Ok(())
}
