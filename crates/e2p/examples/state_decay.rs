use polfuse_e2p::checkpoint::load;
use polfuse_e2p::engine::Tensor;
use polfuse_e2p::nets::e2p::{E2p, E2pState, Sparsity};
fn main() {
    let w = std::path::PathBuf::from(std::env::args().nth(1).unwrap());
    let mut net = E2p::new(&load(&w).unwrap()).unwrap();
    net.sparsity = Sparsity { tolerance: 1e-9, halo: 1 };
    let mut st = E2pState::default();
    let x = Tensor::zeros(5, 260, 346);
    for k in 0..30 {
        let before = st.i[0].clone();
        net.step(&x, &mut st, None).unwrap();
        if let Some(b) = before {
            let d: f32 = b.data.iter().zip(&st.i[0].as_ref().unwrap().data).map(|(a, b)| (a - b).abs()).sum::<f32>() / b.data.len() as f32;
            let m = b.data.iter().zip(&st.i[0].as_ref().unwrap().data).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
            println!("step {k}: mean |dh| {d:.2e} max {m:.2e}");
        }
    }
}
