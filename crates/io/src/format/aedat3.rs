//! AEDAT 3.1 (cAER / DV before 4.0): polarity and frame packets, reader and a compact writer. See
//! `formats.md`.
//!
//! After the `#!AER-DAT3.1` text header (ending with `#!END-HEADER`), the file is a sequence of packets,
//! all little-endian: a 28-byte header (eventType, eventSource as i16; eventSize, eventTSOffset,
//! eventTSOverflow, eventCapacity, eventNumber, eventValid as i32) and eventCapacity × eventSize bytes.
//! Full timestamps are `(overflow << 31) | ts`. Polarity events (type 1) pack valid (bit 0), polarity
//! (bit 1), y (bits 2–16) and x (bits 17–31); frames (type 2) hold u16 samples scaled to 16 bits,
//! row-major from the top-left. Other packet types are skipped.

use crate::error::{Error, Position, Result};
use crate::event::{Event, EventBatch};
use crate::format::order::TimeOrderer;
use crate::format::pump::{next_packet_item, Packets, Pump};
use crate::format::reader::{Format, ReaderOptions, RecordingReader};
use crate::format::source::ByteSource;
use crate::frame::{midpoint, Frame};
use crate::geometry::SensorGeometry;
use crate::output::atomic::write_atomic;
use crate::recording::{Item, RecordingInfo};
use std::path::{Path, PathBuf};

/// `#!AER-DAT3.1`.
pub const MAGIC: &[u8] = b"#!AER-DAT3.1";
const END_HEADER: &[u8] = b"#!END-HEADER";
const PACKET_HEADER: u64 = 28;
const POLARITY: i16 = 1;
const FRAME: i16 = 2;
const FRAME_HEADER: usize = 36;

/// Sensor size of a device named in a `#Source` header line.
pub fn device_geometry(name: &str) -> Option<SensorGeometry> {
    let n = name.to_ascii_uppercase();
    if n.contains("346") {
        Some(SensorGeometry::DAVIS346)
    } else if n.contains("240") {
        Some(SensorGeometry {
            width: 240,
            height: 180,
        })
    } else if n.contains("640") || n.contains("DVXPLORER") {
        Some(SensorGeometry {
            width: 640,
            height: 480,
        })
    } else if n.contains("128") {
        Some(SensorGeometry {
            width: 128,
            height: 128,
        })
    } else {
        None
    }
}

/// Streaming AEDAT 3.1 reader.
pub struct Aedat3Reader {
    src: ByteSource,
    info: RecordingInfo,
    pump: Pump,
    buf: Vec<u8>,
    last_event_t: Option<i64>,
    last_frame_t: Option<i64>,
    frames: bool,
    /// First and last polarity event times, from a walk over the packet headers at opening.
    span: Option<(i64, i64)>,
}

/// A packet's 28-byte header.
struct PacketHeader {
    ty: i16,
    size: i32,
    ts_off: i32,
    overflow: i32,
    capacity: i32,
    number: i32,
}

/// What is wrong with a packet header.
enum BadHeader {
    /// At this offset from the header's start: what was expected, what was found.
    Corrupt(u64, String, String),
    /// The body it announces runs past the end of the file.
    Truncated(String),
}

impl PacketHeader {
    fn parse(h: &[u8; PACKET_HEADER as usize]) -> Self {
        let i16_at = |o: usize| i16::from_le_bytes([h[o], h[o + 1]]);
        let i32_at = |o: usize| i32::from_le_bytes(h[o..o + 4].try_into().expect("28 bytes"));
        Self {
            ty: i16_at(0),
            size: i32_at(4),
            ts_off: i32_at(8),
            overflow: i32_at(12),
            capacity: i32_at(16),
            number: i32_at(20),
        }
    }

    /// The body's length in bytes, with the header's fields checked against each other and the
    /// body against the `remaining` bytes of the file.
    fn body_len(&self, remaining: u64) -> std::result::Result<u64, BadHeader> {
        let Self {
            size,
            ts_off,
            overflow,
            capacity,
            number,
            ..
        } = *self;
        if size <= 0 || capacity < 0 || number < 0 || number > capacity || overflow < 0 {
            return Err(BadHeader::Corrupt(
                0,
                "a packet header with eventSize > 0 and 0 <= eventNumber <= eventCapacity".into(),
                format!("size {size}, number {number}, capacity {capacity}, overflow {overflow}"),
            ));
        }
        if ts_off < 0 || ts_off as i64 + 4 > size as i64 {
            return Err(BadHeader::Corrupt(
                8,
                format!("an eventTSOffset inside the {size}-byte event"),
                ts_off.to_string(),
            ));
        }
        let body = size as u64 * capacity as u64;
        if body > remaining {
            return Err(BadHeader::Truncated(format!(
                "a packet body of {capacity} x {size} bytes"
            )));
        }
        Ok(body)
    }
}

/// The first and last polarity event times: a walk from packet header to packet header (28 bytes
/// read per packet, the bodies skipped) and two 4-byte reads; None where a header does not parse
/// (the reader then reports the damage where it reaches it). Leaves `src` where it found it.
fn event_span(src: &mut ByteSource) -> Option<(i64, i64)> {
    let start = src.pos();
    let span = walk_headers(src);
    let _ = src.seek_to(start);
    span
}

fn walk_headers(src: &mut ByteSource) -> Option<(i64, i64)> {
    let (mut first, mut last) = (None, None);
    while !src.at_end() {
        let pos = src.pos();
        let mut h = [0u8; PACKET_HEADER as usize];
        src.read_exact(&mut h, "a packet header").ok()?;
        let hd = PacketHeader::parse(&h);
        let body = hd.body_len(src.remaining()).ok()?;
        if hd.ty == POLARITY && hd.number > 0 {
            let high = (hd.overflow as i64) << 31;
            let mut ts_at = |k: i32| -> Option<i64> {
                src.seek_to(pos + PACKET_HEADER + k as u64 * hd.size as u64 + hd.ts_off as u64)
                    .ok()?;
                let mut b = [0u8; 4];
                src.read_exact(&mut b, "a timestamp").ok()?;
                Some(high | i32::from_le_bytes(b) as i64)
            };
            if first.is_none() {
                first = ts_at(0);
            }
            last = ts_at(hd.number - 1);
        }
        src.seek_to(pos + PACKET_HEADER + body).ok()?;
    }
    first.zip(last)
}

impl Aedat3Reader {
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
                "'#!AER-DAT3.1'",
                String::from_utf8_lossy(&first[..first.len().min(16)]),
            ));
        }
        let mut device = String::new();
        loop {
            let pos = src.pos();
            let Some(line) = src.read_line(1 << 20)? else {
                return Err(Error::truncated(&path, Position::Byte(pos), "the '#!END-HEADER' line"));
            };
            if line.starts_with(END_HEADER) {
                break;
            }
            if !line.starts_with(b"#") {
                return Err(Error::corrupt(
                    &path,
                    Position::Byte(pos),
                    "a '#' header line or '#!END-HEADER'",
                    String::from_utf8_lossy(&line[..line.len().min(32)]),
                ));
            }
            let text = String::from_utf8_lossy(&line);
            if let Some(rest) = text.strip_prefix("#Source ") {
                if device.is_empty() {
                    device = rest.split_once(':').map_or(rest, |(_, d)| d).trim().to_string();
                }
            }
        }
        let geometry = options
            .geometry
            .or_else(|| device_geometry(&device))
            .ok_or_else(|| Error::Unsupported {
                path: path.clone(),
                what: format!("AEDAT 3.1 source device '{device}' of unknown size; pass the sensor size"),
            })?;
        let info = RecordingInfo {
            format: Format::Aedat3,
            path,
            geometry,
            mosaic: options.mosaic_or_default(),
            event_orientation: options.event_orientation.unwrap_or_default(),
            frame_orientation: options.frame_orientation.unwrap_or_default(),
            source: device,
            size_bytes: src.len(),
        };
        let orderer = TimeOrderer::new(info.path.clone(), options.max_frame_lag_us, options.max_batch_events);
        let span = event_span(&mut src);
        Ok(Self {
            src,
            info,
            pump: Pump::new(orderer),
            buf: Vec::new(),
            last_event_t: None,
            last_frame_t: None,
            frames: options.frames,
            span,
        })
    }

    fn corrupt(&self, pos: u64, expected: impl Into<String>, found: impl Into<String>) -> Error {
        Error::corrupt(&self.info.path, Position::Byte(pos), expected, found)
    }

    fn read_packet(&mut self) -> Result<bool> {
        if self.src.at_end() {
            return Ok(false);
        }
        let pos = self.src.pos();
        let mut h = [0u8; PACKET_HEADER as usize];
        self.src.read_exact(&mut h, "a 28-byte packet header")?;
        let hd = PacketHeader::parse(&h);
        let body = hd.body_len(self.src.remaining()).map_err(|bad| match bad {
            BadHeader::Corrupt(at, expected, found) => self.corrupt(pos + at, expected, found),
            BadHeader::Truncated(what) => Error::truncated(&self.info.path, Position::Byte(pos), what),
        })?;
        let (ty, size, ts_off, overflow) = (hd.ty, hd.size, hd.ts_off, hd.overflow);
        let mut buf = std::mem::take(&mut self.buf);
        self.src.read_into(&mut buf, body, "a packet body")?;
        let r = match ty {
            POLARITY => self.polarity(&buf, pos, size as usize, ts_off as usize, overflow),
            FRAME if self.frames => self.decode_frames(&buf, pos, size as usize, overflow),
            _ => Ok(()),
        };
        self.buf = buf;
        r.map(|_| true)
    }

    fn polarity(&mut self, body: &[u8], pos: u64, size: usize, ts_off: usize, overflow: i32) -> Result<()> {
        if size != 8 {
            return Err(self.corrupt(pos + 4, "eventSize 8 for polarity events", size.to_string()));
        }
        let g = self.info.geometry;
        let high = (overflow as i64) << 31;
        let mut batch = EventBatch::with_capacity(body.len() / 8);
        for (i, e) in body.chunks_exact(8).enumerate() {
            let data = u32::from_le_bytes(e[0..4].try_into().expect("8 bytes"));
            if data & 1 == 0 {
                continue;
            }
            let ts = i32::from_le_bytes(e[ts_off..ts_off + 4].try_into().expect("checked offset"));
            let at = pos + PACKET_HEADER + 8 * i as u64;
            if ts < 0 {
                self.pump.orderer.push_events(batch);
                return Err(self.corrupt(at + ts_off as u64, "a non-negative 31-bit timestamp", ts.to_string()));
            }
            let t = high | ts as i64;
            let x = ((data >> 17) & 0x7FFF) as u16;
            let y = ((data >> 2) & 0x7FFF) as u16;
            if x >= g.width || y >= g.height {
                self.pump.orderer.push_events(batch);
                return Err(self.corrupt(
                    at,
                    format!("a polarity event inside the {}x{} sensor", g.width, g.height),
                    format!("x={x} y={y}"),
                ));
            }
            if self.last_event_t.is_some_and(|p| t < p) {
                self.pump.orderer.push_events(batch);
                return Err(self.corrupt(
                    at + ts_off as u64,
                    format!(
                        "timestamps not decreasing (previous {})",
                        self.last_event_t.unwrap_or(0)
                    ),
                    t.to_string(),
                ));
            }
            self.last_event_t = Some(t);
            let (x, y) = self.info.event_orientation.apply(x, y, g);
            batch.push(Event {
                t,
                x,
                y,
                polarity: data & 2 != 0,
            });
        }
        self.pump.orderer.push_events(batch);
        Ok(())
    }

    fn decode_frames(&mut self, body: &[u8], pos: u64, size: usize, overflow: i32) -> Result<()> {
        if size < FRAME_HEADER {
            return Err(self.corrupt(
                pos + 4,
                format!("eventSize of at least {FRAME_HEADER} for frames"),
                size.to_string(),
            ));
        }
        let high = (overflow as i64) << 31;
        for (i, e) in body.chunks_exact(size).enumerate() {
            let at = pos + PACKET_HEADER + (size * i) as u64;
            let word = |o: usize| i32::from_le_bytes(e[o..o + 4].try_into().expect("frame header"));
            let info = word(0) as u32;
            if info & 1 == 0 {
                continue;
            }
            let channels = (info >> 1) & 7;
            let (lx, ly, px, py) = (word(20), word(24), word(28), word(32));
            if channels != 1 {
                return Err(Error::Unsupported {
                    path: self.info.path.clone(),
                    what: format!("frame at byte {at} with {channels} colour channels (grey frames only)"),
                });
            }
            if lx <= 0 || ly <= 0 || lx > u16::MAX as i32 || ly > u16::MAX as i32 || px != 0 || py != 0 {
                return Err(self.corrupt(
                    at + 20,
                    "a full frame of positive size at position (0, 0)",
                    format!("{lx}x{ly} at ({px}, {py})"),
                ));
            }
            let n = lx as usize * ly as usize;
            if FRAME_HEADER + 2 * n > size {
                return Err(self.corrupt(
                    at,
                    format!("eventSize of at least {} for a {lx}x{ly} frame", FRAME_HEADER + 2 * n),
                    size.to_string(),
                ));
            }
            let (soe, eoe) = (word(12), word(16));
            if soe < 0 || eoe < soe {
                return Err(self.corrupt(
                    at + 12,
                    "0 <= start of exposure <= end of exposure",
                    format!("{soe}..{eoe}"),
                ));
            }
            let pixels: Vec<u16> = e[FRAME_HEADER..FRAME_HEADER + 2 * n]
                .chunks_exact(2)
                .map(|b| u16::from_le_bytes([b[0], b[1]]))
                .collect();
            let (s, end) = (high | soe as i64, high | eoe as i64);
            let mut frame = Frame {
                width: lx as u16,
                height: ly as u16,
                bit_depth: 16,
                exposure_start_us: s,
                exposure_end_us: end,
                timestamp_us: midpoint(s, end),
                pixels,
            };
            let o = self.info.frame_orientation;
            if o.flip_x || o.flip_y {
                let g = SensorGeometry {
                    width: frame.width,
                    height: frame.height,
                };
                let mut out = vec![0; n];
                for y in 0..frame.height {
                    for x in 0..frame.width {
                        let (tx, ty) = o.apply(x, y, g);
                        out[ty as usize * lx as usize + tx as usize] = frame.at(x as usize, y as usize);
                    }
                }
                frame.pixels = out;
            }
            if self.last_frame_t.is_some_and(|p| frame.timestamp_us < p) {
                return Err(self.corrupt(
                    at + 12,
                    "frame timestamps not decreasing",
                    frame.timestamp_us.to_string(),
                ));
            }
            self.last_frame_t = Some(frame.timestamp_us);
            self.pump.orderer.push_frame(frame);
        }
        Ok(())
    }
}

impl Packets for Aedat3Reader {
    fn pump(&mut self) -> &mut Pump {
        &mut self.pump
    }

    fn read_more(&mut self) -> Result<bool> {
        self.read_packet()
    }
}

impl RecordingReader for Aedat3Reader {
    fn info(&self) -> &RecordingInfo {
        &self.info
    }

    /// The first and last polarity events' times, found at opening from the packet headers.
    fn indexed_span(&self) -> Option<(i64, i64)> {
        self.span
    }

    fn next_item(&mut self) -> Result<Option<Item>> {
        next_packet_item(self)
    }
}

fn packet_header(out: &mut Vec<u8>, ty: i16, size: i32, ts_off: i32, overflow: i32, n: i32) {
    out.extend_from_slice(&ty.to_le_bytes());
    out.extend_from_slice(&1i16.to_le_bytes());
    for v in [size, ts_off, overflow, n, n, n] {
        out.extend_from_slice(&v.to_le_bytes());
    }
}

fn encode_events(out: &mut Vec<u8>, events: &EventBatch, range: std::ops::Range<usize>) -> Result<()> {
    let mut i = range.start;
    while i < range.end {
        if events.t[i] < 0 {
            return Err(Error::InvalidData("AEDAT 3.1 timestamps must be non-negative".into()));
        }
        let epoch = events.t[i] >> 31;
        let j = i + events.t[i..range.end].iter().take_while(|&&t| t >> 31 == epoch).count();
        packet_header(out, POLARITY, 8, 4, epoch as i32, (j - i) as i32);
        for k in i..j {
            let data =
                1u32 | ((events.polarity[k] as u32) << 1) | ((events.y[k] as u32) << 2) | ((events.x[k] as u32) << 17);
            out.extend_from_slice(&data.to_le_bytes());
            out.extend_from_slice(&((events.t[k] & 0x7FFF_FFFF) as i32).to_le_bytes());
        }
        i = j;
    }
    Ok(())
}

fn encode_frame(out: &mut Vec<u8>, f: &Frame) -> Result<()> {
    let epoch = f.exposure_start_us >> 31;
    if f.exposure_start_us < 0 || f.exposure_end_us >> 31 != epoch {
        return Err(Error::InvalidData(
            "AEDAT 3.1 frame exposure must be non-negative and not cross a timestamp overflow".into(),
        ));
    }
    let size = FRAME_HEADER + 2 * f.pixels.len();
    packet_header(out, FRAME, size as i32, 12, epoch as i32, 1);
    let lo = |t: i64| ((t & 0x7FFF_FFFF) as i32).to_le_bytes();
    out.extend_from_slice(&(1u32 | (1 << 1)).to_le_bytes());
    for t in [
        f.exposure_start_us,
        f.exposure_end_us,
        f.exposure_start_us,
        f.exposure_end_us,
    ] {
        out.extend_from_slice(&lo(t));
    }
    for v in [f.width as i32, f.height as i32, 0, 0] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    let shift = 16 - f.bit_depth.min(16);
    for p in &f.pixels {
        out.extend_from_slice(&(p << shift).to_le_bytes());
    }
    Ok(())
}

/// Encodes time-ordered events and frames as AEDAT 3.1 bytes, each frame packet placed after the events
/// that precede its end of exposure, as a camera would. Frame samples are scaled to 16 bits as cAER does.
/// Timestamps must be non-negative.
pub fn encode(device: &str, events: &EventBatch, frames: &[Frame]) -> Result<Vec<u8>> {
    let mut out =
        format!("#!AER-DAT3.1\r\n#Format: RAW\r\n#Source 1: {device}\r\n#Start-Time: polfuse\r\n#!END-HEADER\r\n")
            .into_bytes();
    let mut i = 0;
    for f in frames {
        let j = events.t.partition_point(|&t| t < f.exposure_end_us).max(i);
        encode_events(&mut out, events, i..j)?;
        encode_frame(&mut out, f)?;
        i = j;
    }
    encode_events(&mut out, events, i..events.len())?;
    Ok(out)
}

/// Writes [`encode`]d bytes to `path` atomically.
pub fn write(path: &Path, device: &str, events: &EventBatch, frames: &[Frame]) -> Result<()> {
    write_atomic(path, &encode(device, events, frames)?)
}
