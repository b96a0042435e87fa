//! `polfuse export`: what `polfuse fuse` or `polfuse reconstruct` wrote, as images a person can read:
//! one PNG per readout or window with intensity (grey), AoLP (HSV, black where DoLP is low) and DoLP
//! (HOT) side by side, each panel captioned with its method and quantity, and a legend (AoLP colour
//! wheel, DoLP and intensity scale bars); the arbiter's images add its E2P weight (HOT) when
//! `weight.npy` is there. `--bare` writes the panels alone, pixel for pixel as the viewer draws them.
//! `--video OUT.gif|OUT.mp4` writes the side by side over time instead, every method a row (GIF
//! encoded here; MP4 through ffmpeg where it is installed). The stacks are read frame by frame, so any
//! length fits in memory; every output is written atomically, so a rerun after an interruption only
//! rewrites what it reaches.

use super::figure::{self, Style};
use anyhow::Context;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use polfuse_io::display::{panels_png, AOLP_MASK};
use polfuse_io::output::atomic::write_atomic;
use polfuse_io::output::npy::StackReader;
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
    /// Each macro-pixel becomes a ZOOM x ZOOM square (labelled figures and videos).
    #[arg(long, default_value_t = 2)]
    pub zoom: usize,
    /// The panels alone, one pixel per macro-pixel, without captions or legend (the viewer's layout).
    #[arg(long)]
    pub bare: bool,
    /// Write the side by side over time to this .gif or .mp4 (ffmpeg) instead of PNGs.
    #[arg(long, value_name = "FILE")]
    pub video: Option<PathBuf>,
    /// Video frames per second (one readout or window per frame).
    #[arg(long, default_value_t = 10.0)]
    pub fps: f64,
}

const QUANTITIES: [&str; 3] = ["intensity", "aolp", "dolp"];

/// The folders holding the three stacks: `dir` itself (reconstruct), else its subfolders (fuse), with
/// the name their images go under.
fn sets_in(dir: &Path) -> anyhow::Result<Vec<(String, PathBuf)>> {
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

/// One folder's stacks, read in step.
pub(crate) struct Set {
    /// The subfolder its images go under ("" for a reconstruct folder).
    pub(crate) name: String,
    /// The method named in captions.
    pub(crate) label: String,
    stacks: [StackReader; 3],
    weight: Option<StackReader>,
}

impl Set {
    fn open(name: &str, d: &Path) -> anyhow::Result<Self> {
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
        let stacks = [open("intensity")?, open("aolp")?, open("dolp")?];
        let weight = if d.join("weight.npy").is_file() {
            Some(open("weight")?)
        } else {
            None
        };
        // A reconstruct folder names its network in settings.json.
        let label = if name.is_empty() {
            std::fs::read(d.join("settings.json"))
                .ok()
                .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
                .and_then(|v| v["method"].as_str().map(str::to_string))
                .unwrap_or_else(|| "events".to_string())
        } else {
            name.to_string()
        };
        Ok(Self {
            name: name.to_string(),
            label,
            stacks,
            weight,
        })
    }

    pub(crate) fn frames(&self) -> usize {
        self.stacks[0].frames
    }

    /// The next readout and its weight map.
    pub(crate) fn next(&mut self) -> anyhow::Result<(PolarizationImage, Option<Vec<f32>>)> {
        let (w, h) = (self.stacks[0].w, self.stacks[0].h);
        let mut f = [Vec::new(), Vec::new(), Vec::new()];
        for (reader, f) in self.stacks.iter_mut().zip(&mut f) {
            anyhow::ensure!(reader.next_frame(f)?, "a stack ended before its stated frame count");
        }
        let weight = match &mut self.weight {
            Some(r) => {
                let mut v = Vec::new();
                anyhow::ensure!(r.next_frame(&mut v)?, "a stack ended before its stated frame count");
                Some(v)
            }
            None => None,
        };
        let [intensity, aolp, dolp] = f;
        let img = PolarizationImage {
            width: w,
            height: h,
            intensity,
            aolp,
            dolp,
        };
        Ok((img, weight))
    }
}

pub(crate) fn bar(total: usize, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(total as u64);
    let template = format!("{{bar:30}} {{pos}}/{{len}} {what} [{{elapsed}}]");
    bar.set_style(ProgressStyle::with_template(&template).expect("template"));
    bar
}

/// Runs `polfuse export`.
pub fn run(args: &ExportArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.gain.is_finite() && args.gain > 0.0, "--gain must be positive");
    anyhow::ensure!((0.0..=1.0).contains(&args.mask), "--mask must be in [0, 1]");
    anyhow::ensure!((1..=16).contains(&args.zoom), "--zoom must be 1 to 16");
    anyhow::ensure!(
        args.fps.is_finite() && (0.1..=100.0).contains(&args.fps),
        "--fps must be 0.1 to 100"
    );
    let mut sets = Vec::new();
    for (name, d) in sets_in(&args.dir)? {
        sets.push(Set::open(&name, &d)?);
    }
    let style = Style {
        zoom: args.zoom,
        gain: args.gain,
        mask: args.mask,
    };
    if let Some(video) = &args.video {
        return super::export_video::run(video, &mut sets, &style, args.fps);
    }
    let out = args.out.clone().unwrap_or_else(|| args.dir.join("png"));
    let total: usize = sets.iter().map(Set::frames).sum();
    let progress = bar(total, "images");
    let mut figures = figure::Figures::new(style);
    for set in &mut sets {
        let dst = out.join(&set.name);
        std::fs::create_dir_all(&dst).with_context(|| format!("{}: cannot create the folder", dst.display()))?;
        for k in 0..set.frames() {
            let (img, weight) = set.next()?;
            let png = if args.bare {
                panels_png(&img, args.gain, args.mask, weight.as_deref())?
            } else {
                let row = figure::panels(&set.label, &img, weight.as_deref(), &style);
                figures.compose(&[row]).png()?
            };
            write_atomic(&dst.join(format!("{k:05}.png")), &png)?;
            progress.inc(1);
        }
    }
    progress.finish_and_clear();
    println!(
        "{} images ({}) -> {}",
        total,
        sets.iter()
            .map(|s| if s.name.is_empty() { "." } else { s.name.as_str() })
            .collect::<Vec<_>>()
            .join(", "),
        out.display()
    );
    Ok(())
}
