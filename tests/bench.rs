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

/// `bench` on 0.2 s of `static` with `extra` flags, drawing its picture to `path`.
fn plot(path: &std::path::Path, extra: &[&str]) {
    let o = Command::new(env!("CARGO_BIN_EXE_polfuse"))
        .args(["bench", "--scenes", "static", "--seconds", "0.2", "--thresholds", "0.2"])
        .args(extra)
        .arg("--plot")
        .arg(path)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// `--plot` draws run time against error: an SVG of the stated size with a panel per error, every
/// method's mean point labelled (with a point per swept sparse tolerance), and the table of means;
/// the same as PNG (text from the bitmap font); a name that is neither is refused before the bench
/// runs.
#[test]
fn the_plot_shows_every_method_in_every_panel() {
    let dir = tempfile::tempdir().unwrap();
    let svg = dir.path().join("bench.svg");
    plot(&svg, &["--sweep-tolerance", "0.1"]);
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(
        // Two rows more in the table for the sweep's two methods.
        text.starts_with("<svg width=\"1200\" height=\"604\""),
        "{}",
        &text[..80]
    );
    for panel in ["intensity |Δ ln|", "AoLP (w), degrees", "DoLP MAE", "compute ms / s"] {
        assert!(text.contains(panel), "no {panel}");
    }
    // Per method: its label in each of the 3 panels and in the table.
    for m in ["frames", "cf", "e2p", "arbiter", "e2p@0.1", "arbiter@0.1"] {
        let labels = text.matches(&format!("\n{m}\n")).count();
        assert!(labels >= 4, "{m} labelled {labels} times");
    }
    // A small and a large point per method and panel.
    assert!(
        text.matches("<circle").count() >= 2 * 6 * 3,
        "{} points",
        text.matches("<circle").count()
    );
    // The same as PNG: its size, the method colours' points, text in the title's band.
    let png_path = dir.path().join("bench.png");
    plot(&png_path, &[]);
    let (width, height, rgb) = polfuse::io::testing::read_png_rgb(&png_path);
    assert_eq!((width, height), (1200, 560));
    let px: Vec<[u8; 3]> = rgb.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
    for colour in [[31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40]] {
        let n = px.iter().filter(|&&p| p == colour).count();
        assert!(n > 100, "{colour:?}: {n} pixels");
    }
    let title_ink = px[..1200 * 24].iter().filter(|&&p| p == [0, 0, 0]).count();
    assert!(title_ink > 300, "the title is drawn ({title_ink} black pixels)");
    let o = Command::new(env!("CARGO_BIN_EXE_polfuse"))
        .args(["bench", "--plot"])
        .arg(dir.path().join("bench.jpg"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("writes SVG or PNG"), "{err}");
}
