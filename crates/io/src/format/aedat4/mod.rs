//! AEDAT 4.0 (iniVation DV, and jAER 3.x): our own pure-Rust decoder and encoder. See `formats.md`.
//!
//! File: magic, u32 length + IOHeader flatbuffer, then packets (i32 stream id, i32 size, one compressed
//! size-prefixed flatbuffer each), then the compressed FTAB data table at `dataTablePosition`. Timestamps
//! are absolute Unix µs. DV files are top-left; jAER-written files (`originalModuleName="jAER"`) are
//! bottom-left with 16-bit (10-bit ADC) frames and get a row flip by default.
//!
//! Packets are read in time order across streams from the packet table when the file has a complete
//! one (`plan`), else in file order through the reorder window of `TimeOrderer`. One event stream
//! and one frame stream are read: the first of each that the infoNode declares.

mod compression;
mod flatbuffer;
mod header;
mod packet;
mod plan;
mod writer;

pub use compression::Compression;
pub use writer::{Aedat4Writer, WriterOptions};

use crate::error::{Error, Position, Result};
use crate::event::EventBatch;
use crate::format::order::TimeOrderer;
use crate::format::pump::{next_packet_item, Packets, Pump};
use crate::format::reader::{Format, ReaderOptions, RecordingReader};
use crate::format::source::ByteSource;
use crate::geometry::{MosaicLayout, Orientation, SensorGeometry};
use crate::recording::{Item, RecordingInfo};
use header::{StreamDesc, StreamKind};
use packet::TableEntry;
use plan::Plan;
use std::path::{Path, PathBuf};

/// Streaming AEDAT 4 reader.
pub struct Aedat4Reader {
    src: ByteSource,
    info: RecordingInfo,
    compression: Compression,
    streams: Vec<StreamDesc>,
    packets_start: u64,
    data_table_pos: Option<u64>,
    gray16_bits: u8,
    frames: bool,
    event_stream: Option<i32>,
    frame_stream: Option<i32>,
    plan: Option<Plan>,
    pump: Pump,
    max_lag_us: i64,
    max_batch: usize,
    last_event_t: Option<i64>,
    last_frame_t: Option<i64>,
    min_t: Option<i64>,
    index: Option<Vec<TableEntry>>,
    raw: Vec<u8>,
    scratch: Vec<u8>,
    decoded_len: usize,
}

impl Aedat4Reader {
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
        let mut magic = [0u8; 14];
        src.read_exact(&mut magic, "the AEDAT 4 magic '#!AER-DAT4.0\\r\\n'")?;
        if &magic != header::MAGIC {
            return Err(Error::corrupt(
                &path,
                Position::Byte(0),
                "'#!AER-DAT4.0\\r\\n'",
                format!("{:?}", String::from_utf8_lossy(&magic)),
            ));
        }
        let len = src.read_u32_le("the IOHeader length")?;
        let hdr_pos = src.pos();
        let hdr = src.read_vec(len as u64, "the IOHeader flatbuffer")?;
        let io =
            header::decode(&hdr).map_err(|e| Error::corrupt(&path, Position::Byte(hdr_pos), e, "something else"))?;
        let packets_start = src.pos();
        if let Some(d) = io.data_table_pos {
            if d < packets_start {
                return Err(Error::corrupt(
                    &path,
                    Position::Byte(hdr_pos),
                    format!("a dataTablePosition after the header (>= {packets_start})"),
                    d.to_string(),
                ));
            }
        }
        let geo_stream = io
            .streams
            .iter()
            .find(|s| s.kind == StreamKind::Events && s.size_x.is_some())
            .or_else(|| {
                io.streams
                    .iter()
                    .find(|s| s.kind == StreamKind::Frames && s.size_x.is_some())
            });
        let geometry = match (geo_stream, options.geometry) {
            (_, Some(g)) => g,
            (Some(s), None) => SensorGeometry {
                width: s.size_x.unwrap_or(0),
                height: s.size_y.ok_or_else(|| {
                    Error::corrupt(
                        &path,
                        Position::Byte(hdr_pos),
                        format!("sizeY for stream {}", s.id),
                        "none",
                    )
                })?,
            },
            (None, None) => {
                return Err(Error::corrupt(
                    &path,
                    Position::Byte(hdr_pos),
                    "an EVTS or FRME stream with sizeX/sizeY in the infoNode",
                    "none",
                ))
            }
        };
        let jaer = io.streams.iter().any(|s| s.original_module == "jAER");
        let default_orient = if jaer {
            Orientation {
                flip_x: false,
                flip_y: true,
            }
        } else {
            Orientation::IDENTITY
        };
        let file_mosaic = io
            .streams
            .iter()
            .find_map(|s| s.mosaic.as_deref())
            .map(str::parse::<MosaicLayout>)
            .transpose()?;
        let source = io
            .streams
            .iter()
            .find(|s| !s.source.is_empty())
            .map(|s| format!("{} ({})", s.source, s.original_module))
            .unwrap_or_default();
        let gray16_bits = io
            .streams
            .iter()
            .find_map(|s| s.frame_bits)
            .unwrap_or(if jaer { 10 } else { 16 });
        let info = RecordingInfo {
            format: Format::Aedat4,
            path,
            geometry,
            mosaic: options.mosaic.or(file_mosaic).unwrap_or_default(),
            event_orientation: options.event_orientation.unwrap_or(default_orient),
            frame_orientation: options.frame_orientation.unwrap_or(default_orient),
            source,
            size_bytes: src.len(),
        };
        let first = |kind: StreamKind| io.streams.iter().find(|s| s.kind == kind).map(|s| s.id);
        let orderer = TimeOrderer::new(info.path.clone(), options.max_frame_lag_us, options.max_batch_events);
        let mut reader = Self {
            src,
            info,
            compression: io.compression,
            event_stream: first(StreamKind::Events),
            frame_stream: first(StreamKind::Frames),
            streams: io.streams,
            packets_start,
            data_table_pos: io.data_table_pos,
            gray16_bits,
            frames: options.frames,
            plan: None,
            pump: Pump::new(orderer),
            max_lag_us: options.max_frame_lag_us,
            max_batch: options.max_batch_events.max(1),
            last_event_t: None,
            last_frame_t: None,
            min_t: None,
            index: None,
            raw: Vec::new(),
            scratch: Vec::new(),
            decoded_len: 0,
        };
        reader.plan_from_table()?;
        Ok(reader)
    }

    /// Reads the packet table and, when it is complete, reads the packets in its time order from now on.
    /// A file without a table (a recording cut short) is read in file order; one whose table is damaged
    /// or incomplete too, with a warning that says why.
    fn plan_from_table(&mut self) -> Result<()> {
        let table = match self.read_data_table() {
            None => {
                tracing::debug!(
                    "{}: no packet table; packets are read in file order",
                    self.info.path.display()
                );
                return Ok(());
            }
            Some(Err(e)) => {
                tracing::warn!("{e}; packets are read in file order");
                return self.src.seek_to(self.packets_start);
            }
            Some(Ok(t)) => t,
        };
        self.src.seek_to(self.packets_start)?;
        match Plan::new(
            &table,
            self.packets_start,
            self.end_of_packets(),
            self.event_stream,
            self.frame_stream,
        ) {
            Ok(p) => self.plan = Some(p),
            Err(e) => tracing::warn!(
                "{}: the packet table does not describe the file (expected {e}); packets are read in file order",
                self.info.path.display()
            ),
        }
        self.index = Some(table);
        Ok(())
    }

    /// Reads the next packet the plan names; false when the plan is done.
    fn read_planned(&mut self) -> Result<bool> {
        let newest = self.pump.orderer.newest_event_t();
        let Some(entry) = self.plan.as_mut().and_then(|p| p.next(self.frames, newest)) else {
            return Ok(false);
        };
        let at = entry.byte_offset - 8;
        self.src.seek_to(at)?;
        match self.read_packet()? {
            Some((pos, sid, kind)) if sid == entry.stream_id => self.process_packet(pos, kind)?,
            found => {
                return Err(self.corrupt(
                    at,
                    format!("a packet of stream {} as the packet table says", entry.stream_id),
                    found.map_or("the end of the packets".into(), |(_, sid, _)| format!("stream {sid}")),
                ))
            }
        }
        Ok(true)
    }

    /// The last decoded payload.
    fn decoded(&self) -> &[u8] {
        &self.scratch[..self.decoded_len]
    }

    /// Compression of the packets.
    pub fn compression(&self) -> Compression {
        self.compression
    }

    /// The streams declared in the infoNode.
    pub fn streams(&self) -> &[StreamDesc] {
        &self.streams
    }

    fn end_of_packets(&self) -> u64 {
        self.data_table_pos.unwrap_or(self.src.len())
    }

    fn corrupt(&self, pos: u64, expected: impl Into<String>, found: impl Into<String>) -> Error {
        Error::corrupt(&self.info.path, Position::Byte(pos), expected, found)
    }

    /// Reads the next packet header and payload; returns its offset, stream id and decoded payload in
    /// `self.decoded()`, or None at the end of the packets.
    fn read_packet(&mut self) -> Result<Option<(u64, i32, StreamKind)>> {
        let end = self.end_of_packets();
        let pos = self.src.pos();
        if pos >= end {
            if pos > self.src.len() || (self.data_table_pos.is_some() && self.src.len() < end) {
                return Err(Error::truncated(
                    &self.info.path,
                    Position::Byte(self.src.len()),
                    format!("packets up to the data table at byte {end}"),
                ));
            }
            return Ok(None);
        }
        if self.src.at_end() {
            return Err(Error::truncated(
                &self.info.path,
                Position::Byte(pos),
                format!("packets up to the data table at byte {end}"),
            ));
        }
        let mut h = [0u8; 8];
        self.src.read_exact(&mut h, "a packet header (stream id, size)")?;
        let stream_id = i32::from_le_bytes(h[0..4].try_into().expect("8 bytes"));
        let size = i32::from_le_bytes(h[4..8].try_into().expect("8 bytes"));
        if size < 0 || pos + 8 + size as u64 > end {
            if size >= 0 && pos + 8 + size as u64 > self.src.len() {
                return Err(Error::truncated(
                    &self.info.path,
                    Position::Byte(pos),
                    format!("a packet payload of {size} bytes"),
                ));
            }
            return Err(self.corrupt(
                pos + 4,
                format!(
                    "a packet size within the {} bytes before byte {end}",
                    end.saturating_sub(pos + 8)
                ),
                size.to_string(),
            ));
        }
        if !self.streams.iter().any(|s| s.id == stream_id) {
            let ids: Vec<i32> = self.streams.iter().map(|s| s.id).collect();
            return Err(self.corrupt(
                pos,
                format!("a stream id declared in the infoNode {ids:?}"),
                stream_id.to_string(),
            ));
        }
        let kind = self
            .streams
            .iter()
            .find(|s| s.id == stream_id)
            .map_or(StreamKind::Other, |s| s.kind);
        let wanted = match kind {
            StreamKind::Events => Some(stream_id) == self.event_stream,
            StreamKind::Frames => self.frames && Some(stream_id) == self.frame_stream,
            _ => false,
        };
        if !wanted {
            self.src.skip(size as u64, "a packet payload")?;
            self.decoded_len = 0;
            return Ok(Some((pos, stream_id, StreamKind::Other)));
        }
        let mut raw = std::mem::take(&mut self.raw);
        self.src.read_into(&mut raw, size as u64, "a packet payload")?;
        let r = compression::decode(self.compression, &raw, &mut self.scratch);
        self.raw = raw;
        self.decoded_len = r.map_err(|e| self.corrupt(pos + 8, e, "undecodable data"))?;
        Ok(Some((pos, stream_id, kind)))
    }

    fn process_packet(&mut self, pos: u64, kind: StreamKind) -> Result<()> {
        let fb_err = |this: &Self, what: &str, e: flatbuffer::FbError| {
            this.corrupt(
                pos,
                format!(
                    "a valid {what} payload: {} (byte {} of the {}-byte decoded payload)",
                    e.what, e.offset, this.decoded_len
                ),
                "something else",
            )
        };
        match kind {
            StreamKind::Events => {
                let mut batch = EventBatch::new();
                packet::decode_events(
                    self.decoded(),
                    self.info.geometry,
                    self.info.event_orientation,
                    self.last_event_t,
                    &mut batch,
                )
                .map_err(|e| fb_err(self, "EVTS", e))?;
                if let Some(t0) = self.min_t {
                    let _ = batch.split_before(t0);
                }
                if let Some(t) = batch.last_t() {
                    self.last_event_t = Some(t);
                }
                self.pump.orderer.push_events(batch);
            }
            StreamKind::Frames if self.frames => {
                let frame = packet::decode_frame(self.decoded(), self.info.frame_orientation, self.gray16_bits)
                    .map_err(|e| fb_err(self, "FRME", e))?;
                if let Some(prev) = self.last_frame_t {
                    if frame.timestamp_us < prev {
                        return Err(self.corrupt(
                            pos,
                            format!("frame timestamps not decreasing (previous {prev})"),
                            frame.timestamp_us.to_string(),
                        ));
                    }
                }
                self.last_frame_t = Some(frame.timestamp_us);
                if self.min_t.is_none_or(|t0| frame.timestamp_us >= t0) {
                    self.pump.orderer.push_frame(frame);
                }
            }
            StreamKind::Frames | StreamKind::Imu | StreamKind::Triggers | StreamKind::Other => {}
        }
        Ok(())
    }

    /// The packet index: the file data table, or one rebuilt by walking the packets.
    pub fn index(&mut self) -> Result<Vec<TableEntry>> {
        if let Some(ix) = &self.index {
            return Ok(ix.clone());
        }
        let resume = self.src.pos();
        let ix = match self.read_data_table() {
            Some(Ok(ix)) => ix,
            Some(Err(e)) => {
                tracing::warn!("{e}; rebuilding the packet index by walking the file");
                self.rebuild_index()?
            }
            None => self.rebuild_index()?,
        };
        self.src.seek_to(resume)?;
        self.index = Some(ix.clone());
        Ok(ix)
    }

    fn read_data_table(&mut self) -> Option<Result<Vec<TableEntry>>> {
        let d = self.data_table_pos.filter(|&d| d < self.src.len())?;
        let read = |this: &mut Self| -> Result<Vec<TableEntry>> {
            this.src.seek_to(d)?;
            let raw = this.src.read_vec(this.src.len() - d, "the file data table")?;
            let mut dec = Vec::new();
            let n = compression::decode(this.compression, &raw, &mut dec)
                .map_err(|e| this.corrupt(d, e, "undecodable data"))?;
            packet::decode_table(&dec[..n]).map_err(|e| {
                this.corrupt(
                    d,
                    format!("a valid FTAB payload: {} (byte {})", e.what, e.offset),
                    "something else",
                )
            })
        };
        Some(read(self))
    }

    fn rebuild_index(&mut self) -> Result<Vec<TableEntry>> {
        self.src.seek_to(self.packets_start)?;
        let frames = std::mem::replace(&mut self.frames, true);
        let r = self.walk_packets();
        self.frames = frames;
        r
    }

    fn walk_packets(&mut self) -> Result<Vec<TableEntry>> {
        let mut out = Vec::new();
        while let Some((pos, sid, kind)) = self.read_packet()? {
            let span = match kind {
                StreamKind::Events => packet::event_span(self.decoded()).ok().flatten(),
                StreamKind::Frames => packet::decode_frame(self.decoded(), Orientation::IDENTITY, 16)
                    .ok()
                    .map(|f| (1, f.timestamp_us, f.timestamp_us)),
                _ => None,
            };
            if let Some((n, t0, t1)) = span {
                out.push(TableEntry {
                    byte_offset: pos + 8,
                    stream_id: sid,
                    size: (self.src.pos() - pos - 8) as i32,
                    num_elements: n as i64,
                    t_start: t0,
                    t_end: t1,
                });
            }
        }
        Ok(out)
    }
}

impl Packets for Aedat4Reader {
    fn pump(&mut self) -> &mut Pump {
        &mut self.pump
    }

    /// The next packet the plan names, or the next in the file without a usable packet table.
    fn read_more(&mut self) -> Result<bool> {
        if self.plan.is_some() {
            return self.read_planned();
        }
        match self.read_packet()? {
            Some((pos, _, kind)) => self.process_packet(pos, kind).map(|()| true),
            None => Ok(false),
        }
    }

    /// A frame the plan places before the events held is read before they are released.
    fn hold(&mut self) -> bool {
        let newest = self.pump.orderer.newest_event_t();
        self.plan.as_ref().is_some_and(|p| p.frame_due(self.frames, newest))
    }
}

impl RecordingReader for Aedat4Reader {
    fn info(&self) -> &RecordingInfo {
        &self.info
    }

    fn next_item(&mut self) -> Result<Option<Item>> {
        next_packet_item(self)
    }

    fn indexed_span(&self) -> Option<(i64, i64)> {
        let wanted = |sid: i32| Some(sid) == self.event_stream || Some(sid) == self.frame_stream;
        let entries = self.index.as_ref()?.iter().filter(|e| wanted(e.stream_id));
        entries.fold(None, |s, e| {
            Some(s.map_or((e.t_start, e.t_end), |(a, b): (i64, i64)| {
                (a.min(e.t_start), b.max(e.t_end))
            }))
        })
    }

    fn seek(&mut self, t_us: i64) -> Result<()> {
        if let Some(p) = self.plan.as_mut() {
            p.seek(t_us);
        } else {
            let ix = self.index()?;
            let first_at = |sid: Option<i32>| {
                ix.iter()
                    .filter(|e| Some(e.stream_id) == sid && e.t_end >= t_us)
                    .map(|e| e.byte_offset.saturating_sub(8))
                    .min()
            };
            let (ev, fr) = (first_at(self.event_stream), first_at(self.frame_stream));
            let target = ev.into_iter().chain(fr).min().unwrap_or(self.end_of_packets());
            self.src.seek_to(target)?;
        }
        self.pump = Pump::new(TimeOrderer::new(
            self.info.path.clone(),
            self.max_lag_us,
            self.max_batch,
        ));
        self.last_event_t = None;
        self.last_frame_t = None;
        self.min_t = Some(t_us);
        Ok(())
    }
}
