//! `polfuse convert` end to end: the embedded sample through AEDAT 2.0 and E2PD and back to AEDAT 4
//! gives the same events and frames (E2PD keeps 8 bits of a frame, as its layout does), and bad
//! requests are clear errors.

use polfuse_io::format::{read_all, ReaderOptions};
use polfuse_io::{EventBatch, Frame, Item};
use std::path::Path;
use std::process::Command;

fn convert(input: &Path, output: &Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_polfuse"))
        .arg("convert")
        .arg(input)
        .arg(output)
        .output()
        .unwrap()
}

/// All events (merged) and frames of a file.
fn contents(p: &Path) -> (EventBatch, Vec<Frame>) {
    let mut r = polfuse_io::open(p, &ReaderOptions::default()).unwrap();
    let (mut events, mut frames) = (EventBatch::new(), Vec::new());
    for item in read_all(r.as_mut()).unwrap() {
        match item {
            Item::Events(b) => b.iter().for_each(|e| events.push(e)),
            Item::Frame(f) => frames.push(f),
            Item::Truth(_) => {}
        }
    }
    (events, frames)
}

#[test]
fn formats_round_trip_through_convert() {
    let dir = tempfile::tempdir().unwrap();
    let sample = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/sample.aedat4");
    let (a2, h5, back) = (
        dir.path().join("s.aedat"),
        dir.path().join("s.h5"),
        dir.path().join("back.aedat4"),
    );
    for (i, o) in [(&sample, &a2), (&a2, &h5), (&h5, &back)] {
        let out = convert(i, o);
        assert!(
            out.status.success(),
            "{} -> {}: {}",
            i.display(),
            o.display(),
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(String::from_utf8_lossy(&out.stdout).contains("375596 events, 50 frames"));
    }
    let (e0, f0) = contents(&sample);
    let (e2, f2) = contents(&a2);
    assert_eq!(e0, e2, "events through AEDAT 2.0");
    assert_eq!(f0, f2, "frames through AEDAT 2.0 (10-bit)");
    let (e3, f3) = contents(&back);
    assert_eq!(e0, e3, "events through E2PD");
    assert_eq!(f3.len(), f0.len());
    for (a, b) in f0.iter().zip(&f3) {
        assert_eq!((a.timestamp_us, a.exposure_us()), (b.timestamp_us, b.exposure_us()));
        assert_eq!(b.bit_depth, 8);
        assert_eq!(a.to_u8(), b.pixels.iter().map(|&v| v as u8).collect::<Vec<_>>());
    }
}

#[test]
fn bad_requests_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let sample = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/sample.aedat4");
    let e = |o: std::process::Output| {
        assert!(!o.status.success());
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    let msg = e(convert(&sample, &dir.path().join("x.mp4")));
    assert!(msg.contains(".aedat4, .aedat or .h5"), "{msg}");
    let msg = e(convert(&sample, &sample));
    assert!(msg.contains("must not be the input"), "{msg}");
    let missing = dir.path().join("missing.aedat4");
    let msg = e(convert(&missing, &dir.path().join("y.aedat4")));
    assert!(msg.contains("missing.aedat4"), "{msg}");
    assert!(!dir.path().join("y.aedat4").exists());
    // A truncated input: nothing appears at the output.
    let bytes = std::fs::read(&sample).unwrap();
    let cut = dir.path().join("cut.aedat4");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let out = dir.path().join("z.aedat4");
    let msg = e(convert(&cut, &out));
    assert!(msg.contains("cut.aedat4"), "{msg}");
    assert!(!out.exists(), "a failed conversion left {}", out.display());
}
