//! Reading and writing recordings: the [`RecordingReader`] trait, format detection and [`open`].
//!
//! Call order: [`open`] (or [`open_bytes`]) detects the format from the content (the [`MAGIC`] table, then
//! the file name), builds the reader and parses the header; [`RecordingReader::info`] describes the
//! source; [`RecordingReader::next_item`] yields [`Item`]s in time order until `Ok(None)`; an `Err` is
//! returned once, after every item decoded before the damage has been delivered, and the reader then
//! reports the end. [`RecordingReader::seek`] moves to a time, using the file's index where it has one.
//!
//! Every reader converts to the conventions of `conventions.md` at this boundary: top-left coordinates
//! (per-source flips in [`ReaderOptions`]), integer µs, frames stamped at mid-exposure.

pub mod aedat2;
pub mod aedat3;
pub mod aedat4;
pub mod atomic;
pub mod e2pd;
pub mod event_cnn;
mod hdf5_util;
pub mod npy;
mod order;
pub mod rpg_text;
pub mod snapshot;
mod source;

use crate::error::{Error, Result};
use crate::geometry::{MosaicLayout, Orientation, SensorGeometry};
use crate::recording::{Item, RecordingInfo};
use std::path::{Path, PathBuf};

/// The recording formats polfuse reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Format {
    /// AEDAT 2.0 (jAER).
    Aedat2,
    /// AEDAT 3.1.
    Aedat3,
    /// AEDAT 4 (DV, jAER 3).
    Aedat4,
    /// E2PD / PDAVIS HDF5 (`e2p/train/my_merge_h5.py` layout).
    E2pd,
    /// event_cnn_minimal / Monash HDF5.
    EventCnn,
    /// RPG / ECD text folder (events.txt, images.txt, images/).
    RpgText,
}

impl Format {
    /// Short stable name, as printed by `polfuse info`.
    pub fn name(self) -> &'static str {
        match self {
            Format::Aedat2 => "aedat2",
            Format::Aedat3 => "aedat3.1",
            Format::Aedat4 => "aedat4",
            Format::E2pd => "e2pd-hdf5",
            Format::EventCnn => "event-cnn-hdf5",
            Format::RpgText => "rpg-text",
        }
    }

    /// Format implied by a file extension (the fallback after content detection).
    pub fn from_extension(path: &Path) -> Option<Format> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "aedat4" => Some(Format::Aedat4),
            "aedat" | "aedat2" => Some(Format::Aedat2),
            "aedat3" => Some(Format::Aedat3),
            "txt" => Some(Format::RpgText),
            _ => None,
        }
    }
}

impl std::fmt::Display for Format {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Content signatures, checked in order. HDF5 files are told apart by their datasets after the signature.
pub const MAGIC: &[(&[u8], Format)] = &[
    (b"#!AER-DAT4.0", Format::Aedat4),
    (b"#!AER-DAT3.1", Format::Aedat3),
    (b"#!AER-DAT2.0", Format::Aedat2),
    (b"\x89HDF\r\n\x1a\n", Format::E2pd),
];

/// Per-source settings; `None` means "what the format implies".
#[derive(Debug, Clone, PartialEq)]
pub struct ReaderOptions {
    /// Polarizer layout in top-left coordinates; default [`MosaicLayout::E2P`].
    pub mosaic: Option<MosaicLayout>,
    /// Flips applied to event coordinates (default: the format's documented flips).
    pub event_orientation: Option<Orientation>,
    /// Flips applied to frames (default: the format's documented flips).
    pub frame_orientation: Option<Orientation>,
    /// Sensor size when the file does not state it (AEDAT 3.1 from an unknown device, RPG without images).
    pub geometry: Option<SensorGeometry>,
    /// How far behind the newest event a frame may arrive, µs (see the `order` module).
    pub max_frame_lag_us: i64,
    /// Largest event batch delivered at once.
    pub max_batch_events: usize,
    /// Decode frames (false: frames are skipped, without decompressing them where the format allows).
    pub frames: bool,
}

impl Default for ReaderOptions {
    fn default() -> Self {
        Self {
            mosaic: None,
            event_orientation: None,
            frame_orientation: None,
            geometry: None,
            max_frame_lag_us: order::DEFAULT_MAX_LAG_US,
            max_batch_events: 1 << 16,
            frames: true,
        }
    }
}

impl ReaderOptions {
    pub(crate) fn mosaic_or_default(&self) -> MosaicLayout {
        self.mosaic.unwrap_or_default()
    }
}

/// A time-ordered source of events, frames and ground truth. See the module documentation for the call order.
///
/// The order every reader guarantees, whatever order the file stores its streams in: events come in
/// non-decreasing time, and a frame or truth sample at time T (frames at mid-exposure) comes after
/// every event before T and before every event after T; events at exactly T come after it, except in
/// E2PD files whose `/frame_idx` places the frame inside such a run (upstream's windows). AEDAT 4 files with a complete packet
/// table are read in the table's time order, with one packet of each stream in memory; readers of
/// separately sorted sources (E2PD and event_cnn_minimal HDF5, RPG text) merge them; AEDAT 2.0, 3.1 and
/// AEDAT 4 without a usable table hold events back for up to [`ReaderOptions::max_frame_lag_us`]. A
/// frame stored further than that from its events is still delivered, out of place, and counted in one
/// warning at the end.
pub trait RecordingReader: Send {
    /// What the source is.
    fn info(&self) -> &RecordingInfo;

    /// The next item in time order, `Ok(None)` at the end.
    fn next_item(&mut self) -> Result<Option<Item>>;

    /// The time span of the recording's events and frames (first, last, µs) when the file states it
    /// in an index that was read on opening, without reading the data; None otherwise.
    fn indexed_span(&self) -> Option<(i64, i64)> {
        None
    }

    /// Whether the recording carries ground truth ([`Item::Truth`] items: E2PD's `intensity`, `aolp` and
    /// `dolp` at the frame times).
    fn has_truth(&self) -> bool {
        false
    }

    /// Positions the reader so that the next item is the first at or after `t_us`. Readers without an index
    /// return [`Error::Unsupported`]; [`Recording`] then skips forward instead.
    fn seek(&mut self, t_us: i64) -> Result<()> {
        let _ = t_us;
        Err(Error::Unsupported {
            path: self.info().path.clone(),
            what: format!("seeking in {} files", self.info().format),
        })
    }
}

/// Detects the format of `head` (the first bytes of a file) and its path.
pub fn detect(path: &Path, head: &[u8]) -> Result<Format> {
    for (magic, format) in MAGIC {
        if head.starts_with(magic) {
            if *format == Format::E2pd {
                return Ok(Format::E2pd); // refined by hdf5 layout probing in `open`
            }
            return Ok(*format);
        }
    }
    if path.is_dir() && path.join("events.txt").is_file() {
        return Ok(Format::RpgText);
    }
    if rpg_text::looks_like_events_txt(head) {
        return Ok(Format::RpgText);
    }
    if let Some(f) = Format::from_extension(path) {
        if f != Format::RpgText {
            return Ok(f);
        }
    }
    if path.is_dir() {
        return Err(Error::IsFolder {
            path: path.to_path_buf(),
        });
    }
    let hex: Vec<String> = head.iter().take(16).map(|b| format!("{b:02x}")).collect();
    Err(Error::UnknownFormat {
        path: path.to_path_buf(),
        head: if hex.is_empty() {
            "(none: the file is empty)".into()
        } else {
            hex.join(" ")
        },
    })
}

/// Opens a recording file (or RPG folder), detecting its format from the content.
pub fn open(path: impl AsRef<Path>, options: &ReaderOptions) -> Result<Box<dyn RecordingReader>> {
    let path = path.as_ref();
    let head = if path.is_dir() { Vec::new() } else { read_head(path)? };
    match detect(path, &head)? {
        Format::Aedat4 => Ok(Box::new(aedat4::Aedat4Reader::open(path, options)?)),
        Format::Aedat3 => Ok(Box::new(aedat3::Aedat3Reader::open(path, options)?)),
        Format::Aedat2 => Ok(Box::new(aedat2::Aedat2Reader::open(path, options)?)),
        Format::E2pd | Format::EventCnn => hdf5_util::open_hdf5(path, None, options),
        Format::RpgText => Ok(Box::new(rpg_text::RpgTextReader::open(path, options)?)),
    }
}

/// Opens in-memory bytes (fuzzing, tests, embedded samples). RPG text is read as a bare events.txt.
pub fn open_bytes(
    name: impl Into<PathBuf>,
    bytes: Vec<u8>,
    options: &ReaderOptions,
) -> Result<Box<dyn RecordingReader>> {
    let name = name.into();
    match detect(&name, &bytes)? {
        Format::Aedat4 => Ok(Box::new(aedat4::Aedat4Reader::from_bytes(name, bytes, options)?)),
        Format::Aedat3 => Ok(Box::new(aedat3::Aedat3Reader::from_bytes(name, bytes, options)?)),
        Format::Aedat2 => Ok(Box::new(aedat2::Aedat2Reader::from_bytes(name, bytes, options)?)),
        Format::E2pd | Format::EventCnn => hdf5_util::open_hdf5(&name, Some(bytes), options),
        Format::RpgText => Ok(Box::new(rpg_text::RpgTextReader::from_events_bytes(
            name, bytes, options,
        )?)),
    }
}

fn read_head(path: &Path) -> Result<Vec<u8>> {
    use std::io::Read;
    let mut f = std::fs::File::open(path).map_err(|e| Error::io(path, "open", e))?;
    let mut head = vec![0u8; 256];
    let mut n = 0;
    while n < head.len() {
        let k = f.read(&mut head[n..]).map_err(|e| Error::io(path, "read", e))?;
        if k == 0 {
            break;
        }
        n += k;
    }
    head.truncate(n);
    Ok(head)
}

/// A reader plus a seek that always works forward: the file's index when it has one, skipping otherwise.
pub struct Recording {
    reader: Box<dyn RecordingReader>,
    skip_before: Option<i64>,
    pending: Option<Item>,
}

impl Recording {
    /// Opens `path` (see [`open`]).
    pub fn open(path: impl AsRef<Path>, options: &ReaderOptions) -> Result<Self> {
        Ok(Self::new(open(path, options)?))
    }

    /// Wraps an opened reader.
    pub fn new(reader: Box<dyn RecordingReader>) -> Self {
        Self {
            reader,
            skip_before: None,
            pending: None,
        }
    }

    /// What the source is.
    pub fn info(&self) -> &RecordingInfo {
        self.reader.info()
    }

    /// Seeks to `t_us`: exact with an index (the reader then drops what lies before `t_us` itself);
    /// otherwise later reads skip forward to it.
    pub fn seek(&mut self, t_us: i64) -> Result<()> {
        self.pending = None;
        self.skip_before = None;
        match self.reader.seek(t_us) {
            Ok(()) => Ok(()),
            Err(Error::Unsupported { .. }) => {
                self.skip_before = Some(t_us);
                Ok(())
            }
            Err(e) => Err(e),
        }
    }

    /// Puts an item back so that the next call returns it.
    pub fn unread(&mut self, item: Item) {
        self.pending = Some(item);
    }

    /// The next item at or after the seek position.
    pub fn next_item(&mut self) -> Result<Option<Item>> {
        if let Some(item) = self.pending.take() {
            return Ok(Some(item));
        }
        loop {
            let Some(item) = self.reader.next_item()? else {
                return Ok(None);
            };
            let Some(t0) = self.skip_before else {
                return Ok(Some(item));
            };
            match item {
                Item::Events(mut b) => {
                    let _ = b.split_before(t0);
                    if !b.is_empty() {
                        self.skip_before = None;
                        return Ok(Some(Item::Events(b)));
                    }
                }
                other => {
                    if other.first_t().is_some_and(|t| t >= t0) {
                        self.skip_before = None;
                        return Ok(Some(other));
                    }
                }
            }
        }
    }
}

impl Iterator for Recording {
    type Item = Result<Item>;
    fn next(&mut self) -> Option<Self::Item> {
        self.next_item().transpose()
    }
}

/// Reads every item of a recording into memory (tests and small files).
pub fn read_all(reader: &mut dyn RecordingReader) -> Result<Vec<Item>> {
    let mut v = Vec::new();
    while let Some(i) = reader.next_item()? {
        v.push(i);
    }
    Ok(v)
}

/// Reads items until the first error; returns what was delivered and the error, if any.
pub fn read_until_error(reader: &mut dyn RecordingReader) -> (Vec<Item>, Option<Error>) {
    let mut v = Vec::new();
    loop {
        match reader.next_item() {
            Ok(Some(i)) => v.push(i),
            Ok(None) => return (v, None),
            Err(e) => return (v, Some(e)),
        }
    }
}
