//! What a reader delivers: [`Item`]s in time order, and the [`RecordingInfo`] that describes the source.

use crate::event::EventBatch;
use crate::format::Format;
use crate::frame::Frame;
use crate::geometry::{MosaicLayout, Orientation, SensorGeometry};
use crate::polarization::PolarizationImage;
use std::path::PathBuf;

/// Ground-truth polarization at one instant, on the macro-pixel grid (simulated or E2PD data).
#[derive(Debug, Clone, PartialEq)]
pub struct Truth {
    /// The sample's time, µs.
    pub timestamp_us: i64,
    /// Intensity, AoLP and DoLP on the macro-pixel grid.
    pub image: PolarizationImage,
}

/// One element of a recording, in time order.
///
/// Order contract: event batches are time-ordered and follow each other without overlap; a frame (or truth)
/// with timestamp T comes after every event with t < T and before every event with t >= T.
#[derive(Debug, Clone, PartialEq)]
pub enum Item {
    /// A batch of events.
    Events(EventBatch),
    /// An APS frame.
    Frame(Frame),
    /// A ground-truth sample.
    Truth(Truth),
}

impl Item {
    /// Earliest timestamp of the item (None for an empty event batch).
    pub fn first_t(&self) -> Option<i64> {
        match self {
            Item::Events(b) => b.first_t(),
            Item::Frame(f) => Some(f.timestamp_us),
            Item::Truth(t) => Some(t.timestamp_us),
        }
    }
}

/// Description of an opened recording.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordingInfo {
    /// The file's format.
    pub format: Format,
    /// Path (or display name for in-memory sources).
    pub path: PathBuf,
    /// The sensor size.
    pub geometry: SensorGeometry,
    /// Polarizer layout in top-left coordinates (`None` for a plain DAVIS).
    pub mosaic: MosaicLayout,
    /// Flips applied to event coordinates to reach top-left.
    pub event_orientation: Orientation,
    /// Flips applied to frame rows/columns to reach top-left.
    pub frame_orientation: Orientation,
    /// Device, chip or writer named by the file.
    pub source: String,
    /// Size of the source in bytes.
    pub size_bytes: u64,
}
