//! Complementary-filter throughput on one core: events per second on the real street fixture and on a
//! dense synthetic stream over the whole sensor, and the cost of a frame update, each with a naive peer
//! in the same run (separate f64 arrays and `f64::exp` per event) for a ratio.
//!
//! `cargo bench -p polfuse-fusion --bench filter`
//!
//! More recordings, for example a dense simulated scene, are added as cases with
//! `POLFUSE_BENCH_RECORDINGS=a.aedat4:b.aedat4` (any format polfuse reads):
//! `polfuse simulate --scene fast-motion --seconds 1 --out fm.aedat4`.

mod common;

use common::time_best;
use criterion::{Criterion, Throughput};
use polfuse_fusion::{CfConfig, ComplementaryFilter, KalmanGain};
use polfuse_io::{EventBatch, Frame, Item, MosaicLayout, ReaderOptions, SensorGeometry};
use std::hint::black_box;

/// The textbook form: one `exp` per event, separate arrays.
struct NaiveCf {
    w: usize,
    l: Vec<f64>,
    lf: Vec<f64>,
    t_last: Vec<i64>,
    alpha: f64,
    c: f64,
}

impl NaiveCf {
    fn new(g: SensorGeometry) -> Self {
        let n = g.pixels();
        Self {
            w: g.width as usize,
            l: vec![0.0; n],
            lf: vec![0.0; n],
            t_last: vec![0; n],
            alpha: 2.0 * std::f64::consts::PI,
            c: 0.25,
        }
    }
    fn events(&mut self, b: &EventBatch) {
        for i in 0..b.len() {
            let k = b.y[i] as usize * self.w + b.x[i] as usize;
            let beta = (-self.alpha * (b.t[i] - self.t_last[k]) as f64 * 1e-6).exp();
            self.l[k] = beta * self.l[k] + (1.0 - beta) * self.lf[k] + if b.polarity[i] { self.c } else { -self.c };
            self.t_last[k] = b.t[i];
        }
    }
}

fn street() -> Option<(EventBatch, Vec<Frame>)> {
    let p =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/fixtures/real/davis346_street.aedat4");
    if !p.is_file() {
        eprintln!("NOTE: shared fixtures absent: the real-recording benchmark is skipped");
        return None;
    }
    Some(read(&p))
}

/// Every event and frame of a recording (on a plain mosaic: the layout does not change the cost).
fn read(p: &std::path::Path) -> (EventBatch, Vec<Frame>) {
    let mut r = polfuse_io::open(
        p,
        &ReaderOptions {
            mosaic: Some(MosaicLayout::None),
            ..Default::default()
        },
    )
    .unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    let (mut ev, mut fr) = (EventBatch::new(), Vec::new());
    while let Some(i) = r.next_item().unwrap() {
        match i {
            Item::Events(b) => ev.extend_from(&b),
            Item::Frame(f) => fr.push(f),
            _ => {}
        }
    }
    (ev, fr)
}

/// `reps` copies of `ev`, shifted in time so that the stream stays ordered.
fn repeat(ev: &EventBatch, reps: usize) -> EventBatch {
    let span = ev.last_t().unwrap() - ev.first_t().unwrap() + 1;
    let mut out = EventBatch::with_capacity(ev.len() * reps);
    for r in 0..reps {
        for e in ev.iter() {
            out.push(polfuse_io::Event {
                t: e.t + r as i64 * span,
                ..e
            });
        }
    }
    out
}

/// A filter on the whole sensor (plain mosaic) with `frame` entered just before time `t`.
/// `frame` at `t`, with a 500 µs exposure around it.
fn frame_at(frame: &Frame, t: i64) -> Frame {
    Frame {
        timestamp_us: t,
        exposure_start_us: t - 250,
        exposure_end_us: t + 250,
        ..frame.clone()
    }
}

fn primed_filter(g: SensorGeometry, frame: &Frame, t: i64) -> ComplementaryFilter {
    let mut cf = ComplementaryFilter::new(
        g,
        CfConfig {
            mosaic: MosaicLayout::None,
            ..Default::default()
        },
    )
    .unwrap();
    cf.frame(&Frame {
        timestamp_us: t - 1,
        ..frame.clone()
    })
    .unwrap();
    cf
}

fn main() {
    let g = SensorGeometry::DAVIS346;
    let mut c = Criterion::default().configure_from_args();
    let (dense, _) = polfuse_io::testing::pattern(g, 0, 10_000_000, 4_000_000, 0, 8, 0, 5);
    let mut cases = vec![("dense-4M".to_string(), dense)];
    let mut frame = Frame::new(
        g.width,
        g.height,
        8,
        0,
        500,
        (0..g.pixels()).map(|i| (i * 7 % 256) as u16).collect(),
    )
    .unwrap();
    if let Some((ev, fr)) = street() {
        cases.insert(0, ("street-x40".to_string(), repeat(&ev, 40)));
        frame = fr[0].clone();
    }
    for p in std::env::var("POLFUSE_BENCH_RECORDINGS").unwrap_or_default().split(':') {
        if !p.is_empty() {
            let p = std::path::Path::new(p);
            let (ev, _) = read(p);
            assert!(!ev.is_empty(), "{}: no events", p.display());
            let name = p.file_stem().unwrap_or_default().to_string_lossy().into_owned();
            cases.push((name, ev));
        }
    }
    for (name, ev) in &cases {
        let mut grp = c.benchmark_group(format!("cf-events-{name}"));
        grp.throughput(Throughput::Elements(ev.len() as u64));
        grp.bench_function("polfuse", |b| {
            b.iter_batched_ref(
                || primed_filter(g, &frame, ev.t[0]),
                |cf| cf.events(ev).unwrap(),
                criterion::BatchSize::LargeInput,
            )
        });
        grp.bench_function("naive", |b| {
            b.iter_batched_ref(|| NaiveCf::new(g), |n| n.events(ev), criterion::BatchSize::LargeInput)
        });
        grp.finish();
    }
    let mut grp = c.benchmark_group("cf-frame-update-346x260");
    grp.bench_function("polfuse", |b| {
        let mut cf = primed_filter(g, &frame, 1);
        let mut t = 0;
        b.iter(|| {
            t += 40_000;
            cf.frame(&frame_at(&frame, t)).unwrap();
        })
    });
    grp.finish();
    c.final_summary();
    println!("\nsame-run best of 5, one core:");
    for (name, ev) in &cases {
        let mut chunks = ev.clone();
        let mut batches = Vec::new();
        while !chunks.is_empty() {
            batches.push(chunks.split_first(8192));
        }
        let fresh = || primed_filter(g, &frame, ev.t[0]);
        // Filters are built before the clock starts: only event processing is timed.
        let mut t_ours = f64::MAX;
        let mut t_naive = f64::MAX;
        for _ in 0..3 {
            let mut pool: Vec<ComplementaryFilter> = (0..5).map(|_| fresh()).collect();
            t_ours = t_ours.min(time_best(&mut || {
                let mut f = pool.pop().unwrap_or_else(fresh);
                for b in &batches {
                    f.events(b).unwrap();
                }
                black_box(f.log_at(0, ev.t[0]));
            }));
            let mut naive_pool: Vec<NaiveCf> = (0..5).map(|_| NaiveCf::new(g)).collect();
            t_naive = t_naive.min(time_best(&mut || {
                let mut n = naive_pool.pop().unwrap_or_else(|| NaiveCf::new(g));
                for b in &batches {
                    n.events(b);
                }
                black_box(n.l[0]);
            }));
        }
        let n = ev.len() as f64;
        println!(
            "  {name:>11}: polfuse {:6.1} Mev/s, naive {:6.1} Mev/s, time ratio polfuse/naive = {:.2} (8192-event batches)",
            n / t_ours / 1e6,
            n / t_naive / 1e6,
            t_ours / t_naive
        );
    }
    // The frame update, the paper's crossover and the Kalman gain (with its fit) in the same run.
    let frame_update = |cf: &mut ComplementaryFilter| {
        let mut t = 0;
        time_best(&mut || {
            for _ in 0..20 {
                t += 40_000;
                cf.frame(&frame_at(&frame, t)).unwrap();
            }
        }) / 20.0
    };
    let crossover = frame_update(&mut primed_filter(g, &frame, 1));
    let mut kalman = ComplementaryFilter::new(
        g,
        CfConfig {
            kalman: Some(KalmanGain::default()),
            ..CfConfig::default()
        },
    )
    .unwrap();
    let kalman_frame = frame_update(&mut kalman);
    println!(
        "  frame update 346x260: {:.0} µs with the crossover, {:.0} µs with the Kalman gain and its fit (time ratio {:.2}; incl. the frame copy)",
        crossover * 1e6,
        kalman_frame * 1e6,
        kalman_frame / crossover
    );
    // A polarization readout of the whole sensor (with the default deadband, and without it), against
    // the readout without it pixel by pixel through log_at and LogDomain::dn8_of (libm exp), each
    // followed by the same macro-pixel Stokes step.
    let mut head = cases[0].1.clone();
    let head = head.split_first(200_000);
    let primed_with = |deadband: f64, kalman: Option<KalmanGain>| {
        let cfg = CfConfig {
            polarization_deadband: deadband,
            kalman,
            ..CfConfig::default()
        };
        let mut cf = ComplementaryFilter::new(g, cfg).unwrap();
        // Two frames, so that the Kalman gain has fitted its model (and reads out its h).
        for dt in [20_000, 1] {
            cf.frame(&Frame {
                timestamp_us: head.t[0] - dt,
                ..frame.clone()
            })
            .unwrap();
        }
        cf.events(&head).unwrap();
        cf
    };
    let primed = |deadband: f64| primed_with(deadband, None);
    let (cf, plain) = (primed(CfConfig::default().polarization_deadband), primed(0.0));
    let kalman = primed_with(CfConfig::default().polarization_deadband, Some(KalmanGain::default()));
    let t = cf.time_us() + 10_000;
    let conv = polfuse_io::StokesConvention::E2p;
    let mut scratch = Vec::new();
    let mut readout = |cf: &ComplementaryFilter| {
        time_best(&mut || {
            black_box(polfuse_fusion::polarization_readout::filter_polarization(cf, t, conv, &mut scratch).unwrap());
        })
    };
    let (ours, without, with_kalman) = (readout(&cf), readout(&plain), readout(&kalman));
    let domain = cf.config().thresholds.domain;
    let naive = time_best(&mut || {
        let lin: Vec<f32> = (0..g.pixels())
            .map(|i| (domain.dn8_of(cf.log_at(i, t), cf.exposure_term()) / 255.0) as f32)
            .collect();
        black_box(polfuse_io::PolarizationImage::from_mosaic(&lin, g, MosaicLayout::E2P, conv).unwrap());
    });
    println!(
        "  polarization readout 346x260: {:.0} µs with the deadband, {:.0} µs without, per pixel with libm (without) {:.0} µs; time ratios {:.2} and {:.2}",
        ours * 1e6,
        without * 1e6,
        naive * 1e6,
        ours / naive,
        without / naive
    );
    println!(
        "  polarization readout under the Kalman gain (its h on every pixel, the deadband): {:.0} µs, time ratio {:.2} to the crossover's",
        with_kalman * 1e6,
        with_kalman / ours
    );
}
