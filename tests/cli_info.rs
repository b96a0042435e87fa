//! `polfuse info` end to end: the real fixture's numbers in text and JSON, the embedded default, and a
//! clear error for a damaged file.

use std::path::PathBuf;
use std::process::Command;

fn polfuse() -> Command {
    Command::new(env!("CARGO_BIN_EXE_polfuse"))
}

fn fixtures() -> Option<PathBuf> {
    polfuse::io::testing::shared_fixtures(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn info_json_on_the_real_street_recording() {
    let Some(fx) = fixtures() else { return };
    let out = polfuse()
        .args(["info", "--json", "--mosaic", "none"])
        .arg(fx.join("real/davis346_street.aedat4"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["format"], "aedat4");
    assert_eq!((v["width"].as_u64(), v["height"].as_u64()), (Some(346), Some(260)));
    assert_eq!(v["events"], 78_830);
    assert_eq!(
        v["on_events"].as_u64().unwrap() + v["off_events"].as_u64().unwrap(),
        78_830
    );
    assert_eq!(v["frames"], 59);
    assert_eq!(v["frame_rate_hz"].as_f64(), Some(25.0));
    assert_eq!(v["exposure_us"], 500);
    let span = v["t_end_us"].as_i64().unwrap() - v["t_start_us"].as_i64().unwrap();
    assert!((v["duration_s"].as_f64().unwrap() - span as f64 / 1e6).abs() < 1e-9);
    assert!((2.3..2.4).contains(&v["duration_s"].as_f64().unwrap()));
}

#[test]
fn info_text_on_the_real_street_recording() {
    let Some(fx) = fixtures() else { return };
    let out = polfuse()
        .args(["info", "--mosaic", "none"])
        .arg(fx.join("real/davis346_street.aedat4"))
        .output()
        .unwrap();
    let text = String::from_utf8(out.stdout).unwrap();
    for want in ["346x260", "78830", "frames      59", "25.000 Hz", "500 µs"] {
        assert!(text.contains(want), "missing {want:?} in\n{text}");
    }
}

#[test]
fn info_runs_on_the_embedded_default() {
    let out = polfuse().args(["info", "--json"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["mosaic"], "90,45,135,0");
    assert!(v["events"].as_u64().unwrap() > 100_000);
    assert_eq!(v["frames"], 50);
    assert_eq!(v["frame_bit_depth"], 10);
    let ch = &v["channels"]["fraction"];
    for a in ["0", "45", "90", "135"] {
        assert!((ch[a].as_f64().unwrap() - 0.25).abs() < 0.1, "channel {a}: {ch}");
    }
}

#[test]
fn info_on_a_damaged_file_names_file_and_offset() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("cut.aedat4");
    let bytes = polfuse::sample::BYTES;
    std::fs::write(&p, &bytes[..bytes.len() / 2]).unwrap();
    let out = polfuse().arg("info").arg(&p).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("cut.aedat4") && err.contains("byte offset") && err.contains("truncated"),
        "{err}"
    );
}

/// The isolated events `info` counts estimate the sensor's noise: on the still part of
/// `static-then-move` (shot noise of 0.5 Hz per pixel, and nothing moves) within 10 %, and on a moving
/// scene a small share of the events.
#[test]
fn info_estimates_the_noise_rate_from_isolated_events() {
    let dir = tempfile::tempdir().unwrap();
    let still = dir.path().join("still.aedat4");
    let still = still.to_str().unwrap();
    run(&[
        "simulate",
        "--scene",
        "static-then-move",
        "--seconds",
        "1",
        "--seed",
        "5",
        "--out",
        still,
    ]);
    let j: serde_json::Value = serde_json::from_str(&run(&["info", still, "--json"])).unwrap();
    let rate = j["isolated_events"]["rate_per_pixel_hz"].as_f64().unwrap();
    assert!(
        (rate - 0.5).abs() < 0.05,
        "isolated events at {rate} Hz per pixel for 0.5 Hz of noise"
    );
    let o = polfuse().args(["info", "--json"]).output().unwrap();
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let share = j["isolated_events"]["fraction"].as_f64().unwrap();
    assert!(share < 0.2, "{share} of the embedded sample's events isolated");
}

/// Runs polfuse with `args`, asserting success; its stdout.
fn run(args: &[&str]) -> String {
    let o = polfuse().args(args).output().unwrap();
    assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout).unwrap()
}

fn json_file(path: &std::path::Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

#[test]
fn a_simulation_labels_its_noise_and_the_hot_pixels_are_found_and_dropped() {
    let dir = tempfile::tempdir().unwrap();
    let path = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let file = path("noisy.h5");
    let sim = ["simulate", "--scene", "static", "--seconds", "0.5", "--seed", "5"];
    run(&[
        &sim[..],
        &[
            "--shot-noise-hz",
            "0.5",
            "--hot-pixel-fraction",
            "0.0001",
            "--out",
            &file,
        ],
    ]
    .concat());
    // 0.0001 of 89,960 pixels: 9 hot pixels, each at 100 Hz.
    let j: serde_json::Value = serde_json::from_str(&run(&["info", &file, "--json"])).unwrap();
    assert_eq!(j["hot_pixels"], 9);
    let s = &j["noise_filter_on_labels"];
    let n = |cause: &str, what: &str| s[cause][what].as_u64().unwrap() as f64;
    assert_eq!(n("signal", "events"), 0.0, "a still scene made signal events");
    assert!((n("shot", "events") - 0.5 * 0.5 * 89_960.0).abs() < 1000.0, "{s}");
    assert!((n("hot", "events") - 9.0 * 50.0).abs() < 100.0, "{s}");
    assert_eq!(
        n("noise", "events"),
        j["events"].as_f64().unwrap(),
        "every event is noise here"
    );
    // The 5 ms filter: a noise event survives when two of 24 neighbours fired within 5 ms (rare).
    let kept = n("noise", "kept") / n("noise", "events");
    assert!(kept < 0.01, "{kept} of the noise kept");
    // The calibration finds the same hot pixels, saves them with the thresholds, and the noise
    // filter of `fuse` drops their events.
    let cal = path("cal.json");
    assert!(run(&["calibrate", &file, "--out", &cal]).contains("hot pixels: 9"));
    let saved = json_file(cal.as_ref());
    let hot = saved["thresholds"]["hot_pixels"].as_array().unwrap();
    assert_eq!(hot.len(), 9);
    let out = path("fused");
    let fuse = ["fuse", &file, "--method", "cf,e2p"];
    let text = run(&[&fuse[..], &["--noise-filter-ms", "5", "--thresholds", &cal, "-o", &out]].concat());
    assert!(text.contains("9 hot pixels among them"), "{text}");
    let settings = json_file(&dir.path().join("fused/settings.json"));
    assert_eq!(settings.to_string().matches("hot_pixels").count(), 1, "{settings}");
    // The calibration measures the noise rate where the frames saw no change (0.5 Hz here), and
    // `--noise-filter-ms auto` takes the window from it: 0.03 s / rate.
    let rate = saved["calibration"]["noise_rate_hz"].as_f64().unwrap();
    assert!(
        (rate - 0.5).abs() < 0.05,
        "noise rate {rate} Hz for 0.5 Hz of shot noise"
    );
    run(&[
        &fuse[..],
        &["--noise-filter-ms", "auto", "--seconds", "0.2", "-o", &path("auto")],
    ]
    .concat());
    let settings = json_file(&dir.path().join("auto/settings.json"));
    let window = settings["noise_filter_us"].as_f64().unwrap();
    assert!(
        (window - 30_000.0 / rate).abs() < 1.0,
        "window {window} µs for {rate} Hz"
    );
    // Without a calibration there is no rate to take it from: a clear error.
    let o = polfuse()
        .args(fuse)
        .args(["--noise-filter-ms", "auto", "--thresholds", "0.25", "-o", &path("none")])
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && e.contains("--noise-filter-ms auto needs"), "{e}");
}
