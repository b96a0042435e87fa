#![deny(missing_docs)]
#![forbid(unsafe_code)]
/*!
`polfuse-io`: the PDAVIS data model, polarization math, and readers and writers for the recording
formats of event cameras.

Main types:
- [`Event`] and the columnar [`EventBatch`]; [`Frame`] (raw APS mosaic, mid-exposure timestamp);
  [`SensorGeometry`], [`Orientation`] and the polarizer [`MosaicLayout`].
- [`Stokes`] and [`PolarizationImage`] with the E2P conventions (`polarization`), never returning NaN.
- [`format::RecordingReader`], the one reader trait, with [`format::open`] detecting AEDAT 2.0 / 3.1 / 4,
  E2PD and event_cnn_minimal HDF5 and RPG text from the content; [`format::Recording`] adds seeking and
  [`window::Windows`] cuts time windows. Writers: [`format::aedat4::Aedat4Writer`],
  [`format::aedat2::Aedat2Writer`], [`format::e2pd::E2pdWriter`] (all atomic).
- Outputs and jobs: [`output::npy`] (streamed float32 stacks, resumable, and [`output::npy::read_stack`]),
  [`output::atomic`] (atomic and resumable files), [`output::snapshot`] (checkpoint state of long jobs).
- [`display`]: the upstream display encodings (HSV AoLP masked by DoLP, HOT DoLP).
- [`summary::summarize`] for `polfuse info`.

Conventions (see `docs/conventions.md` of the shared reference): top-left origin, x = column, integer µs
timestamps, frames stamped at mid-exposure.
*/

#[cfg(feature = "ndarray")]
pub mod arrays;
pub mod display;
pub mod error;
pub mod event;
pub mod format;
pub mod frame;
#[doc(hidden)]
pub mod fuzzing;
pub mod geometry;
pub mod output;
pub mod polarization;
pub mod recording;
pub mod summary;
#[doc(hidden)]
pub mod testing;
pub mod window;

pub use error::{Error, Position, Result};
pub use event::{Event, EventBatch};
pub use format::{open, Format, ReaderOptions, Recording, RecordingReader};
pub use frame::Frame;
pub use geometry::{MosaicLayout, Orientation, PolarizerAngle, SensorGeometry};
pub use polarization::{PolarizationImage, Stokes, StokesConvention};
pub use recording::{Item, RecordingInfo, Truth};
