//! The complementary filter against exact ground truth on simulated PDAVIS data, through
//! `polfuse eval --protocol truth`. With its defaults (thresholds calibrated on the simulated frames
//! and events, the Kalman frame gain fitted online) it beats the frame-only baseline on intensity, AoLP
//! and DoLP on every preset, read out every 10 ms. The paper's crossover, with the simulator's
//! nominal contrast threshold (0.2): on the HDR preset it beats the frames on all three, on the static
//! preset it is no worse; with calibrated thresholds and α = 15 rad/s it beats them in fast motion, and
//! still on HDR and static.

use std::process::Command;

fn eval(scene: &str) -> serde_json::Value {
    eval_with(scene, &["--thresholds", "0.2", "--frame-gain", "crossover"])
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
const FAST: [&str; 6] = ["--thresholds", "auto", "--alpha", "15", "--frame-gain", "crossover"];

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

/// The defaults on every preset (seed 0, the development seed; the held-out seeds' figures are in the
/// README): strictly better than the frames on all three errors, and the result says how it was set.
#[test]
fn the_default_filter_beats_the_frames_on_every_preset() {
    for scene in [
        "static",
        "slow-pan",
        "fast-motion",
        "hdr",
        "polarized-objects",
        "mixed",
        "low-light",
        "glossy",
    ] {
        let v = eval_with(scene, &["--truth-every-ms", "10"]);
        assert_eq!(v["filter"]["frame_gain"], "kalman", "{v}");
        for k in KEYS {
            assert!(metric(&v, "cf", k) < metric(&v, "frames", k), "{scene} {k}: {v}");
        }
    }
}

/// The same on the dark hand-held pan over the fixtures' carps and fruits mosaics (median 16 DN, another
/// sensor's thresholds and photoreceptor), where the filter's first defaults lost on polarization.
#[test]
fn the_default_filter_beats_the_frames_on_a_dark_hand_held_pan() {
    let Some(fx) = polfuse::io::testing::shared_fixtures(env!("CARGO_MANIFEST_DIR")) else {
        return;
    };
    for image in ["carps_IMX250MZR.png", "fruits_IMX250MZR.png"] {
        let scene = format!("dark-pan:{}", fx.join("polarization").join(image).display());
        let v = eval_with(&scene, &["--truth-every-ms", "10"]);
        for k in KEYS {
            assert!(metric(&v, "cf", k) < metric(&v, "frames", k), "{image} {k}: {v}");
        }
    }
}
