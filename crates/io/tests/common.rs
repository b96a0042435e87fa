//! Helpers shared by the integration tests: locating `../shared/fixtures` and collecting items.
#![allow(dead_code)]

use polfuse_io::{EventBatch, Frame, Item};
use std::path::PathBuf;

/// The shared fixtures folder, or None (with a clear message) when it is absent; see
/// `polfuse_io::testing::shared_fixtures`.
pub fn fixtures() -> Option<PathBuf> {
    polfuse_io::testing::shared_fixtures(env!("CARGO_MANIFEST_DIR"))
}

/// Splits items into all events, frames and truth count.
pub fn collect(items: &[Item]) -> (EventBatch, Vec<Frame>, usize) {
    let mut ev = EventBatch::new();
    let mut fr = Vec::new();
    let mut truth = 0;
    for i in items {
        match i {
            Item::Events(b) => ev.extend_from(b),
            Item::Frame(f) => fr.push(f.clone()),
            Item::Truth(_) => truth += 1,
        }
    }
    (ev, fr, truth)
}

/// Checks the order contract of `Item`: events ordered, each frame after all events before it.
pub fn assert_time_ordered(items: &[Item]) {
    check_order(items, false);
}

/// [`assert_time_ordered`] where events at exactly a frame's time may come on either side of it (an
/// E2PD file's `/frame_idx` may split such a run).
pub fn assert_time_ordered_with_ties(items: &[Item]) {
    check_order(items, true);
}

fn check_order(items: &[Item], ties: bool) {
    let mut last_event = i64::MIN;
    let mut last_frame = i64::MIN;
    for i in items {
        match i {
            Item::Events(b) => {
                assert!(b.is_time_ordered());
                if let Some(t) = b.first_t() {
                    assert!(t >= last_event, "event batch starts at {t} before {last_event}");
                    assert!(t >= last_frame, "event at {t} after a frame at {last_frame}");
                    last_event = b.last_t().unwrap();
                }
            }
            Item::Frame(f) => {
                assert!(
                    f.timestamp_us > last_event || last_event == i64::MIN || (ties && f.timestamp_us == last_event),
                    "frame at {} after event at {last_event}",
                    f.timestamp_us
                );
                assert!(f.timestamp_us >= last_frame);
                last_frame = f.timestamp_us;
            }
            Item::Truth(_) => {}
        }
    }
}

/// Reads a `.npy` oracle file.
pub fn read_npy(path: &std::path::Path) -> (Vec<usize>, Vec<f64>) {
    polfuse_io::testing::read_npy(path)
}
