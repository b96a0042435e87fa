//! The sensor's thresholds from `calibrate`'s pass against the truth, on recordings of known sensors
//! made by the simulator and by a second, simpler event model (exact crossings of a known log signal,
//! no photoreceptor, no noise): in conditions where pixels keep moving one way over several frames,
//! each channel's ON and OFF threshold within 10 %, where the filter's frame-rate ratios read them
//! far lower. Held-out sensor seeds; the grid over all conditions is `benches/calibration.rs`.

use polfuse_fusion::calibration::CalibrationOptions;
use polfuse_fusion::calibration::Calibrator;
use polfuse_io::{MosaicLayout, SensorGeometry};
use polfuse_pipeline::eval::calibration::{
    record, record_ideal, record_with, score, sensor, true_thresholds, Condition, Score,
};

const G: SensorGeometry = SensorGeometry { width: 120, height: 90 };

/// The scores of the sensor's thresholds and of the filter's, on one recording of `c`.
fn scores(c: &Condition, seed: u64, simple: bool) -> [Vec<Score>; 2] {
    let (items, truth) = if simple {
        record_ideal(c, G, seed, 1.0, 250)
    } else {
        let items = record(c, G, seed, 1.0).unwrap();
        (items, true_thresholds(G, MosaicLayout::E2P, sensor(c), seed))
    };
    [false, true].map(|filter| {
        let (s, _) = score(
            &items,
            G,
            MosaicLayout::E2P,
            CalibrationOptions::default(),
            truth,
            filter,
        );
        s.into_iter().flatten().collect()
    })
}

#[test]
fn the_sensor_thresholds_are_found_within_ten_percent_where_pixels_keep_moving() {
    let conditions = [
        (60.0, 1000.0, 30.0, 0.15),
        (180.0, 200.0, 0.0, 0.15),
        (180.0, 50.0, 150.0, 0.15),
        (60.0, 200.0, 150.0, 0.25),
    ];
    for (k, &(level_dn, cutoff_hz, speed_px_s, threshold)) in conditions.iter().enumerate() {
        let c = Condition {
            level_dn,
            cutoff_hz,
            speed_px_s,
            threshold,
        };
        for simple in [false, true] {
            let seed = 12_000 + k as u64;
            let [own, filter] = scores(&c, seed, simple);
            // A channel the filter's gate left without an estimate counts as 100 % off.
            let mean =
                |s: &[Score]| s.iter().map(|s| s.relative_error().map_or(1.0, f64::abs)).sum::<f64>() / s.len() as f64;
            for s in &own {
                let e = s.relative_error().expect("estimated");
                assert!(e.abs() < 0.10, "{c:?} simple {simple}: {s:?}");
            }
            assert!(
                mean(&own) < 0.5 * mean(&filter),
                "{c:?} simple {simple}: {} vs {}",
                mean(&own),
                mean(&filter)
            );
        }
    }
}

/// A sensor whose pixels see ln(irradiance + 15 DN): the calibration finds that offset within 20 %
/// (the filter's own domain stays ln(DN + 10)).
#[test]
fn the_sensor_log_offset_is_recovered() {
    let c = Condition {
        level_dn: 40.0,
        cutoff_hz: 1000.0,
        speed_px_s: 150.0,
        threshold: 0.15,
    };
    let dvs = polfuse_sim::dvs::DvsConfig {
        log_offset_dn: 15.0,
        ..sensor(&c)
    };
    let items = record_with(&c, dvs, G, 12_100, 1.5).unwrap();
    let mut cal = Calibrator::new(G, MosaicLayout::E2P, CalibrationOptions::default());
    items.iter().for_each(|i| cal.feed(i));
    let r = cal.finish();
    assert!(r.sensor.offset_fitted);
    let offset = r.sensor.domain.offset;
    assert!((offset / 15.0 - 1.0).abs() < 0.2, "offset {offset}");
    assert_eq!(r.domain.offset, 10.0);
    // Without the offset fit the sensor's thresholds are read in the filter's domain.
    let fixed = CalibrationOptions {
        fit_offset: false,
        ..CalibrationOptions::default()
    };
    let mut cal = Calibrator::new(G, MosaicLayout::E2P, fixed);
    items.iter().for_each(|i| cal.feed(i));
    let r = cal.finish();
    assert!(!r.sensor.offset_fitted && r.sensor.domain.offset == 10.0);
}
