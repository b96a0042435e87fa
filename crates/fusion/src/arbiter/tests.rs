use super::*;
use polfuse_io::output::snapshot::{SnapshotReader, SnapshotWriter};
use polfuse_io::Event;
use proptest::prelude::*;
use std::path::Path;

const G: SensorGeometry = SensorGeometry { width: 64, height: 48 };
const MW: usize = 32;
const MH: usize = 24;

/// The project's generator, with uniform and (sum-of-twelve) Gaussian draws.
struct Rng(polfuse_io::testing::XorShift);

impl Rng {
    fn new(seed: u64) -> Self {
        Self(polfuse_io::testing::XorShift::new(seed))
    }

    fn uniform(&mut self) -> f32 {
        (self.0.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }

    fn gauss(&mut self) -> f32 {
        (0..12).map(|_| self.uniform()).sum::<f32>() - 6.0
    }
}

/// A scene of macro-pixel polarization: smooth, shifted by `shift` macro-pixels along x.
fn scene(shift: f32) -> PolarizationImage {
    let mut p = PolarizationImage::zeros(MW, MH);
    for v in 0..MH {
        for u in 0..MW {
            let x = u as f32 + shift;
            let m = v * MW + u;
            p.intensity[m] = 0.3 + 0.15 * (0.4 * x).sin() + 0.05 * (0.3 * v as f32).cos();
            p.aolp[m] = 0.6 * (0.2 * x + 0.1 * v as f32).sin();
            p.dolp[m] = 0.2 + 0.15 * (0.25 * x).cos();
        }
    }
    p
}

/// An 8-bit frame of a scene with Gaussian read noise of `sigma` (unit full scale).
fn frame_of(p: &PolarizationImage, t: i64, sigma: f32, rng: &mut Rng) -> Frame {
    let w = G.width as usize;
    let mut px = vec![0u16; G.pixels()];
    let offsets = PolarizerAngle::ALL.map(|a| MosaicLayout::E2P.offset_of(a).unwrap());
    let thetas = [0.0f32, 45.0, 90.0, 135.0].map(f32::to_radians);
    for v in 0..MH {
        for u in 0..MW {
            let m = v * MW + u;
            for (c, (dx, dy)) in offsets.iter().enumerate() {
                let i = p.intensity[m] * (1.0 + p.dolp[m] * (2.0 * (thetas[c] - p.aolp[m])).cos());
                let dn = ((i + sigma * rng.gauss()) * 255.0).round().clamp(0.0, 255.0);
                px[(2 * v + dy) * w + 2 * u + dx] = dn as u16;
            }
        }
    }
    Frame::new(64, 48, 8, t - 500, t + 500, px).unwrap()
}

fn noisy(p: &PolarizationImage, sigma: f32, rng: &mut Rng) -> PolarizationImage {
    let mut q = p.clone();
    for m in 0..q.intensity.len() {
        q.intensity[m] = (q.intensity[m] * (1.0 + sigma * rng.gauss())).max(0.0);
        q.aolp[m] += sigma * rng.gauss();
        q.dolp[m] = (q.dolp[m] + sigma * rng.gauss()).clamp(0.0, 1.0);
    }
    q
}

fn random_image(rng: &mut Rng) -> PolarizationImage {
    let mut q = PolarizationImage::zeros(MW, MH);
    for m in 0..q.intensity.len() {
        q.intensity[m] = rng.uniform();
        q.aolp[m] = (rng.uniform() - 0.5) * std::f32::consts::PI;
        q.dolp[m] = rng.uniform();
    }
    q
}

/// Events over every macro-pixel of the sensor in [t0, t1), `per_macro` each.
fn events_everywhere(t0: i64, t1: i64, per_macro: usize) -> EventBatch {
    let mut b = EventBatch::new();
    let n = MW * MH * per_macro;
    for i in 0..n {
        let m = i % (MW * MH);
        b.push(Event {
            t: t0 + (i as i64 * (t1 - t0)) / n as i64,
            x: (2 * (m % MW)) as u16,
            y: (2 * (m / MW)) as u16,
            polarity: i % 2 == 0,
        });
    }
    b
}

fn mean_weight(w: &[f32], c: usize) -> f32 {
    let n = MW * MH;
    w[c * n..(c + 1) * n].iter().sum::<f32>() / n as f32
}

const CANDIDATES: [Candidate; 3] = [Candidate::Frames, Candidate::Filter, Candidate::E2p];

#[test]
fn a_noise_network_loses_its_weight_within_a_few_frames_of_a_still_scene() {
    let mut a = Arbiter::new(G, MosaicLayout::E2P, &CANDIDATES, ArbiterConfig::default()).unwrap();
    let mut rng = Rng::new(3);
    let truth = scene(0.0);
    let mut prev: Option<PolarizationImage> = None;
    let (mut w, mut out) = (Vec::new(), PolarizationImage::zeros(0, 0));
    for n in 0..8 {
        let t = 20_000 + 40_000 * n;
        let f = frame_of(&truth, t, 0.01, &mut rng);
        let filter = noisy(&truth, 0.01, &mut rng);
        let junk = random_image(&mut rng);
        let frames = prev.clone();
        a.observe(&f, &[frames.as_ref(), Some(&filter), Some(&junk)]).unwrap();
        prev = Some(
            crate::polarization_readout::frame_polarization(&f, MosaicLayout::E2P, polfuse_io::StokesConvention::E2p)
                .unwrap(),
        );
        let junk = random_image(&mut rng);
        a.blend(
            t + 20_000,
            &[prev.as_ref(), Some(&filter), Some(&junk)],
            &mut w,
            &mut out,
        )
        .unwrap();
    }
    let e2p = mean_weight(&w, 2);
    assert!(e2p < 0.02, "the noise network keeps weight {e2p}");
    for m in 0..out.dolp.len() {
        assert!((0.0..=1.0).contains(&out.dolp[m]) && out.aolp[m].is_finite() && out.intensity[m] >= 0.0);
    }
}

#[test]
fn an_oracle_takes_the_weight_where_the_scene_moves() {
    let mut a = Arbiter::new(G, MosaicLayout::E2P, &CANDIDATES, ArbiterConfig::default()).unwrap();
    let mut rng = Rng::new(5);
    let mut prev: Option<PolarizationImage> = None;
    let (mut w, mut out) = (Vec::new(), PolarizationImage::zeros(0, 0));
    let mut halfway = 0.0;
    let mut err = (0.0f32, 0.0f32);
    for n in 0..20i64 {
        let t = 20_000 + 40_000 * n;
        // Two macro-pixels of motion per frame, with events everywhere.
        a.events(&events_everywhere((t - 20_000).max(0) + 1, t, 3)).unwrap();
        let truth = scene(2.0 * n as f32);
        let f = frame_of(&truth, t, 0.01, &mut rng);
        let filter = noisy(&scene(2.0 * n as f32 - 0.7), 0.02, &mut rng); // lags the motion
        let oracle = noisy(&truth, 0.002, &mut rng);
        a.observe(&f, &[prev.as_ref(), Some(&filter), Some(&oracle)]).unwrap();
        prev = Some(
            crate::polarization_readout::frame_polarization(&f, MosaicLayout::E2P, polfuse_io::StokesConvention::E2p)
                .unwrap(),
        );
        // A readout half-way to the next frame, where the frames are stale.
        let tr = t + 20_000;
        a.events(&events_everywhere(t + 1, tr, 3)).unwrap();
        let truth_r = scene(2.0 * n as f32 + 1.0);
        let oracle_r = noisy(&truth_r, 0.002, &mut rng);
        let filter_r = noisy(&scene(2.0 * n as f32 + 0.3), 0.02, &mut rng);
        a.blend(tr, &[prev.as_ref(), Some(&filter_r), Some(&oracle_r)], &mut w, &mut out)
            .unwrap();
        if n == 9 {
            halfway = mean_weight(&w, 2);
        }
        if n >= 10 {
            for m in 0..out.dolp.len() {
                err.0 += (out.dolp[m] - truth_r.dolp[m]).abs();
                err.1 += (filter_r.dolp[m] - truth_r.dolp[m]).abs();
            }
        }
    }
    let oracle = mean_weight(&w, 2);
    // The filter is left only as far as the evidence shows the gain to be significant (two standard
    // errors of the gain's estimate on a tile's residuals); a candidate this much better passes that
    // within ten frames: most of the weight, and more than half of the filter's error gone.
    assert!(
        oracle > 0.6 && halfway > 0.6,
        "the oracle's weight is {oracle} ({halfway} after ten frames)"
    );
    assert!(
        err.0 < 0.5 * err.1,
        "blend DoLP error {} against the filter's {}",
        err.0,
        err.1
    );
}

#[test]
fn sensor_noise_events_leave_a_still_region_with_the_frame_side() {
    let cfg = ArbiterConfig::default();
    let mut a = Arbiter::new(G, MosaicLayout::E2P, &CANDIDATES, cfg.clone()).unwrap();
    // 0.5 Hz per pixel: 2 events per macro-pixel per second, spread over the sensor.
    let mut b = EventBatch::new();
    let mut rng = Rng::new(11);
    let n = (MW * MH) as f32 * 2.0;
    let mut t = 0i64;
    while t < 1_000_000 {
        t += (1e6 / n * (-rng.uniform().max(1e-6).ln())) as i64 + 1;
        b.push(Event {
            t,
            x: (rng.uniform() * 63.99) as u16,
            y: (rng.uniform() * 47.99) as u16,
            polarity: rng.uniform() < 0.5,
        });
    }
    a.events(&b).unwrap();
    let bins: Vec<f32> = (0..MW * MH).map(|m| a.bin_position(m, t)).collect();
    let mean = bins.iter().sum::<f32>() / bins.len() as f32;
    let moved = bins.iter().filter(|&&b| b > 0.5).count();
    assert!(
        mean < 0.01 && moved <= bins.len() / 100,
        "noise puts still macro-pixels at bin {mean} ({moved} above 0.5)"
    );
}

#[test]
fn clipped_frames_leave_the_frame_baseline_out() {
    let mut a = Arbiter::new(G, MosaicLayout::E2P, &CANDIDATES, ArbiterConfig::default()).unwrap();
    let f = Frame::new(64, 48, 8, 0, 1000, vec![255; G.pixels()]).unwrap();
    let img = scene(0.0);
    a.observe(&f, &[None, Some(&img), Some(&img)]).unwrap();
    let (mut w, mut out) = (Vec::new(), PolarizationImage::zeros(0, 0));
    a.blend(2000, &[Some(&img), Some(&img), Some(&img)], &mut w, &mut out)
        .unwrap();
    assert_eq!(mean_weight(&w, 0), 0.0);
    assert!((mean_weight(&w, 1) + mean_weight(&w, 2) - 1.0).abs() < 1e-5);
}

#[test]
fn checkpoints_restore_the_same_blend() {
    let mut a = Arbiter::new(G, MosaicLayout::E2P, &CANDIDATES, ArbiterConfig::default()).unwrap();
    let mut rng = Rng::new(9);
    let mut prev = None;
    for n in 0..4i64 {
        let t = 20_000 + 40_000 * n;
        a.events(&events_everywhere(t - 39_000, t - 1, 2)).unwrap();
        let truth = scene(n as f32);
        let f = frame_of(&truth, t, 0.01, &mut rng);
        let e = noisy(&truth, 0.05, &mut rng);
        a.observe(&f, &[prev.as_ref(), Some(&truth), Some(&e)]).unwrap();
        prev = Some(truth);
    }
    let mut w = SnapshotWriter::new();
    a.save(&mut w);
    let bytes = w.into_bytes();
    let mut b = Arbiter::new(G, MosaicLayout::E2P, &CANDIDATES, ArbiterConfig::default()).unwrap();
    b.restore(&mut SnapshotReader::new(Path::new("snap"), &bytes).unwrap())
        .unwrap();
    let img = [scene(5.0), noisy(&scene(5.0), 0.1, &mut rng), scene(4.0)];
    let est = [Some(&img[0]), Some(&img[1]), Some(&img[2])];
    let (mut wa, mut oa, mut wb, mut ob) = (
        Vec::new(),
        PolarizationImage::zeros(0, 0),
        Vec::new(),
        PolarizationImage::zeros(0, 0),
    );
    a.blend(200_000, &est, &mut wa, &mut oa).unwrap();
    b.blend(200_000, &est, &mut wb, &mut ob).unwrap();
    assert_eq!((wa, oa), (wb, ob));
    // A snapshot of another geometry is refused.
    let mut c = Arbiter::new(
        SensorGeometry { width: 32, height: 48 },
        MosaicLayout::E2P,
        &CANDIDATES,
        ArbiterConfig::default(),
    )
    .unwrap();
    assert!(c
        .restore(&mut SnapshotReader::new(Path::new("snap"), &bytes).unwrap())
        .is_err());
}

#[test]
fn bad_input_is_a_clear_error() {
    let mut a = Arbiter::new(G, MosaicLayout::E2P, &CANDIDATES, ArbiterConfig::default()).unwrap();
    a.events(&events_everywhere(100, 200, 1)).unwrap();
    let e = a.events(&events_everywhere(50, 60, 1)).unwrap_err().to_string();
    assert!(e.contains("backwards") && e.contains("50"), "{e}");
    let f = Frame::new(64, 48, 8, 0, 10, vec![100; G.pixels()]).unwrap();
    assert!(
        a.observe(&f, &[None, None, None]).is_err(),
        "a frame before the events seen"
    );
    let img = scene(0.0);
    let small = PolarizationImage::zeros(3, 3);
    let (mut w, mut out) = (Vec::new(), PolarizationImage::zeros(0, 0));
    assert!(a
        .blend(300, &[Some(&small), Some(&img), Some(&img)], &mut w, &mut out)
        .is_err());
    assert!(a.blend(300, &[Some(&img), Some(&img)], &mut w, &mut out).is_err());
    for bad in [
        ArbiterConfig {
            memory_us: 0,
            ..Default::default()
        },
        ArbiterConfig {
            tile: 0,
            ..Default::default()
        },
        ArbiterConfig {
            forget: f64::NAN,
            ..Default::default()
        },
        ArbiterConfig {
            exposure_margin: 0.5,
            ..Default::default()
        },
    ] {
        assert!(Arbiter::new(G, MosaicLayout::E2P, &CANDIDATES, bad).is_err());
    }
    assert!(Arbiter::new(
        G,
        MosaicLayout::E2P,
        &[Candidate::Frames, Candidate::Frames],
        ArbiterConfig::default()
    )
    .is_err());
    assert!(Arbiter::new(G, MosaicLayout::None, &CANDIDATES, ArbiterConfig::default()).is_err());
}

#[test]
fn hours_of_events_keep_the_trace_bounded() {
    let mut a = Arbiter::new(G, MosaicLayout::E2P, &CANDIDATES, ArbiterConfig::default()).unwrap();
    let mut t = 0i64;
    let mut b = EventBatch::new();
    for _ in 0..3600 {
        b.clear();
        for _ in 0..1000 {
            b.push(Event {
                t,
                x: 0,
                y: 0,
                polarity: false,
            });
            t += 10;
        }
        a.events(&b).unwrap();
    }
    let bound = 1.0 / (1.0 - (-10.0f64 / a.config().memory_us as f64).exp());
    assert!(
        a.activity[0].is_finite() && (a.activity[0] as f64) <= bound * 1.001,
        "{}",
        a.activity[0]
    );
    assert_eq!(a.since_frame[0], u16::MAX, "the count saturates");
}

fn extreme() -> impl Strategy<Value = f32> {
    prop_oneof![
        Just(f32::NAN),
        Just(f32::INFINITY),
        Just(-f32::INFINITY),
        Just(0.0f32),
        Just(1e30f32),
        Just(-1e30f32),
        -10.0f32..10.0,
    ]
}

proptest! {
    #[test]
    fn blends_are_convex_and_physical(i in extreme(), ang in extreme(), d in extreme(), dn in 0u16..256,
                                      n in 0usize..8, dt in 0i64..1_000_000, seed in 1u64..1000) {
        let mut a = Arbiter::new(G, MosaicLayout::E2P, &CANDIDATES, ArbiterConfig::default()).unwrap();
        let mut rng = Rng::new(seed);
        let mut bad = PolarizationImage::zeros(MW, MH);
        bad.intensity.fill(i);
        bad.aolp.fill(ang);
        bad.dolp.fill(d);
        let good = scene(0.0);
        let mut t = 0;
        for k in 0..n as i64 {
            t = 20_000 + 40_000 * k;
            let f = Frame::new(64, 48, 8, t - 500, t + 500, (0..G.pixels()).map(|p| (dn as usize + p) as u16 % 256).collect()).unwrap();
            a.observe(&f, &[Some(&good), Some(&bad), Some(&random_image(&mut rng))]).unwrap();
        }
        let (mut w, mut out) = (Vec::new(), PolarizationImage::zeros(0, 0));
        a.blend(t + dt, &[Some(&bad), Some(&good), Some(&bad)], &mut w, &mut out).unwrap();
        let nm = MW * MH;
        for m in 0..nm {
            let s: f32 = (0..3).map(|c| w[c * nm + m]).sum();
            prop_assert!((s - 1.0).abs() < 1e-4, "weights sum to {}", s);
            prop_assert!((0..3).all(|c| (0.0..=1.0).contains(&w[c * nm + m])), "weights {:?}", (0..3).map(|c| w[c * nm + m]).collect::<Vec<_>>());
            prop_assert!(out.intensity[m].is_finite() && out.intensity[m] >= 0.0 && out.aolp[m].is_finite());
            prop_assert!((0.0..=1.0).contains(&out.dolp[m]));
        }
    }
}
