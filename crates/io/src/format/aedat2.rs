//! AEDAT 2.0 (jAER) for DAVIS cameras: DVS events and APS frames, reader and writer. See `formats.md`.
//!
//! Records are 8 bytes: big-endian i32 address, big-endian i32 timestamp (µs, wrapping at 2^31). DVS
//! addresses (bit 31 = 0) carry y (30..22), x (21..12) and polarity (bit 11); bit 10 marks external
//! events, which are skipped. APS/IMU addresses (bit 31 = 1) carry the read type in bits 11..10 (00 reset,
//! 01 signal, 11 IMU) and a 10-bit ADC sample. Frames are rebuilt by correlated double sampling,
//! `clamp(reset − signal, 0, 1023)`, and emitted after W·H signal reads; a global shutter is assumed, so
//! the exposure runs from the last reset read to the first signal read and the frame is stamped at its
//! midpoint. In the file, DVS coordinates are mirrored in x and y and APS rows in y relative to the
//! sensor's top-left: these are the default flips, overridable in [`ReaderOptions`].

use crate::error::{Error, Position, Result};
use crate::event::{Event, EventBatch};
use crate::format::order::TimeOrderer;
use crate::format::pump::{next_packet_item, Packets, Pump};
use crate::format::reader::{Format, ReaderOptions, RecordingReader};
use crate::format::source::ByteSource;
use crate::frame::{midpoint, Frame};
use crate::geometry::{Orientation, SensorGeometry};
use crate::output::atomic::AtomicFile;
use crate::recording::{Item, RecordingInfo};
use std::path::{Path, PathBuf};

/// `#!AER-DAT2.0`.
pub const MAGIC: &[u8] = b"#!AER-DAT2.0";
const END_OF_HEADER: &[u8] = b"#End Of ASCII Header";
const RECORDS_PER_READ: usize = 8192;

/// DVS flips in jAER files: both axes.
pub const DVS_ORIENTATION: Orientation = Orientation {
    flip_x: true,
    flip_y: true,
};
/// APS flips in jAER files: rows only.
pub const APS_ORIENTATION: Orientation = Orientation {
    flip_x: false,
    flip_y: true,
};

/// Sensor size of a jAER chip class named in the `AEChip:` header line.
pub fn chip_geometry(chip: &str) -> Option<SensorGeometry> {
    let c = chip.rsplit('.').next().unwrap_or(chip).to_ascii_lowercase();
    if c.starts_with("davis346") {
        Some(SensorGeometry::DAVIS346)
    } else if c.starts_with("davis240") {
        Some(SensorGeometry {
            width: 240,
            height: 180,
        })
    } else if c.starts_with("davis640") || c.starts_with("davisrgbw640") {
        Some(SensorGeometry {
            width: 640,
            height: 480,
        })
    } else {
        None
    }
}

struct FrameAssembly {
    reset: Vec<u16>,
    pixels: Vec<u16>,
    resets: usize,
    signals: usize,
    last_reset_t: i64,
    first_signal_t: i64,
}

/// Streaming AEDAT 2.0 reader.
pub struct Aedat2Reader {
    src: ByteSource,
    info: RecordingInfo,
    pump: Pump,
    frame: FrameAssembly,
    buf: Vec<u8>,
    wrap_offset: i64,
    last_raw_t: Option<i32>,
    last_t: Option<i64>,
    dropped_frames: u64,
    frames: bool,
}

impl Aedat2Reader {
    /// Opens a file.
    pub fn open(path: &Path, options: &ReaderOptions) -> Result<Self> {
        Self::new(ByteSource::open(path)?, options)
    }

    /// Reads in-memory bytes.
    pub fn from_bytes(name: PathBuf, bytes: Vec<u8>, options: &ReaderOptions) -> Result<Self> {
        Self::new(ByteSource::from_bytes(name, bytes), options)
    }

    fn new(mut src: ByteSource, options: &ReaderOptions) -> Result<Self> {
        let path = src.name().to_path_buf();
        let first = src.read_line(4096)?.unwrap_or_default();
        if !first.starts_with(MAGIC) {
            return Err(Error::corrupt(
                &path,
                Position::Byte(0),
                "'#!AER-DAT2.0'",
                String::from_utf8_lossy(&first[..first.len().min(16)]),
            ));
        }
        let mut chip = String::new();
        loop {
            if src.peek_byte()? != Some(b'#') {
                break;
            }
            let line = src.read_line(1 << 20)?.unwrap_or_default();
            let text = String::from_utf8_lossy(&line);
            if let Some(rest) = text.trim_start_matches('#').trim().strip_prefix("AEChip:") {
                chip = rest.trim().to_string();
            }
            if line.starts_with(END_OF_HEADER) {
                break;
            }
        }
        let geometry = options
            .geometry
            .or_else(|| chip_geometry(&chip))
            .ok_or_else(|| Error::Unsupported {
                path: path.clone(),
                what: format!(
                    "AEDAT 2.0 chip class '{chip}' (known: Davis346*, Davis240*, Davis640); pass the sensor size"
                ),
            })?;
        let n = geometry.pixels();
        let info = RecordingInfo {
            format: Format::Aedat2,
            path,
            geometry,
            mosaic: options.mosaic_or_default(),
            event_orientation: options.event_orientation.unwrap_or(DVS_ORIENTATION),
            frame_orientation: options.frame_orientation.unwrap_or(APS_ORIENTATION),
            source: chip,
            size_bytes: src.len(),
        };
        let orderer = TimeOrderer::new(info.path.clone(), options.max_frame_lag_us, options.max_batch_events);
        Ok(Self {
            src,
            info,
            pump: Pump::new(orderer),
            frame: FrameAssembly {
                reset: vec![0; n],
                pixels: vec![0; n],
                resets: 0,
                signals: 0,
                last_reset_t: 0,
                first_signal_t: 0,
            },
            buf: Vec::new(),
            wrap_offset: 0,
            last_raw_t: None,
            last_t: None,
            dropped_frames: 0,
            frames: options.frames,
        })
    }

    /// Frames whose readout was cut off by a new reset phase (logged and dropped).
    pub fn dropped_frames(&self) -> u64 {
        self.dropped_frames
    }

    fn corrupt(&self, pos: u64, expected: impl Into<String>, found: impl Into<String>) -> Error {
        Error::corrupt(&self.info.path, Position::Byte(pos), expected, found)
    }

    fn read_chunk(&mut self) -> Result<bool> {
        let remaining = self.src.remaining();
        if remaining == 0 {
            return Ok(false);
        }
        if remaining < 8 {
            return Err(Error::truncated(
                &self.info.path,
                Position::Byte(self.src.pos()),
                format!("an 8-byte record, {remaining} bytes left"),
            ));
        }
        let n = (remaining / 8).min(RECORDS_PER_READ as u64);
        let start = self.src.pos();
        let mut buf = std::mem::take(&mut self.buf);
        self.src.read_into(&mut buf, n * 8, "AEDAT 2.0 records")?;
        let r = self.decode_records(&buf, start);
        self.buf = buf;
        r.map(|_| true)
    }

    fn decode_records(&mut self, buf: &[u8], start: u64) -> Result<()> {
        let g = self.info.geometry;
        let mut events = EventBatch::with_capacity(buf.len() / 8);
        for (i, rec) in buf.chunks_exact(8).enumerate() {
            let pos = start + 8 * i as u64;
            let addr = u32::from_be_bytes(rec[0..4].try_into().expect("8-byte record"));
            let raw_t = i32::from_be_bytes(rec[4..8].try_into().expect("8-byte record"));
            if let Some(prev) = self.last_raw_t {
                if (raw_t as i64) < prev as i64 {
                    if (raw_t as i64) - (prev as i64) < -(1i64 << 31) {
                        self.wrap_offset += 1i64 << 32;
                    } else {
                        self.pump.orderer.push_events(events);
                        return Err(self.corrupt(
                            pos + 4,
                            format!("timestamps not decreasing (previous {prev})"),
                            raw_t.to_string(),
                        ));
                    }
                }
            }
            self.last_raw_t = Some(raw_t);
            let t = raw_t as i64 + self.wrap_offset;
            self.last_t = Some(t);
            let x = ((addr >> 12) & 0x3FF) as u16;
            let y = ((addr >> 22) & 0x1FF) as u16;
            if addr & 0x8000_0000 == 0 {
                if addr & (1 << 10) != 0 {
                    continue; // external / special event
                }
                if x >= g.width || y >= g.height {
                    self.pump.orderer.push_events(events);
                    return Err(self.corrupt(
                        pos,
                        format!("a DVS address inside the {}x{} sensor", g.width, g.height),
                        format!("x={x} y={y} (address {addr:#010x})"),
                    ));
                }
                let (x, y) = self.info.event_orientation.apply(x, y, g);
                events.push(Event {
                    t,
                    x,
                    y,
                    polarity: addr & (1 << 11) != 0,
                });
                continue;
            }
            let kind = (addr >> 10) & 3;
            if kind == 3 || kind == 2 || !self.frames {
                continue; // IMU word or unused APS type
            }
            if x >= g.width || y >= g.height {
                self.pump.orderer.push_events(events);
                return Err(self.corrupt(
                    pos,
                    format!("an APS address inside the {}x{} sensor", g.width, g.height),
                    format!("x={x} y={y} (address {addr:#010x})"),
                ));
            }
            let (x, y) = self.info.frame_orientation.apply(x, y, g);
            let idx = y as usize * g.width as usize + x as usize;
            let adc = (addr & 0x3FF) as u16;
            if kind == 0 {
                if self.frame.signals > 0 {
                    self.dropped_frames += 1;
                    tracing::warn!(path = %self.info.path.display(), byte = pos, "APS frame cut off by a new reset read; dropped");
                    self.frame.signals = 0;
                    self.frame.resets = 0;
                }
                self.frame.reset[idx] = adc;
                self.frame.resets += 1;
                self.frame.last_reset_t = t;
            } else {
                if self.frame.resets == 0 {
                    continue; // signal read without a reset phase (recording started mid-frame)
                }
                if self.frame.signals == 0 {
                    self.frame.first_signal_t = t;
                }
                self.frame.pixels[idx] = self.frame.reset[idx].saturating_sub(adc).min(1023);
                self.frame.signals += 1;
                if self.frame.signals == g.pixels() {
                    let (s, e) = (self.frame.last_reset_t, self.frame.first_signal_t);
                    let frame = Frame {
                        width: g.width,
                        height: g.height,
                        bit_depth: 10,
                        exposure_start_us: s,
                        exposure_end_us: e.max(s),
                        timestamp_us: midpoint(s, e.max(s)),
                        pixels: self.frame.pixels.clone(),
                    };
                    self.pump.orderer.push_events(std::mem::take(&mut events));
                    self.pump.orderer.push_frame(frame);
                    self.frame.signals = 0;
                    self.frame.resets = 0;
                }
            }
        }
        self.pump.orderer.push_events(events);
        Ok(())
    }
}

impl Packets for Aedat2Reader {
    fn pump(&mut self) -> &mut Pump {
        &mut self.pump
    }

    fn read_more(&mut self) -> Result<bool> {
        self.read_chunk()
    }
}

impl RecordingReader for Aedat2Reader {
    fn info(&self) -> &RecordingInfo {
        &self.info
    }

    fn next_item(&mut self) -> Result<Option<Item>> {
        next_packet_item(self)
    }
}

/// Writes DAVIS recordings as AEDAT 2.0 (jAER layout, `Davis346B` chip class by default), atomically.
///
/// A frame becomes reset reads at its exposure start and signal reads at its end, which fall before
/// and after events already given (frames come at mid-exposure). Records are therefore held and
/// written sorted by time, in flushes of those older than the newest input time by a lag of at least
/// 1 s (and twice the longest exposure seen), so memory stays bounded over hours. Timestamps are stored
/// modulo 2^32 as jAER does; a reader unwraps them relative to the first record.
pub struct Aedat2Writer {
    path: PathBuf,
    geometry: SensorGeometry,
    chip: String,
    records: Vec<(i64, u32)>,
    out: Option<AtomicFile>,
    /// Newest input time (events, and frames at mid-exposure), and every record older than
    /// `written_before` is written.
    latest: i64,
    written_before: i64,
    lag_us: i64,
    /// Records held before a flush is tried.
    flush_records: usize,
}

/// The smallest reorder lag, µs.
const MIN_LAG_US: i64 = 1_000_000;

impl Aedat2Writer {
    /// A writer for `path` with the given chip class (e.g. `eu.seebetter.ini.chips.davis.Davis346B`).
    pub fn new(path: &Path, geometry: SensorGeometry, chip: &str) -> Self {
        Self {
            path: path.to_path_buf(),
            geometry,
            chip: chip.to_string(),
            records: Vec::new(),
            out: None,
            latest: i64::MIN,
            written_before: i64::MIN,
            lag_us: MIN_LAG_US,
            flush_records: 1 << 20,
        }
    }

    /// Adds top-left events.
    pub fn write_events(&mut self, batch: &EventBatch) -> Result<()> {
        let g = self.geometry;
        for e in batch.iter() {
            if e.x >= g.width || e.y >= g.height {
                return Err(Error::InvalidData(format!(
                    "event at ({}, {}) outside the {}x{} sensor",
                    e.x, e.y, g.width, g.height
                )));
            }
            if e.t < self.written_before {
                return Err(self.too_late("an event", e.t));
            }
            let (x, y) = DVS_ORIENTATION.apply(e.x, e.y, g);
            let addr = ((y as u32) << 22) | ((x as u32) << 12) | ((e.polarity as u32) << 11);
            self.records.push((e.t, addr));
            self.latest = self.latest.max(e.t);
        }
        self.flush_old()
    }

    fn too_late(&self, what: &str, t: i64) -> Error {
        Error::InvalidData(format!(
            "{}: {what} at {t} µs after records up to {} µs were written (input more than {} µs out of order)",
            self.path.display(),
            self.written_before,
            self.lag_us
        ))
    }

    /// Writes, in time order, the records older than the newest input time by the lag.
    fn flush_old(&mut self) -> Result<()> {
        if self.records.len() < self.flush_records {
            return Ok(());
        }
        let before = self.latest.saturating_sub(self.lag_us);
        if before <= self.written_before {
            return Ok(());
        }
        self.records.sort_by_key(|r| r.0);
        let n = self.records.partition_point(|r| r.0 < before);
        let rest = self.records.split_off(n);
        let old = std::mem::replace(&mut self.records, rest);
        self.write_records(&old)?;
        self.written_before = before;
        // Hold at least twice what stays, so that a flush is not tried after every record.
        self.flush_records = self.flush_records.max(2 * self.records.len());
        Ok(())
    }

    /// Appends `records` to the file (created, with its header, on the first call).
    fn write_records(&mut self, records: &[(i64, u32)]) -> Result<()> {
        if self.out.is_none() {
            let mut out = AtomicFile::create(&self.path)?;
            let header = format!(
                "#!AER-DAT2.0\r\n# This is a raw AE data file created by polfuse\r\n# Data format is int32 address, int32 timestamp (8 bytes total), repeated for each event\r\n# Timestamps tick is 1 us\r\n# AEChip: {}\r\n#End Of ASCII Header\r\n",
                self.chip
            );
            out.write_all(header.as_bytes())?;
            self.out = Some(out);
        }
        let out = self.out.as_mut().expect("created above");
        let mut buf = Vec::with_capacity(records.len().min(1 << 20) * 8);
        for (t, addr) in records {
            buf.extend_from_slice(&addr.to_be_bytes());
            buf.extend_from_slice(&(*t as u32).to_be_bytes());
            if buf.len() >= 1 << 23 {
                out.write_all(&buf)?;
                buf.clear();
            }
        }
        out.write_all(&buf)
    }

    /// Adds a frame as reset reads at exposure start and signal reads at exposure end (10-bit samples;
    /// frames of another depth are rescaled).
    pub fn write_frame(&mut self, frame: &Frame) -> Result<()> {
        frame.validate()?;
        let g = self.geometry;
        if frame.width != g.width || frame.height != g.height {
            return Err(Error::InvalidData(format!(
                "frame of {}x{} on a {}x{} sensor",
                frame.width, frame.height, g.width, g.height
            )));
        }
        if frame.exposure_start_us < self.written_before {
            return Err(self.too_late("a frame's exposure start", frame.exposure_start_us));
        }
        self.lag_us = self.lag_us.max(2 * frame.exposure_us());
        self.latest = self.latest.max(frame.timestamp_us);
        let to10 = |v: u16| -> u32 {
            if frame.bit_depth >= 10 {
                (v >> (frame.bit_depth - 10)) as u32
            } else {
                (v as u32) << (10 - frame.bit_depth)
            }
        };
        for phase in 0..2u32 {
            let t = if phase == 0 {
                frame.exposure_start_us
            } else {
                frame.exposure_end_us
            };
            // Davis346B readout: raw row H−1 first, down to raw row 0.
            for raw_y in (0..g.height).rev() {
                for raw_x in 0..g.width {
                    let (x, y) = APS_ORIENTATION.apply(raw_x, raw_y, g);
                    let dn = to10(frame.at(x as usize, y as usize));
                    let sample = if phase == 0 { 1023 } else { 1023 - dn };
                    let addr = 0x8000_0000 | ((raw_y as u32) << 22) | ((raw_x as u32) << 12) | (phase << 10) | sample;
                    self.records.push((t, addr));
                }
            }
        }
        self.flush_old()
    }

    /// Writes what is held, in time order, and moves the file into place.
    pub fn finish(mut self) -> Result<()> {
        self.records.sort_by_key(|r| r.0);
        let rest = std::mem::take(&mut self.records);
        self.write_records(&rest)?;
        self.out.take().expect("written above").commit()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Events and 10-bit frames over 3 s, handed over in time order with frames at mid-exposure.
    /// Returns the time before which records were written ahead of `finish`.
    fn write(path: &Path, flush_records: usize) -> Result<i64> {
        let g = SensorGeometry {
            width: 346,
            height: 260,
        };
        let (events, frames) = crate::testing::pattern(g, 0, 3_000_000, 20_000, 4, 10, 40_000, 3);
        let mut w = Aedat2Writer::new(path, g, "eu.seebetter.ini.chips.davis.Davis346B");
        w.flush_records = flush_records;
        let mut next = 0;
        for f in &frames {
            let upto = events.t.partition_point(|&t| t <= f.timestamp_us);
            w.write_events(&events.iter().skip(next).take(upto - next).collect())?;
            next = upto;
            w.write_frame(f)?;
        }
        w.write_events(&events.iter().skip(next).collect())?;
        let flushed = w.written_before;
        w.finish()?;
        Ok(flushed)
    }

    #[test]
    fn streamed_flushes_give_the_same_file_as_one_sort() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("a.aedat"), dir.path().join("b.aedat"));
        assert_eq!(write(&a, usize::MAX).unwrap(), i64::MIN);
        // Records were written well before the end (the last flush comes 1 s, the lag, behind its input).
        let flushed = write(&b, 1000).unwrap();
        assert!(flushed > 1_000_000, "{flushed}");
        let (x, y) = (std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
        assert!(x.len() > 4 * 346 * 260 * 2 * 8, "{} bytes", x.len());
        assert!(x == y, "the streamed file differs");
    }

    #[test]
    fn input_older_than_what_was_written_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("late.aedat");
        let g = SensorGeometry {
            width: 346,
            height: 260,
        };
        let mut w = Aedat2Writer::new(&p, g, "eu.seebetter.ini.chips.davis.Davis346B");
        w.flush_records = 1;
        let ev = |t: i64| -> EventBatch {
            std::iter::once(Event {
                t,
                x: 1,
                y: 2,
                polarity: true,
            })
            .collect()
        };
        w.write_events(&ev(0)).unwrap();
        w.write_events(&ev(5_000_000)).unwrap();
        let e = w.write_events(&ev(10)).unwrap_err().to_string();
        assert!(e.contains("late.aedat") && e.contains("out of order"), "{e}");
    }
}
