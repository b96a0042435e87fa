//! The real street recording copied through iniVation's dv-processing (which stores every event packet
//! first and every frame packet after) gives the same `polfuse eval` result as the original, to the
//! last digit, in every compression, without a warning; a copy whose packet table is damaged falls
//! back to the reorder window and warns once, with a count.

use std::path::{Path, PathBuf};
use std::process::Command;

fn polfuse() -> Command {
    Command::new(env!("CARGO_BIN_EXE_polfuse"))
}

fn dv_copy(python: &Path, input: &Path, out: &Path, compression: &str) {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("crates/io/tests/dv/dv_interop.py");
    let o = Command::new(python)
        .arg(script)
        .arg("copy")
        .arg(input)
        .arg(out)
        .args(["--compression", compression, "--order", "streams"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// `polfuse eval FILE --mosaic none --json`: the hold-out ratio as printed, and stderr.
fn eval(file: &Path) -> (String, String) {
    let o = polfuse()
        .args(["eval", "--mosaic", "none", "--json"])
        .arg(file)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    (v["ratio"].to_string(), String::from_utf8_lossy(&o.stderr).into_owned())
}

fn street() -> Option<(PathBuf, PathBuf)> {
    let fx = polfuse::io::testing::shared_fixtures(env!("CARGO_MANIFEST_DIR"))?;
    let py = polfuse::io::testing::dv_processing_python()?;
    Some((fx.join("real/davis346_street.aedat4"), py))
}

#[test]
fn eval_on_the_dv_processing_copy_matches_the_original() {
    let Some((street, py)) = street() else { return };
    let (want, _) = eval(&street);
    let dir = tempfile::tempdir().unwrap();
    for c in ["LZ4", "ZSTD", "NONE"] {
        let copy = dir.path().join(format!("street-{c}.aedat4"));
        dv_copy(&py, &street, &copy, c);
        let (got, stderr) = eval(&copy);
        assert_eq!(got, want, "{c}: hold-out ratio of the copy");
        assert!(!stderr.contains("WARN"), "{c}: {stderr}");
    }
}

#[test]
fn a_damaged_packet_table_falls_back_and_warns_once() {
    let Some((street, py)) = street() else { return };
    let dir = tempfile::tempdir().unwrap();
    let copy = dir.path().join("street.aedat4");
    dv_copy(&py, &street, &copy, "NONE");
    // The uncompressed table is the file's tail; zeroing its last bytes breaks it.
    let mut bytes = std::fs::read(&copy).unwrap();
    let n = bytes.len();
    bytes[n - 64..].fill(0);
    std::fs::write(&copy, bytes).unwrap();
    let o = polfuse()
        .args(["info", "--mosaic", "none", "--json"])
        .arg(&copy)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!((v["events"].as_u64(), v["frames"].as_u64()), (Some(78_830), Some(59)));
    assert_eq!(stderr.matches("packets are read in file order").count(), 1, "{stderr}");
    let late: Vec<&str> = stderr.lines().filter(|l| l.contains("out of place")).collect();
    assert_eq!(late.len(), 1, "{stderr}");
    assert!(late[0].contains("frame(s) arrived"), "{stderr}");
}
