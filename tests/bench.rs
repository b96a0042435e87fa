//! `polfuse bench`: one row per method and scene, errors and compute all finite and positive.

use std::process::Command;

#[test]
fn every_method_gets_errors_and_compute() {
    let o = Command::new(env!("CARGO_BIN_EXE_polfuse"))
        .args([
            "bench",
            "--scenes",
            "static,hdr",
            "--seconds",
            "0.3",
            "--thresholds",
            "0.2",
            "--json",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows: Vec<serde_json::Value> = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(rows.len(), 8);
    for r in &rows {
        for k in [
            "intensity_log_mae",
            "aolp_weighted_mae_deg",
            "dolp_mae",
            "compute_ms_per_s",
        ] {
            let v = r[k].as_f64().unwrap_or(f64::NAN);
            assert!(v.is_finite() && v >= 0.0, "{k} in {r}");
        }
        assert!(r["compute_ms_per_s"].as_f64().unwrap() > 0.0, "{r}");
    }
    let cost = |m: &str| {
        rows.iter().find(|r| r["method"] == m).unwrap()["compute_ms_per_s"]
            .as_f64()
            .unwrap()
    };
    // The arbiter needs the filter and the network: it never costs less than either.
    assert!(cost("arbiter") >= cost("e2p") && cost("arbiter") >= cost("cf"));
}
