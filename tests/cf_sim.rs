//! The complementary filter against exact ground truth on simulated PDAVIS data, through
//! `polfuse eval --protocol truth`, with the simulator's nominal contrast threshold (0.2): on the HDR
//! preset it beats the frame-only baseline on intensity, AoLP and DoLP; on the static preset it is no
//! worse than the frames. (On fast-motion it is not yet better: see the issue notes.)

use std::process::Command;

fn eval(scene: &str) -> serde_json::Value {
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
            "--thresholds",
            "0.2",
            "--json",
        ])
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
