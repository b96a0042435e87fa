//! The reader contract every format implements: [`RecordingReader`], the [`ReaderOptions`] it is built
//! with and the [`Format`] it names. The readers depend on this module alone, not on the registry
//! ([`super::open`]) that picks one of them.

use super::order;
use crate::error::{Error, Result};
use crate::geometry::{MosaicLayout, Orientation, SensorGeometry};
use crate::recording::{Item, RecordingInfo};
use std::path::Path;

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
    /// return [`Error::Unsupported`]; [`Recording`](super::Recording) then skips forward instead.
    fn seek(&mut self, t_us: i64) -> Result<()> {
        let _ = t_us;
        Err(Error::Unsupported {
            path: self.info().path.clone(),
            what: format!("seeking in {} files", self.info().format),
        })
    }
}
