//! `.npy` stacks are read back (the viewer, `export`, resumed jobs) and may come from anywhere: every
//! truncation and thousands of seeded byte mutations of a valid stack give a stack or an error
//! naming the file, never a panic, and a header that claims a huge shape is refused before anything
//! is allocated for it.

use polfuse_io::output::npy::{read_stack, NpyWriter};
use polfuse_io::testing::XorShift;

#[test]
fn mutated_and_truncated_stacks_never_panic() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("good.npy");
    let mut w = NpyWriter::create(&good, 3, 4).unwrap();
    for k in 0..5 {
        w.push(&(0..12).map(|i| (i * k) as f32 * 0.25).collect::<Vec<_>>())
            .unwrap();
    }
    w.finish().unwrap();
    let data = std::fs::read(&good).unwrap();
    let s = read_stack(&good).unwrap();
    assert_eq!((s.frames, s.h, s.w), (5, 3, 4));
    let mut rng = XorShift::new(5);
    let mut cases: Vec<Vec<u8>> = (0..data.len()).map(|n| data[..n].to_vec()).collect();
    for _ in 0..2000 {
        let mut d = data.clone();
        // Mutations land in the header (the first 128 bytes) half of the time.
        for _ in 0..1 + rng.below(3) {
            let span = if rng.below(2) == 0 { 128.min(d.len()) } else { d.len() };
            let i = rng.below(span as u64) as usize;
            d[i] = rng.below(256) as u8;
        }
        cases.push(d);
    }
    let bad = dir.path().join("bad.npy");
    let (mut ok, mut refused) = (0, 0);
    for d in &cases {
        std::fs::write(&bad, d).unwrap();
        match std::panic::catch_unwind(|| read_stack(&bad)) {
            Ok(Ok(s)) => {
                assert_eq!(s.data.len(), s.frames * s.h * s.w);
                ok += 1;
            }
            Ok(Err(e)) => {
                assert!(e.to_string().contains("bad.npy"), "{e}");
                refused += 1;
            }
            Err(_) => panic!("a panic on {} bytes: {:?}", d.len(), &d[..d.len().min(128)]),
        }
    }
    assert!(ok > 0 && refused > 0, "{ok} read, {refused} refused");
}

/// A version 1 `.npy` of float32 C order whose header states `shape`, with `body` zero bytes after it.
fn stack_claiming(shape: &str, body: usize) -> Vec<u8> {
    let mut h = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {shape}, }}");
    while !(10 + h.len() + 1).is_multiple_of(64) {
        h.push(' ');
    }
    h.push('\n');
    let mut d = b"\x93NUMPY\x01\x00".to_vec();
    d.extend_from_slice(&(h.len() as u16).to_le_bytes());
    d.extend_from_slice(h.as_bytes());
    d.extend_from_slice(&vec![0u8; body]);
    d
}

#[test]
fn a_stack_claiming_a_huge_shape_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("huge.npy");
    std::fs::write(&p, stack_claiming("(1000000000, 100000, 100000)", 64)).unwrap();
    let e = read_stack(&p).expect_err("a huge shape");
    assert!(e.to_string().contains("huge.npy"), "{e}");
}

/// The `npy` fuzz target's seed (`fuzz/corpus/npy/`) is what this version writes and reads back
/// through the target's body, whose every truncation is an error, not a panic.
/// `POLFUSE_WRITE_SEEDS=1 cargo test -p polfuse-io --test hostile_npy` rewrites it after a deliberate
/// format change.
#[test]
fn the_fuzz_seed_is_current_and_reads() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("seed.npy");
    let mut w = NpyWriter::create(&path, 3, 4).unwrap();
    for k in 0..4 {
        w.push(&(0..12).map(|i| (i + k) as f32 * 0.5 - 2.0).collect::<Vec<_>>())
            .unwrap();
    }
    w.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let seed = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/corpus/npy/stack-4x3x4");
    if std::env::var_os("POLFUSE_WRITE_SEEDS").is_some() {
        std::fs::write(&seed, &bytes).unwrap();
    }
    assert!(
        std::fs::read(&seed).unwrap_or_default() == bytes,
        "{} is not what this version writes: rerun with POLFUSE_WRITE_SEEDS=1",
        seed.display()
    );
    assert_eq!(polfuse_io::fuzzing::npy_stack(&bytes), None);
    for cut in 0..bytes.len() {
        let e = polfuse_io::fuzzing::npy_stack(&bytes[..cut]).unwrap_or_else(|| panic!("a stack cut at {cut} read"));
        assert!(e.contains("polfuse-fuzz-"), "the error names the file: {e}");
    }
}

/// Found by the `npy` fuzz target: a header whose shape has a zero H or W (here written as a run of
/// zeros after an unparsable first dimension) claimed billions of empty frames from a tiny file, and
/// reading it never ended. Such shapes, and dimensions that do not parse, are refused.
#[test]
fn a_shape_of_empty_frames_or_garbage_dimensions_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("x.npy");
    for shape in [
        "(99999999999, 0, 4)",
        "(5, 3, 0)",
        "(5\u{1}, 3, 4)",
        "(5, 3, x4)",
        "(0, 0, 0)",
    ] {
        std::fs::write(&path, stack_claiming(shape, 48)).unwrap();
        let e = read_stack(&path).expect_err(shape).to_string();
        assert!(e.contains("x.npy") && e.contains("H, W > 0"), "{shape}: {e}");
    }
}
