//! Helpers shared by the integration tests: locating `../shared/fixtures` and collecting items.
#![allow(dead_code)]

use polfuse_io::{EventBatch, Frame, Item};
use std::path::PathBuf;

/// The shared fixtures folder, or None (with a clear message) when it is absent. Under CI (`CI` set) a
/// missing folder is a failure, since CI always has the fixtures.
pub fn fixtures() -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/fixtures");
    if p.is_dir() {
        return Some(p);
    }
    if std::env::var_os("CI").is_some() {
        panic!("shared fixtures not found at {} (CI must have them)", p.display());
    }
    eprintln!(
        "NOTE: shared fixtures not found at {}: this fixture test checks nothing on this machine",
        p.display()
    );
    None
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
                    f.timestamp_us > last_event || last_event == i64::MIN,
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

/// Reads a little-endian .npy array of f32, u8 or i64 as f64 values with its shape.
pub fn read_npy(path: &std::path::Path) -> (Vec<usize>, Vec<f64>) {
    let b = std::fs::read(path).unwrap();
    assert_eq!(&b[..6], b"\x93NUMPY");
    let (hlen, start) = if b[6] == 1 {
        (u16::from_le_bytes([b[8], b[9]]) as usize, 10)
    } else {
        (u32::from_le_bytes(b[8..12].try_into().unwrap()) as usize, 12)
    };
    let header = std::str::from_utf8(&b[start..start + hlen]).unwrap();
    let data = &b[start + hlen..];
    let shape_s = header.split("'shape': (").nth(1).unwrap().split(')').next().unwrap();
    let shape: Vec<usize> = shape_s.split(',').filter_map(|s| s.trim().parse().ok()).collect();
    let vals = if header.contains("'<f4'") {
        data.chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().unwrap()) as f64)
            .collect()
    } else if header.contains("'|u1'") {
        data.iter().map(|&v| v as f64).collect()
    } else if header.contains("'<i8'") {
        data.chunks_exact(8)
            .map(|c| i64::from_le_bytes(c.try_into().unwrap()) as f64)
            .collect()
    } else {
        panic!("unsupported npy dtype in {header}")
    };
    (shape, vals)
}
