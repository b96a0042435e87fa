//! Parity with the upstream fixtures (fixtures/parity/small and full): voxel grids of E2P and FireNet
//! (before and after LegacyNorm), and every checkpoint loading with the documented keys, shapes and
//! parameter counts; the same weights in two containers, or scaled x3 between the sets, agree.

use polfuse_e2p::checkpoint::{load, safetensors};
use polfuse_e2p::voxel::{events_to_voxel, legacy_norm};
use polfuse_io::{Event, EventBatch};
use std::path::{Path, PathBuf};

fn parity() -> Option<PathBuf> {
    polfuse_io::testing::shared_fixtures(env!("CARGO_MANIFEST_DIR")).map(|f| f.join("parity"))
}

fn npy(path: &Path) -> (Vec<usize>, Vec<f64>) {
    polfuse_io::testing::read_npy(path)
}

fn events(path: &Path) -> EventBatch {
    let (shape, v) = npy(path);
    (0..shape[0])
        .map(|i| Event {
            t: v[4 * i] as i64,
            x: v[4 * i + 1] as u16,
            y: v[4 * i + 2] as u16,
            polarity: v[4 * i + 3] > 0.5,
        })
        .collect()
}

fn max_diff(a: &[f32], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(&x, &y)| (x as f64 - y).abs()).fold(0.0, f64::max)
}

#[test]
fn e2p_voxel_grids_match_upstream() {
    let Some(p) = parity() else { return };
    for (set, steps, h, w) in [("small", 3, 64, 80), ("full", 3, 260, 346)] {
        for k in 0..steps {
            let ev = events(&p.join(format!("{set}/e2p_events_step{k}.npy")));
            let g = events_to_voxel(&ev, 5, h, w).unwrap();
            let (shape, want) = npy(&p.join(format!("{set}/e2p_input_step{k}.npy")));
            assert_eq!(shape, vec![1, 5, h, w]);
            let d = max_diff(&g.data, &want);
            assert!(d <= 1e-6, "{set} step {k}: max |diff| {d}");
        }
    }
}

#[test]
fn firenet_channel_voxels_and_legacy_norm_match_upstream() {
    let Some(p) = parity() else { return };
    for k in 0..3 {
        // The 90° channel: pixels with x and y even, at (x/2, y/2), with the channel's own time origin.
        let all = events(&p.join(format!("small/e2p_events_step{k}.npy")));
        let ch: EventBatch = all
            .iter()
            .filter(|e| e.x % 2 == 0 && e.y % 2 == 0)
            .map(|e| Event {
                x: e.x / 2,
                y: e.y / 2,
                ..e
            })
            .collect();
        let mut g = events_to_voxel(&ch, 5, 32, 40).unwrap();
        let (_, raw) = npy(&p.join(format!("small/firenet_input_raw_step{k}.npy")));
        assert!(max_diff(&g.data, &raw) <= 1e-6, "raw step {k}");
        legacy_norm(&mut g.data);
        let (_, normed) = npy(&p.join(format!("small/firenet_input_step{k}.npy")));
        let d = max_diff(&g.data, &normed);
        assert!(d <= 2e-6, "normalised step {k}: {d}");
    }
}

#[test]
fn too_few_events_give_an_empty_grid() {
    let ev: EventBatch = (0..2)
        .map(|i| Event {
            t: i,
            x: 1,
            y: 1,
            polarity: true,
        })
        .collect();
    assert!(events_to_voxel(&ev, 5, 4, 4).unwrap().data.iter().all(|&v| v == 0.0));
    let same: EventBatch = (0..5)
        .map(|_| Event {
            t: 7,
            x: 1,
            y: 1,
            polarity: true,
        })
        .collect();
    assert!(events_to_voxel(&same, 5, 4, 4).unwrap().data.iter().all(|&v| v == 0.0));
    assert!(events_to_voxel(&same, 5, 1, 1).is_err());
}

#[test]
fn every_checkpoint_loads_with_the_documented_shapes() {
    let Some(p) = parity() else { return };
    let small = load(&p.join("small/e2p_v16_seed0_checkpoint-epoch1.pth")).unwrap();
    assert_eq!(small.tensors.len(), 118);
    assert_eq!(small.parameters(), 516_923);
    small.expect("head_i.pattern1.0.weight", &[8, 5, 3, 3]).unwrap();
    small.expect("head_a.pattern0.0.weight", &[8, 5, 2, 2]).unwrap();
    small.expect("G1_d.update_gate.weight", &[32, 64, 3, 3]).unwrap();
    small.expect("fusion_weight2.conv4.weight", &[96, 32, 1, 1]).unwrap();
    assert_eq!(small.tensors[0].0, "head_i.pattern1.0.weight", "file order is kept");
    let err = small.expect("pred_a.weight", &[2, 32, 3, 3]).unwrap_err().to_string();
    assert!(
        err.contains("pred_a.weight") && err.contains("[1, 32, 3, 3]") && err.contains("[2, 32, 3, 3]"),
        "{err}"
    );
    assert!(small
        .expect("no.such.key", &[1])
        .unwrap_err()
        .to_string()
        .contains("no.such.key"));

    let full = load(&p.join("full/e2p_v16_x3_state_dict.pth")).unwrap();
    assert_eq!(full.parameters(), 516_923);
    for ((ka, a), (kb, b)) in small.tensors.iter().zip(&full.tensors) {
        assert_eq!(ka, kb);
        // full/README.txt: weights scaled by 3, biases not.
        let k = if ka.ends_with(".weight") { 3.0 } else { 1.0 };
        assert!(
            a.data
                .iter()
                .zip(&b.data)
                .all(|(x, y)| (k * x - y).abs() <= 1e-6 * y.abs().max(1.0)),
            "{ka}: full = {k} x small"
        );
    }

    let sc = load(&p.join("full/e2psc_x3_checkpoint-epoch1.pth")).unwrap();
    let sc_bare = load(&p.join("full/e2psc_x3_state_dict.pth")).unwrap();
    assert_eq!(sc.parameters(), 517_212);
    sc.expect("pred_a.weight", &[2, 32, 3, 3]).unwrap();
    assert_eq!(
        sc, sc_bare,
        "trainer container and bare state dict hold the same weights"
    );

    let fire = load(&p.join("../weights/firenet_1000.pth.tar")).unwrap();
    assert_eq!(fire.tensors.len(), 24);
    assert_eq!(fire.parameters(), 37_777);
    fire.expect("net.head.conv.conv2d.weight", &[16, 5, 3, 3]).unwrap();
    fire.expect("net.pred.conv2d.weight", &[1, 16, 1, 1]).unwrap();
}

#[test]
fn safetensors_round_trip_and_bad_files() {
    let Some(p) = parity() else { return };
    let sd = load(&p.join("../weights/firenet_1000.pth.tar")).unwrap();
    let bytes = safetensors::encode(&sd);
    let back = polfuse_e2p::checkpoint::load_bytes(Path::new("x.safetensors"), &bytes).unwrap();
    assert_eq!(back, sd);
    for cut in [0, 5, 9, bytes.len() / 2, bytes.len() - 1] {
        let r = polfuse_e2p::checkpoint::load_bytes(Path::new("cut.safetensors"), &bytes[..cut]);
        assert!(r.is_err(), "truncated at {cut}");
        assert!(r.unwrap_err().to_string().contains("cut.safetensors"));
    }
    let pth = std::fs::read(p.join("small/e2p_v16_seed0_checkpoint-epoch1.pth")).unwrap();
    for cut in [100, pth.len() / 3, pth.len() - 30] {
        let r = polfuse_e2p::checkpoint::load_bytes(Path::new("cut.pth"), &pth[..cut]);
        assert!(r.is_err(), "torch zip truncated at {cut}");
    }
    let legacy = std::fs::read(p.join("../weights/firenet_1000.pth.tar")).unwrap();
    for cut in [10, 300, legacy.len() / 2, legacy.len() - 4] {
        let r = polfuse_e2p::checkpoint::load_bytes(Path::new("cut.pth.tar"), &legacy[..cut]);
        assert!(r.is_err(), "legacy truncated at {cut}");
    }
}
