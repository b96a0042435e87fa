//! Event decoding throughput: polfuse's AEDAT 4 reader against the `aedat` crate (C lz4 + generated
//! flatbuffers, decoding into the same columns) on the real fixture and on a dense synthetic file, and
//! polfuse's AEDAT 2 reader. After the criterion groups, an interleaved run prints the median ratio
//! polfuse / aedat for each file, since the machines are shared and noisy.
//!
//! `cargo bench -p polfuse-io --bench decode`

use criterion::{Criterion, Throughput};
use polfuse_io::format::aedat2::Aedat2Writer;
use polfuse_io::format::aedat4::{Aedat4Writer, WriterOptions};
use polfuse_io::testing::pattern;
use polfuse_io::{EventBatch, Item, MosaicLayout, ReaderOptions, SensorGeometry};
use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::time::Instant;

fn polfuse_events(path: &Path) -> usize {
    polfuse_decode(path, false)
}

/// polfuse's reader; with `frames`, frames are decoded to u16 pixels too.
fn polfuse_decode(path: &Path, frames: bool) -> usize {
    let opts = ReaderOptions {
        mosaic: Some(MosaicLayout::None),
        frames,
        ..Default::default()
    };
    let mut r = polfuse_io::open(path, &opts).unwrap();
    let mut n = 0;
    while let Some(item) = r.next_item().unwrap() {
        if let Item::Events(b) = item {
            n += b.len();
            black_box(&b);
        }
    }
    n
}

fn aedat_crate_events(path: &Path) -> usize {
    aedat_crate_decode(path, false)
}

/// The `aedat` crate's decoder into the same columns; with `frames`, frames are converted to u16 pixels.
fn aedat_crate_decode(path: &Path, frames: bool) -> usize {
    let dec = aedat::base::Decoder::new_from_file(path).unwrap();
    let mut out = EventBatch::new();
    let mut n = 0;
    for p in dec {
        let p = p.unwrap();
        if p.stream_id == 1 && frames {
            let f = aedat::frame_generated::size_prefixed_root_as_frame(&p.buffer).unwrap();
            let px: Vec<u16> = f.pixels().unwrap().iter().map(|&v| v as u16).collect();
            black_box(px);
            continue;
        }
        if p.stream_id != 0 {
            continue;
        }
        let packet = aedat::events_generated::size_prefixed_root_as_event_packet(&p.buffer).unwrap();
        let ev = packet.elements().unwrap();
        out.t.clear();
        out.x.clear();
        out.y.clear();
        out.polarity.clear();
        for e in ev {
            out.t.push(e.t());
            out.x.push(e.x() as u16);
            out.y.push(e.y() as u16);
            out.polarity.push(e.on());
        }
        n += ev.len();
        black_box(&out);
    }
    n
}

struct Files {
    _dir: tempfile::TempDir,
    street: Option<PathBuf>,
    dense4: PathBuf,
    dense2: PathBuf,
    dense_events: usize,
}

fn files() -> Files {
    let dir = tempfile::tempdir().unwrap();
    let street = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/fixtures/real/davis346_street.aedat4");
    let street = street.is_file().then_some(street);
    if street.is_none() {
        eprintln!("NOTE: shared fixtures absent: the real-recording benchmark is skipped");
    }
    let g = SensorGeometry::DAVIS346;
    let n = 2_000_000;
    let (ev, _) = pattern(g, 1_600_000_000_000_000, 1_000_000, n, 0, 8, 0, 42);
    let dense4 = dir.path().join("dense.aedat4");
    let mut w = Aedat4Writer::create(&dense4, g, WriterOptions::default()).unwrap();
    w.write_events(&ev).unwrap();
    w.finish().unwrap();
    let dense2 = dir.path().join("dense.aedat");
    let (ev2, _) = pattern(g, 0, 1_000_000, n, 0, 8, 0, 43);
    let mut w = Aedat2Writer::new(&dense2, g, "eu.seebetter.ini.chips.davis.Davis346B");
    w.write_events(&ev2).unwrap();
    w.finish().unwrap();
    Files {
        _dir: dir,
        street,
        dense4,
        dense2,
        dense_events: n,
    }
}

fn median_time(f: &dyn Fn() -> usize) -> f64 {
    let mut v: Vec<f64> = (0..7)
        .map(|_| {
            let t = Instant::now();
            black_box(f());
            t.elapsed().as_secs_f64()
        })
        .collect();
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

fn main() {
    let fx = files();
    let mut c = Criterion::default().configure_from_args();
    let mut cases: Vec<(&str, PathBuf, usize)> = vec![("dense-2M", fx.dense4.clone(), fx.dense_events)];
    if let Some(s) = &fx.street {
        cases.insert(0, ("street", s.clone(), 78_830));
    }
    for (name, path, n) in &cases {
        assert_eq!(polfuse_events(path), *n);
        assert_eq!(aedat_crate_events(path), *n);
        let mut g = c.benchmark_group(format!("aedat4-{name}"));
        g.throughput(Throughput::Elements(*n as u64));
        g.bench_function("polfuse-events", |b| b.iter(|| polfuse_events(path)));
        g.bench_function("aedat-crate-events", |b| b.iter(|| aedat_crate_events(path)));
        g.bench_function("polfuse-events+frames", |b| b.iter(|| polfuse_decode(path, true)));
        g.bench_function("aedat-crate-events+frames", |b| {
            b.iter(|| aedat_crate_decode(path, true))
        });
        g.finish();
    }
    {
        assert_eq!(polfuse_events(&fx.dense2), fx.dense_events);
        let mut g = c.benchmark_group("aedat2-dense-2M");
        g.throughput(Throughput::Elements(fx.dense_events as u64));
        g.bench_function("polfuse", |b| b.iter(|| polfuse_events(&fx.dense2)));
        g.finish();
    }
    c.final_summary();
    println!("\ninterleaved medians (7 runs each, same process):");
    for (name, path, n) in &cases {
        for frames in [false, true] {
            let (mut ours, mut theirs) = (Vec::new(), Vec::new());
            for _ in 0..3 {
                ours.push(median_time(&|| polfuse_decode(path, frames)));
                theirs.push(median_time(&|| aedat_crate_decode(path, frames)));
            }
            ours.sort_by(|a, b| a.partial_cmp(b).unwrap());
            theirs.sort_by(|a, b| a.partial_cmp(b).unwrap());
            let (a, b) = (ours[1], theirs[1]);
            println!(
                "  aedat4 {name:>9} {:>13}: polfuse {:7.1} Mev/s, aedat crate {:7.1} Mev/s, time ratio polfuse/aedat = {:.2}",
                if frames { "events+frames" } else { "events" },
                *n as f64 / a / 1e6,
                *n as f64 / b / 1e6,
                a / b
            );
        }
    }
    let t2 = median_time(&|| polfuse_events(&fx.dense2));
    println!(
        "  aedat2  dense-2M: polfuse {:7.1} Mev/s (no peer reader for AEDAT 2.0 in Rust)",
        fx.dense_events as f64 / t2 / 1e6
    );
}
