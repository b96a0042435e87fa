//! Sensor noise is not motion: on a still scene with DAVIS346-like noise (0.5 Hz of shot noise per
//! pixel, hot pixels), the noise filter lets sparse E2P skip nearly every tile, and the arbiter reads
//! the frame side there. Seed 7 is used for nothing else; the tolerances are the README's.

use std::path::Path;
use std::process::Command;

fn polfuse() -> Command {
    Command::new(env!("CARGO_BIN_EXE_polfuse"))
}

fn run(args: &[&str], paths: &[&Path]) -> String {
    let o = polfuse().args(args).args(paths).output().unwrap();
    assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout).unwrap()
}

#[test]
fn a_still_noisy_scene_skips_e2p_and_the_arbiter_reads_the_frame_side() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("still.h5");
    let sim = ["simulate", "--scene", "static", "--seconds", "2.5", "--seed", "7"];
    run(
        &[
            &sim[..],
            &["--shot-noise-hz", "0.5", "--hot-pixel-fraction", "0.0001", "--out"],
        ]
        .concat(),
        &[&file],
    );
    let sparse = [
        "--tolerance",
        "0.1",
        "--input-tolerance",
        "0.01",
        "--noise-filter-ms",
        "5",
    ];
    let out = dir.path().join("fused");
    let text = polfuse()
        .args(["fuse", "--method", "frames,cf,e2p,arbiter"])
        .args(sparse)
        .arg(&file)
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    assert!(text.status.success(), "{}", String::from_utf8_lossy(&text.stderr));
    // The share of E2P's tiles computed after the first second (20 readouts).
    let csv = std::fs::read_to_string(out.join("readouts.csv")).unwrap();
    let rows: Vec<Vec<u64>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 50);
    let (done, total) = rows[20..].iter().fold((0, 0), |(a, b), r| (a + r[3], b + r[4]));
    let share = done as f64 / total as f64;
    assert!(share < 0.10, "{share} of the tiles computed in a still scene");
    // Without the noise filter the noise keeps nearly every tile busy.
    let dense = dir.path().join("unfiltered");
    let o = polfuse()
        .args([
            "fuse",
            "--method",
            "e2p",
            "--tolerance",
            "0.1",
            "--input-tolerance",
            "0.01",
            "--seconds",
            "1",
        ])
        .arg(&file)
        .arg("-o")
        .arg(&dense)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(dense.join("readouts.csv")).unwrap();
    let (done, total) = csv.lines().skip(6).fold((0u64, 0u64), |(a, b), l| {
        let r: Vec<u64> = l.split(',').map(|v| v.parse().unwrap()).collect();
        (a + r[3], b + r[4])
    });
    assert!(
        done as f64 / total as f64 > 0.5,
        "{done} of {total} tiles without the filter"
    );
    // The arbiter is within 1 % of the better of frames and filter on every error.
    let o = polfuse()
        .args(["eval", "--protocol", "truth", "--with-e2p", "--json"])
        .args(sparse)
        .arg(&file)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(
        j["network"]["samples"], j["samples"],
        "the arbiter scored on other samples"
    );
    for key in ["intensity_log_mae", "aolp_err_deg", "dolp_mae"] {
        let e = |m: &serde_json::Value| m[key].as_f64().unwrap();
        let best = e(&j["frames"]).min(e(&j["cf"]));
        let arbiter = e(&j["network"]["arbiter"]);
        assert!(arbiter <= 1.01 * best, "{key}: arbiter {arbiter} against {best}");
    }
}
