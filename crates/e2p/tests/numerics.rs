//! Numerical robustness of E2P: an empty window, a window of 10^7 events, and thousands of recurrent
//! steps keep the outputs finite and bounded (the GRU states are convex blends of tanh values).

use polfuse_e2p::checkpoint::load;
use polfuse_e2p::engine::Tensor;
use polfuse_e2p::nets::e2p::{E2p, E2pState};
use polfuse_e2p::voxel::events_to_voxel;
use polfuse_io::testing::pattern;
use polfuse_io::SensorGeometry;

fn net() -> Option<E2p> {
    let f = polfuse_io::testing::shared_fixtures(env!("CARGO_MANIFEST_DIR"))?;
    Some(E2p::new(&load(&f.join("parity/small/e2p_v16_seed0_checkpoint-epoch1.pth")).unwrap()).unwrap())
}

fn check(out: &polfuse_e2p::nets::e2p::E2pOutput, state: &E2pState) {
    for t in [&out.i, &out.a, &out.d] {
        assert!(
            t.data.iter().all(|v| v.is_finite() && v.abs() < 1e3),
            "outputs finite and bounded"
        );
    }
    for s in state.i.iter().chain(&state.a).chain(&state.d).flatten() {
        assert!(
            s.data.iter().all(|v| v.is_finite() && v.abs() <= 1.0 + 1e-6),
            "GRU state within [-1, 1]"
        );
    }
    let p = out.to_polarization();
    assert!(p.dolp.iter().all(|d| (0.0..=1.0).contains(d)));
}

#[test]
fn empty_and_huge_windows_and_long_sequences_stay_finite() {
    let Some(net) = net() else { return };
    let g = SensorGeometry { width: 80, height: 64 };
    let mut state = E2pState::default();
    let out = net.step(&Tensor::zeros(5, 64, 80), &mut state).unwrap();
    check(&out, &state);
    let (ev, _) = pattern(g, 0, 50_000, 10_000_000, 0, 8, 0, 1);
    let v = events_to_voxel(&ev, 5, 64, 80).unwrap();
    assert!(v.data.iter().all(|x| x.is_finite()));
    let out = net.step(&Tensor::from_vec(5, 64, 80, v.data), &mut state).unwrap();
    check(&out, &state);
    // Thousands of steps, on a small map (32x48) to keep the test short.
    let mut state = E2pState::default();
    let mut r = polfuse_io::testing::XorShift::new(9);
    let (h, w) = (32, 48);
    for k in 0..2000 {
        let data = (0..5 * h * w)
            .map(|_| {
                if r.below(10) == 0 {
                    (r.below(7) as f32 - 3.0) * (1 + k % 5) as f32
                } else {
                    0.0
                }
            })
            .collect();
        let out = net.step(&Tensor::from_vec(5, h, w, data), &mut state).unwrap();
        if k % 250 == 0 || k == 1999 {
            check(&out, &state);
        }
    }
}
