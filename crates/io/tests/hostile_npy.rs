//! `.npy` stacks are read back (the viewer, `export`, resumed jobs) and may come from anywhere: every
//! truncation and thousands of seeded byte mutations of a valid stack give a stack or an error
//! naming the file, never a panic, and a header that claims a huge shape is refused before anything
//! is allocated for it.

use polfuse_io::format::npy::{read_stack, NpyWriter};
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

#[test]
fn a_stack_claiming_a_huge_shape_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("huge.npy");
    let header = "{'descr': '<f4', 'fortran_order': False, 'shape': (1000000000, 100000, 100000), }";
    let mut h = header.to_string();
    while !(10 + h.len() + 1).is_multiple_of(64) {
        h.push(' ');
    }
    h.push('\n');
    let mut d = b"\x93NUMPY\x01\x00".to_vec();
    d.extend_from_slice(&(h.len() as u16).to_le_bytes());
    d.extend_from_slice(h.as_bytes());
    d.extend_from_slice(&[0u8; 64]);
    std::fs::write(&p, &d).unwrap();
    let e = read_stack(&p).expect_err("a huge shape");
    assert!(e.to_string().contains("huge.npy"), "{e}");
}
