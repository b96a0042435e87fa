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

/// The body of the `npy` fuzz target: `data` as a `.npy` stack (written to a file of this process in
/// the temporary folder, since stacks are read from files), read whole and frame by frame; returns
/// the error's message. A stack that reads must hold frames × h × w values.
pub fn npy_stack(data: &[u8]) -> Option<String> {
    use crate::output::npy::{read_stack, StackReader};
    let path = std::env::temp_dir().join(format!("polfuse-fuzz-{}.npy", std::process::id()));
    if let Err(e) = std::fs::write(&path, data) {
        return Some(format!("cannot write {}: {e}", path.display()));
    }
    let whole = read_stack(&path);
    let streamed = StackReader::open(&path).and_then(|mut r| {
        let (mut frame, mut n) = (Vec::new(), 0usize);
        while r.next_frame(&mut frame)? {
            assert_eq!(frame.len(), r.h * r.w, "a frame holds h x w values");
            n += 1;
        }
        assert_eq!(n, r.frames, "the reader delivers the frames its header states");
        Ok(n)
    });
    let _ = std::fs::remove_file(&path);
    match (whole, streamed) {
        (Ok(s), Ok(n)) => {
            assert_eq!(
                s.data.len(),
                s.frames * s.h * s.w,
                "a stack holds frames x h x w values"
            );
            assert_eq!(n, s.frames, "whole and streamed reads agree");
            None
        }
        (Err(e), _) | (_, Err(e)) => Some(e.to_string()),
    }
}
