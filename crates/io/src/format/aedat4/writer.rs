//! AEDAT 4 writer: events (stream 0, EVTS) and frames (stream 1, FRME), with the file data table, written
//! atomically (a temporary file renamed on [`Aedat4Writer::finish`]).

use super::compression::{self, Compression};
use super::header;
use super::packet::{self, TableEntry};
use crate::error::{Error, Result};
use crate::event::EventBatch;
use crate::frame::Frame;
use crate::geometry::{MosaicLayout, SensorGeometry};
use crate::output::atomic::AtomicFile;
use std::path::Path;

/// Settings of the AEDAT 4 writer.
#[derive(Debug, Clone)]
pub struct WriterOptions {
    /// Packet compression.
    pub compression: Compression,
    /// Events per EVTS packet.
    pub events_per_packet: usize,
    /// Device or generator name stored as the streams' `source`.
    pub source: String,
    /// Polarizer layout recorded in the infoNode (`polarizerMosaic`), or None for a plain DAVIS.
    pub mosaic: Option<MosaicLayout>,
    /// `originalModuleName` of the streams. Readers treat "jAER" as a bottom-left source with 10-bit
    /// samples in 16-bit frames, so only set that when the data is laid out that way (tests, exchange).
    pub module: String,
    /// Significant bits of the frames, recorded for 16-bit storage (`frameBitDepth`), e.g. 10 for APS.
    pub frame_bit_depth: Option<u8>,
}

impl Default for WriterOptions {
    fn default() -> Self {
        Self {
            compression: Compression::Lz4,
            events_per_packet: 8192,
            source: "polfuse".into(),
            mosaic: None,
            module: "polfuse".into(),
            frame_bit_depth: None,
        }
    }
}

/// Streams events and frames into an AEDAT 4 file.
pub struct Aedat4Writer {
    out: AtomicFile,
    options: WriterOptions,
    geometry: SensorGeometry,
    table: Vec<TableEntry>,
    dtp_field: u64,
    last_event_t: i64,
    last_frame_t: i64,
}

impl Aedat4Writer {
    /// Creates `path` (atomically, on [`finish`](Self::finish)).
    pub fn create(path: &Path, geometry: SensorGeometry, options: WriterOptions) -> Result<Self> {
        let mut out = AtomicFile::create(path)?;
        let mosaic = options
            .mosaic
            .filter(|m| *m != MosaicLayout::None)
            .map(|m| m.to_string());
        let xml = header::info_node_xml(
            geometry.width,
            geometry.height,
            options.compression,
            &options.source,
            &options.module,
            mosaic.as_deref(),
            options.frame_bit_depth,
        );
        // Write a non-default placeholder so the field is present; patched in `finish`.
        let (hdr, field) = header::encode(options.compression, i64::MAX, &xml);
        out.write_all(header::MAGIC)?;
        out.write_all(&(hdr.len() as u32).to_le_bytes())?;
        let dtp_field = out.pos() + field as u64;
        out.write_all(&hdr)?;
        Ok(Self {
            out,
            options,
            geometry,
            table: Vec::new(),
            dtp_field,
            last_event_t: i64::MIN,
            last_frame_t: i64::MIN,
        })
    }

    fn packet(&mut self, stream_id: i32, payload: &[u8], n: i64, t0: i64, t1: i64) -> Result<()> {
        let data = compression::encode(self.options.compression, payload);
        let offset = self.out.pos();
        self.out.write_all(&stream_id.to_le_bytes())?;
        self.out.write_all(&(data.len() as i32).to_le_bytes())?;
        self.out.write_all(&data)?;
        self.table.push(TableEntry {
            byte_offset: offset + 8,
            stream_id,
            size: data.len() as i32,
            num_elements: n,
            t_start: t0,
            t_end: t1,
        });
        Ok(())
    }

    /// Appends time-ordered events (top-left coordinates on the writer's geometry).
    pub fn write_events(&mut self, batch: &EventBatch) -> Result<()> {
        if batch.is_empty() {
            return Ok(());
        }
        if !batch.is_time_ordered() || batch.t[0] < self.last_event_t {
            return Err(Error::InvalidData(
                "events must be written in non-decreasing time order".into(),
            ));
        }
        if let Some(i) =
            (0..batch.len()).find(|&i| batch.x[i] >= self.geometry.width || batch.y[i] >= self.geometry.height)
        {
            return Err(Error::InvalidData(format!(
                "event {i} at ({}, {}) lies outside the {}x{} sensor",
                batch.x[i], batch.y[i], self.geometry.width, self.geometry.height
            )));
        }
        let step = self.options.events_per_packet.max(1);
        let mut i = 0;
        while i < batch.len() {
            let j = (i + step).min(batch.len());
            let payload = packet::encode_events(batch, i..j);
            self.packet(0, &payload, (j - i) as i64, batch.t[i], batch.t[j - 1])?;
            i = j;
        }
        self.last_event_t = batch.t[batch.len() - 1];
        Ok(())
    }

    /// The frame bit depth the header declares (None: not declared).
    pub fn declared_bit_depth(&self) -> Option<u8> {
        self.options.frame_bit_depth
    }

    /// Appends a frame (frames in timestamp order).
    pub fn write_frame(&mut self, frame: &Frame) -> Result<()> {
        frame.validate()?;
        if frame.timestamp_us < self.last_frame_t {
            return Err(Error::InvalidData("frames must be written in timestamp order".into()));
        }
        if frame.width != self.geometry.width || frame.height != self.geometry.height {
            return Err(Error::InvalidData(format!(
                "frame of {}x{} on a {}x{} sensor",
                frame.width, frame.height, self.geometry.width, self.geometry.height
            )));
        }
        if self.options.frame_bit_depth.is_some_and(|b| frame.bit_depth > b) {
            return Err(Error::InvalidData(format!(
                "a {}-bit frame in a file declared {:?}-bit",
                frame.bit_depth, self.options.frame_bit_depth
            )));
        }
        let payload = packet::encode_frame(frame);
        self.packet(1, &payload, 1, frame.timestamp_us, frame.timestamp_us)?;
        self.last_frame_t = frame.timestamp_us;
        Ok(())
    }

    /// Writes the data table, patches the header and moves the file into place.
    pub fn finish(mut self) -> Result<()> {
        let dtp = self.out.pos();
        let table = compression::encode(self.options.compression, &packet::encode_table(&self.table));
        self.out.write_all(&table)?;
        self.out.patch(self.dtp_field, &(dtp as i64).to_le_bytes())?;
        self.out.commit()
    }
}
