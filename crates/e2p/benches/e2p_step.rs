//! One dense E2P V16 step at 260x346 (10.63 GMAC = 21.3 GFLOP) on all threads of this machine, with the
//! full-size parity weights and input, after a warm-up step. Prints the median of 7 steps.
//! `python3 train/bench_e2p.py` runs it in alternation with the PyTorch peer and prints the ratio;
//! `POLFUSE_KERNEL=avx512|avx2|portable` and `POLFUSE_WINOGRAD=0` pick the paths to compare (this
//! bench reads them and passes the choice to the network: the library reads no environment).
//!
//! `cargo bench -p polfuse-e2p --bench e2p_step`

use polfuse_e2p::checkpoint::load;
use polfuse_e2p::engine::{Isa, Kernels, Tensor};
use polfuse_e2p::nets::e2p::{E2p, E2pState};
use std::time::Instant;

fn main() {
    let d = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/fixtures/parity/full");
    if !d.is_dir() {
        eprintln!("NOTE: parity fixtures absent: nothing to benchmark");
        return;
    }
    let kernels = kernels_from_env();
    let net = E2p::with_kernels(&load(&d.join("e2p_v16_x3_state_dict.pth")).unwrap(), kernels).unwrap();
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
    net.step(&x, &mut state).unwrap();
    let cpu0 = cpu_seconds();
    let mut times: Vec<f64> = (0..7)
        .map(|_| {
            let t = Instant::now();
            std::hint::black_box(net.step(&x, &mut state).unwrap());
            t.elapsed().as_secs_f64()
        })
        .collect();
    let cpu = cpu0.zip(cpu_seconds()).map(|(a, b)| (b - a) / 7.0);
    times.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let med = times[3];
    println!(
        "E2P V16 dense step 260x346 on {} threads, kernel {}: {:.1} ms median ({:.0} GFLOP/s at 21.3 GFLOP)",
        rayon::current_num_threads(),
        kernels,
        med * 1e3,
        21.3 / med
    );
    // On a shared virtual machine, time stolen by other guests inflates the wall time; the process's CPU
    // time (all threads, 10 ms ticks) does not count it.
    if let Some(c) = cpu {
        println!("  CPU time {:.1} ms per step (all threads)", c * 1e3);
    }
}

/// `POLFUSE_KERNEL` (an instruction set this CPU has; the best when unset) and `POLFUSE_WINOGRAD=0`.
fn kernels_from_env() -> Kernels {
    let isa = match std::env::var("POLFUSE_KERNEL") {
        Ok(s) => s.parse::<Isa>().unwrap_or_else(|e| panic!("POLFUSE_KERNEL: {e}")),
        Err(_) => Isa::detect(),
    };
    let winograd = std::env::var("POLFUSE_WINOGRAD").as_deref() != Ok("0");
    Kernels::new(isa, winograd).unwrap_or_else(|e| panic!("POLFUSE_KERNEL: {e}"))
}

/// User + system CPU time of this process from /proc/self/stat (Linux; 100 ticks per second).
fn cpu_seconds() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/stat").ok()?;
    let rest = &s[s.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}
