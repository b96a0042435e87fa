//! Sparse execution: run time against error. For each recording (the real street fixture and the
//! embedded simulated `mixed` sample), E2P V16 with the shipped weights (`data/e2p_v16_sim.safetensors`,
//! trained on simulated data; or the weights file given) runs over 50 ms
//! windows, once dense and once per tolerance; each row prints the time per step, the speed-up over the
//! dense run of the same session, the share of tiles computed, and the mean and max |difference| of the
//! raw outputs (i, a, d) to dense over all steps after the first (which is always dense).
//!
//! `cargo bench -p polfuse-e2p --bench sparse [-- SECONDS] [WEIGHTS] [tol=A,B,..] [input=T] [halo=N]`
//! (default: the first 2 s of each recording, the default tolerances, the input tolerance equal to
//! the state tolerance, halo 1). The full-size parity weights (random, scaled x3) are no model for this: their recurrent
//! state never settles, so nothing can be skipped.

use polfuse_e2p::checkpoint::load;
use polfuse_e2p::engine::Tensor;
use polfuse_e2p::nets::e2p::{E2p, E2pOutput, E2pState, Sparsity};
use polfuse_e2p::voxel::events_to_voxel;
use polfuse_io::format::{ReaderOptions, Recording};
use polfuse_io::window::{WindowSpec, Windows};
use std::path::Path;
use std::time::Instant;

const TOLERANCES: [f32; 6] = [1e-4, 1e-3, 3e-3, 1e-2, 3e-2, 1e-1];

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let fx = root.join("../../../shared/fixtures");
    if !fx.is_dir() {
        eprintln!("NOTE: ../shared/fixtures absent: nothing to benchmark");
        return;
    }
    let args: Vec<String> = std::env::args().skip(1).filter(|a| a != "--bench").collect();
    let seconds: f64 = args.iter().find_map(|a| a.parse().ok()).unwrap_or(2.0);
    let tolerances: Vec<f32> = match args.iter().find_map(|a| a.strip_prefix("tol=")) {
        Some(list) => list.split(',').map(|t| t.parse().expect("tol=a,b,c")).collect(),
        None => TOLERANCES.to_vec(),
    };
    let halo: usize = args
        .iter()
        .find_map(|a| a.strip_prefix("halo="))
        .map_or(Sparsity::default().halo, |h| h.parse().expect("halo=N"));
    let input_tol: Option<f32> = args
        .iter()
        .find_map(|a| a.strip_prefix("input="))
        .map(|t| t.parse().expect("input=T"));
    let weights = args
        .iter()
        .find(|a| a.parse::<f64>().is_err() && !a.contains('='))
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| root.join("../../data/e2p_v16_sim.safetensors"));
    println!("weights: {}", weights.display());
    let mut net = E2p::new(&load(&weights).unwrap()).unwrap();
    for (name, path) in [
        ("street (real)", fx.join("real/davis346_street.aedat4")),
        ("mixed (simulated)", root.join("../../data/sample.aedat4")),
    ] {
        let inputs = voxels(&path, seconds);
        let events: usize = inputs.iter().map(|v| v.1).sum();
        println!(
            "{name}: {} windows of 50 ms, {events} events ({:.0} ev/s)",
            inputs.len(),
            events as f64 / (inputs.len() as f64 * 0.05)
        );
        println!("  tolerance  ms/step  speed-up  tiles computed  mean |diff|  max |diff|");
        net.sparsity = Sparsity::default();
        let (dense, t_dense, _) = run(&net, &inputs);
        println!(
            "  {:>9}  {:7.1}  {:8.2}  {:13.1}%  {:11}  {:10}",
            "0 (dense)",
            t_dense * 1e3,
            1.0,
            100.0,
            "-",
            "-"
        );
        for &tol in &tolerances {
            net.sparsity = Sparsity {
                tolerance: tol,
                input_tolerance: input_tol.unwrap_or(tol),
                halo,
            };
            let (outs, t, share) = run(&net, &inputs);
            let (mut sum, mut n, mut max) = (0.0f64, 0usize, 0.0f32);
            for (a, b) in outs.iter().zip(&dense).skip(1) {
                for (x, y) in [(&a.i, &b.i), (&a.a, &b.a), (&a.d, &b.d)] {
                    for (p, q) in x.data.iter().zip(&y.data) {
                        let d = (p - q).abs();
                        sum += d as f64;
                        max = max.max(d);
                    }
                    n += x.data.len();
                }
            }
            println!(
                "  {tol:>9}  {:7.1}  {:8.2}  {:13.1}%  {:11.2e}  {:10.2e}",
                t * 1e3,
                t_dense / t,
                share * 100.0,
                sum / n as f64,
                max
            );
        }
    }
}

/// The 50 ms voxel grids of the first `seconds` of a recording, with their event counts.
fn voxels(path: &Path, seconds: f64) -> Vec<(Tensor, usize)> {
    let mut rec = Recording::open(path, &ReaderOptions::default()).unwrap();
    let (w, h) = (rec.info().geometry.width as usize, rec.info().geometry.height as usize);
    Windows::new(&mut rec, WindowSpec::Duration(50_000))
        .unwrap()
        .map(|w| w.unwrap())
        .take((seconds / 0.05).round() as usize)
        .map(|win| {
            let g = events_to_voxel(&win.events, 5, h, w).unwrap();
            (Tensor::from_vec(5, h, w, g.data), win.events.len())
        })
        .collect()
}

/// Runs the sequence from a fresh state: outputs, median-free mean seconds per step, share of tiles.
fn run(net: &E2p, inputs: &[(Tensor, usize)]) -> (Vec<E2pOutput>, f64, f64) {
    let mut state = E2pState::default();
    let (mut computed, mut total) = (0usize, 0usize);
    let t = Instant::now();
    let outs: Vec<E2pOutput> = inputs
        .iter()
        .map(|(x, _)| {
            let o = net.step(x, &mut state).unwrap();
            let (c, n) = state.last_active();
            computed += c;
            total += n;
            o
        })
        .collect();
    let secs = t.elapsed().as_secs_f64() / inputs.len() as f64;
    (outs, secs, computed as f64 / total as f64)
}
