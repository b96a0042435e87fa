//! Reading and writing recordings: the [`RecordingReader`] trait, format detection and [`open`].
//!
//! Call order: [`open`] (or [`open_bytes`]) detects the format from the content (the [`MAGIC`] table, then
//! the file name), builds the reader and parses the header; [`RecordingReader::info`] describes the
//! source; [`RecordingReader::next_item`] yields [`Item`](crate::Item)s in time order until `Ok(None)`; an `Err` is
//! returned once, after every item decoded before the damage has been delivered, and the reader then
//! reports the end. [`RecordingReader::seek`] moves to a time, using the file's index where it has one.
//!
//! Every reader converts to the conventions of `conventions.md` at this boundary: top-left coordinates
//! (per-source flips in [`ReaderOptions`]), integer µs, frames stamped at mid-exposure.

pub mod aedat2;
pub mod aedat3;
pub mod aedat4;
pub mod e2pd;
pub mod event_cnn;
mod hdf5_util;
mod order;
mod pump;
pub mod rpg_text;
mod source;

mod open;
pub(crate) mod reader;
mod writer;

pub use open::{detect, open, open_bytes, read_all, read_until_error, Recording};
pub use reader::{Format, ReaderOptions, RecordingReader, MAGIC};
pub use writer::RecordingWriter;
