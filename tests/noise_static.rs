//! Sensor noise is not motion: on a still scene with DAVIS346-like noise (0.5 Hz of shot noise per
//! pixel, hot pixels), the noise filter lets sparse E2P skip nearly every tile, and the arbiter reads
//! the frame side there. Seed 7 is used for nothing else; the tolerances are the README's.

use std::path::Path;
use std::process::Command;

fn polfuse() -> Command {
    Command::new(env!("CARGO_BIN_EXE_polfuse"))
}

/// Runs polfuse with `args`, asserting success; its stdout.
fn run(args: &[&str]) -> Vec<u8> {
    let o = polfuse().args(args).output().unwrap();
    assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
    o.stdout
}

/// The share of E2P's tiles computed from readout `from` on, read from a fuse folder's readouts.csv
/// (`index,t_us,events,tiles_computed,tiles_total`), and the readouts in all.
fn tile_share(out: &Path, from: usize) -> (f64, usize) {
    let csv = std::fs::read_to_string(out.join("readouts.csv")).unwrap();
    let rows: Vec<Vec<u64>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    let (done, total) = rows[from..].iter().fold((0, 0), |(a, b), r| (a + r[3], b + r[4]));
    (done as f64 / total as f64, rows.len())
}

#[test]
fn a_still_noisy_scene_skips_e2p_and_the_arbiter_reads_the_frame_side() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("still.h5");
    let f = file.to_str().unwrap();
    let noise = ["--shot-noise-hz", "0.5", "--hot-pixel-fraction", "0.0001"];
    run(&[
        &[
            "simulate",
            "--scene",
            "static",
            "--seconds",
            "2.5",
            "--seed",
            "7",
            "--out",
            f,
        ][..],
        &noise,
    ]
    .concat());
    let sparse = ["--tolerance", "0.1", "--input-tolerance", "0.01"];
    let out = dir.path().join("fused");
    let fuse = [
        "fuse",
        f,
        "-o",
        out.to_str().unwrap(),
        "--method",
        "frames,cf,e2p,arbiter",
    ];
    run(&[&fuse[..], &sparse, &["--noise-filter-ms", "5"]].concat());
    // The share of E2P's tiles computed after the first second (20 readouts).
    let (share, readouts) = tile_share(&out, 20);
    assert_eq!(readouts, 50);
    assert!(share < 0.10, "{share} of the tiles computed in a still scene");
    // Without the noise filter the noise keeps nearly every tile busy.
    let dense = dir.path().join("unfiltered");
    let fuse = [
        "fuse",
        f,
        "-o",
        dense.to_str().unwrap(),
        "--method",
        "e2p",
        "--seconds",
        "1",
    ];
    run(&[&fuse[..], &sparse].concat());
    let (share, _) = tile_share(&dense, 5);
    assert!(share > 0.5, "{share} of the tiles computed without the filter");
    // The arbiter is within 1 % of the better of frames and filter on every error.
    let eval = [
        "eval",
        f,
        "--protocol",
        "truth",
        "--with-e2p",
        "--json",
        "--noise-filter-ms",
        "5",
    ];
    let j: serde_json::Value = serde_json::from_slice(&run(&[&eval[..], &sparse].concat())).unwrap();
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
