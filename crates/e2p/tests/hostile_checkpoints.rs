//! Checkpoints are untrusted input: the committed fuzz seeds (`fuzz/corpus/checkpoint/`, made by
//! PyTorch and by hand with `fuzz/make_checkpoint_corpus.py`) load, and every truncation of them and
//! thousands of seeded byte mutations give a result or an error, never a panic, and never allocate
//! more than a small multiple of the input; a file that claims huge tensors is refused before any
//! large allocation.

use polfuse_e2p::fuzzing::load_all;
use polfuse_io::testing::XorShift;
use std::alloc::{GlobalAlloc, Layout, System};
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// The largest single allocation, counted by a global allocator in this test binary.
struct Largest;
static LARGEST: AtomicUsize = AtomicUsize::new(0);
static ONE: Mutex<()> = Mutex::new(());

unsafe impl GlobalAlloc for Largest {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        LARGEST.fetch_max(l.size(), Ordering::Relaxed);
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, new: usize) -> *mut u8 {
        LARGEST.fetch_max(new, Ordering::Relaxed);
        unsafe { System.realloc(p, l, new) }
    }
}

#[global_allocator]
static A: Largest = Largest;

fn seeds() -> Vec<(String, Vec<u8>)> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/corpus/checkpoint");
    let mut out: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect();
    out.sort();
    assert_eq!(out.len(), 3, "{dir:?}");
    out
}

/// Runs `load_all` on `data`, with the largest allocation it made.
fn run(data: &[u8]) -> (std::thread::Result<Result<usize, String>>, usize) {
    LARGEST.store(0, Ordering::Relaxed);
    let r = std::panic::catch_unwind(|| load_all(data));
    (r, LARGEST.load(Ordering::Relaxed))
}

#[test]
fn the_seeds_load_with_their_tensors() {
    let _one = ONE.lock().unwrap_or_else(|e| e.into_inner());
    for (name, data) in seeds() {
        // 4·2·3·3 + 4 + 3·4 elements.
        let (r, _) = run(&data);
        assert_eq!(r.unwrap(), Ok(88), "{name}");
    }
}

#[test]
fn truncated_and_mutated_checkpoints_never_panic_nor_balloon() {
    let _one = ONE.lock().unwrap_or_else(|e| e.into_inner());
    let mut rng = XorShift::new(11);
    let (mut ok, mut refused) = (0, 0);
    for (name, data) in seeds() {
        let mut cases: Vec<Vec<u8>> = (0..data.len()).map(|n| data[..n].to_vec()).collect();
        for _ in 0..3000 {
            let mut d = data.clone();
            for _ in 0..1 + rng.below(4) {
                let i = rng.below(d.len() as u64) as usize;
                d[i] = match rng.below(3) {
                    0 => rng.below(256) as u8,
                    1 => 0xff,
                    _ => d[i] ^ (1 << rng.below(8)),
                };
            }
            cases.push(d);
        }
        for d in &cases {
            let (r, largest) = run(d);
            match r {
                Ok(Ok(_)) => ok += 1,
                Ok(Err(msg)) => {
                    assert!(!msg.is_empty(), "{name}: an empty error");
                    refused += 1;
                }
                Err(_) => panic!("{name}: a panic on {} bytes", d.len()),
            }
            // Nothing needs more than the input (and the networks' small buffers) allows.
            assert!(
                largest < (1 << 20),
                "{name}: an allocation of {largest} bytes for {} bytes of input",
                d.len()
            );
        }
    }
    assert!(ok > 0 && refused > 0, "{ok} loaded, {refused} refused");
}

#[test]
fn a_checkpoint_claiming_huge_tensors_is_refused_before_allocating() {
    let _one = ONE.lock().unwrap_or_else(|e| e.into_inner());
    // safetensors: 2^40 float32 elements claimed, 16 bytes present.
    let header = br#"{"w":{"dtype":"F32","shape":[1048576,1048576],"data_offsets":[0,4398046511104]}}"#;
    let mut st = (header.len() as u64).to_le_bytes().to_vec();
    st.extend_from_slice(header);
    st.extend_from_slice(&[0u8; 16]);
    // A header length beyond the file.
    let mut long = (1u64 << 60).to_le_bytes().to_vec();
    long.extend_from_slice(b"{}");
    for (what, data) in [("tensor", st), ("header", long)] {
        let (r, largest) = run(&data);
        let msg = r.expect("no panic").expect_err(what);
        assert!(!msg.is_empty());
        assert!(largest < (1 << 20), "{what}: {largest} bytes allocated");
    }
}
