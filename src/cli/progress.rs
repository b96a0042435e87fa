//! Progress of the long jobs: a bar with a total and the time left when the length is known, else a
//! spinner. The length comes from `--seconds` or from the span a reader finds at opening without
//! reading the data: AEDAT 4's packet table, AEDAT 3.1's packet headers, E2PD's and event_cnn's first
//! and last rows, RPG text's first and last lines. AEDAT 2.0 gives none: its 31-bit timestamps wrap
//! every 35.8 minutes and the file does not say how often, so its first and last records do not give
//! its length. The span is never found by reading the recording an extra time: for an hour of events
//! that pass would cost minutes.

use super::reader_args::ReaderArgs;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::Path;

/// The recording's time span (first, last, µs) from its index; None without one (or when the file
/// cannot be opened: the job itself then says why).
pub fn span(reader: &ReaderArgs, file: Option<&Path>) -> Option<(i64, i64)> {
    reader.open(file).ok()?.indexed_span()
}

/// A bar of `total` steps (a spinner without a total).
pub fn bar(total: Option<u64>) -> ProgressBar {
    match total {
        Some(n) => {
            let b = ProgressBar::new(n);
            b.set_style(
                ProgressStyle::with_template("{bar:30} {pos}/{len} {msg} [{elapsed} < {eta}]")
                    .expect("static template"),
            );
            b
        }
        None => super::spinner(""),
    }
}

/// Steps of `every_us` in the span, up to `seconds` of it (`seconds` alone without a span).
pub fn steps(span: Option<(i64, i64)>, seconds: Option<f64>, every_us: i64) -> Option<u64> {
    let limit = seconds.map(|s| (s * 1e6) as i64);
    let len = match (span, limit) {
        (Some((a, b)), Some(l)) => (b - a).max(0).min(l),
        (Some((a, b)), None) => (b - a).max(0),
        (None, Some(l)) => l,
        (None, None) => return None,
    };
    Some((len / every_us.max(1)) as u64 + 1)
}
