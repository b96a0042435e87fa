//! `polfuse reconstruct` end to end: E2P with the shipped weights on the embedded sample (dense and
//! sparse), Polarization FireNet with the real FireNet weights, and clear errors for bad settings.

use polfuse::io::testing::read_npy;
use std::process::Command;

fn polfuse() -> Command {
    Command::new(env!("CARGO_BIN_EXE_polfuse"))
}

/// Shapes, windows.csv and physical ranges of one output folder; returns (windows, intensity values).
fn check(dir: &std::path::Path) -> (usize, Vec<f64>) {
    let (shape, i) = read_npy(&dir.join("intensity.npy"));
    let (sa, a) = read_npy(&dir.join("aolp.npy"));
    let (sd, d) = read_npy(&dir.join("dolp.npy"));
    assert_eq!(shape[1..], [130, 173]);
    assert_eq!((sa, sd), (shape.clone(), shape.clone()));
    let csv = std::fs::read_to_string(dir.join("windows.csv")).unwrap();
    assert_eq!(csv.lines().count(), shape[0] + 1, "one csv row per window");
    assert!(i.iter().all(|v| v.is_finite()));
    let half_pi = std::f64::consts::FRAC_PI_2 + 1e-6;
    assert!(a.iter().all(|v| v.abs() <= half_pi), "AoLP in radians");
    assert!(d.iter().all(|v| (0.0..=1.0).contains(v)), "DoLP in [0, 1]");
    (shape[0], i)
}

#[test]
fn e2p_on_the_embedded_sample_dense_and_sparse() {
    let dir = tempfile::tempdir().unwrap();
    let (dense, sparse) = (dir.path().join("dense"), dir.path().join("sparse"));
    let out = polfuse()
        .args(["reconstruct", "--seconds", "0.3", "--out"])
        .arg(&dense)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let (n, i_dense) = check(&dense);
    assert_eq!(n, 6, "0.3 s of 50 ms windows");
    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(dense.join("settings.json")).unwrap()).unwrap();
    assert_eq!(
        (&s["command"], &s["method"], &s["window"], &s["network"]["weights"]),
        (&"reconstruct".into(), &"e2p".into(), &"50ms".into(), &"shipped".into()),
        "{s}"
    );
    // The shipped weights reconstruct something: intensity varies across the image.
    let mean = i_dense.iter().sum::<f64>() / i_dense.len() as f64;
    assert!(i_dense.iter().any(|v| (v - mean).abs() > 0.05));

    let out = polfuse()
        .args(["reconstruct", "--seconds", "0.3", "--tolerance", "1e-9", "--out"])
        .arg(&sparse)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let (_, i_sparse) = check(&sparse);
    let d = i_dense
        .iter()
        .zip(&i_sparse)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(d < 1e-3, "a tiny tolerance stays near dense: {d}");
}

#[test]
fn polarization_firenet_with_the_real_weights() {
    let Some(fx) = polfuse::io::testing::shared_fixtures(env!("CARGO_MANIFEST_DIR")) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = polfuse()
        .args([
            "reconstruct",
            "--method",
            "firenet",
            "--window",
            "between-frames",
            "--seconds",
            "0.2",
        ])
        .arg("--weights")
        .arg(fx.join("weights/firenet_1000.pth.tar"))
        .arg("--out")
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let (n, _) = check(dir.path());
    assert!(n >= 4, "{n} windows");
}

#[test]
fn the_kernels_are_a_setting_recorded_in_settings_json() {
    let dir = tempfile::tempdir().unwrap();
    let run = |name: &str, extra: &[&str]| {
        let d = dir.path().join(name);
        let out = polfuse()
            .args(["reconstruct", "--seconds", "0.1"])
            .args(extra)
            .arg("--out")
            .arg(&d)
            .output()
            .unwrap();
        (d, out)
    };
    let (best, out) = run("best", &[]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let (portable, out) = run("portable", &["--isa", "portable"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let kernels = |d: &std::path::Path| {
        let s: serde_json::Value = serde_json::from_slice(&std::fs::read(d.join("settings.json")).unwrap()).unwrap();
        s["network"]["kernels"].as_str().unwrap().to_string()
    };
    assert_eq!(kernels(&portable), "portable");
    assert!(
        ["avx512", "avx2", "portable"].contains(&kernels(&best).as_str()),
        "{}",
        kernels(&best)
    );
    // The same network up to rounding.
    for f in ["intensity.npy", "aolp.npy", "dolp.npy"] {
        let (a, b) = (read_npy(&best.join(f)).1, read_npy(&portable.join(f)).1);
        assert_eq!(a.len(), b.len());
        let d = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
        assert!(d < 1e-3, "{f}: max |diff| {d}");
    }
    let (_, out) = run("bad", &["--isa", "sse9"]);
    assert!(!out.status.success());
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("sse9") && e.contains("avx2"), "{e}");
}

#[test]
fn bad_settings_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let out = polfuse()
        .args(["reconstruct", "--method", "firenet", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("needs --weights"));
    let out = polfuse()
        .args(["reconstruct", "--weights", "/nonexistent.pth", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent.pth"));
}

#[test]
fn an_interrupted_reconstruction_resumes_to_the_same_outputs() {
    let dir = tempfile::tempdir().unwrap();
    // Every kind of window: event-count windows end mid-microsecond, between-frame windows at a frame.
    for window in ["50ms", "4000ev", "between-frames"] {
        let name = window.replace('-', "_");
        let (whole, cut) = (
            dir.path().join(format!("whole_{name}")),
            dir.path().join(format!("cut_{name}")),
        );
        let base = [
            "reconstruct",
            "--seconds",
            "0.5",
            "--checkpoint-every",
            "4",
            "--window",
            window,
        ];
        let ok = |extra: &[&str], out: &std::path::Path| {
            let o = polfuse().args(base).args(extra).arg("--out").arg(out).output().unwrap();
            assert!(o.status.success(), "{window}: {}", String::from_utf8_lossy(&o.stderr));
            String::from_utf8_lossy(&o.stderr).into_owned()
        };
        ok(&[], &whole);
        let o = polfuse()
            .args(base)
            .args(["--abort-after", "6", "--out"])
            .arg(&cut)
            .output()
            .unwrap();
        assert!(
            !o.status.success() && cut.join(".reconstruct-checkpoint").is_file(),
            "{window}"
        );
        assert!(ok(&["--resume"], &cut).contains("resuming after window 4"), "{window}");
        let (n, _) = check(&whole);
        assert!(n > 6, "{window}: {n} windows, the cut must fall inside");
        for f in ["intensity.npy", "aolp.npy", "dolp.npy", "windows.csv"] {
            assert_eq!(
                std::fs::read(whole.join(f)).unwrap(),
                std::fs::read(cut.join(f)).unwrap(),
                "{window}: {f}"
            );
        }
    }
}

#[test]
fn a_recording_that_turns_bad_midway_keeps_the_windows_before_it() {
    let dir = tempfile::tempdir().unwrap();
    let sample = std::fs::read(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/sample.aedat4")).unwrap();
    let cut = dir.path().join("cut.aedat4");
    std::fs::write(&cut, &sample[..sample.len() / 4]).unwrap();
    let out = dir.path().join("out");
    let o = polfuse()
        .arg("reconstruct")
        .arg(&cut)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("stopped after"), "{err}");
    let (n, _) = check(&out);
    assert!(n > 0, "the windows before the damage are kept");
}

/// Between-frames windows: one per frame (the events before it), plus the events after the last frame
/// unless `--no-trailing-window`, which gives upstream's count.
#[test]
fn the_trailing_window_can_be_left_out() {
    let dir = tempfile::tempdir().unwrap();
    let h5 = dir.path().join("s.h5");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_polfuse"))
        .args(["simulate", "--scene", "static", "--seconds", "0.25", "--out"])
        .arg(&h5)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let windows = |extra: &[&str], out: &str| {
        let out = dir.path().join(out);
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_polfuse"))
            .arg("reconstruct")
            .arg(&h5)
            .args(["--window", "between-frames", "-o"])
            .arg(&out)
            .args(extra)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let csv = std::fs::read_to_string(out.join("windows.csv")).unwrap();
        let settings = std::fs::read_to_string(out.join("settings.json")).unwrap();
        (csv.lines().count() - 1, settings)
    };
    // Frames at 20, 60, ..., 220 ms: 6.
    let (with, s) = windows(&[], "a");
    assert_eq!(with, 7);
    assert!(s.contains("\"trailing_window\": true"), "{s}");
    let (without, s) = windows(&["--no-trailing-window"], "b");
    assert_eq!(without, 6);
    assert!(s.contains("\"trailing_window\": false"), "{s}");
}

#[test]
fn the_noise_filter_feeds_the_network_fewer_events_and_resumes_to_the_same_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let (plain, whole, cut) = (
        dir.path().join("plain"),
        dir.path().join("whole"),
        dir.path().join("cut"),
    );
    let base = ["reconstruct", "--seconds", "0.5", "--checkpoint-every", "3"];
    let run = |extra: &[&str], out: &std::path::Path| {
        polfuse().args(base).args(extra).arg("--out").arg(out).output().unwrap()
    };
    let o = run(&[], &plain);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = run(&["--noise-filter-ms", "5"], &whole);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("noise filter:") && text.contains("before the network"),
        "{text}"
    );
    // The network saw other events: other outputs, the same windows.
    assert_ne!(
        std::fs::read(plain.join("intensity.npy")).unwrap(),
        std::fs::read(whole.join("intensity.npy")).unwrap()
    );
    assert_eq!(check(&plain).0, check(&whole).0);
    let settings: serde_json::Value =
        serde_json::from_slice(&std::fs::read(whole.join("settings.json")).unwrap()).unwrap();
    assert_eq!(settings["noise_filter_us"], 5000, "{settings}");
    // Interrupted and resumed, the filter's state comes back with the network's.
    let o = run(&["--noise-filter-ms", "5", "--abort-after", "5"], &cut);
    assert!(!o.status.success() && cut.join(".reconstruct-checkpoint").is_file());
    let o = run(&["--noise-filter-ms", "5", "--resume"], &cut);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in ["intensity.npy", "aolp.npy", "dolp.npy", "windows.csv"] {
        assert_eq!(
            std::fs::read(whole.join(f)).unwrap(),
            std::fs::read(cut.join(f)).unwrap(),
            "{f}"
        );
    }
}
