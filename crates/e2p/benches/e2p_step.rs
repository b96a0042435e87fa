//! One dense E2P V16 step at 260x346 (10.63 GMAC = 21.3 GFLOP) on all threads of this machine, with the
//! full-size parity weights and input, after a warm-up step. Prints the median of 7 steps.
//! `python3 train/bench_e2p.py` runs it in alternation with the PyTorch peer and prints the ratio;
//! `POLFUSE_KERNEL=avx512|avx2|portable` and `POLFUSE_WINOGRAD=0` pick the paths to compare.
//!
//! `cargo bench -p polfuse-e2p --bench e2p_step`

use polfuse_e2p::checkpoint::load;
use polfuse_e2p::engine::Tensor;
use polfuse_e2p::nets::e2p::{E2p, E2pState};
use std::time::Instant;

fn main() {
    let d = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/fixtures/parity/full");
    if !d.is_dir() {
        eprintln!("NOTE: parity fixtures absent: nothing to benchmark");
        return;
    }
    let net = E2p::new(&load(&d.join("e2p_v16_x3_state_dict.pth")).unwrap()).unwrap();
    let b = std::fs::read(d.join("e2p_input_step0.npy")).unwrap();
    let hlen = u16::from_le_bytes([b[8], b[9]]) as usize;
    let x = Tensor::from_vec(
        5,
        260,
        346,
        b[10 + hlen..]
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
            .collect(),
    );
    let mut state = E2pState::default();
    net.step(&x, &mut state, None).unwrap();
    let mut times: Vec<f64> = (0..7)
        .map(|_| {
            let t = Instant::now();
            std::hint::black_box(net.step(&x, &mut state, None).unwrap());
            t.elapsed().as_secs_f64()
        })
        .collect();
    times.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let med = times[3];
    println!(
        "E2P V16 dense step 260x346 on {} threads: {:.1} ms median ({:.0} GFLOP/s at 21.3 GFLOP)",
        rayon::current_num_threads(),
        med * 1e3,
        21.3 / med
    );
}
