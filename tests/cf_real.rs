//! The complementary filter on the real DAVIS346 street recording, with the held-out-frame protocol of
//! cf.md, through the command line: default and calibrated settings beat the zero-order hold by the
//! required margin, so does the fast-motion setting of `tests/cf_sim.rs`, and the reference setting
//! reproduces the verified numbers of cf.md.

use std::path::PathBuf;
use std::process::Command;

fn street() -> Option<PathBuf> {
    polfuse::io::testing::shared_fixtures(env!("CARGO_MANIFEST_DIR")).map(|f| f.join("real/davis346_street.aedat4"))
}

fn eval(extra: &[&str]) -> Option<serde_json::Value> {
    let f = street()?;
    let out = Command::new(env!("CARGO_BIN_EXE_polfuse"))
        .args(["eval"])
        .arg(f)
        .args([
            "--protocol",
            "holdout-frames",
            "--method",
            "cf",
            "--json",
            "--mosaic",
            "none",
        ])
        .args(extra)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    Some(serde_json::from_slice(&out.stdout).unwrap())
}

#[test]
fn default_settings_beat_the_zero_order_hold() {
    let Some(v) = eval(&[]) else { return };
    let (cf, zoh, ratio) = (
        v["cf_error"].as_f64().unwrap(),
        v["zoh_error"].as_f64().unwrap(),
        v["ratio"].as_f64().unwrap(),
    );
    assert!((ratio - cf / zoh).abs() < 1e-12);
    assert!(ratio < 0.6, "ratio {ratio}");
    assert_eq!(v["frames_evaluated"], 29);
    assert_eq!(v["frames_fed"], 30);
}

#[test]
fn calibrated_settings_beat_the_zero_order_hold() {
    let Some(v) = eval(&["--thresholds", "auto"]) else {
        return;
    };
    assert!(v["ratio"].as_f64().unwrap() < 0.6, "{v}");
    let on = v["thresholds_on"][0].as_f64().unwrap();
    assert!((0.2..0.4).contains(&on), "calibrated ON threshold {on}");
}

/// The paper's crossover at the setting that beat the frames in simulated fast motion before the
/// Kalman gain (`tests/cf_sim.rs`).
#[test]
fn the_fast_motion_setting_beats_the_zero_order_hold() {
    let Some(v) = eval(&["--thresholds", "auto", "--alpha", "15", "--frame-gain", "crossover"]) else {
        return;
    };
    assert!(v["ratio"].as_f64().unwrap() < 0.6, "{v}");
    assert_eq!(v["alpha_rad_s"].as_f64(), Some(15.0), "{v}");
}

#[test]
fn reference_setting_reproduces_cf_md() {
    // cf.md (verified): ln(DN + 10), c = 0.3, constant α = 2π: CF MAE 0.187, ZOH MAE 0.334.
    let Some(v) = eval(&["--thresholds", "0.3", "--no-adaptive-gain", "--frame-gain", "crossover"]) else {
        return;
    };
    let (cf, zoh) = (v["cf_error"].as_f64().unwrap(), v["zoh_error"].as_f64().unwrap());
    assert!((cf - 0.187).abs() < 0.002, "cf {cf}");
    assert!((zoh - 0.334).abs() < 0.002, "zoh {zoh}");
    // And without events (c → tiny) the filter is only a blur of frames: no better than the hold.
    let Some(v) = eval(&[
        "--thresholds",
        "1e-6",
        "--no-adaptive-gain",
        "--frame-gain",
        "crossover",
    ]) else {
        return;
    };
    assert!(v["ratio"].as_f64().unwrap() > 0.9, "{v}");
}

#[test]
fn calibrate_writes_thresholds_that_eval_accepts() {
    let Some(f) = street() else { return };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("th.json");
    let o = Command::new(env!("CARGO_BIN_EXE_polfuse"))
        .arg("calibrate")
        .arg(&f)
        .args(["--mosaic", "none", "-o"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8(o.stdout).unwrap();
    assert!(text.contains("ON 0.") && text.contains("±"), "{text}");
    let v = eval(&["--thresholds", out.to_str().unwrap()]).unwrap();
    assert!(v["ratio"].as_f64().unwrap() < 0.6);
}
