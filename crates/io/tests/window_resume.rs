//! Windows resumed from a [`Position`] continue exactly as an uninterrupted run: for every kind of
//! window and every cut, on a file that seeks by its index (AEDAT 4) and on one that is read forward
//! to the position (E2PD), with many events per microsecond and events stamped with a frame's time.

use polfuse_io::format::aedat4::{Aedat4Writer, WriterOptions};
use polfuse_io::format::e2pd::E2pdWriter;
use polfuse_io::format::Recording;
use polfuse_io::output::snapshot::{SnapshotReader, SnapshotWriter};
use polfuse_io::testing::pattern;
use polfuse_io::window::{Position, Window, WindowSpec, Windows};
use polfuse_io::{EventBatch, Frame, PolarizationImage, ReaderOptions, SensorGeometry, Truth};
use std::path::Path;

const G: SensorGeometry = SensorGeometry { width: 32, height: 24 };

/// 6,000 events over 30 ms (about five per µs), and frames every 4 ms whose timestamps are event times.
fn recording() -> (EventBatch, Vec<Frame>) {
    let (ev, _) = pattern(G, 1_000, 30_000, 6_000, 0, 8, 0, 3);
    let frames = (1..7)
        .map(|k| {
            let t = ev.t[k * 850];
            Frame::new(G.width, G.height, 8, t - 100, t + 100, vec![k as u16 * 20; G.pixels()]).unwrap()
        })
        .collect::<Vec<_>>();
    assert!(frames.iter().all(|f| ev.t.contains(&f.timestamp_us)));
    (ev, frames)
}

fn write_aedat4(path: &Path, ev: &EventBatch, frames: &[Frame]) {
    let mut w = Aedat4Writer::create(
        path,
        G,
        WriterOptions {
            events_per_packet: 500,
            ..Default::default()
        },
    )
    .unwrap();
    let mut i = 0;
    for f in frames {
        // Events up to and including the frame's time go before it, like a camera that stamps them.
        let j = ev.t.partition_point(|&t| t <= f.timestamp_us);
        let mut part = EventBatch::new();
        part.extend_from_range(ev, i..j);
        w.write_events(&part).unwrap();
        w.write_frame(f).unwrap();
        i = j;
    }
    let mut rest = EventBatch::new();
    rest.extend_from_range(ev, i..ev.len());
    w.write_events(&rest).unwrap();
    w.finish().unwrap();
}

fn write_e2pd(path: &Path, ev: &EventBatch, frames: &[Frame]) {
    let mut w = E2pdWriter::new(path, G, None, "test");
    w.write_events(ev).unwrap();
    let (mw, mh) = G.macro_size();
    for f in frames {
        w.write_frame(f).unwrap();
        w.write_truth(&Truth {
            timestamp_us: f.timestamp_us,
            image: PolarizationImage::zeros(mw, mh),
        })
        .unwrap();
    }
    w.finish().unwrap();
}

fn open(path: &Path) -> Recording {
    Recording::new(polfuse_io::open(path, &ReaderOptions::default()).unwrap())
}

fn key(w: &Window) -> (usize, i64, i64, EventBatch, Vec<i64>, Vec<i64>) {
    (
        w.index,
        w.t_start,
        w.t_end,
        w.events.clone(),
        w.frames.iter().map(|f| f.timestamp_us).collect(),
        w.truth.iter().map(|t| t.timestamp_us).collect(),
    )
}

/// The position after `k` windows, through a checkpoint's bytes.
fn position_after(path: &Path, spec: WindowSpec, k: usize) -> Position {
    let mut rec = open(path);
    let mut ws = Windows::new(&mut rec, spec).unwrap();
    for _ in 0..k {
        ws.next().unwrap().unwrap();
    }
    let mut w = SnapshotWriter::new();
    ws.position().save(&mut w);
    let bytes = w.into_bytes();
    Position::load(&mut SnapshotReader::new(path, &bytes).unwrap()).unwrap()
}

#[test]
fn every_kind_of_window_resumes_exactly_at_every_cut() {
    let dir = tempfile::tempdir().unwrap();
    let (ev, frames) = recording();
    let files = [dir.path().join("a.aedat4"), dir.path().join("a.h5")];
    write_aedat4(&files[0], &ev, &frames);
    write_e2pd(&files[1], &ev, &frames);
    for path in &files {
        for spec in [
            WindowSpec::Duration(2_500),
            WindowSpec::EventCount(1),
            WindowSpec::EventCount(333),
            WindowSpec::BetweenFrames,
        ] {
            let mut rec = open(path);
            let whole: Vec<_> = Windows::new(&mut rec, spec)
                .unwrap()
                .map(|w| key(&w.unwrap()))
                .collect();
            assert!(whole.len() >= 7, "{spec:?}: {} windows", whole.len());
            let total: usize = whole.iter().map(|w| w.3.len()).sum();
            assert_eq!(total, ev.len(), "{spec:?}: the windows hold every event once");
            let cuts: Vec<usize> = if whole.len() > 40 {
                vec![1, 2, 17, 850, 851, 1700, whole.len() - 1]
            } else {
                (0..whole.len()).collect()
            };
            for k in cuts {
                let at = position_after(path, spec, k);
                let mut rec = open(path);
                let rest: Vec<_> = Windows::resume(&mut rec, spec, &at)
                    .unwrap()
                    .map(|w| key(&w.unwrap()))
                    .collect();
                assert_eq!(
                    rest,
                    whole[k..],
                    "{}: {spec:?} resumed after {k} windows",
                    path.display()
                );
            }
        }
    }
}
