//! Per-pixel threshold calibration against the simulator's own pixel thresholds: on simulated fast
//! motion (many events per pixel), the per-pixel map follows each pixel's mismatch, where the channel
//! values cannot, and pixels that the calibration never saw keep their channel's value.

use polfuse_fusion::calibration::{CalibrationOptions, Calibrator};
use polfuse_io::{MosaicLayout, SensorGeometry};
use polfuse_sim::dvs::DvsArray;
use polfuse_sim::{preset, Simulator};

fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
    let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
    cov / (va * vb).sqrt()
}

#[test]
fn per_pixel_map_follows_the_simulated_mismatch() {
    let g = SensorGeometry::DAVIS346;
    let p = preset("fast-motion", 0, g).unwrap();
    let dvs = p.dvs;
    let cfg = p.sim_config(0);
    let opts = CalibrationOptions {
        per_pixel: true,
        ..Default::default()
    };
    let mut cal = Calibrator::new(g, MosaicLayout::E2P, opts);
    let mut sim = Simulator::new(p.scene.as_ref(), cfg).unwrap();
    sim.run(1_000_000, &mut |item| {
        cal.feed(&item);
        Ok(())
    })
    .unwrap();
    let c = cal.finish();
    let map = &c.pixel_map;
    assert_eq!(map.len(), g.pixels());
    let truth = DvsArray::new(g, dvs, 0);
    let w = g.width as usize;
    let channel = |i: usize| {
        MosaicLayout::E2P
            .angle_at((i % w) as u16, (i / w) as u16)
            .unwrap()
            .channel()
    };
    for sign in 0..2 {
        let (mut est, mut tru) = (Vec::new(), Vec::new());
        let mut untouched = 0;
        for (i, px) in map.iter().enumerate() {
            let ch = &c.channels[channel(i)];
            let (e, spread) = if sign == 0 {
                (ch.on, ch.on_pixels)
            } else {
                (ch.off, ch.off_pixels)
            };
            let (e, spread) = (e.unwrap(), spread.unwrap());
            assert!(spread.sigma_pixels > 0.005 && spread.sigma_pixels < 0.05, "{spread:?}");
            let m = if sign == 0 { px.0 } else { px.1 } as f64;
            let t = if sign == 0 {
                truth.thresholds(i).0
            } else {
                truth.thresholds(i).1
            };
            if m == e.value as f32 as f64 {
                untouched += 1;
                continue;
            }
            est.push(m - e.value);
            tru.push(t);
        }
        // The map is in the filter's log domain, the simulator's thresholds in its own, so compare
        // how they vary from pixel to pixel, not their values.
        let r = correlation(&est, &tru);
        eprintln!(
            "sign {sign}: {} pixels with their own value, {untouched} at the channel's, r = {r:.3}",
            est.len()
        );
        assert!(est.len() > g.pixels() / 2, "{} of {}", est.len(), g.pixels());
        assert!(r > 0.3, "correlation with the true mismatch {r}");
    }
}

#[test]
fn calibrate_saves_a_per_pixel_map_that_eval_accepts() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("th.json");
    let bin = env!("CARGO_BIN_EXE_polfuse");
    // The embedded sample recording.
    let o = std::process::Command::new(bin)
        .args(["calibrate", "--per-pixel", "-o"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8(o.stdout).unwrap();
    assert!(text.contains("per pixel") && text.contains("spread"), "{text}");
    // The sensor's own thresholds are reported beside the filter's, in their own log domain (the
    // short sample rarely sees a pixel move one way over four frames: no estimate is a
    // clear "too few samples", not a guess).
    assert!(text.contains("the sensor's own thresholds, in ln(DN8 + "), "{text}");
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    let map = v["thresholds"]["per_pixel"].as_array().unwrap();
    assert_eq!(map.len(), SensorGeometry::DAVIS346.pixels());
    assert!(map
        .iter()
        .all(|p| p[0].as_f64().unwrap() > 0.0 && p[1].as_f64().unwrap() > 0.0));
    assert!(
        v["calibration"]["channels"][0]["on_pixels"]["sigma_pixels"].is_number(),
        "{}",
        v["calibration"]
    );
    let sensor = &v["calibration"]["sensor"];
    assert_eq!(sensor["channels"].as_array().map(Vec::len), Some(4), "{sensor}");
    assert!(sensor["domain"]["offset"].as_f64().is_some_and(|c| c > 0.0), "{sensor}");
    for t in [out.to_str().unwrap(), "auto-pixel"] {
        let o = std::process::Command::new(bin)
            .args(["eval", "--json", "--thresholds", t])
            .output()
            .unwrap();
        assert!(o.status.success(), "{t}: {}", String::from_utf8_lossy(&o.stderr));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert!(v["ratio"].as_f64().unwrap() < 1.0, "{t}: {v}");
    }
}

fn truth_eval(thresholds: &str) -> serde_json::Value {
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_polfuse"))
        .args([
            "eval",
            "--protocol",
            "truth",
            "--scene",
            "fast-motion",
            "--seconds",
            "0.3",
            "--json",
            // The deadband hides much of what wrong thresholds do to DoLP, and the Kalman gain's fit
            // much of the rest; this measures the thresholds, so through the paper's crossover.
            "--polarization-deadband",
            "0",
            "--frame-gain",
            "crossover",
        ])
        .args(["--thresholds", thresholds])
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{thresholds}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap()
}

#[test]
fn the_truth_protocol_calibrates_on_the_simulated_frames_and_events() {
    let nominal = truth_eval("0.2");
    assert!(nominal.get("calibration").is_none());
    let (channels, pixels) = (truth_eval("auto"), truth_eval("auto-pixel"));
    let c = &pixels["calibration"];
    assert!(c["frame_pairs"].as_u64().unwrap() >= 6, "{c}");
    assert!(c["channels"][3]["off_pixels"]["pixels"].as_u64().unwrap() > 1000, "{c}");
    assert!(channels["calibration"]["channels"][0].get("on_pixels").is_none());
    // Mismatch and the offset domain make the nominal 0.2 wrong for this sensor: calibrated thresholds
    // cut the filter's DoLP error by a fifth, and the per-pixel map cuts it further.
    let dolp = |v: &serde_json::Value| v["cf"]["dolp_mae"].as_f64().unwrap();
    assert!(
        dolp(&channels) < 0.8 * dolp(&nominal),
        "{} vs {}",
        dolp(&channels),
        dolp(&nominal)
    );
    assert!(
        dolp(&pixels) < dolp(&channels),
        "{} vs {}",
        dolp(&pixels),
        dolp(&channels)
    );
}
