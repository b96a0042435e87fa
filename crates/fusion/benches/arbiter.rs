//! The arbiter's own cost against the complementary filter's, in one run, on one core: per frame its
//! evidence ([`Arbiter::observe`], the filter's readout at the frame's time included, as the fuser
//! pays it) and per readout its blend ([`Arbiter::blend`]), beside the filter's work on the same stream
//! (its events, its frames and its readout at every readout). Whole sensor (DAVIS346), 1 s of a
//! synthetic stream: 25 frames of a drifting polarized texture, 1 M events/s, readouts every 50 ms, and
//! three candidates (the frames, the filter and a perturbed copy of the truth in E2P's place).
//!
//! `cargo bench -p polfuse-fusion --bench arbiter`

mod common;

use common::time_best;
use polfuse_fusion::arbiter::Planes;
use polfuse_fusion::polarization_readout::{filter_polarization, frame_polarization};
use polfuse_fusion::{Arbiter, ArbiterConfig, Candidate, CfConfig, ComplementaryFilter};
use polfuse_io::{EventBatch, Frame, MosaicLayout, PolarizationImage, SensorGeometry, StokesConvention};
use std::hint::black_box;
use std::time::{Duration, Instant};

const FRAMES: usize = 25;
const FRAME_US: i64 = 40_000;
const READOUT_US: i64 = 50_000;

/// A drifting polarized texture: frame k of the E2P mosaic, 10-bit.
fn frame(g: SensorGeometry, k: usize) -> Frame {
    let mosaic = MosaicLayout::E2P;
    let (w, h) = (g.width as usize, g.height as usize);
    let shift = 3.0 * k as f64;
    let px = (0..w * h)
        .map(|i| {
            let (x, y) = ((i % w) as f64, (i / w) as f64);
            let (u, v) = ((x + shift) / 2.0, y / 2.0);
            let level = 300.0 + 200.0 * (u / 9.0).sin() * (v / 7.0).cos();
            let aolp = (u / 23.0 + v / 31.0).sin() * 1.5;
            let dolp = 0.3 + 0.25 * (u / 13.0).cos();
            let theta = mosaic
                .angle_at((i % w) as u16, (i / w) as u16)
                .map_or(0.0, |a| a.radians());
            let v = level * (1.0 + dolp * (2.0 * (theta - aolp)).cos());
            v.clamp(0.0, 1023.0) as u16
        })
        .collect();
    let t = 20_000 + k as i64 * FRAME_US;
    Frame::new(g.width, g.height, 10, t - 4_000, t + 4_000, px).unwrap()
}

struct Times {
    observe: Duration,
    blend: Duration,
    filter: Duration,
    readouts: usize,
}

fn run(g: SensorGeometry, frames: &[Frame], events: &EventBatch) -> Times {
    let mosaic = MosaicLayout::E2P;
    let mut cf = ComplementaryFilter::new(g, CfConfig::default()).unwrap();
    let cands = [Candidate::Frames, Candidate::Filter, Candidate::E2p];
    let mut arb = Arbiter::new(g, mosaic, &cands, ArbiterConfig::default()).unwrap();
    let conv = StokesConvention::E2p;
    let (mut scratch, mut weights) = (Vec::new(), Vec::new());
    let mut out = PolarizationImage::zeros(0, 0);
    let mut times = Times {
        observe: Duration::ZERO,
        blend: Duration::ZERO,
        filter: Duration::ZERO,
        readouts: 0,
    };
    // Each estimate with its planes, computed once per estimate as the fuser does (counted as the
    // arbiter's work); the filter's planes at every use.
    let mut frames_img: Option<(PolarizationImage, Planes)> = None;
    let mut net_img: Option<(PolarizationImage, Planes)> = None;
    let mut cf_planes = Planes::default();
    let (mut next_readout, mut e) = (READOUT_US, 0usize);
    let end = 20_000 + FRAMES as i64 * FRAME_US;
    let mut feed = |cf: &mut ComplementaryFilter, arb: &mut Arbiter, until: i64, filter: &mut Duration| {
        let from = e;
        while e < events.len() && events.t[e] < until {
            e += 1;
        }
        let mut b = EventBatch::new();
        b.extend_from_range(events, from..e);
        let t = Instant::now();
        cf.events(&b).unwrap();
        *filter += t.elapsed();
        arb.events(&b).unwrap();
    };
    for (k, f) in frames.iter().enumerate() {
        // Readouts before this frame.
        while next_readout < f.timestamp_us {
            feed(&mut cf, &mut arb, next_readout, &mut times.filter);
            if cf.has_frame() {
                let t = Instant::now();
                let cf_img = filter_polarization(&cf, next_readout, conv, &mut scratch).unwrap();
                times.filter += t.elapsed();
                let t = Instant::now();
                cf_planes.set_from_mosaic(&scratch, g, mosaic).unwrap();
                let est = [pair(&frames_img), Some((&cf_img, &cf_planes)), pair(&net_img)];
                arb.blend_planes(next_readout, &est, &mut weights, &mut out).unwrap();
                times.blend += t.elapsed();
                times.readouts += 1;
                black_box(&out);
            }
            next_readout += READOUT_US;
        }
        feed(&mut cf, &mut arb, f.timestamp_us, &mut times.filter);
        // The evidence: the filter's planes straight from its linear readout, as the fuser takes them.
        let t = Instant::now();
        let cf_ready = cf.has_frame();
        if cf_ready {
            cf.readout_linear_deadband(f.timestamp_us, 1.0 / 255.0, &mut scratch)
                .unwrap();
            cf_planes.set_from_mosaic(&scratch, g, mosaic).unwrap();
        }
        let est = [
            frames_img.as_ref().map(|(_, p)| p),
            cf_ready.then_some(&cf_planes),
            net_img.as_ref().map(|(_, p)| p),
        ];
        arb.observe_planes(f, &est).unwrap();
        times.observe += t.elapsed();
        let t = Instant::now();
        cf.frame(f).unwrap();
        times.filter += t.elapsed();
        let img = frame_polarization(f, mosaic, conv).unwrap();
        // The network's stand-in: the next frame's polarization, a little off.
        let mut net = frame_polarization(&frames[(k + 1).min(FRAMES - 1)], mosaic, conv).unwrap();
        net.aolp
            .iter_mut()
            .for_each(|a| *a = (*a + 0.05).min(std::f32::consts::FRAC_PI_2));
        let t = Instant::now();
        let (pn, pf) = (Planes::of(&net), Planes::of(&img));
        times.observe += t.elapsed();
        net_img = Some((net, pn));
        frames_img = Some((img, pf));
    }
    assert!(next_readout >= end - READOUT_US);
    times
}

fn pair(e: &Option<(PolarizationImage, Planes)>) -> Option<(&PolarizationImage, &Planes)> {
    e.as_ref().map(|(i, p)| (i, p))
}

fn main() {
    let g = SensorGeometry::DAVIS346;
    let frames: Vec<Frame> = (0..FRAMES).map(|k| frame(g, k)).collect();
    let span = FRAMES as i64 * FRAME_US;
    let (events, _) = polfuse_io::testing::pattern(g, 0, span, span as usize, 0, 10, 0, 3);
    let mut best: Option<Times> = None;
    time_best(&mut || {
        let t = run(g, &frames, &events);
        let total = |t: &Times| t.observe + t.blend;
        if best.as_ref().is_none_or(|b| total(&t) < total(b)) {
            best = Some(t);
        }
    });
    let t = best.expect("ran");
    let per_s = |d: Duration| d.as_secs_f64() * 1e3 / (span as f64 / 1e6);
    println!(
        "arbiter (DAVIS346, {FRAMES} frames, {} readouts, 1 M events/s, best of 5): observe {:.3} ms per frame, \
         blend {:.3} ms per readout",
        t.readouts,
        t.observe.as_secs_f64() * 1e3 / FRAMES as f64,
        t.blend.as_secs_f64() * 1e3 / t.readouts.max(1) as f64
    );
    println!(
        "per second of recording: arbiter own {:.1} ms, the filter's own work {:.1} ms; ratio {:.3}",
        per_s(t.observe + t.blend),
        per_s(t.filter),
        (t.observe + t.blend).as_secs_f64() / t.filter.as_secs_f64()
    );
}
