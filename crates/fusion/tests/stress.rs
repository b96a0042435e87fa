//! Numerical stress tests of the complementary filter: extreme frames, a million events on one pixel,
//! gaps of hours, time going backwards, thresholds near zero, and property tests that intensity, AoLP
//! and DoLP stay finite with DoLP in [0, 1], with and without the polarization deadband, between
//! frames and right after one.

use polfuse_fusion::polarization_readout::{filter_polarization, frame_polarization};
use polfuse_fusion::{CfConfig, ComplementaryFilter, Error, Thresholds};
use polfuse_io::{Event, EventBatch, Frame, MosaicLayout, SensorGeometry, StokesConvention};
use proptest::prelude::*;

const G: SensorGeometry = SensorGeometry { width: 8, height: 6 };

fn filter(cfg: CfConfig) -> ComplementaryFilter {
    ComplementaryFilter::new(G, cfg).unwrap()
}

fn frame(t: i64, dn: u16) -> Frame {
    Frame::new(G.width, G.height, 8, t - 250, t + 250, vec![dn; G.pixels()]).unwrap()
}

fn assert_sane(cf: &ComplementaryFilter, t: i64) {
    let mut log = Vec::new();
    cf.readout_log(t, &mut log).unwrap();
    assert!(log.iter().all(|v| v.is_finite()), "log state finite");
    let mut s = Vec::new();
    let p = filter_polarization(cf, t, StokesConvention::E2p, &mut s).unwrap();
    for i in 0..p.dolp.len() {
        assert!(p.intensity[i].is_finite() && p.aolp[i].is_finite() && p.dolp[i].is_finite());
        assert!((0.0..=1.0).contains(&p.dolp[i]), "dolp {}", p.dolp[i]);
    }
}

#[test]
fn zero_and_saturated_frames() {
    let mut cf = filter(CfConfig::default());
    cf.frame(&frame(1_000, 0)).unwrap();
    assert_sane(&cf, 2_000);
    cf.frame(&frame(41_000, 255)).unwrap();
    assert_sane(&cf, 80_000);
    let p = frame_polarization(&frame(0, 0), MosaicLayout::E2P, StokesConvention::E2p).unwrap();
    assert!(p.dolp.iter().all(|&d| d == 0.0), "a dark frame has no polarization");
    let p = frame_polarization(&frame(0, 255), MosaicLayout::E2P, StokesConvention::E2p).unwrap();
    assert!(
        p.dolp.iter().all(|&d| d == 0.0),
        "a saturated frame has no polarization"
    );
}

#[test]
fn a_million_events_on_one_pixel() {
    let cfg = CfConfig {
        adaptive: None,
        ..Default::default()
    };
    let mut cf = filter(cfg);
    cf.frame(&frame(0, 100)).unwrap();
    let b: EventBatch = (0..1_000_000)
        .map(|i| Event {
            t: 1 + i,
            x: 3,
            y: 2,
            polarity: i % 2 == 0,
        })
        .collect();
    cf.events(&b).unwrap();
    assert_sane(&cf, 2_000_000);
    // Alternating ON/OFF of equal size cancels: the state stays within one threshold of the frame.
    let mut log = Vec::new();
    cf.readout_log(1_000_001, &mut log).unwrap();
    let i = 2 * G.width as usize + 3;
    assert!((log[i] - log[0]).abs() <= 0.26, "{} vs {}", log[i], log[0]);
}

#[test]
fn pure_integration_does_not_drift_over_hours() {
    // α = 0: the state is the exact sum of thresholds; 10^6 balanced pairs over 10 hours end where they began.
    let cfg = CfConfig {
        alpha_rad_s: 0.0,
        adaptive: None,
        thresholds: Thresholds::uniform(0.1, 0.1),
        ..Default::default()
    };
    let mut cf = filter(cfg);
    let hour = 3_600_000_000i64;
    let n = 1_000_000i64;
    let b: EventBatch = (0..2 * n)
        .map(|i| Event {
            t: i * (10 * hour / (2 * n)),
            x: 0,
            y: 0,
            polarity: i % 2 == 0,
        })
        .collect();
    cf.events(&b).unwrap();
    assert!(cf.log_at(0, 10 * hour).abs() < 1e-9, "{}", cf.log_at(0, 10 * hour));
}

#[test]
fn gaps_of_hours_settle_on_the_frame() {
    let mut cf = filter(CfConfig::default());
    cf.frame(&frame(0, 50)).unwrap();
    let b: EventBatch = (0..100)
        .map(|i| Event {
            t: 10 + i,
            x: 1,
            y: 1,
            polarity: true,
        })
        .collect();
    cf.events(&b).unwrap();
    let later = 5 * 3_600_000_000i64;
    assert_sane(&cf, later);
    assert!((cf.log_at(G.width as usize + 1, later) - cf.log_at(0, later)).abs() < 1e-9);
    cf.events(
        &[Event {
            t: later,
            x: 1,
            y: 1,
            polarity: false,
        }]
        .into_iter()
        .collect(),
    )
    .unwrap();
    assert_sane(&cf, later + 1);
}

#[test]
fn time_backwards_is_a_clear_error() {
    let mut cf = filter(CfConfig::default());
    cf.frame(&frame(1_000, 10)).unwrap();
    let err = cf
        .events(
            &[Event {
                t: 500,
                x: 0,
                y: 0,
                polarity: true,
            }]
            .into_iter()
            .collect(),
        )
        .unwrap_err();
    assert!(
        matches!(
            err,
            Error::TimeWentBackwards {
                t_us: 500,
                last_us: 1_000,
                ..
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("time went backwards"));
    let unordered: EventBatch = [(2_000, true), (1_500, false)]
        .iter()
        .map(|&(t, p)| Event {
            t,
            x: 0,
            y: 0,
            polarity: p,
        })
        .collect();
    assert!(cf.events(&unordered).is_err());
    assert_sane(&cf, 3_000);
}

#[test]
fn thresholds_near_zero_and_invalid_ones() {
    let cfg = CfConfig {
        thresholds: Thresholds::uniform(1e-9, 1e-9),
        ..Default::default()
    };
    let mut cf = filter(cfg);
    cf.frame(&frame(0, 80)).unwrap();
    let b: EventBatch = (0..10_000)
        .map(|i| Event {
            t: 1 + i,
            x: (i % 8) as u16,
            y: (i % 6) as u16,
            polarity: i % 3 == 0,
        })
        .collect();
    cf.events(&b).unwrap();
    assert_sane(&cf, 20_000);
    for bad in [0.0, -0.1, f64::NAN, f64::INFINITY, 1e39, 1e-50] {
        let cfg = CfConfig {
            thresholds: Thresholds::uniform(bad, 0.2),
            ..Default::default()
        };
        assert!(ComplementaryFilter::new(G, cfg).is_err(), "threshold {bad}");
    }
    assert!(ComplementaryFilter::new(
        G,
        CfConfig {
            alpha_rad_s: f64::NAN,
            ..Default::default()
        }
    )
    .is_err());
    for bad in [-1.0, f64::NAN, f64::INFINITY] {
        let cfg = CfConfig {
            polarization_deadband: bad,
            ..Default::default()
        };
        assert!(ComplementaryFilter::new(G, cfg).is_err(), "deadband {bad}");
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn outputs_stay_finite_and_dolp_bounded(
        dn in prop::collection::vec(0u16..=255, 48),
        dn2 in prop::collection::vec(0u16..=255, 48),
        ev in prop::collection::vec((0u16..8, 0u16..6, any::<bool>(), 0i64..5_000_000), 0..400),
        c in 0.001f64..2.0, alpha in 0.0f64..1000.0, adaptive in any::<bool>(), deadband in 0.0f64..4.0) {
        let cfg = CfConfig {
            alpha_rad_s: alpha,
            adaptive: adaptive.then(Default::default),
            thresholds: Thresholds::uniform(c, c * 0.7),
            polarization_deadband: deadband,
            ..Default::default()
        };
        let mut cf = filter(cfg);
        cf.frame(&Frame::new(8, 6, 8, 0, 1000, dn).unwrap()).unwrap();
        let mut ev = ev;
        ev.sort_by_key(|e| e.3);
        let b: EventBatch = ev.iter().map(|&(x, y, p, t)| Event { t: 1000 + t, x, y, polarity: p }).collect();
        cf.events(&b).unwrap();
        assert_sane(&cf, 5_500_000);
        cf.frame(&Frame::new(8, 6, 8, 6_000_000, 6_001_000, dn2).unwrap()).unwrap();
        assert_sane(&cf, 6_000_500);
        assert_sane(&cf, 7_000_000);
    }
}
