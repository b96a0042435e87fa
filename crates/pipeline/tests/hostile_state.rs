//! What the pipeline reads back besides recordings and weights, from hostile bytes: checkpoint
//! snapshots (`fuse --resume`, `reconstruct --resume`) and thresholds files (`--thresholds`). The
//! committed fuzz seeds replay cleanly and stay current, and every truncation and flipped byte of them
//! gives an error naming the file or a state that runs, never a panic.
//!
//! `POLFUSE_WRITE_SEEDS=1 cargo test -p polfuse-pipeline --test hostile_state` rewrites the seeds after
//! a deliberate format change.

use polfuse_fusion::Thresholds;
use polfuse_pipeline::fuzzing::{restore_all, snapshot_seed, thresholds, GEOMETRY};
use std::path::{Path, PathBuf};

fn corpus(dir: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fuzz/corpus")
        .join(dir)
}

fn per_pixel_seed() -> String {
    let mut t = Thresholds::uniform(0.2, 0.3);
    t.per_pixel = (0..GEOMETRY.pixels())
        .map(|i| (0.15 + 0.001 * i as f32, 0.25))
        .collect();
    serde_json::json!({ "thresholds": t }).to_string()
}

fn seeds() -> Vec<(&'static str, &'static str, Vec<u8>)> {
    vec![
        ("checkpoint_state", "fuser-grid-arbiter-e2p", snapshot_seed()),
        (
            "thresholds",
            "uniform",
            serde_json::to_string(&Thresholds::uniform(0.2, 0.3))
                .unwrap()
                .into_bytes(),
        ),
        ("thresholds", "calibrated-per-pixel", per_pixel_seed().into_bytes()),
    ]
}

#[test]
fn the_committed_seeds_are_current_and_valid() {
    for (dir, name, bytes) in seeds() {
        let path = corpus(dir).join(name);
        if std::env::var_os("POLFUSE_WRITE_SEEDS").is_some() {
            std::fs::write(&path, &bytes).unwrap();
        }
        let committed = std::fs::read(&path).unwrap_or_default();
        assert!(
            committed == bytes,
            "{} is not what this version writes: rerun with POLFUSE_WRITE_SEEDS=1",
            path.display()
        );
        match dir {
            "checkpoint_state" => {
                let errors = restore_all(&bytes);
                assert!(
                    errors.iter().all(|e| !e.contains("x.checkpoint")),
                    "the seed restores: {errors:?}"
                );
            }
            _ => assert_eq!(thresholds(&bytes), None, "{name}"),
        }
    }
}

#[test]
fn every_truncation_and_flipped_byte_of_a_snapshot_is_handled() {
    let seed = snapshot_seed();
    let step = (seed.len() / 2000).max(1);
    let mut refused = 0;
    for cut in (0..seed.len()).step_by(step) {
        let errors = restore_all(&seed[..cut]);
        assert!(
            !errors.is_empty(),
            "a snapshot cut at {cut} of {} restored whole",
            seed.len()
        );
        refused += errors.iter().any(|e| e.contains("x.checkpoint")) as usize;
    }
    assert!(refused > 0);
    for pos in (0..seed.len()).step_by(step) {
        let mut d = seed.clone();
        d[pos] ^= 0xFF;
        for e in restore_all(&d) {
            assert!(!e.is_empty());
        }
    }
}

#[test]
fn hostile_thresholds_are_refused_with_a_reason() {
    let t = |on: f64| serde_json::to_string(&Thresholds::uniform(on, 0.3)).unwrap();
    let mut wrong_size = Thresholds::uniform(0.2, 0.3);
    wrong_size.per_pixel = vec![(0.2, 0.2); 5];
    let mut bad_pixel = Thresholds::uniform(0.2, 0.3);
    bad_pixel.per_pixel = vec![(0.2, 0.2); GEOMETRY.pixels()];
    bad_pixel.per_pixel[7] = (-1.0, 0.2);
    let cases = [
        ("{", "x.json".to_string()),
        ("[1, 2]", "expected a thresholds JSON object".to_string()),
        (&t(1e300), "finite and positive".to_string()),
        (&t(1e-300), "finite and positive".to_string()),
        (&t(-0.2), "finite and positive".to_string()),
        (
            &serde_json::to_string(&wrong_size).unwrap(),
            "per-pixel thresholds for 5 pixels".to_string(),
        ),
        (
            &serde_json::to_string(&bad_pixel).unwrap(),
            "per-pixel thresholds must be".to_string(),
        ),
    ];
    for (text, want) in cases {
        let e = thresholds(text.as_bytes()).unwrap_or_else(|| panic!("{text:.80} was accepted"));
        assert!(e.contains(&want), "{text:.80}: {e}");
    }
    let seed = per_pixel_seed();
    for cut in 0..seed.len() {
        assert!(
            thresholds(&seed.as_bytes()[..cut]).is_some(),
            "a file cut at {cut} was accepted"
        );
    }
}
