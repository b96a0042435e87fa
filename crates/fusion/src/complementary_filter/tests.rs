//! The filter against its per-event definition and the paper's closed forms: decay, batched events,
//! the readouts, frames acting through α only, time going backwards, the adaptive gain and the
//! incremental readout.

use super::*;
use crate::log_domain::LogDomain;
use polfuse_io::Event;

fn one_pixel(alpha: f64) -> ComplementaryFilter {
    let cfg = CfConfig {
        alpha_rad_s: alpha,
        adaptive: None,
        thresholds: Thresholds::uniform(0.1, 0.2),
        mosaic: MosaicLayout::None,
        ..Default::default()
    };
    ComplementaryFilter::new(SensorGeometry { width: 1, height: 1 }, cfg).unwrap()
}

fn ev(t: i64, on: bool) -> EventBatch {
    std::iter::once(Event {
        t,
        x: 0,
        y: 0,
        polarity: on,
    })
    .collect()
}

fn frame(t: i64, dn: u16) -> Frame {
    Frame::new(1, 1, 8, t - 500, t + 500, vec![dn]).unwrap()
}

#[test]
fn decay_matches_exp() {
    for x in [0.0, 1e-12, 1e-9, 1e-4, 0.01, 0.0299, 0.03, 0.5, 1.0, 10.0, 100.0, 690.0] {
        let (got, want) = (decay(x), (-x).exp());
        assert!((got / want - 1.0).abs() < 1e-8, "{x}: {got} vs {want}");
    }
    assert_eq!(decay(0.0), 1.0);
    for x in [800.0, 1e12, f64::INFINITY] {
        assert!((0.0..1e-300).contains(&decay(x)), "{x}");
    }
    for k in 0..200_000 {
        let x = k as f64 * 1e-4;
        assert!((decay(x) / (-x).exp() - 1.0).abs() < 1e-8, "{x}");
    }
}

/// The chunked event path against the definition, one event at a time in f64, bit for bit: long
/// batches over a few pixels put many repeats of a pixel in one chunk, and per-pixel ON/OFF
/// thresholds and α catch a step or decay taken from the wrong pixel.
#[test]
fn batched_events_equal_the_per_event_definition() {
    let g = SensorGeometry { width: 5, height: 3 };
    let n = g.pixels();
    let per_pixel: Vec<(f32, f32)> = (0..n)
        .map(|i| (0.1 + 0.01 * i as f32, 0.3 - 0.005 * i as f32))
        .collect();
    let cfg = CfConfig {
        thresholds: Thresholds {
            per_pixel: per_pixel.clone(),
            ..Thresholds::default()
        },
        mosaic: MosaicLayout::None,
        ..Default::default()
    };
    let mut f = ComplementaryFilter::new(g, cfg).unwrap();
    let fr = Frame::new(5, 3, 8, 0, 1000, (0..n as u16).map(|i| i * 17).collect()).unwrap();
    f.frame(&fr).unwrap();
    let mut l: Vec<f64> = (0..n).map(|i| f.log_at(i, 500)).collect();
    let lf: Vec<f32> = f.clock.iter().map(|c| c.lf).collect();
    let alpha: Vec<f32> = f.clock.iter().map(|c| c.alpha).collect();
    assert!(
        alpha.iter().any(|&a| a != alpha[0]),
        "the adaptive gain gives per-pixel α"
    );
    let mut t_last = vec![500i64; n];
    let mut rng = polfuse_io::testing::XorShift::new(7);
    let mut t = 500;
    for len in [1, 7, CHUNK - 1, CHUNK, CHUNK + 1, 3 * CHUNK + 5] {
        let batch: EventBatch = (0..len)
            .map(|_| {
                t += rng.below(300) as i64;
                Event {
                    t,
                    x: rng.below(5) as u16,
                    y: rng.below(3) as u16,
                    polarity: rng.below(2) == 1,
                }
            })
            .collect();
        f.events(&batch).unwrap();
        for e in batch.iter() {
            let k = e.y as usize * 5 + e.x as usize;
            let beta = decay(alpha[k] as f64 * (e.t - t_last[k]) as f64);
            let (on, off) = per_pixel[k];
            let step = if e.polarity { on } else { -off };
            l[k] = beta * l[k] + (1.0 - beta) * lf[k] as f64 + step as f64;
            t_last[k] = e.t;
        }
        for k in 0..n {
            let beta = decay(alpha[k] as f64 * (t - t_last[k]) as f64);
            let want = beta * l[k] + (1.0 - beta) * lf[k] as f64;
            assert_eq!(
                f.log_at(k, t).to_bits(),
                want.to_bits(),
                "pixel {k} after a batch of {len}"
            );
        }
    }
}

/// The vectorised linear readout against the scalar definition (log estimate, then the log
/// domain's inverse), from black to far above full scale, and exp_fast against libm.
#[test]
fn linear_readout_matches_the_log_domain_inverse() {
    for x in [
        -800.0, -700.0, -30.0, -1.0, -1e-9, 0.0, 1e-9, 0.7, 5.5, 30.0, 700.0, 709.0,
    ] {
        let (got, want) = (exp_fast(x), f64::exp(x));
        assert!(
            (got / want - 1.0).abs() < 1e-8 || (x < -700.0 && got < 1e-300),
            "{x}: {got} vs {want}"
        );
    }
    assert!(exp_fast(1e6).is_finite() && exp_fast(-1e6) >= 0.0);
    let g = SensorGeometry { width: 16, height: 6 };
    let mut f = ComplementaryFilter::new(g, CfConfig::default()).unwrap();
    let fr = Frame::new(16, 6, 8, 0, 1000, (0..96).map(|i| (i * 37 % 256) as u16).collect()).unwrap();
    f.frame(&fr).unwrap();
    // Bursts of ON events drive some pixels far above full scale, OFF bursts others below black.
    let batch: EventBatch = (0..4000)
        .map(|k| Event {
            t: 600 + k as i64,
            x: (k % 7) as u16,
            y: (k % 5) as u16,
            polarity: k % 7 < 4,
        })
        .collect();
    f.events(&batch).unwrap();
    let d = f.config().thresholds.domain;
    for t in [4600, 50_000, 3_000_000] {
        let mut got = Vec::new();
        f.readout_linear_scaled(t, 1.0 / 255.0, &mut got).unwrap();
        assert_eq!(got.len(), 96);
        for (i, &v) in got.iter().enumerate() {
            let want = d.dn8_of(f.log_at(i, t), f.exposure_term()) / 255.0;
            assert!(v >= 0.0 && v.is_finite(), "pixel {i} at {t}: {v}");
            assert!(
                (v as f64 - want).abs() <= 1e-6 * want + 1e-9,
                "pixel {i} at {t}: {v} vs {want}"
            );
        }
        if t == 4600 {
            let (lo, hi) = got.iter().fold((f32::MAX, 0f32), |(a, b), &v| (a.min(v), b.max(v)));
            assert!(hi > 1.5 && lo == 0.0, "above full scale and at black: {lo}..{hi}");
        }
    }
}

#[test]
fn pure_integrator_sums_thresholds() {
    let mut f = one_pixel(0.0);
    f.events(&ev(10, true)).unwrap();
    f.events(&ev(20, true)).unwrap();
    f.events(&ev(30, false)).unwrap();
    assert!((f.log_at(0, 1_000_000) - 0.0).abs() < 1e-12);
}

#[test]
fn exact_decay_toward_the_frame() {
    let mut f = one_pixel(2.0 * PI);
    f.frame(&frame(0, 100)).unwrap();
    let lf = LogDomain::default().log_dn8(100.0, LogDomain::default().exposure_term(&frame(0, 100)));
    assert!((f.log_at(0, 0) - lf).abs() < 1e-6);
    f.events(&ev(1000, true)).unwrap();
    // One time constant later the event's step has decayed by e.
    let tau_us = (1e6 / (2.0 * PI)) as i64;
    let v = f.log_at(0, 1000 + tau_us) - lf;
    assert!((v - 0.1 / std::f64::consts::E).abs() < 1e-6, "{v}");
}

#[test]
fn new_frame_acts_through_alpha_only() {
    let mut f = one_pixel(2.0 * PI);
    f.frame(&frame(0, 100)).unwrap();
    let before = f.log_at(0, 40_000);
    f.frame(&frame(40_000, 200)).unwrap();
    assert!((f.log_at(0, 40_000) - before).abs() < 1e-9, "no jump at the frame");
    assert!(
        f.log_at(0, 10_000_000) > before + 0.5,
        "then it converges to the new frame"
    );
}

#[test]
fn time_backwards_is_an_error() {
    let mut f = one_pixel(1.0);
    f.events(&ev(100, true)).unwrap();
    assert!(matches!(f.events(&ev(50, true)), Err(Error::TimeWentBackwards { .. })));
    assert!(f.frame(&frame(10, 3)).is_err());
    let mut v = Vec::new();
    assert!(f.readout_log(99, &mut v).is_err());
}

#[test]
fn adaptive_gain_follows_the_table() {
    let g = AdaptiveGain::default();
    let (a, lmin, lmax) = (1.0, 0.0, 10.0);
    assert_eq!(g.alpha(a, 5.0, lmin, lmax), 1.0);
    assert!((g.alpha(a, 0.0, lmin, lmax) - 0.1).abs() < 1e-12);
    assert!((g.alpha(a, 10.0, lmin, lmax) - 0.1).abs() < 1e-12);
    assert!((g.alpha(a, 0.25, lmin, lmax) - 0.55).abs() < 1e-12);
    assert!((g.alpha(a, 9.75, lmin, lmax) - 0.55).abs() < 1e-12);
}

#[test]
fn incremental_readout_matches_full_and_skips_settled_pixels() {
    let g = SensorGeometry { width: 8, height: 4 };
    let cfg = CfConfig {
        alpha_rad_s: 50.0,
        adaptive: None,
        ..Default::default()
    };
    let mut f = ComplementaryFilter::new(g, cfg).unwrap();
    let fr = Frame::new(8, 4, 8, 0, 1000, (0..32).map(|i| i * 7).collect()).unwrap();
    f.frame(&fr).unwrap();
    let mut inc = Vec::new();
    assert_eq!(f.readout_log_incremental(500, &mut inc).unwrap(), 32);
    let e: EventBatch = [Event {
        t: 600,
        x: 3,
        y: 1,
        polarity: true,
    }]
    .into_iter()
    .collect();
    f.events(&e).unwrap();
    let n = f.readout_log_incremental(700, &mut inc).unwrap();
    assert!(n <= 32);
    let mut full = Vec::new();
    f.readout_log(700, &mut full).unwrap();
    assert_eq!(inc, full);
    // Much later the pixel has settled: the next readouts touch nothing.
    f.readout_log_incremental(5_000_000, &mut inc).unwrap();
    assert_eq!(f.readout_log_incremental(6_000_000, &mut inc).unwrap(), 0);
    f.readout_log(6_000_000, &mut full).unwrap();
    for (a, b) in inc.iter().zip(&full) {
        assert!((a - b).abs() < 1e-5);
    }
}
