//! `polfuse export --video`: the side by side over time, one frame per readout or window with every
//! method a row (captions and legend as in the PNGs), as an animated GIF encoded here (looping, one
//! global palette: the 64 knots of the HSV and HOT colormaps, which OpenCV interpolates its tables
//! from, 64 greys, black, the background and the ink; each colour maps to its nearest entry) or an
//! MP4 through ffmpeg (H.264, yuv420p) where ffmpeg is installed.
//! Either is written to a temporary file beside the target and renamed when complete.

use super::export::{bar, Set};
use super::figure::{self, Canvas, Style, BACKGROUND, INK};
use polfuse_io::display::{hot, hsv};
use polfuse_io::output::atomic::AtomicFile;
use std::io::Write;
use std::path::Path;
use std::process::{Child, Command, Stdio};

/// An [`AtomicFile`] as a [`std::io::Write`] for the GIF encoder.
struct Sink(AtomicFile);

impl Write for Sink {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.write_all(buf).map_err(std::io::Error::other)?;
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// The GIF's global palette and the entry each colour seen so far maps to (indexed by the 24-bit
/// colour; `UNSEEN` until first met).
struct Palette {
    colours: Vec<[u8; 3]>,
    seen: Vec<u16>,
}

const UNSEEN: u16 = u16::MAX;

impl Palette {
    fn new() -> Self {
        let knot = |k: usize| k * 255 / 63;
        let mut colours: Vec<[u8; 3]> = Vec::new();
        for k in 0..64 {
            colours.extend([hsv()[knot(k)], hot()[knot(k)], [knot(k) as u8; 3]]);
        }
        colours.extend([[0, 0, 0], BACKGROUND, INK]);
        colours.dedup();
        assert!(colours.len() <= 256);
        Self {
            colours,
            seen: vec![UNSEEN; 1 << 24],
        }
    }

    fn bytes(&self) -> Vec<u8> {
        self.colours.iter().flatten().copied().collect()
    }

    fn index(&mut self, c: [u8; 3]) -> u8 {
        let key = (c[0] as usize) << 16 | (c[1] as usize) << 8 | c[2] as usize;
        if self.seen[key] == UNSEEN {
            let d = |p: &[u8; 3]| (0..3).map(|i| (p[i] as i32 - c[i] as i32).pow(2)).sum::<i32>();
            let nearest = (0..self.colours.len()).min_by_key(|&k| d(&self.colours[k]));
            self.seen[key] = nearest.unwrap_or(0) as u16;
        }
        self.seen[key] as u8
    }
}

enum Encoder {
    Gif(gif::Encoder<Sink>, Palette),
    /// ffmpeg reading raw RGB on its stdin, writing `tmp`.
    Mp4 {
        child: Child,
        tmp: std::path::PathBuf,
    },
}

impl Encoder {
    fn start(path: &Path, width: usize, height: usize, fps: f64) -> anyhow::Result<Self> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .unwrap_or("")
            .to_ascii_lowercase();
        match ext.as_str() {
            "gif" => {
                let (w, h) = (u16::try_from(width), u16::try_from(height));
                let (Ok(w), Ok(h)) = (w, h) else {
                    anyhow::bail!(
                        "{}: a GIF is at most 65535 pixels a side; this figure is {width}x{height} (lower --zoom)",
                        path.display()
                    );
                };
                let palette = Palette::new();
                let mut e = gif::Encoder::new(Sink(AtomicFile::create(path)?), w, h, &palette.bytes())
                    .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
                e.set_repeat(gif::Repeat::Infinite)
                    .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
                Ok(Encoder::Gif(e, palette))
            }
            "mp4" => {
                let tmp = AtomicFile::partial_path(path);
                // H.264 in yuv420p wants even sides: pad by one pixel where needed.
                let spawned = Command::new("ffmpeg")
                    .args(["-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24"])
                    .args(["-s", &format!("{width}x{height}"), "-r", &format!("{fps}"), "-i", "-"])
                    .args([
                        "-vf",
                        "pad=ceil(iw/2)*2:ceil(ih/2)*2",
                        "-pix_fmt",
                        "yuv420p",
                        "-f",
                        "mp4",
                    ])
                    .arg(&tmp)
                    .stdin(Stdio::piped())
                    .stdout(Stdio::null())
                    .stderr(Stdio::piped())
                    .spawn();
                match spawned {
                    Ok(child) => Ok(Encoder::Mp4 { child, tmp }),
                    Err(e) if e.kind() == std::io::ErrorKind::NotFound => anyhow::bail!(
                        "{}: MP4 is written through ffmpeg, which is not installed here (not on PATH); install it, or write a .gif",
                        path.display()
                    ),
                    Err(e) => anyhow::bail!("{}: cannot start ffmpeg: {e}", path.display()),
                }
            }
            other => anyhow::bail!("{}: a video must end in .gif or .mp4, not '.{other}'", path.display()),
        }
    }

    fn push(&mut self, c: &Canvas, fps: f64) -> anyhow::Result<()> {
        match self {
            Encoder::Gif(e, palette) => {
                let indices: Vec<u8> = c
                    .rgb
                    .chunks_exact(3)
                    .map(|p| palette.index([p[0], p[1], p[2]]))
                    .collect();
                let frame = gif::Frame {
                    width: c.width as u16,
                    height: c.height as u16,
                    delay: (100.0 / fps).round().max(1.0) as u16,
                    buffer: std::borrow::Cow::Owned(indices),
                    ..gif::Frame::default()
                };
                e.write_frame(&frame).map_err(|e| anyhow::anyhow!("GIF: {e}"))
            }
            Encoder::Mp4 { child, .. } => {
                let stdin = child.stdin.as_mut().expect("piped");
                stdin
                    .write_all(&c.rgb)
                    .map_err(|e| anyhow::anyhow!("ffmpeg stopped reading frames: {e}"))
            }
        }
    }

    fn finish(self, path: &Path) -> anyhow::Result<()> {
        match self {
            Encoder::Gif(e, _) => {
                let sink = e.into_inner().map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
                sink.0.commit()?;
            }
            Encoder::Mp4 { mut child, tmp } => {
                drop(child.stdin.take());
                let out = child.wait_with_output()?;
                if !out.status.success() {
                    let _ = std::fs::remove_file(&tmp);
                    anyhow::bail!(
                        "{}: ffmpeg failed ({}): {}",
                        path.display(),
                        out.status,
                        String::from_utf8_lossy(&out.stderr).trim()
                    );
                }
                std::fs::rename(&tmp, path).map_err(|e| anyhow::anyhow!("{}: cannot rename: {e}", path.display()))?;
            }
        }
        Ok(())
    }
}

/// Writes `sets` (equal frame counts) to `path` as a video at `fps`.
pub(crate) fn run(path: &Path, sets: &mut [Set], style: &Style, fps: f64) -> anyhow::Result<()> {
    let frames = sets.first().map_or(0, Set::frames);
    for s in sets.iter() {
        anyhow::ensure!(
            s.frames() == frames,
            "{}: the methods hold different numbers of readouts ({} has {}, {} has {frames}): a video needs one per frame",
            path.display(),
            s.label,
            s.frames(),
            sets[0].label
        );
    }
    anyhow::ensure!(frames > 0, "{}: no readouts to write", path.display());
    let mut encoder: Option<Encoder> = None;
    let progress = bar(frames, "video frames");
    let mut figures = figure::Figures::new(*style);
    for _ in 0..frames {
        let mut rows = Vec::new();
        for s in sets.iter_mut() {
            let (img, weight) = s.next()?;
            rows.push(figure::panels(&s.label, &img, weight.as_deref(), style));
        }
        let fig = figures.compose(&rows);
        if encoder.is_none() {
            encoder = Some(Encoder::start(path, fig.width, fig.height, fps)?);
        }
        encoder.as_mut().expect("started").push(&fig, fps)?;
        progress.inc(1);
    }
    progress.finish_and_clear();
    encoder.expect("at least one frame").finish(path)?;
    println!("{frames} video frames ({} methods) -> {}", sets.len(), path.display());
    Ok(())
}
