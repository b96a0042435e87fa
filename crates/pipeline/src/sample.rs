//! The embedded default recording: `data/sample.aedat4`, compiled into the binary so that `polfuse info`
//! (and later the fusion job) runs on a fresh machine without any download. How it was made is written
//! in `data/README.md`.

use polfuse_io::format::{open_bytes, ReaderOptions, RecordingReader};

/// Display name of the embedded sample.
pub const NAME: &str = "<embedded>/data/sample.aedat4";

/// The sample's bytes.
pub const BYTES: &[u8] = include_bytes!("../../../data/sample.aedat4");

/// Opens the embedded sample.
pub fn open(options: &ReaderOptions) -> polfuse_io::Result<Box<dyn RecordingReader>> {
    open_bytes(NAME, BYTES.to_vec(), options)
}
