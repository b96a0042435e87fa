//! `polfuse convert-weights` on the real FireNet weights and the E2P trainer checkpoint: the safetensors
//! output loads back to the same tensors, and a missing input is a clear error.

use std::path::PathBuf;
use std::process::Command;

fn fixtures() -> Option<PathBuf> {
    polfuse::io::testing::shared_fixtures(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn converts_upstream_checkpoints_to_safetensors() {
    let Some(fx) = fixtures() else { return };
    let dir = tempfile::tempdir().unwrap();
    for input in [
        fx.join("weights/firenet_1000.pth.tar"),
        fx.join("parity/small/e2p_v16_seed0_checkpoint-epoch1.pth"),
    ] {
        let out = dir.path().join("w.safetensors");
        let o = Command::new(env!("CARGO_BIN_EXE_polfuse"))
            .arg("convert-weights")
            .arg(&input)
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let a = polfuse_e2p::checkpoint::load(&input).unwrap();
        let b = polfuse_e2p::checkpoint::load(&out).unwrap();
        assert_eq!(a, b, "{}", input.display());
    }
    let o = Command::new(env!("CARGO_BIN_EXE_polfuse"))
        .args(["convert-weights", "missing.pth", "x.safetensors"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("missing.pth"));
}
