//! The body of every fuzz target (`fuzz/`), also replayed over the committed corpus by the tests: decode
//! the bytes to the end with default settings and with a small sensor size, and render any error. It
//! must never panic and never allocate beyond what the input justifies.

use crate::format::{open_bytes, ReaderOptions};
use crate::geometry::SensorGeometry;

/// Decodes `data` as if it were a file called `name`; returns items delivered per attempt and the
/// errors' messages.
pub fn decode_all(name: &str, data: &[u8]) -> Vec<(usize, Option<String>)> {
    let small = ReaderOptions {
        geometry: Some(SensorGeometry { width: 8, height: 6 }),
        ..Default::default()
    };
    let mut out = Vec::new();
    for options in [ReaderOptions::default(), small] {
        match open_bytes(name, data.to_vec(), &options) {
            Err(e) => out.push((0, Some(e.to_string()))),
            Ok(mut r) => {
                let (items, err) = crate::format::read_until_error(r.as_mut());
                out.push((items.len(), err.map(|e| e.to_string())));
            }
        }
    }
    out
}
