//! Progress of the long jobs: a bar with a total and the time left when the length is known, from a
//! quick first pass over the recording's events (frames are not decoded), else a spinner.

use super::reader_args::ReaderArgs;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::Path;

/// The time span of the recording's events, µs (first, last); None when it has none or cannot be read
/// (the job itself then says why).
pub fn span(reader: &ReaderArgs, file: Option<&Path>) -> Option<(i64, i64)> {
    let mut options = reader.options().ok()?;
    options.frames = false;
    let mut r = match file {
        Some(p) => polfuse_io::open(p, &options).ok()?,
        None => crate::sample::open(&options).ok()?,
    };
    let s = polfuse_io::summary::summarize(r.as_mut(), |_| {}).ok()?;
    Some((s.t_start_us?, s.t_end_us?))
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

/// Steps of `every_us` in the span, up to `seconds` of it.
pub fn steps(span: Option<(i64, i64)>, seconds: Option<f64>, every_us: i64) -> Option<u64> {
    let (a, b) = span?;
    let mut len = (b - a).max(0);
    if let Some(s) = seconds {
        len = len.min((s * 1e6) as i64);
    }
    Some((len / every_us.max(1)) as u64 + 1)
}
