//! The complementary filter against exact ground truth on simulated PDAVIS data, through
//! `polfuse eval --protocol truth`. With the simulator's nominal contrast threshold (0.2) and the
//! default crossover: on the HDR preset it beats the frame-only baseline on intensity, AoLP and DoLP;
//! on the static preset it is no worse than the frames. With thresholds calibrated on the simulated
//! frames and events and a crossover for fast motion (α = 15 rad/s), it beats the frames on all three
//! in fast motion, and still on HDR and static.

use std::process::Command;

fn eval(scene: &str) -> serde_json::Value {
    eval_with(scene, &["--thresholds", "0.2"])
}

fn eval_with(scene: &str, flags: &[&str]) -> serde_json::Value {
    let out = Command::new(env!("CARGO_BIN_EXE_polfuse"))
        .args([
            "eval",
            "--protocol",
            "truth",
            "--scene",
            scene,
            "--seconds",
            "0.5",
            "--seed",
            "0",
            "--json",
        ])
        .args(flags)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

fn metric(v: &serde_json::Value, method: &str, key: &str) -> f64 {
    v[method][key]
        .as_f64()
        .unwrap_or_else(|| panic!("{method}.{key} in {v}"))
}

const KEYS: [&str; 3] = ["intensity_log_mae", "aolp_weighted_mae_deg", "dolp_mae"];

#[test]
fn filter_beats_frames_on_hdr() {
    let v = eval("hdr");
    assert!(v["samples"].as_u64().unwrap() > 50);
    for k in KEYS {
        assert!(metric(&v, "cf", k) < metric(&v, "frames", k), "{k}: {v}");
    }
}

#[test]
fn filter_is_no_worse_than_frames_on_a_static_scene() {
    let v = eval("static");
    for k in KEYS {
        assert!(metric(&v, "cf", k) <= metric(&v, "frames", k) * 1.05, "{k}: {v}");
    }
}

/// The fast-motion settings: calibrated thresholds (`auto`: from the simulated frames and events, never
/// the truth) and a crossover that follows the motion; the polarization deadband is on by default.
/// The same settings meet the real-data criterion (`tests/cf_real.rs`).
const FAST: [&str; 4] = ["--thresholds", "auto", "--alpha", "15"];

#[test]
fn filter_beats_frames_in_fast_motion() {
    let v = eval_with("fast-motion", &FAST);
    assert!(v["samples"].as_u64().unwrap() > 50);
    // The result records the settings that produced it.
    assert_eq!(v["filter"]["alpha_rad_s"].as_f64(), Some(15.0), "{v}");
    assert_eq!(v["filter"]["polarization_deadband"].as_f64(), Some(1.0), "{v}");
    assert!(v["calibration"].is_object(), "{v}");
    for k in KEYS {
        assert!(metric(&v, "cf", k) < metric(&v, "frames", k), "{k}: {v}");
    }
}

#[test]
fn the_fast_motion_settings_keep_the_hdr_and_static_results() {
    let (hdr, still) = (eval_with("hdr", &FAST), eval_with("static", &FAST));
    for k in KEYS {
        assert!(metric(&hdr, "cf", k) < metric(&hdr, "frames", k), "{k}: {hdr}");
        assert!(
            metric(&still, "cf", k) <= metric(&still, "frames", k) * 1.05,
            "{k}: {still}"
        );
    }
}
