//! What the fusion benchmarks share.

use std::time::Instant;

/// The best of 5 runs of `f`, seconds (the least disturbed by other work on a shared machine).
pub fn time_best(f: &mut dyn FnMut()) -> f64 {
    (0..5)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .fold(f64::MAX, f64::min)
}
