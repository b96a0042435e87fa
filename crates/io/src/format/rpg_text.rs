//! RPG / Event Camera Dataset text format, reader. See `formats.md`.
//!
//! A sequence folder holds `events.txt` (`t x y p` per line, t in decimal seconds, p = 1 ON / 0 OFF; an
//! optional first line `W H` as rpg_e2vid writes it), `images.txt` (`t images/frame_%08d.png`) and the
//! 8- or 16-bit grey PNGs. Seconds are parsed as decimal strings and rounded to the nearest µs, so no
//! float rounding enters the timestamps. The sensor size comes from the `W H` line, else from the first
//! image, else from [`ReaderOptions::geometry`].

use crate::error::{Error, Position, Result};
use crate::event::{Event, EventBatch};
use crate::format::pump::{next_framed_item, Framed, Merge};
use crate::format::reader::{Format, ReaderOptions, RecordingReader};
use crate::frame::Frame;
use crate::geometry::SensorGeometry;
use crate::recording::{Item, RecordingInfo};
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};

/// Parses decimal seconds ("12.3456789") to the nearest µs without floating point.
pub fn parse_seconds_us(s: &str) -> Option<i64> {
    let (neg, s) = match s.strip_prefix('-') {
        Some(r) => (true, r),
        None => (false, s),
    };
    let (int, frac) = s.split_once('.').unwrap_or((s, ""));
    if (int.is_empty() && frac.is_empty())
        || !int.bytes().all(|b| b.is_ascii_digit())
        || !frac.bytes().all(|b| b.is_ascii_digit())
    {
        return None;
    }
    let whole: i64 = if int.is_empty() { 0 } else { int.parse().ok()? };
    let mut us = whole.checked_mul(1_000_000)?;
    let digits = frac.as_bytes();
    let mut f = 0i64;
    for k in 0..6 {
        f = f * 10 + digits.get(k).map_or(0, |d| (d - b'0') as i64);
    }
    if digits.get(6).is_some_and(|&d| d >= b'5') {
        f += 1;
    }
    us = us.checked_add(f)?;
    Some(if neg { -us } else { us })
}

fn parse_event(line: &str) -> Option<(i64, i64, i64, i64)> {
    let mut it = line.split_ascii_whitespace();
    let t = parse_seconds_us(it.next()?)?;
    let x = it.next()?.parse().ok()?;
    let y = it.next()?.parse().ok()?;
    let p = it.next()?.parse().ok()?;
    if it.next().is_some() {
        return None;
    }
    Some((t, x, y, p))
}

fn parse_size_line(line: &str) -> Option<(u16, u16)> {
    let mut it = line.split_ascii_whitespace();
    let w = it.next()?.parse().ok()?;
    let h = it.next()?.parse().ok()?;
    if it.next().is_some() || w == 0 || h == 0 {
        return None;
    }
    Some((w, h))
}

/// Formats events as an events.txt: the `W H` line, then `t x y p` with t in seconds (6 decimals, exact
/// for integer µs, non-negative times) and p = 1 ON / 0 OFF, as rpg_e2vid writes it.
pub fn events_txt(geometry: SensorGeometry, events: &EventBatch) -> String {
    let mut txt = format!("{} {}\n", geometry.width, geometry.height);
    for e in events.iter() {
        txt += &format!(
            "{}.{:06} {} {} {}\n",
            e.t / 1_000_000,
            e.t % 1_000_000,
            e.x,
            e.y,
            e.polarity as u8
        );
    }
    txt
}

/// True when `head` starts like an events.txt (optional `W H`, then `t x y p` lines).
pub fn looks_like_events_txt(head: &[u8]) -> bool {
    let text = String::from_utf8_lossy(head);
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    match lines.next() {
        Some(l) if parse_event(l).is_some() => true,
        Some(l) if parse_size_line(l).is_some() => lines
            .next()
            .is_none_or(|l2| parse_event(l2).is_some() || !text.contains('\n')),
        _ => false,
    }
}

/// Streaming RPG text reader.
pub struct RpgTextReader {
    info: RecordingInfo,
    lines: Box<dyn BufRead + Send>,
    line_no: u64,
    line: String,
    images: Vec<(i64, PathBuf, u64)>,
    next_image: usize,
    m: Merge,
    events_done: bool,
    /// First and last times of the events and images, from the file's first lines and its tail.
    span: Option<(i64, i64)>,
}

/// The times of the first event line and of the last (the last 4 kB of the file), merged with the
/// images' times; None where either line does not parse (the reader reports the damage in order).
fn text_span(events: &Path, images: &[(i64, PathBuf, u64)]) -> Option<(i64, i64)> {
    use std::io::{Seek, SeekFrom};
    let mut f = std::fs::File::open(events).ok()?;
    let len = f.metadata().ok()?.len();
    let mut head = BufReader::new(&mut f);
    let mut first = None;
    for _ in 0..2 {
        let mut line = String::new();
        if head.read_line(&mut line).ok()? == 0 {
            break;
        }
        if parse_size_line(line.trim()).is_none() {
            first = parse_event(line.trim()).map(|e| e.0);
            break;
        }
    }
    f.seek(SeekFrom::Start(len.saturating_sub(4096))).ok()?;
    let mut tail = String::new();
    f.read_to_string(&mut tail).ok()?;
    let last = tail
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| !l.is_empty())
        .and_then(parse_event)
        .map(|e| e.0);
    let events = first.zip(last);
    let frames = images.first().zip(images.last()).map(|(a, b)| (a.0, b.0));
    match (events, frames) {
        (Some((a, b)), Some((c, d))) => Some((a.min(c), b.max(d))),
        (one, other) => one.or(other),
    }
}

impl RpgTextReader {
    /// Opens a sequence folder, or an events.txt (images.txt is looked for beside it).
    pub fn open(path: &Path, options: &ReaderOptions) -> Result<Self> {
        let (dir, events) = if path.is_dir() {
            (path.to_path_buf(), path.join("events.txt"))
        } else {
            (
                path.parent().unwrap_or(Path::new(".")).to_path_buf(),
                path.to_path_buf(),
            )
        };
        let f = std::fs::File::open(&events).map_err(|e| Error::io(&events, "open", e))?;
        let size = f.metadata().map(|m| m.len()).unwrap_or(0);
        let images = if options.frames {
            read_images_txt(&dir)?
        } else {
            Vec::new()
        };
        let span = text_span(&events, &images);
        let mut r = Self::new(
            events,
            Box::new(BufReader::with_capacity(1 << 20, f)),
            size,
            images,
            options,
        )?;
        r.span = span;
        Ok(r)
    }

    /// Reads an in-memory events.txt (no images).
    pub fn from_events_bytes(name: PathBuf, bytes: Vec<u8>, options: &ReaderOptions) -> Result<Self> {
        let size = bytes.len() as u64;
        Self::new(name, Box::new(std::io::Cursor::new(bytes)), size, Vec::new(), options)
    }

    fn new(
        path: PathBuf,
        mut lines: Box<dyn BufRead + Send>,
        size: u64,
        images: Vec<(i64, PathBuf, u64)>,
        options: &ReaderOptions,
    ) -> Result<Self> {
        // Peek at the first line for an optional `W H`.
        let mut first = String::new();
        read_line(&mut lines, &mut first, &path, 1)?;
        let size_line = parse_size_line(first.trim());
        let geometry =
            match (options.geometry, size_line) {
                (Some(g), _) => g,
                (None, Some((w, h))) => SensorGeometry { width: w, height: h },
                (None, None) => match images.first() {
                    Some((_, p, _)) => {
                        let (w, h, _) = png_info(p)?;
                        SensorGeometry { width: w, height: h }
                    }
                    None => return Err(Error::Unsupported {
                        path,
                        what:
                            "RPG events.txt without a 'W H' first line or images: the sensor size is unknown; pass it"
                                .into(),
                    }),
                },
            };
        let info = RecordingInfo {
            format: Format::RpgText,
            path,
            geometry,
            mosaic: options.mosaic_or_default(),
            event_orientation: options.event_orientation.unwrap_or_default(),
            frame_orientation: options.frame_orientation.unwrap_or_default(),
            source: String::new(),
            size_bytes: size,
        };
        let mut r = Self {
            info,
            lines,
            line_no: 1,
            line: String::new(),
            images,
            next_image: 0,
            m: Merge::new(options.max_batch_events.max(1)),
            events_done: false,
            span: None,
        };
        if size_line.is_none() && !first.trim().is_empty() {
            if let Err(e) = r.take_line(&first.clone(), 1) {
                r.m.error = Some(e);
            }
        }
        Ok(r)
    }

    fn take_line(&mut self, line: &str, line_no: u64) -> Result<()> {
        let l = line.trim();
        if l.is_empty() {
            return Ok(());
        }
        let path = &self.info.path;
        let (t, x, y, p) = parse_event(l).ok_or_else(|| {
            Error::corrupt(
                path,
                Position::Line(line_no),
                "'t x y p' with t in decimal seconds",
                l.chars().take(60).collect::<String>(),
            )
        })?;
        let g = self.info.geometry;
        if !g.contains(x, y) {
            return Err(Error::corrupt(
                path,
                Position::Line(line_no),
                format!("x, y inside {}x{}", g.width, g.height),
                format!("x={x} y={y}"),
            ));
        }
        if !(p == 0 || p == 1 || p == -1) {
            return Err(Error::corrupt(
                path,
                Position::Line(line_no),
                "polarity 1, 0 or -1",
                p.to_string(),
            ));
        }
        if self.m.last_t.is_some_and(|q| t < q) {
            return Err(Error::corrupt(
                path,
                Position::Line(line_no),
                format!("timestamps not decreasing (previous {} µs)", self.m.last_t.unwrap_or(0)),
                format!("{t} µs"),
            ));
        }
        self.m.last_t = Some(t);
        self.m.pending.push(Event {
            t,
            x: x as u16,
            y: y as u16,
            polarity: p == 1,
        });
        Ok(())
    }

    fn fill(&mut self) {
        let mut line = std::mem::take(&mut self.line);
        while self.m.pending.len() < self.m.max_batch && !self.events_done && self.m.error.is_none() {
            self.line_no += 1;
            match read_line(&mut self.lines, &mut line, &self.info.path, self.line_no) {
                Ok(0) => self.events_done = true,
                Ok(_) => {
                    let (l, n) = (line.clone(), self.line_no);
                    if let Err(e) = self.take_line(&l, n) {
                        self.m.error = Some(e);
                    }
                }
                Err(e) => self.m.error = Some(e),
            }
        }
        self.line = line;
    }

    fn read_image(&self, k: usize) -> Result<Frame> {
        let (t, p, line) = &self.images[k];
        let (w, h, px) = read_png(p).map_err(|e| match e {
            Error::Corrupt { expected, found, .. } => Error::corrupt(
                p,
                Position::Whole,
                format!("{expected} (images.txt line {line})"),
                found,
            ),
            other => other,
        })?;
        let g = self.info.geometry;
        if (w, h) != (g.width, g.height) {
            return Err(Error::corrupt(
                p,
                Position::Whole,
                format!("a {}x{} image (images.txt line {line})", g.width, g.height),
                format!("{w}x{h}"),
            ));
        }
        let (bits, pixels) = px;
        Ok(Frame {
            width: w,
            height: h,
            bit_depth: bits,
            exposure_start_us: *t,
            exposure_end_us: *t,
            timestamp_us: *t,
            pixels,
        })
    }
}

fn read_line(r: &mut Box<dyn BufRead + Send>, line: &mut String, path: &Path, line_no: u64) -> Result<usize> {
    line.clear();
    let mut raw = Vec::new();
    let n = r
        .by_ref()
        .take(1 << 16)
        .read_until(b'\n', &mut raw)
        .map_err(|e| Error::io(path, "read", e))?;
    if n == 1 << 16 && raw.last() != Some(&b'\n') {
        return Err(Error::corrupt(
            path,
            Position::Line(line_no),
            "a line shorter than 64 KiB",
            "a longer line",
        ));
    }
    match String::from_utf8(raw) {
        Ok(s) => {
            *line = s;
            Ok(n)
        }
        Err(_) => Err(Error::corrupt(
            path,
            Position::Line(line_no),
            "UTF-8 text",
            "invalid bytes",
        )),
    }
}

fn read_images_txt(dir: &Path) -> Result<Vec<(i64, PathBuf, u64)>> {
    let p = dir.join("images.txt");
    let Ok(text) = std::fs::read_to_string(&p) else {
        return Ok(Vec::new());
    };
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let l = line.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let (t, file) = l
            .split_once(char::is_whitespace)
            .ok_or_else(|| Error::corrupt(&p, Position::Line(i as u64 + 1), "'t images/frame_%08d.png'", l))?;
        let t = parse_seconds_us(t)
            .ok_or_else(|| Error::corrupt(&p, Position::Line(i as u64 + 1), "t in decimal seconds", t))?;
        if out.last().is_some_and(|(q, _, _): &(i64, PathBuf, u64)| t < *q) {
            return Err(Error::corrupt(
                &p,
                Position::Line(i as u64 + 1),
                "image times not decreasing",
                t.to_string(),
            ));
        }
        out.push((t, dir.join(file.trim()), i as u64 + 1));
    }
    Ok(out)
}

fn png_decoder(p: &Path) -> Result<png::Reader<BufReader<std::fs::File>>> {
    let f = std::fs::File::open(p).map_err(|e| Error::io(p, "open", e))?;
    let mut d = png::Decoder::new(BufReader::new(f));
    d.set_transformations(png::Transformations::IDENTITY);
    d.read_info()
        .map_err(|e| Error::corrupt(p, Position::Whole, "a PNG image", e.to_string()))
}

fn png_info(p: &Path) -> Result<(u16, u16, u8)> {
    let r = png_decoder(p)?;
    let i = r.info();
    Ok((i.width as u16, i.height as u16, i.bit_depth as u8))
}

type PngPixels = (u8, Vec<u16>);

/// Reads a grey 8- or 16-bit PNG (grey+alpha and RGB are converted to grey).
pub fn read_png(p: &Path) -> Result<(u16, u16, PngPixels)> {
    let mut r = png_decoder(p)?;
    let (w, h) = (r.info().width, r.info().height);
    if w > u16::MAX as u32 || h > u16::MAX as u32 {
        return Err(Error::corrupt(
            p,
            Position::Whole,
            "an image of at most 65535x65535",
            format!("{w}x{h}"),
        ));
    }
    let mut buf = vec![
        0;
        r.output_buffer_size().ok_or_else(|| Error::corrupt(
            p,
            Position::Whole,
            "a PNG of sane size",
            "too large"
        ))?
    ];
    let out = r
        .next_frame(&mut buf)
        .map_err(|e| Error::corrupt(p, Position::Whole, "PNG image data", e.to_string()))?;
    let data = &buf[..out.buffer_size()];
    let wide = out.bit_depth == png::BitDepth::Sixteen;
    let samples: Vec<u16> = if wide {
        data.chunks_exact(2).map(|c| u16::from_be_bytes([c[0], c[1]])).collect()
    } else if out.bit_depth == png::BitDepth::Eight {
        data.iter().map(|&v| v as u16).collect()
    } else {
        return Err(Error::Unsupported {
            path: p.to_path_buf(),
            what: format!("PNG bit depth {:?} (8 or 16 only)", out.bit_depth),
        });
    };
    let ch = match out.color_type {
        png::ColorType::Grayscale => 1,
        png::ColorType::GrayscaleAlpha => 2,
        png::ColorType::Rgb => 3,
        png::ColorType::Rgba => 4,
        png::ColorType::Indexed => {
            return Err(Error::Unsupported {
                path: p.to_path_buf(),
                what: "indexed-colour PNG".into(),
            })
        }
    };
    let grey = samples
        .chunks_exact(ch)
        .map(|c| {
            if ch >= 3 {
                ((299 * c[0] as u32 + 587 * c[1] as u32 + 114 * c[2] as u32 + 500) / 1000) as u16
            } else {
                c[0]
            }
        })
        .collect();
    Ok((w as u16, h as u16, (if wide { 16 } else { 8 }, grey)))
}

impl Framed for RpgTextReader {
    fn merge(&mut self) -> &mut Merge {
        &mut self.m
    }

    fn events_left(&self) -> bool {
        !self.events_done
    }

    /// Reads lines until a batch is pending, the file ends or a line is bad (kept in the merge).
    fn refill(&mut self) -> Result<()> {
        self.fill();
        Ok(())
    }

    fn next_frame_t(&self) -> Option<i64> {
        self.images.get(self.next_image).map(|x| x.0)
    }

    fn take_frame(&mut self) -> Result<Frame> {
        self.next_image += 1;
        self.read_image(self.next_image - 1)
    }

    fn stop(&mut self) {
        self.events_done = true;
        self.images.truncate(self.next_image);
    }
}

impl RecordingReader for RpgTextReader {
    fn info(&self) -> &RecordingInfo {
        &self.info
    }

    /// The first and last event lines' times and the images' (read at opening from the file's ends).
    fn indexed_span(&self) -> Option<(i64, i64)> {
        self.span
    }

    fn next_item(&mut self) -> Result<Option<Item>> {
        next_framed_item(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seconds_parse_exactly() {
        assert_eq!(parse_seconds_us("0.000001"), Some(1));
        assert_eq!(parse_seconds_us("1403636579.758555"), Some(1_403_636_579_758_555));
        assert_eq!(parse_seconds_us("1.0000005"), Some(1_000_001));
        assert_eq!(parse_seconds_us("1.0000004999"), Some(1_000_000));
        assert_eq!(parse_seconds_us("12"), Some(12_000_000));
        assert_eq!(parse_seconds_us("1e3"), None);
        assert_eq!(parse_seconds_us("."), None);
        assert_eq!(parse_seconds_us("99999999999999999999"), None);
    }

    #[test]
    fn detection() {
        assert!(looks_like_events_txt(b"346 260\n0.001 1 2 1\n"));
        assert!(looks_like_events_txt(b"0.001 1 2 0\n0.002 3 4 1\n"));
        assert!(!looks_like_events_txt(b"hello world\n"));
        assert!(!looks_like_events_txt(b"\x89HDF"));
    }
}
