//! AEDAT 4 against iniVation's own library, dv-processing (the Python bindings, through
//! `tests/dv/dv_interop.py`): what dv-processing writes, polfuse reads exactly and in time order, with
//! every compression and with the streams interleaved or stored one after the other; what polfuse
//! writes, dv-processing reads back exactly; and the embedded sample opens in dv-processing.

mod common;

use polfuse_io::format::aedat4::{Aedat4Writer, Compression, WriterOptions};
use polfuse_io::format::read_all;
use polfuse_io::testing::{dv_processing_python, pattern, read_dv_dump, DvDump};
use polfuse_io::{EventBatch, Frame, MosaicLayout, ReaderOptions, SensorGeometry};
use std::path::{Path, PathBuf};
use std::process::Command;

fn script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/dv/dv_interop.py")
}

fn dv(python: &Path, args: &[&str]) {
    let out = Command::new(python).arg(script()).args(args).output().unwrap();
    assert!(
        out.status.success(),
        "dv_interop.py {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn options() -> ReaderOptions {
    ReaderOptions {
        mosaic: Some(MosaicLayout::None),
        ..Default::default()
    }
}

/// polfuse's reading of a file as a dump: events, and frames as (exposure start, exposure, size,
/// samples), since dv-processing's frame timestamp is the start of exposure where polfuse places a
/// frame at mid-exposure; asserts the time-order contract on the way.
fn polfuse_read(path: &Path) -> DvDump {
    let mut r = polfuse_io::open(path, &options()).unwrap();
    let items = read_all(r.as_mut()).unwrap();
    common::assert_time_ordered(&items);
    let (ev, frames, _) = common::collect(&items);
    as_dump(&ev, &frames)
}

fn as_dump(ev: &EventBatch, frames: &[Frame]) -> DvDump {
    let events = (0..ev.len())
        .map(|i| (ev.t[i], ev.x[i], ev.y[i], ev.polarity[i]))
        .collect();
    let frames = frames
        .iter()
        .map(|f| {
            (
                f.exposure_start_us,
                f.exposure_us(),
                f.width,
                f.height,
                f.pixels.clone(),
            )
        })
        .collect();
    (events, frames)
}

fn assert_same(what: &str, got: &DvDump, want: &DvDump) {
    assert_eq!(got.0.len(), want.0.len(), "{what}: event count");
    if let Some(i) = (0..got.0.len()).find(|&i| got.0[i] != want.0[i]) {
        panic!("{what}: event {i} is {:?}, expected {:?}", got.0[i], want.0[i]);
    }
    assert_eq!(got.1.len(), want.1.len(), "{what}: frame count");
    for (k, (g, w)) in got.1.iter().zip(&want.1).enumerate() {
        assert_eq!((g.0, g.1, g.2, g.3), (w.0, w.1, w.2, w.3), "{what}: frame {k} header");
        assert!(g.4 == w.4, "{what}: frame {k} pixels differ");
    }
}

#[test]
fn polfuse_reads_what_dv_processing_writes() {
    let Some(py) = dv_processing_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let mut checked = 0;
    for compression in ["LZ4", "ZSTD", "NONE"] {
        for order in ["interleaved", "streams"] {
            // Seed 0 writes 8-bit frames, seed 1 16-bit ones.
            for seed in ["0", "1"] {
                let name = format!("{compression}-{order}-{seed}");
                let file = dir.path().join(format!("{name}.aedat4"));
                let dump = dir.path().join(&name);
                std::fs::create_dir(&dump).unwrap();
                let f = file.to_str().unwrap();
                let d = dump.to_str().unwrap();
                dv(
                    &py,
                    &[
                        "write",
                        f,
                        "--compression",
                        compression,
                        "--order",
                        order,
                        "--seed",
                        seed,
                        "--dump",
                        d,
                    ],
                );
                let want = read_dv_dump(&dump);
                assert!(
                    want.0.len() > 10_000 && want.1.len() == 12,
                    "{name}: the script wrote little"
                );
                assert_same(&name, &polfuse_read(&file), &want);
                checked += 1;
            }
        }
    }
    assert_eq!(checked, 12);
}

/// Seeking in a dv-processing file whose streams are stored apart gives what reading from the start
/// gives after the seek time.
#[test]
fn seeking_in_a_file_stored_stream_by_stream() {
    let Some(py) = dv_processing_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("s.aedat4");
    let f = file.to_str().unwrap();
    let d = dir.path().to_str().unwrap();
    dv(
        &py,
        &["write", f, "--compression", "LZ4", "--order", "streams", "--dump", d],
    );
    let (all_ev, all_fr) = polfuse_read(&file);
    let t = all_fr[5].0;
    let mut r = polfuse_io::open(&file, &options()).unwrap();
    r.seek(t).unwrap();
    let items = read_all(r.as_mut()).unwrap();
    common::assert_time_ordered(&items);
    let (ev, fr, _) = common::collect(&items);
    let got = as_dump(&ev, &fr);
    let want_ev: Vec<_> = all_ev.into_iter().filter(|e| e.0 >= t).collect();
    // Frames are placed at mid-exposure: those from the sixth on follow `t`, their exposure start.
    assert_eq!(got.0, want_ev);
    assert_eq!(got.1, all_fr[5..].to_vec());
}

#[test]
fn dv_processing_reads_what_polfuse_writes() {
    let Some(py) = dv_processing_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let g = SensorGeometry::DAVIS346;
    for (bits, seed) in [(8u8, 3u64), (10, 4)] {
        let (ev, frames) = pattern(g, 1_650_000_000_000_000, 1_500_000, 120_000, 9, bits, 4_000, seed);
        for c in [Compression::None, Compression::Lz4, Compression::Zstd] {
            let path = dir.path().join(format!("{c:?}-{bits}.aedat4"));
            let wo = WriterOptions {
                compression: c,
                events_per_packet: 5000,
                frame_bit_depth: (bits > 8).then_some(bits),
                ..Default::default()
            };
            let mut w = Aedat4Writer::create(&path, g, wo).unwrap();
            let mut i = 0;
            for f in &frames {
                let j = ev.t.partition_point(|&t| t < f.exposure_end_us + 7_000);
                let mut part = EventBatch::new();
                part.extend_from_range(&ev, i..j);
                w.write_events(&part).unwrap();
                w.write_frame(f).unwrap();
                i = j;
            }
            let mut rest = EventBatch::new();
            rest.extend_from_range(&ev, i..ev.len());
            w.write_events(&rest).unwrap();
            w.finish().unwrap();
            let dump = dir.path().join(format!("{c:?}-{bits}"));
            std::fs::create_dir(&dump).unwrap();
            dv(&py, &["read", path.to_str().unwrap(), "--dump", dump.to_str().unwrap()]);
            let want = as_dump(&ev, &frames);
            assert_same(&format!("{c:?}, {bits}-bit"), &read_dv_dump(&dump), &want);
        }
    }
}

#[test]
fn the_embedded_sample_opens_in_dv_processing() {
    let Some(py) = dv_processing_python() else { return };
    let sample = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/sample.aedat4");
    let dir = tempfile::tempdir().unwrap();
    dv(
        &py,
        &["read", sample.to_str().unwrap(), "--dump", dir.path().to_str().unwrap()],
    );
    let got = read_dv_dump(dir.path());
    assert_eq!((got.0.len(), got.1.len()), (375_596, 50));
    assert_same("the embedded sample", &got, &polfuse_read(&sample));
}
