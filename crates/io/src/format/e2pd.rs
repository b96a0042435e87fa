//! E2PD / PDAVIS HDF5 (`e2p/train/my_merge_h5.py` layout), reader and writer. See `formats.md`.
//!
//! Root datasets: `/events` u32 N×4 [t_µs, x, y, p∈{0,1}] (top-left rows), `/frame` u8 F×H×W raw mosaic,
//! `/frame_ts` u32 F, `/frame_idx` u64 F (the events before each frame: polfuse writes the frame's
//! place in the stream it was given, kept within the run of events at the frame's time, so a file
//! read and written again keeps its indices; upstream's binary search may land anywhere in such a
//! run, and the reader follows the stored indices while they agree with the timestamps, so that
//! between-frames windows are upstream's; without them, or from the first disagreement on, with a
//! warning, frames come before the events at their time), and the optional ground truth
//! `/intensity`, `/aolp`, `/dolp` u8 F×H/2×W/2 in the E2PD encodings; attribute `sensor_resolution` =
//! (W, H). polfuse adds optional items that other readers ignore: the attribute `t0_us` (added to
//! every timestamp, so absolute times survive the u32 columns), `/frame_exposure_us` u32 F, and, in
//! simulated files, `/event_label` u8 N, what made each event (0 signal, 1 shot noise, 2 leak, 3 hot
//! pixel; [`read_event_labels`]).
//! Events are read in row windows, so memory stays bounded on large files.

use super::hdf5_util::{attr_ints, h5err, open_file, sensor_resolution};
use crate::error::{Error, Position, Result};
use crate::event::{Event, EventBatch};
use crate::format::order::MergeStep;
use crate::format::pump::{next_framed_item, Framed, Merge};
use crate::format::reader::{Format, ReaderOptions, RecordingReader};
use crate::frame::Frame;
use crate::geometry::SensorGeometry;
use crate::output::atomic::write_atomic;
use crate::polarization::{unit_to_aolp, PolarizationImage};
use crate::recording::{Item, RecordingInfo, Truth};
use hdf5_pure::{AttrValue, Dataset, File, FileBuilder};
use std::f64::consts::{FRAC_PI_2, PI};
use std::path::{Path, PathBuf};

const ROWS_PER_READ: u64 = 1 << 16;

/// Streaming E2PD reader.
pub struct E2pdReader {
    info: RecordingInfo,
    events: Dataset,
    n_events: u64,
    next_row: u64,
    m: Merge,
    frames: Option<Dataset>,
    frame_ts: Vec<i64>,
    /// The stored `/frame_idx` while it is followed (see [`E2pdReader::index_step`]).
    frame_idx: Option<Vec<u64>>,
    exposure_us: Vec<i64>,
    next_frame: usize,
    truth: Option<[Dataset; 3]>,
    truth_due: Option<usize>,
    t0: i64,
    _file: File,
}

impl E2pdReader {
    /// Opens a file.
    pub fn open(path: &Path, options: &ReaderOptions) -> Result<Self> {
        let size = std::fs::metadata(path).map_err(|e| Error::io(path, "stat", e))?.len();
        Self::from_file(path, open_file(path, None)?, size, options)
    }

    /// Reads in-memory bytes.
    pub fn from_bytes(name: PathBuf, bytes: Vec<u8>, options: &ReaderOptions) -> Result<Self> {
        let size = bytes.len() as u64;
        let f = open_file(&name, Some(bytes))?;
        Self::from_file(&name, f, size, options)
    }

    pub(crate) fn from_file(path: &Path, file: File, size: u64, options: &ReaderOptions) -> Result<Self> {
        let root = file.root().attrs().map_err(|e| h5err(path, "/ attributes", e))?;
        let geometry = sensor_resolution(path, &root, options, true)?;
        let t0 = attr_ints(&root, "t0_us").and_then(|v| v.first().copied()).unwrap_or(0);
        let events = file.dataset("events").map_err(|e| h5err(path, "/events", e))?;
        let shape = events.shape().map_err(|e| h5err(path, "/events", e))?;
        let n_events = match shape.as_slice() {
            [n, 4] => *n,
            [0] => 0,
            other => {
                return Err(Error::corrupt(
                    path,
                    Position::Whole,
                    "/events of shape (N, 4)",
                    format!("{other:?}"),
                ))
            }
        };
        let (frames, frame_ts, exposure_us) = match file.dataset("frame").ok().filter(|_| options.frames) {
            None => (None, Vec::new(), Vec::new()),
            Some(ds) => {
                let fshape = ds.shape().map_err(|e| h5err(path, "/frame", e))?;
                let nf = match fshape.as_slice() {
                    [f, h, w] if *h == geometry.height as u64 && *w == geometry.width as u64 => *f,
                    other => {
                        return Err(Error::corrupt(
                            path,
                            Position::Whole,
                            format!("/frame of shape (F, {}, {})", geometry.height, geometry.width),
                            format!("{other:?}"),
                        ))
                    }
                };
                let ts_ds = file.dataset("frame_ts").map_err(|e| h5err(path, "/frame_ts", e))?;
                let ts: Vec<i64> = ts_ds
                    .read_f64()
                    .map_err(|e| h5err(path, "/frame_ts", e))?
                    .iter()
                    .map(|&t| t.round() as i64 + t0)
                    .collect();
                if ts.len() as u64 != nf {
                    return Err(Error::corrupt(
                        path,
                        Position::Whole,
                        format!("{nf} frame timestamps in /frame_ts"),
                        ts.len().to_string(),
                    ));
                }
                if let Some(k) = (1..ts.len()).find(|&k| ts[k] < ts[k - 1]) {
                    return Err(Error::corrupt(
                        path,
                        Position::Row(k as u64),
                        "/frame_ts not decreasing",
                        format!("{} after {}", ts[k], ts[k - 1]),
                    ));
                }
                let exp = match file.dataset("frame_exposure_us") {
                    Ok(d) => d
                        .read_f64()
                        .map_err(|e| h5err(path, "/frame_exposure_us", e))?
                        .iter()
                        .map(|&v| v.max(0.0) as i64)
                        .collect(),
                    Err(_) => vec![0; ts.len()],
                };
                if exp.len() != ts.len() {
                    return Err(Error::corrupt(
                        path,
                        Position::Whole,
                        format!("{} exposures in /frame_exposure_us", ts.len()),
                        exp.len().to_string(),
                    ));
                }
                (Some(ds), ts, exp)
            }
        };
        // Upstream splits windows at the stored indices; they are followed where they are usable.
        let frame_idx = match file.dataset("frame_idx") {
            Ok(ds) if frames.is_some() => {
                let idx = ds.read_u64().ok();
                let usable = idx.as_ref().is_some_and(|v| {
                    v.len() == frame_ts.len() && v.windows(2).all(|w| w[0] <= w[1]) && v.iter().all(|&i| i <= n_events)
                });
                if !usable {
                    tracing::warn!(
                        path = %path.display(),
                        "/frame_idx is not one index per frame, rising, within the events: windows follow the timestamps"
                    );
                }
                idx.filter(|_| usable)
            }
            _ => None,
        };
        let truth = match (file.dataset("intensity"), file.dataset("aolp"), file.dataset("dolp")) {
            (Ok(i), Ok(a), Ok(d)) if frames.is_some() => {
                let (mw, mh) = geometry.macro_size();
                for (name, ds) in [("intensity", &i), ("aolp", &a), ("dolp", &d)] {
                    let s = ds.shape().map_err(|e| h5err(path, name, e))?;
                    if s != [frame_ts.len() as u64, mh as u64, mw as u64] {
                        return Err(Error::corrupt(
                            path,
                            Position::Whole,
                            format!("/{name} of shape ({}, {mh}, {mw})", frame_ts.len()),
                            format!("{s:?}"),
                        ));
                    }
                }
                Some([i, a, d])
            }
            _ => None,
        };
        let info = RecordingInfo {
            format: Format::E2pd,
            path: path.to_path_buf(),
            geometry,
            mosaic: options.mosaic_or_default(),
            event_orientation: options.event_orientation.unwrap_or_default(),
            frame_orientation: options.frame_orientation.unwrap_or_default(),
            source: super::hdf5_util::attr_string(&root, "source").unwrap_or_default(),
            size_bytes: size,
        };
        Ok(Self {
            info,
            events,
            n_events,
            next_row: 0,
            m: Merge::new(options.max_batch_events.max(1)),
            frames,
            frame_ts,
            frame_idx,
            exposure_us,
            next_frame: 0,
            truth,
            truth_due: None,
            t0,
            _file: file,
        })
    }

    fn refill(&mut self) -> Result<()> {
        let path = &self.info.path;
        let n = ROWS_PER_READ.min(self.n_events - self.next_row);
        let raw = self
            .events
            .read_u32_rows(self.next_row, n)
            .map_err(|e| h5err(path, "/events", e))?;
        if raw.len() as u64 != 4 * n {
            return Err(Error::corrupt(
                path,
                Position::Row(self.next_row),
                format!("{} values in /events rows", 4 * n),
                raw.len().to_string(),
            ));
        }
        let g = self.info.geometry;
        let mut b = EventBatch::with_capacity(n as usize);
        for (i, r) in raw.chunks_exact(4).enumerate() {
            let row = self.next_row + i as u64;
            let t = r[0] as i64 + self.t0;
            let bad = |expected: String, found: String| Error::corrupt(path, Position::Row(row), expected, found);
            if r[1] >= g.width as u32 || r[2] >= g.height as u32 {
                self.m.pending = b;
                return Err(bad(
                    format!("/events x, y inside {}x{}", g.width, g.height),
                    format!("x={} y={}", r[1], r[2]),
                ));
            }
            if r[3] > 1 {
                self.m.pending = b;
                return Err(bad("/events polarity 0 or 1".into(), r[3].to_string()));
            }
            if self.m.last_t.is_some_and(|p| t < p) {
                self.m.pending = b;
                return Err(bad(
                    "/events timestamps not decreasing".into(),
                    format!("{t} after {}", self.m.last_t.unwrap_or(0)),
                ));
            }
            self.m.last_t = Some(t);
            b.push(Event {
                t,
                x: r[1] as u16,
                y: r[2] as u16,
                polarity: r[3] == 1,
            });
        }
        self.next_row += n;
        self.m.pending = b;
        Ok(())
    }

    fn read_frame(&self, k: usize) -> Result<Frame> {
        let path = &self.info.path;
        let ds = self.frames.as_ref().expect("frames exist");
        let px = ds.read_u8_rows(k as u64, 1).map_err(|e| h5err(path, "/frame", e))?;
        let g = self.info.geometry;
        if px.len() != g.pixels() {
            return Err(Error::corrupt(
                path,
                Position::Row(k as u64),
                format!("{} samples in /frame", g.pixels()),
                px.len().to_string(),
            ));
        }
        let t = self.frame_ts[k];
        let half = self.exposure_us[k] / 2;
        Ok(Frame {
            width: g.width,
            height: g.height,
            bit_depth: 8,
            exposure_start_us: t - half,
            exposure_end_us: t - half + self.exposure_us[k],
            timestamp_us: t,
            pixels: px.into_iter().map(u16::from).collect(),
        })
    }

    /// The next step by the stored `/frame_idx`: frame k comes after exactly the events of rows below
    /// its index, as upstream splits its windows, even inside a run of events at the frame's time. The
    /// indices are followed while they agree with the timestamps (the events before a frame no later
    /// than it, those after no earlier); at the first disagreement, or after a failure, the reader
    /// warns once and orders by time from there on (None: decide by time).
    fn index_step(&mut self) -> Option<MergeStep> {
        let idx = self.frame_idx.as_ref()?;
        if self.m.error.is_some() {
            return None;
        }
        let Some((&at, &t)) = idx.get(self.next_frame).zip(self.frame_ts.get(self.next_frame)) else {
            // No frame left: the rest are events.
            return (!self.m.pending.is_empty()).then(|| {
                let n = self.m.pending.len().min(self.m.max_batch);
                MergeStep::Events(self.m.pending.split_first(n))
            });
        };
        let row0 = self.next_row - self.m.pending.len() as u64;
        let before = at.saturating_sub(row0).min(self.m.pending.len() as u64) as usize;
        let agrees = if before > 0 {
            self.m.pending.t[before - 1] <= t
        } else {
            // At the frame's row: the events after it may not be earlier than the frame.
            self.m.pending.first_t().is_none_or(|e| e >= t) && (row0 == at || self.next_row >= self.n_events)
        };
        if !agrees {
            tracing::warn!(
                path = %self.info.path.display(),
                frame = self.next_frame,
                "/frame_idx disagrees with the timestamps here: windows follow the timestamps from this frame on"
            );
            self.frame_idx = None;
            return None;
        }
        Some(if before > 0 {
            MergeStep::Events(self.m.pending.split_first(before.min(self.m.max_batch)))
        } else {
            MergeStep::Frame
        })
    }

    fn read_truth(&self, k: usize) -> Result<Truth> {
        let path = &self.info.path;
        let [i, a, d] = self.truth.as_ref().expect("truth exists");
        let (w, h) = self.info.geometry.macro_size();
        let read = |ds: &Dataset, name: &str| -> Result<Vec<u8>> {
            let v = ds.read_u8_rows(k as u64, 1).map_err(|e| h5err(path, name, e))?;
            if v.len() != w * h {
                return Err(Error::corrupt(
                    path,
                    Position::Row(k as u64),
                    format!("{} values in /{name}", w * h),
                    v.len().to_string(),
                ));
            }
            Ok(v)
        };
        let (iv, av, dv) = (read(i, "intensity")?, read(a, "aolp")?, read(d, "dolp")?);
        let mut img = PolarizationImage::zeros(w, h);
        for j in 0..w * h {
            img.intensity[j] = iv[j] as f32 / 255.0;
            img.aolp[j] = unit_to_aolp(av[j] as f64 / 255.0) as f32;
            img.dolp[j] = dv[j] as f32 / 255.0;
        }
        Ok(Truth {
            timestamp_us: self.frame_ts[k],
            image: img,
        })
    }
}

impl Framed for E2pdReader {
    fn merge(&mut self) -> &mut Merge {
        &mut self.m
    }

    fn events_left(&self) -> bool {
        self.next_row < self.n_events
    }

    fn refill(&mut self) -> Result<()> {
        E2pdReader::refill(self)
    }

    fn next_frame_t(&self) -> Option<i64> {
        self.frame_ts.get(self.next_frame).copied()
    }

    /// The frame, with its truth due next.
    fn take_frame(&mut self) -> Result<Frame> {
        let k = self.next_frame;
        self.next_frame += 1;
        if self.truth.is_some() {
            self.truth_due = Some(k);
        }
        self.read_frame(k)
    }

    fn stop(&mut self) {
        self.n_events = self.next_row;
        self.frame_ts.truncate(self.next_frame);
    }

    fn merge_by_index(&mut self) -> Option<MergeStep> {
        self.index_step()
    }
}

impl RecordingReader for E2pdReader {
    fn has_truth(&self) -> bool {
        self.truth.is_some()
    }

    /// The first and last event rows (two small reads) and the frame times, which are read on opening.
    fn indexed_span(&self) -> Option<(i64, i64)> {
        let row = |k: u64| {
            let r = self.events.read_u32_rows(k, 1).ok()?;
            (r.len() == 4).then(|| r[0] as i64 + self.t0)
        };
        let events = if self.n_events > 0 {
            Some((row(0)?, row(self.n_events - 1)?))
        } else {
            None
        };
        let frames = self.frame_ts.first().zip(self.frame_ts.last()).map(|(&a, &b)| (a, b));
        match (events, frames) {
            (Some((a, b)), Some((c, d))) => Some((a.min(c), b.max(d))),
            (one, other) => one.or(other),
        }
    }

    fn info(&self) -> &RecordingInfo {
        &self.info
    }

    fn next_item(&mut self) -> Result<Option<Item>> {
        if let Some(k) = self.truth_due.take() {
            return self.read_truth(k).map(|t| Some(Item::Truth(t)));
        }
        next_framed_item(self)
    }
}

/// Collects a recording and writes it in the E2PD layout on [`finish`](Self::finish), atomically. Frames
/// are stored as 8-bit samples. Ground truth, when given, must exist for every frame timestamp.
pub struct E2pdWriter {
    path: PathBuf,
    geometry: SensorGeometry,
    origin_us: Option<i64>,
    source: String,
    events: Vec<u32>,
    event_t: Vec<i64>,
    frames: Vec<u8>,
    frame_t: Vec<i64>,
    /// Events written before each frame: its place in the stream.
    frame_pos: Vec<u64>,
    exposure: Vec<u32>,
    truth: Vec<Truth>,
    event_labels: Vec<u8>,
}

/// The `/event_label` column of an E2PD file (one code per event row: 0 signal, 1 shot noise, 2 leak, 3
/// hot pixel), or None when the file has none. Errors name the file when it cannot be read or the
/// column's length is not the event count.
pub fn read_event_labels(path: &Path) -> Result<Option<Vec<u8>>> {
    let file = open_file(path, None)?;
    let Ok(ds) = file.dataset("event_label") else {
        return Ok(None);
    };
    let labels = ds
        .read_u8_rows(0, u64::MAX)
        .map_err(|e| h5err(path, "/event_label", e))?;
    let events = file.dataset("events").map_err(|e| h5err(path, "/events", e))?;
    let n = events
        .shape()
        .map_err(|e| h5err(path, "/events", e))?
        .first()
        .copied()
        .unwrap_or(0);
    if labels.len() as u64 != n {
        return Err(Error::corrupt(
            path,
            Position::Whole,
            format!("{n} rows in /event_label, one per event"),
            labels.len().to_string(),
        ));
    }
    Ok(Some(labels))
}

impl E2pdWriter {
    /// A writer for `path`. `origin_us` is subtracted from every time (stored as `t0_us`); None picks 0
    /// when the first time fits the u32 columns, else the first time.
    pub fn new(path: &Path, geometry: SensorGeometry, origin_us: Option<i64>, source: &str) -> Self {
        Self {
            path: path.to_path_buf(),
            geometry,
            origin_us,
            source: source.to_string(),
            events: Vec::new(),
            event_t: Vec::new(),
            frames: Vec::new(),
            frame_t: Vec::new(),
            frame_pos: Vec::new(),
            exposure: Vec::new(),
            truth: Vec::new(),
            event_labels: Vec::new(),
        }
    }

    /// Adds the labels of the events written last (one code per event, in order; see
    /// [`read_event_labels`]). Either every event gets one or none does: [`finish`](Self::finish)
    /// refuses anything in between.
    pub fn write_event_labels(&mut self, labels: &[u8]) {
        self.event_labels.extend_from_slice(labels);
    }

    fn origin(&mut self, t: i64) -> i64 {
        *self
            .origin_us
            .get_or_insert(if (0..=u32::MAX as i64).contains(&t) { 0 } else { t })
    }

    fn rel(&mut self, t: i64) -> Result<u32> {
        let o = self.origin(t);
        u32::try_from(t - o)
            .map_err(|_| Error::InvalidData(format!("time {t} µs is outside the E2PD u32 range from origin {o}")))
    }

    /// Adds time-ordered events.
    pub fn write_events(&mut self, b: &EventBatch) -> Result<()> {
        for e in b.iter() {
            if e.x >= self.geometry.width || e.y >= self.geometry.height {
                return Err(Error::InvalidData(format!(
                    "event at ({}, {}) outside {}x{}",
                    e.x, e.y, self.geometry.width, self.geometry.height
                )));
            }
            if self.event_t.last().is_some_and(|&p| e.t < p) {
                return Err(Error::InvalidData("events must be written in time order".into()));
            }
            let t = self.rel(e.t)?;
            self.events
                .extend_from_slice(&[t, e.x as u32, e.y as u32, e.polarity as u32]);
            self.event_t.push(e.t);
        }
        Ok(())
    }

    /// Adds a frame (8-bit stored).
    pub fn write_frame(&mut self, f: &Frame) -> Result<()> {
        f.validate()?;
        if f.width != self.geometry.width || f.height != self.geometry.height {
            return Err(Error::InvalidData(format!(
                "frame of {}x{} on a {}x{} sensor",
                f.width, f.height, self.geometry.width, self.geometry.height
            )));
        }
        if self.frame_t.last().is_some_and(|&p| f.timestamp_us < p) {
            return Err(Error::InvalidData("frames must be written in time order".into()));
        }
        self.rel(f.timestamp_us)?;
        self.frames.extend(f.to_u8());
        self.frame_t.push(f.timestamp_us);
        self.frame_pos.push(self.event_t.len() as u64);
        self.exposure.push(u32::try_from(f.exposure_us()).unwrap_or(u32::MAX));
        Ok(())
    }

    /// The time of the last frame written, if any.
    pub fn last_frame_us(&self) -> Option<i64> {
        self.frame_t.last().copied()
    }

    /// Adds ground truth for a frame time (intensity in units of the APS full scale, [0, 1]).
    pub fn write_truth(&mut self, t: &Truth) -> Result<()> {
        let (w, h) = self.geometry.macro_size();
        if t.image.width != w || t.image.height != h {
            return Err(Error::InvalidData(format!(
                "truth of {}x{} for a {w}x{h} macro grid",
                t.image.width, t.image.height
            )));
        }
        self.truth.push(t.clone());
        Ok(())
    }

    /// Writes the file.
    pub fn finish(mut self) -> Result<()> {
        let origin = self.origin_us.unwrap_or(0);
        let (w, h) = (self.geometry.width as u64, self.geometry.height as u64);
        let nf = self.frame_t.len();
        let mut fb = FileBuilder::new();
        let n = self.event_t.len() as u64;
        fb.create_dataset("events")
            .with_u32_data(&self.events)
            .with_shape(&[n, 4]);
        if !self.event_labels.is_empty() {
            if self.event_labels.len() as u64 != n {
                return Err(Error::InvalidData(format!(
                    "{}: {} event labels for {n} events",
                    self.path.display(),
                    self.event_labels.len()
                )));
            }
            fb.create_dataset("event_label").with_u8_data(&self.event_labels);
        }
        if nf > 0 {
            let ts: Vec<u32> = self.frame_t.iter().map(|&t| (t - origin) as u32).collect();
            // Where the frame came in the stream, kept within the run of events at its time: a
            // file read with its /frame_idx (upstream's may point inside such a run) is written
            // back with the same indices, and a frame written out of place gets the nearest one.
            let idx: Vec<u64> = self
                .frame_t
                .iter()
                .zip(&self.frame_pos)
                .map(|(&t, &pos)| {
                    let before = self.event_t.partition_point(|&e| e < t) as u64;
                    let through = self.event_t.partition_point(|&e| e <= t) as u64;
                    pos.clamp(before, through)
                })
                .collect();
            fb.create_dataset("frame")
                .with_u8_data(&self.frames)
                .with_shape(&[nf as u64, h, w]);
            fb.create_dataset("frame_ts").with_u32_data(&ts);
            fb.create_dataset("frame_idx").with_u64_data(&idx);
            fb.create_dataset("frame_exposure_us").with_u32_data(&self.exposure);
        }
        if !self.truth.is_empty() {
            let (mw, mh) = self.geometry.macro_size();
            let mut enc = [Vec::new(), Vec::new(), Vec::new()];
            self.truth.sort_by_key(|t| t.timestamp_us);
            for &ft in &self.frame_t {
                let t = self
                    .truth
                    .binary_search_by_key(&ft, |t| t.timestamp_us)
                    .map(|k| &self.truth[k])
                    .map_err(|_| Error::InvalidData(format!("no ground truth at frame time {ft} µs")))?;
                // Truncated, as E2PD's encoding is (conventions.md), but with a margin of 1/1000
                // LSB: a byte k read from an E2PD file decodes to k/255 (or k·π/255 − π/2), which
                // may come back a hair below k, and must be written back as k (a read–write round
                // trip is the identity).
                let img = &t.image;
                let byte = |v: f64| (if v.is_finite() { v } else { 0.0 }.clamp(0.0, 1.0) * 255.0 + 1e-3).floor() as u8;
                enc[0].extend(img.intensity.iter().map(|&v| byte(v as f64)));
                enc[1].extend(img.aolp.iter().map(|&a| byte((a as f64 + FRAC_PI_2) / PI)));
                enc[2].extend(img.dolp.iter().map(|&v| byte(v as f64)));
            }
            self.truth.clear();
            for (name, data) in ["intensity", "aolp", "dolp"].iter().zip(&enc) {
                fb.create_dataset(name)
                    .with_u8_data(data)
                    .with_shape(&[nf as u64, mh as u64, mw as u64]);
            }
        }
        fb.set_attr("sensor_resolution", AttrValue::I64Array(vec![w as i64, h as i64]));
        fb.set_attr("t0_us", AttrValue::I64(origin));
        if !self.source.is_empty() {
            // Variable-length, as h5py writes strings: upstream E2P's loader calls
            // `data_sources.index(source)`, which a fixed-length (numpy.bytes_) value breaks.
            fb.set_attr("source", AttrValue::VarLenString(self.source.clone()));
        }
        let bytes = fb.finish().map_err(|e| h5err(&self.path, "write", e))?;
        write_atomic(&self.path, &bytes)
    }
}
