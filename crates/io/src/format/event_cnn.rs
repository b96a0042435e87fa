//! event_cnn_minimal / Monash HDF5 (`train/data_formats/event_packagers.py`), reader. See `formats.md`.
//!
//! `events/xs`, `events/ys` (i16), `events/ts` (f64 seconds, converted to the nearest µs), `events/ps`
//! (bool, ON = true); `images/image%09d` u8 H×W (or H×W×3 BGR, converted to grey) with attribute
//! `timestamp` in seconds; root attribute `sensor_resolution` = (H, W), the opposite order to E2PD.

use super::hdf5_util::{attr_f64, h5err, seconds_to_us, sensor_resolution};
use crate::error::{Error, Position, Result};
use crate::event::{Event, EventBatch};
use crate::format::pump::{next_framed_item, Framed, Merge};
use crate::format::reader::{Format, ReaderOptions, RecordingReader};
use crate::frame::Frame;
use crate::recording::{Item, RecordingInfo};
use hdf5_pure::{Dataset, File};
use std::path::Path;

const ROWS_PER_READ: u64 = 1 << 16;

/// Streaming event_cnn_minimal reader.
pub struct EventCnnReader {
    info: RecordingInfo,
    file: File,
    columns: [Dataset; 4],
    n_events: u64,
    next_row: u64,
    m: Merge,
    images: Vec<(i64, String)>,
    next_image: usize,
}

impl EventCnnReader {
    pub(crate) fn from_file(path: &Path, file: File, size: u64, options: &ReaderOptions) -> Result<Self> {
        let root = file.root().attrs().map_err(|e| h5err(path, "/ attributes", e))?;
        let geometry = sensor_resolution(path, &root, options, false)?;
        let col = |name: &str| {
            file.dataset(&format!("events/{name}"))
                .map_err(|e| h5err(path, &format!("/events/{name}"), e))
        };
        let columns = [col("xs")?, col("ys")?, col("ts")?, col("ps")?];
        let mut n_events = None;
        for (c, name) in columns.iter().zip(["xs", "ys", "ts", "ps"]) {
            let s = c.shape().map_err(|e| h5err(path, name, e))?;
            let n = s.first().copied().unwrap_or(0);
            if s.len() != 1 || n_events.is_some_and(|m| m != n) {
                return Err(Error::corrupt(
                    path,
                    Position::Whole,
                    "events/xs, ys, ts, ps as 1-D columns of one length",
                    format!("events/{name} of shape {s:?}"),
                ));
            }
            n_events = Some(n);
        }
        let mut images = Vec::new();
        if let Ok(g) = file.group("images") {
            for name in g.datasets().map_err(|e| h5err(path, "/images", e))? {
                let obj = format!("images/{name}");
                let ds = file.dataset(&obj).map_err(|e| h5err(path, &obj, e))?;
                let attrs = ds.attrs().map_err(|e| h5err(path, &obj, e))?;
                let s = attr_f64(&attrs, "timestamp").ok_or_else(|| {
                    Error::corrupt(path, Position::Whole, format!("attribute timestamp on /{obj}"), "none")
                })?;
                images.push((seconds_to_us(path, &obj, 0, s)?, obj));
            }
        }
        images.sort();
        if !options.frames {
            images.clear();
        }
        let info = RecordingInfo {
            format: Format::EventCnn,
            path: path.to_path_buf(),
            geometry,
            mosaic: options.mosaic_or_default(),
            event_orientation: options.event_orientation.unwrap_or_default(),
            frame_orientation: options.frame_orientation.unwrap_or_default(),
            source: String::new(),
            size_bytes: size,
        };
        Ok(Self {
            info,
            file,
            columns,
            n_events: n_events.unwrap_or(0),
            next_row: 0,
            m: Merge::new(options.max_batch_events.max(1)),
            images,
            next_image: 0,
        })
    }

    fn refill(&mut self) -> Result<()> {
        let path = &self.info.path;
        let (s, n) = (self.next_row, ROWS_PER_READ.min(self.n_events - self.next_row));
        let [cx, cy, ct, cp] = &self.columns;
        let xs = cx.read_i32_rows(s, n).map_err(|e| h5err(path, "/events/xs", e))?;
        let ys = cy.read_i32_rows(s, n).map_err(|e| h5err(path, "/events/ys", e))?;
        let ts = ct.read_f64_rows(s, n).map_err(|e| h5err(path, "/events/ts", e))?;
        let ps = cp.read_i32_rows(s, n).map_err(|e| h5err(path, "/events/ps", e))?;
        if [xs.len(), ys.len(), ts.len(), ps.len()].iter().any(|&l| l as u64 != n) {
            return Err(Error::corrupt(
                path,
                Position::Row(s),
                format!("{n} rows in each events column"),
                "fewer",
            ));
        }
        let g = self.info.geometry;
        let mut b = EventBatch::with_capacity(n as usize);
        for i in 0..n as usize {
            let row = s + i as u64;
            let t = match seconds_to_us(path, "/events/ts", row, ts[i]) {
                Ok(t) => t,
                Err(e) => {
                    self.m.pending = b;
                    return Err(e);
                }
            };
            let fail = |expected: String, found: String| Error::corrupt(path, Position::Row(row), expected, found);
            if xs[i] < 0 || ys[i] < 0 || xs[i] >= g.width as i32 || ys[i] >= g.height as i32 {
                self.m.pending = b;
                return Err(fail(
                    format!("events x, y inside {}x{}", g.width, g.height),
                    format!("x={} y={}", xs[i], ys[i]),
                ));
            }
            if self.m.last_t.is_some_and(|p| t < p) {
                self.m.pending = b;
                return Err(fail(
                    "/events/ts not decreasing".into(),
                    format!("{t} µs after {} µs", self.m.last_t.unwrap_or(0)),
                ));
            }
            self.m.last_t = Some(t);
            b.push(Event {
                t,
                x: xs[i] as u16,
                y: ys[i] as u16,
                polarity: ps[i] > 0,
            });
        }
        self.next_row += n;
        self.m.pending = b;
        Ok(())
    }

    fn read_image(&self, k: usize) -> Result<Frame> {
        let path = &self.info.path;
        let (t, obj) = &self.images[k];
        let ds = self.file.dataset(obj).map_err(|e| h5err(path, obj, e))?;
        let shape = ds.shape().map_err(|e| h5err(path, obj, e))?;
        let px = ds.read_u8().map_err(|e| h5err(path, obj, e))?;
        let g = self.info.geometry;
        let (h, w) = (g.height as u64, g.width as u64);
        let grey: Vec<u16> = match shape.as_slice() {
            [sh, sw] if *sh == h && *sw == w => px.into_iter().map(u16::from).collect(),
            [sh, sw, 3] if *sh == h && *sw == w => px
                .chunks_exact(3)
                .map(|c| ((114 * c[0] as u32 + 587 * c[1] as u32 + 299 * c[2] as u32 + 500) / 1000) as u16)
                .collect(),
            other => {
                return Err(Error::corrupt(
                    path,
                    Position::Whole,
                    format!("/{obj} of shape ({h}, {w}) or ({h}, {w}, 3)"),
                    format!("{other:?}"),
                ))
            }
        };
        Ok(Frame {
            width: g.width,
            height: g.height,
            bit_depth: 8,
            exposure_start_us: *t,
            exposure_end_us: *t,
            timestamp_us: *t,
            pixels: grey,
        })
    }
}

impl Framed for EventCnnReader {
    fn merge(&mut self) -> &mut Merge {
        &mut self.m
    }

    fn events_left(&self) -> bool {
        self.next_row < self.n_events
    }

    fn refill(&mut self) -> Result<()> {
        EventCnnReader::refill(self)
    }

    fn next_frame_t(&self) -> Option<i64> {
        self.images.get(self.next_image).map(|x| x.0)
    }

    fn take_frame(&mut self) -> Result<Frame> {
        self.next_image += 1;
        self.read_image(self.next_image - 1)
    }

    fn stop(&mut self) {
        self.n_events = self.next_row;
        self.images.truncate(self.next_image);
    }
}

impl RecordingReader for EventCnnReader {
    fn info(&self) -> &RecordingInfo {
        &self.info
    }

    /// The first and last rows of `events/ts` (two small reads) and the image timestamps, which are read
    /// on opening.
    fn indexed_span(&self) -> Option<(i64, i64)> {
        let path = &self.info.path;
        let row = |k: u64| {
            let v = self.columns[2].read_f64_rows(k, 1).ok()?;
            seconds_to_us(path, "/events/ts", k, *v.first()?).ok()
        };
        let events = if self.n_events > 0 {
            Some((row(0)?, row(self.n_events - 1)?))
        } else {
            None
        };
        let images = self.images.first().zip(self.images.last()).map(|(a, b)| (a.0, b.0));
        match (events, images) {
            (Some((a, b)), Some((c, d))) => Some((a.min(c), b.max(d))),
            (one, other) => one.or(other),
        }
    }

    fn next_item(&mut self) -> Result<Option<Item>> {
        next_framed_item(self)
    }
}
