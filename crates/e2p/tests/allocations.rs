//! Steady-state steps reuse their buffers: after warm-up, one E2P step (dense and sparse) and one
//! Polarization FireNet step allocate only their returned outputs plus small bookkeeping (tile and
//! vector lists), far below one activation tensor. Counted by a global allocator in this test binary.

use polfuse_e2p::checkpoint::load;
use polfuse_e2p::engine::Tensor;
use polfuse_e2p::nets::e2p::{E2p, E2pState, Sparsity};
use polfuse_e2p::nets::firenet::{PolarizationFireNet, PolarizationFireNetState};
use polfuse_io::testing::{shared_fixtures, XorShift};
use polfuse_io::{Event, EventBatch, MosaicLayout};
use std::alloc::{GlobalAlloc, Layout, System};
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

struct Counting;
static BYTES: AtomicUsize = AtomicUsize::new(0);
// Tests run in parallel threads and the counter sees every thread's allocations: each test holds this
// for its whole run, weight loading included (a FireNet checkpoint loaded beside an E2P step was once
// counted as that step's).
static ONE: Mutex<()> = Mutex::new(());

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        BYTES.fetch_add(l.size(), Ordering::Relaxed);
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, new: usize) -> *mut u8 {
        BYTES.fetch_add(new.saturating_sub(l.size()), Ordering::Relaxed);
        unsafe { System.realloc(p, l, new) }
    }
}

#[global_allocator]
static A: Counting = Counting;

/// Tile, vector and tap lists of a step (measured about 9 KB for E2P and 27 KB for the four FireNet
/// sequences at these sizes; before the convolutions kept their lists, 388 KB and 503 KB).
const BOOKKEEPING: usize = 64 << 10;

fn allocated<T>(f: impl FnOnce() -> T) -> (T, usize) {
    let before = BYTES.load(Ordering::Relaxed);
    let r = f();
    (r, BYTES.load(Ordering::Relaxed) - before)
}

fn events(n: usize, w: u16, h: u16, t0: i64, seed: u64) -> EventBatch {
    let mut r = XorShift::new(seed);
    let mut b = EventBatch::with_capacity(n);
    for i in 0..n {
        b.push(Event {
            t: t0 + i as i64 * 10,
            x: r.below(w as u64) as u16,
            y: r.below(h as u64) as u16,
            polarity: r.below(2) == 1,
        });
    }
    b
}

fn voxel(b: &EventBatch, h: usize, w: usize) -> Tensor {
    let g = polfuse_e2p::voxel::events_to_voxel(b, 5, h, w).unwrap();
    Tensor::from_vec(5, h, w, g.data)
}

#[test]
fn e2p_steps_allocate_only_their_outputs() {
    let _g = ONE.lock().unwrap_or_else(|e| e.into_inner());
    let weights = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/e2p_v16_sim.safetensors");
    let mut net = E2p::new(&load(&weights).unwrap()).unwrap();
    let (h, w) = (128, 192);
    // Dense: events anywhere. Sparse: events in the top-left 40x40 pixels only, so that the steps
    // take the region path (3x3 of the 4x6 tiles).
    let inputs = |ew: u16, eh: u16| -> Vec<Tensor> {
        (0..10)
            .map(|k| voxel(&events(3000, ew, eh, k * 50_000, k as u64 + 1), h, w))
            .collect()
    };
    // The outputs are 3 maps of (h/2)x(w/2); one 64-channel activation would be 1.6 MB.
    let outputs = 3 * (h / 2) * (w / 2) * 4;
    let sparse = Sparsity {
        tolerance: 0.05,
        input_tolerance: 1e-3,
        halo: 1,
    };
    for (sparsity, xs) in [
        (Sparsity::default(), inputs(w as u16, h as u16)),
        (sparse, inputs(40, 40)),
    ] {
        net.sparsity = sparsity;
        let mut state = E2pState::default();
        for x in &xs[..8] {
            net.step(x, &mut state).unwrap();
        }
        for x in &xs[8..] {
            let (out, bytes) = allocated(|| net.step(x, &mut state).unwrap());
            drop(out);
            let (computed, total) = state.last_active();
            if sparsity.tolerance > 0.0 {
                assert!(computed < total, "the sparse step computed {computed} of {total} tiles");
            }
            assert!(
                bytes < outputs + BOOKKEEPING,
                "{sparsity:?}: a steady step allocated {bytes} bytes (outputs {outputs})"
            );
        }
    }
}

#[test]
fn polarization_firenet_steps_allocate_only_their_outputs() {
    let _g = ONE.lock().unwrap_or_else(|e| e.into_inner());
    let Some(fx) = shared_fixtures(env!("CARGO_MANIFEST_DIR")) else {
        return;
    };
    let sd = load(&fx.join("weights/firenet_1000.pth.tar")).unwrap();
    let (w, h) = (160usize, 128usize);
    let geometry = polfuse_io::SensorGeometry {
        width: w as u16,
        height: h as u16,
    };
    let net = PolarizationFireNet::new(&sd, MosaicLayout::E2P, geometry).unwrap();
    let mut state = PolarizationFireNetState::default();
    let batches: Vec<EventBatch> = (0..6)
        .map(|k| events(4000, w as u16, h as u16, k * 50_000, k as u64 + 7))
        .collect();
    let quarter = (w / 2) * (h / 2);
    // Returned: 4 raw channel maps (f32) and 3 uint8 images; one 16-channel activation would be 327 KB.
    let outputs = 4 * quarter * 4 + 3 * quarter;
    for b in &batches[..4] {
        net.step(b, &mut state).unwrap();
    }
    for b in &batches[4..] {
        let (out, bytes) = allocated(|| net.step(b, &mut state).unwrap());
        drop(out);
        assert!(
            bytes < outputs + BOOKKEEPING,
            "a steady step allocated {bytes} bytes (outputs {outputs})"
        );
    }
}
