//! Cost of one 64->64 3x3 convolution (a ConvGRU gate at 130x173) on all tiles and on scattered subsets
//! of the 16x16 tiles, as the sparse mode runs it: how close sparse cost comes to proportional.
//!
//! `cargo run --release -p polfuse-e2p --example region_speed`

use polfuse_e2p::engine::{tiles, Act, Conv2d, Tensor, View};
use std::time::Instant;
fn main() {
    let (h, w) = (130, 173);
    let conv = Conv2d::new(64, 64, 3, 1, (1, 1, 1, 1), vec![0.01; 64 * 64 * 9], vec![0.0; 64]);
    let x = Tensor::from_vec(32, h, w, vec![0.5; 32 * h * w]);
    let hh = Tensor::from_vec(32, h, w, vec![0.5; 32 * h * w]);
    let all = tiles::all(h, w);
    for frac in [1.0, 0.5, 0.3, 0.1] {
        let n = (all.len() as f64 * frac) as usize;
        let sel: Vec<_> = all
            .iter()
            .copied()
            .step_by((all.len() / n.max(1)).max(1))
            .take(n)
            .collect();
        let rects = tiles::spans(&sel);
        let mut out = Tensor::default();
        let region = if frac == 1.0 { None } else { Some(&rects[..]) };
        conv.forward_into(&[View::from(&x), View::from(&hh)], &mut out, None, region, Act::Sigmoid);
        let t = Instant::now();
        for _ in 0..20 {
            conv.forward_into(&[View::from(&x), View::from(&hh)], &mut out, None, region, Act::Sigmoid);
        }
        println!(
            "{} tiles ({} rects): {:.2} ms",
            sel.len(),
            rects.len(),
            t.elapsed().as_secs_f64() * 1e3 / 20.0
        );
    }
}
