//! `polfuse eval FILE --protocol truth`: recordings that carry ground truth are scored at their own truth
//! samples, with the E2P paper's MSE and SSIM beside the physical errors; a recording without truth is
//! refused instead of silently scoring a simulated preset.

use std::process::{Command, Output};

fn polfuse(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_polfuse")).args(args).output().unwrap()
}

fn json(o: &Output) -> serde_json::Value {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

const KEYS: [&str; 10] = [
    "intensity_log_mae",
    "aolp_weighted_mae_deg",
    "aolp_err_deg",
    "dolp_mae",
    "mse_i",
    "mse_a",
    "mse_d",
    "ssim_i",
    "ssim_a",
    "ssim_d",
];

/// An E2PD file written by h5py (`tests/data/e2pd_truth_fixture.py`), scored against the values the
/// script computed by hand with NumPy and scikit-image.
#[test]
fn an_e2pd_file_written_outside_polfuse_is_scored_as_computed_by_hand() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data");
    let expected: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(format!("{dir}/e2pd_truth_expected.json")).unwrap()).unwrap();
    let r = json(&polfuse(&[
        "eval",
        &format!("{dir}/e2pd_truth.h5"),
        "--protocol",
        "truth",
        "--json",
    ]));
    assert_eq!(r["samples"], expected["samples"]);
    assert!(r.get("seed").is_none(), "a recording has no seed: {r}");
    for key in KEYS {
        let (got, want) = (
            r["frames"][key].as_f64().unwrap(),
            // The script names the AoLP error once; the JSON also as `aolp_err_deg`.
            expected["frames"][if key == "aolp_err_deg" {
                "aolp_weighted_mae_deg"
            } else {
                key
            }]
            .as_f64()
            .unwrap(),
        );
        // The physical errors agree to float rounding; the MSE and SSIM of u8-truncated encodings may
        // see a value computed in f32 fall on the other side of a byte boundary (a few in 192).
        let tol = if key.starts_with("mse") || key.starts_with("ssim") {
            2e-3
        } else {
            1e-4 * want.abs().max(1.0)
        };
        assert!((got - want).abs() <= tol, "frames {key}: {got}, by hand {want}");
        assert!(r["cf"][key].as_f64().unwrap().is_finite(), "cf {key}");
    }
}

/// A file `polfuse simulate` wrote scores as the simulation protocol does at the frame times: the same
/// samples and events, and errors that differ only by the E2PD file's u8 truth and frames.
#[test]
fn a_simulated_file_scores_as_its_simulation() {
    let t = tempfile::tempdir().unwrap();
    let h5 = t.path().join("mixed.h5");
    let sim = ["--scene", "polarized-objects", "--seconds", "0.4", "--seed", "3"];
    let mut args = vec!["simulate", "--out", h5.to_str().unwrap()];
    args.extend_from_slice(&sim);
    let o = polfuse(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let file = json(&polfuse(&[
        "eval",
        h5.to_str().unwrap(),
        "--protocol",
        "truth",
        "--json",
    ]));
    let mut args = vec!["eval", "--protocol", "truth", "--at-frames", "--json"];
    args.extend_from_slice(&sim);
    let simulated = json(&polfuse(&args));
    assert_eq!(file["samples"], simulated["samples"]);
    assert_eq!(file["events"], simulated["events"]);
    assert!(file["samples"].as_u64().unwrap() >= 8, "{file}");
    for method in ["frames", "cf"] {
        for (key, tol) in [
            ("intensity_log_mae", 0.01),
            ("aolp_weighted_mae_deg", 0.5),
            ("dolp_mae", 0.005),
            ("ssim_i", 0.01),
        ] {
            let (a, b) = (
                file[method][key].as_f64().unwrap(),
                simulated[method][key].as_f64().unwrap(),
            );
            assert!((a - b).abs() <= tol, "{method} {key}: file {a}, simulation {b}");
        }
    }
}

#[test]
fn a_recording_without_truth_is_refused_not_replaced_by_a_simulation() {
    let t = tempfile::tempdir().unwrap();
    let file = t.path().join("plain.aedat4");
    let o = polfuse(&[
        "simulate",
        "--scene",
        "static",
        "--seconds",
        "0.1",
        "--out",
        file.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = polfuse(&["eval", file.to_str().unwrap(), "--protocol", "truth"]);
    assert!(!o.status.success(), "scored a file without truth");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("plain.aedat4") && err.contains("no ground truth"), "{err}");
}

/// A recording is scored at its own truth samples; a readout grid asked for it (`--truth-every-ms`,
/// which sets a simulated preset's grid) is refused by name rather than silently ignored.
#[test]
fn a_grid_asked_for_a_recording_is_refused_not_ignored() {
    let fixture = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/e2pd_truth.h5");
    let f = fixture.to_str().unwrap();
    let o = polfuse(&["eval", f, "--protocol", "truth", "--truth-every-ms", "10"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "the grid was ignored");
    assert!(
        err.contains("e2pd_truth.h5") && err.contains("--truth-every-ms 10"),
        "{err}"
    );
    let o = polfuse(&["eval", f, "--protocol", "truth"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}
