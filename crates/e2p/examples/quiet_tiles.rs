//! Why sparse E2P cannot skip much at a 1e-3 budget: on a recording, dense E2P with the shipped weights
//! over 50 ms windows, the share of 16x16 half-resolution tiles with no event in their 3x3 tile
//! neighbourhood and how far their dense output still moves per step, the percentiles of the per-tile
//! change, and how the output settles on an all-zero input (the network's own dynamics).
//!
//! `cargo run --release -p polfuse-e2p --example quiet_tiles -- RECORDING [WINDOWS]` (default 48).

use polfuse_e2p::checkpoint::load;
use polfuse_e2p::engine::Tensor;
use polfuse_e2p::nets::e2p::{E2p, E2pOutput, E2pState};
use polfuse_e2p::voxel::events_to_voxel;
use polfuse_io::format::{ReaderOptions, Recording};
use polfuse_io::window::{WindowSpec, Windows};
use std::path::Path;

const TILE: usize = 16;

fn flat(o: &E2pOutput) -> Vec<f32> {
    [&o.i, &o.a, &o.d].iter().flat_map(|t| t.data.iter().copied()).collect()
}

fn main() {
    let mut args = std::env::args().skip(1);
    let path = args.next().expect("usage: quiet_tiles RECORDING [WINDOWS]");
    let windows: usize = args.next().map_or(48, |s| s.parse().expect("WINDOWS"));
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let net = E2p::new(&load(&root.join("../../data/e2p_v16_sim.safetensors")).unwrap()).unwrap();
    let mut rec = Recording::open(Path::new(&path), &ReaderOptions::default()).unwrap();
    let (w, h) = (rec.info().geometry.width as usize, rec.info().geometry.height as usize);
    let (hh, hw) = (h / 2, w / 2);
    let (ty, tx) = (hh.div_ceil(TILE), hw.div_ceil(TILE));
    let mut state = E2pState::default();
    let mut prev: Option<Vec<f32>> = None;
    // Per step: events per tile, mean |Δ output| per tile.
    let mut steps: Vec<(Vec<usize>, Vec<f64>)> = Vec::new();
    for win in Windows::new(&mut rec, WindowSpec::Duration(50_000))
        .unwrap()
        .take(windows)
    {
        let win = win.unwrap();
        let mut count = vec![0usize; ty * tx];
        for e in win.events.iter() {
            let (y, x) = (e.y as usize / 2 / TILE, e.x as usize / 2 / TILE);
            if y < ty && x < tx {
                count[y * tx + x] += 1;
            }
        }
        let g = events_to_voxel(&win.events, 5, h, w).unwrap();
        let cur = flat(&net.step(&Tensor::from_vec(5, h, w, g.data), &mut state).unwrap());
        let mut change = vec![0f64; ty * tx];
        if let Some(p) = &prev {
            for (k, (a, b)) in cur.iter().zip(p).enumerate() {
                let (y, x) = (k % (hh * hw) / hw, k % hw);
                change[(y / TILE) * tx + x / TILE] += (a - b).abs() as f64;
            }
            for (t, c) in change.iter_mut().enumerate() {
                let (y, x) = (t / tx, t % tx);
                *c /= (3 * TILE.min(hh - TILE * y) * TILE.min(hw - TILE * x)) as f64;
            }
            steps.push((count, change));
        }
        prev = Some(cur);
    }
    let around = |count: &[usize], t: usize| -> usize {
        let (y, x) = ((t / tx) as isize, (t % tx) as isize);
        let mut n = 0;
        for (dy, dx) in (-1..=1).flat_map(|dy| (-1..=1).map(move |dx| (dy, dx))) {
            let (a, b) = (y + dy, x + dx);
            if a >= 0 && b >= 0 && (a as usize) < ty && (b as usize) < tx {
                n += count[a as usize * tx + b as usize];
            }
        }
        n
    };
    // The first few steps are the network waking up; skip them.
    let settled = &steps[steps.len().min(4)..];
    for most in [0usize, 5, 20] {
        let (mut all, mut quiet, mut moved) = (0usize, 0usize, 0.0f64);
        for (count, change) in settled {
            for (t, c) in change.iter().enumerate() {
                all += 1;
                if around(count, t) <= most {
                    quiet += 1;
                    moved += c;
                }
            }
        }
        println!(
            "tiles with <= {most:2} events in their 3x3 neighbourhood: {:5.1} % of tile-steps, mean |Δ output| per step {:.2e}",
            100.0 * quiet as f64 / all.max(1) as f64,
            moved / quiet.max(1) as f64
        );
    }
    let mut all: Vec<f64> = settled.iter().flat_map(|s| s.1.iter().copied()).collect();
    all.sort_by(f64::total_cmp);
    for p in [0.2, 0.4, 0.5, 0.6, 0.8, 0.9] {
        println!(
            "p{:.0} of the per-tile change per step: {:.2e}",
            p * 100.0,
            all[(p * (all.len() - 1) as f64) as usize]
        );
    }
    let mut s = E2pState::default();
    let zero = Tensor::zeros(5, h, w);
    let mut last = flat(&net.step(&zero, &mut s).unwrap());
    for k in 1..=30 {
        let cur = flat(&net.step(&zero, &mut s).unwrap());
        if [1, 2, 5, 10, 20, 30].contains(&k) {
            let d = cur.iter().zip(&last).map(|(a, b)| (a - b).abs() as f64).sum::<f64>() / cur.len() as f64;
            println!("zero input, step {k}: mean |Δ output| {d:.2e}");
        }
        last = cur;
    }
}
