//! Sparse execution of E2P: tolerance 0 is the dense network bit for bit; with a tolerance, a step
//! whose input did not change in a tile and whose state settled there leaves that tile's outputs and
//! states exactly as they were, and only the changed tiles (grown by the halo) are computed.

use polfuse_e2p::checkpoint::load;
use polfuse_e2p::engine::Tensor;
use polfuse_e2p::nets::e2p::{E2p, E2pOutput, E2pState, Sparsity};
use polfuse_io::testing::XorShift;

const H: usize = 128;
const W: usize = 160;

fn net() -> Option<E2p> {
    let f = polfuse_io::testing::shared_fixtures(env!("CARGO_MANIFEST_DIR"))?;
    Some(E2p::new(&load(&f.join("parity/full/e2p_v16_x3_state_dict.pth")).unwrap()).unwrap())
}

/// A voxel grid with `n` random ±1 entries inside rows y0..y1, columns x0..x1.
fn window(seed: u64, n: usize, (y0, y1, x0, x1): (usize, usize, usize, usize)) -> Tensor {
    let mut r = XorShift::new(seed);
    let mut t = Tensor::zeros(5, H, W);
    for _ in 0..n {
        let (b, y, x) = (
            r.below(5) as usize,
            y0 + r.below((y1 - y0) as u64) as usize,
            x0 + r.below((x1 - x0) as u64) as usize,
        );
        t.data[(b * H + y) * W + x] += if r.below(2) == 0 { 1.0 } else { -1.0 };
    }
    t
}

fn all(o: &E2pOutput) -> Vec<f32> {
    [&o.i.data, &o.a.data, &o.d.data]
        .into_iter()
        .flatten()
        .copied()
        .collect()
}

/// All outputs of a sequence from a fresh state.
fn run(net: &E2p, xs: &[Tensor]) -> Vec<Vec<f32>> {
    let mut s = E2pState::default();
    xs.iter().map(|x| all(&net.step(x, &mut s).unwrap())).collect()
}

#[test]
fn zero_tolerance_is_the_dense_network() {
    let Some(mut net) = net() else { return };
    let xs: Vec<Tensor> = (0..3).map(|k| window(k, 4000, (0, H, 0, W))).collect();
    let dense = run(&net, &xs);
    net.sparsity = Sparsity {
        tolerance: 0.0,
        input_tolerance: 1.0,
        halo: 0,
    };
    assert_eq!(run(&net, &xs), dense);
}

#[test]
fn unchanged_tiles_keep_their_outputs_and_states() {
    let Some(mut net) = net() else { return };
    // A tolerance no state change reaches: only input changes (any event) select tiles.
    net.sparsity = Sparsity {
        tolerance: 1e6,
        input_tolerance: 0.0,
        halo: 1,
    };
    let mut s = E2pState::default();
    let x = window(1, 4000, (0, H, 0, W));
    net.step(&x, &mut s).unwrap();
    let (computed, total) = s.last_active();
    assert_eq!((computed, total), (20, 20), "a fresh state is computed everywhere");

    // The same input again: nothing to compute, everything kept.
    let before = s.clone();
    let o1 = net.step(&x, &mut s).unwrap();
    assert_eq!(s.last_active().0, 0);
    assert_eq!(s.i, before.i);
    assert_eq!(s.d, before.d);

    // Events in one half-resolution tile (rows 16..32, columns 32..48 at half resolution).
    let mut x2 = x.clone();
    let extra = window(7, 200, (32, 64, 64, 96));
    x2.data.iter_mut().zip(&extra.data).for_each(|(a, b)| *a += b);
    let o2 = net.step(&x2, &mut s).unwrap();
    assert_eq!(s.last_active().0, 9, "the tile and its 8 neighbours");
    // Outside tile rows 0..3 and columns 1..4 (16 px each) nothing moved.
    let (hh, hw) = (H / 2, W / 2);
    let mut same = 0;
    for y in 0..hh {
        for x in 0..hw {
            let near = (0..48).contains(&y) && (16..64).contains(&x);
            let k = y * hw + x;
            if !near {
                assert_eq!(o2.i.data[k], o1.i.data[k], "i at ({y}, {x})");
                assert_eq!(o2.d.data[k], o1.d.data[k], "d at ({y}, {x})");
                same += 1;
            }
        }
    }
    assert!(same > hh * hw / 2);
    // And the changed tile did change.
    let k = 24 * hw + 40;
    assert_ne!(o2.i.data[k], o1.i.data[k]);
}

/// With a small tolerance on a settling sequence the outputs stay close to dense.
#[test]
fn small_tolerance_stays_close_to_dense() {
    let Some(mut net) = net() else { return };
    let xs: Vec<Tensor> = (0..6).map(|k| window(k, 300, (0, 40, 0, 48))).collect();
    let dense = run(&net, &xs);
    net.sparsity = Sparsity {
        tolerance: 1e-6,
        input_tolerance: 0.0,
        halo: 1,
    };
    let sparse = run(&net, &xs);
    for (a, b) in sparse.iter().zip(&dense) {
        let d = a.iter().zip(b).map(|(p, q)| (p - q).abs()).fold(0.0, f32::max);
        assert!(d < 1e-4, "max |diff| {d}");
    }
}

/// Odd input sizes (the space-to-depth map is then one row or column larger than the output grid).
#[test]
fn odd_sizes_run_sparse() {
    let Some(mut net) = net() else { return };
    net.sparsity = Sparsity {
        tolerance: 0.01,
        input_tolerance: 0.0,
        halo: 1,
    };
    let (h, w) = (67, 85);
    let mut r = XorShift::new(3);
    let mut s = E2pState::default();
    for k in 0..3 {
        let data = (0..5 * h * w)
            .map(|i| {
                if (i + k) % 97 == 0 {
                    r.below(3) as f32 - 1.0
                } else {
                    0.0
                }
            })
            .collect();
        let o = net.step(&Tensor::from_vec(5, h, w, data), &mut s).unwrap();
        assert_eq!((o.i.h, o.i.w), (33, 42));
        assert!(all(&o).iter().all(|v| v.is_finite()));
    }
}

/// A caller's tile mask (the arbiter's, in `polfuse fuse --e2p-mask`) limits a dense network's steps to
/// the wanted tiles grown by the halo: the others keep their outputs, a fresh state is computed whole,
/// an all-true mask is the dense step, and a mask of the wrong size is refused.
#[test]
fn a_tile_mask_limits_the_step_to_the_wanted_tiles() {
    let Some(mut net) = net() else { return };
    net.sparsity.halo = 1;
    assert_eq!(E2pState::tile_grid(H, W), (4, 5));
    let xs: Vec<Tensor> = (0..3).map(|k| window(10 + k, 4000, (0, H, 0, W))).collect();
    let dense = run(&net, &xs);

    let mut s = E2pState::default();
    let mut only = vec![false; 20];
    only[2 * 5 + 4] = true; // tile row 2, column 4 (half-resolution rows 32..48, columns 64..80)
    s.want_tiles(Some(only));
    let o0 = all(&net.step(&xs[0], &mut s).unwrap());
    assert_eq!(s.last_active().0, 20, "a fresh state is computed everywhere");
    assert_eq!(o0, dense[0]);
    let o1 = net.step(&xs[1], &mut s).unwrap();
    assert_eq!(s.last_active().0, 6, "the tile and its neighbours inside the grid");
    let (hh, hw) = (H / 2, W / 2);
    let plane = hh * hw;
    for y in 0..hh {
        for x in 0..hw {
            let k = y * hw + x;
            if !((16..64).contains(&y) && (48..80).contains(&x)) {
                assert_eq!(o1.i.data[k], o0[k], "i kept at ({y}, {x})");
                assert_eq!(o1.d.data[k], o0[2 * plane + k], "d kept at ({y}, {x})");
            }
        }
    }
    let k = 40 * hw + 72;
    assert_ne!(o1.i.data[k], o0[k], "the wanted tile was computed");

    let mut s = E2pState::default();
    s.want_tiles(Some(vec![true; 20]));
    let masked: Vec<Vec<f32>> = xs.iter().map(|x| all(&net.step(x, &mut s).unwrap())).collect();
    assert_eq!(masked, dense, "an all-true mask is the dense network");
    s.want_tiles(Some(vec![true; 7]));
    let e = net.step(&xs[0], &mut s).unwrap_err().to_string();
    assert!(e.contains("a tile mask of 7 tiles for a grid of 4x5"), "{e}");
}
