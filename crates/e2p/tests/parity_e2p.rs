//! E2P V16 and E2PSC against the upstream PyTorch outputs (fixtures/parity): raw outputs of every step,
//! every step-0 intermediate, and the hidden states after the last step, within the tolerances of the
//! fixture READMEs (1e-5 small, 2e-5 full). Every instruction set this CPU has is checked (with
//! Winograd where it runs), so one test run covers the AVX-512, AVX2 and portable paths.

use polfuse_e2p::checkpoint::load;
use polfuse_e2p::engine::{Isa, Kernels, Tensor};
use polfuse_e2p::nets::e2p::{E2p, E2pDebug, E2pState};
use std::path::{Path, PathBuf};

/// Each instruction set this CPU has, with Winograd where it runs.
fn each_isa() -> impl Iterator<Item = Kernels> {
    Isa::available().map(|isa| Kernels::new(isa, true).expect("available"))
}

fn parity() -> Option<PathBuf> {
    polfuse_io::testing::shared_fixtures(env!("CARGO_MANIFEST_DIR")).map(|f| f.join("parity"))
}

fn npy(path: &Path) -> (Vec<usize>, Vec<f32>) {
    let (shape, v) = polfuse_io::testing::read_npy(path);
    (shape, v.into_iter().map(|x| x as f32).collect())
}

fn input(path: &Path) -> Tensor {
    let (s, v) = npy(path);
    Tensor::from_vec(s[1], s[2], s[3], v)
}

fn close(name: &str, got: &[f32], want: &[f32], tol: f32) {
    assert_eq!(got.len(), want.len(), "{name}: size");
    let d = got.iter().zip(want).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
    assert!(d <= tol, "{name}: max |diff| {d} > {tol}");
}

fn run(set: &str, ckpt: &str, steps: usize, tol: f32, with_debug: bool) {
    run_with_empty(set, ckpt, steps, tol, with_debug, false)
}

/// With `empty`, one more step on an all-zero window (the fixture's empty window) follows.
fn run_with_empty(set: &str, ckpt: &str, steps: usize, tol: f32, with_debug: bool, empty: bool) {
    let Some(p) = parity() else { return };
    let d = p.join(set);
    let sd = load(&d.join(ckpt)).unwrap();
    for kernels in each_isa() {
        run_one(
            &d,
            set,
            &E2p::with_kernels(&sd, kernels).unwrap(),
            steps,
            tol,
            with_debug,
            empty,
            kernels,
        );
    }
}

#[allow(clippy::too_many_arguments)]
fn run_one(d: &Path, set: &str, net: &E2p, steps: usize, tol: f32, with_debug: bool, empty: bool, kernels: Kernels) {
    let set = &format!("{set} ({kernels})");
    let mut state = E2pState::default();
    for k in 0..steps {
        let x = input(&d.join(format!("e2p_input_step{k}.npy")));
        let mut dbg = E2pDebug::default();
        let out = if with_debug && k == 0 {
            net.step_debug(&x, &mut state, &mut dbg)
        } else {
            net.step(&x, &mut state)
        }
        .unwrap();
        for (name, t) in [("i", &out.i), ("a", &out.a), ("d", &out.d)] {
            close(
                &format!("{set} step {k} {name}"),
                &t.data,
                &npy(&d.join(format!("e2p_out_{name}_step{k}.npy"))).1,
                tol,
            );
        }
        for (name, t) in &dbg.tensors {
            close(
                &format!("{set} step 0 {name}"),
                &t.data,
                &npy(&d.join(format!("e2p_debug_step0/{name}.npy"))).1,
                tol,
            );
        }
        if with_debug && k == 0 {
            assert_eq!(dbg.tensors.len(), 17, "every fixture intermediate is compared");
        }
    }
    if empty {
        let ev = npy_events(&d.join(format!("e2p_events_step{steps}.npy")));
        let g = polfuse_e2p::voxel::events_to_voxel(&ev, 5, 260, 346).unwrap();
        assert!(g.data.iter().all(|&v| v == 0.0), "the empty window's grid is all zeros");
        let out = net.step(&Tensor::from_vec(5, 260, 346, g.data), &mut state).unwrap();
        for (name, t) in [("i", &out.i), ("a", &out.a), ("d", &out.d)] {
            close(
                &format!("{set} empty step {name}"),
                &t.data,
                &npy(&d.join(format!("e2p_out_{name}_step{steps}.npy"))).1,
                tol,
            );
        }
    }
    if with_debug {
        for (b, st) in [("i", &state.i), ("a", &state.a), ("d", &state.d)] {
            let (_, want) = npy(&d.join(format!("e2p_state_after_step{}_{b}.npy", steps - 1)));
            let half = want.len() / 2;
            close(
                &format!("{set} state G1 {b}"),
                &st[0].as_ref().unwrap().data,
                &want[..half],
                tol,
            );
            close(
                &format!("{set} state G2 {b}"),
                &st[1].as_ref().unwrap().data,
                &want[half..],
                tol,
            );
        }
    }
}

#[test]
fn e2p_small_matches_upstream_with_intermediates_and_states() {
    run("small", "e2p_v16_seed0_checkpoint-epoch1.pth", 3, 1e-5, true);
}

#[test]
fn e2p_full_size_matches_upstream_including_an_empty_window() {
    run_with_empty("full", "e2p_v16_x3_state_dict.pth", 3, 2e-5, false, true);
}

fn npy_events(path: &Path) -> polfuse_io::EventBatch {
    let b = std::fs::read(path).unwrap();
    let (hlen, start) = (u16::from_le_bytes([b[8], b[9]]) as usize, 10);
    let data = &b[start + hlen..];
    let v: Vec<i64> = data
        .chunks_exact(8)
        .map(|c| i64::from_le_bytes(c.try_into().unwrap()))
        .collect();
    (0..v.len() / 4)
        .map(|i| polfuse_io::Event {
            t: v[4 * i],
            x: v[4 * i + 1] as u16,
            y: v[4 * i + 2] as u16,
            polarity: v[4 * i + 3] > 0,
        })
        .collect()
}

fn u8npy(path: &Path) -> Vec<u8> {
    polfuse_io::testing::read_npy(path)
        .1
        .into_iter()
        .map(|v| v as u8)
        .collect()
}

#[test]
fn e2psc_matches_upstream() {
    let Some(p) = parity() else { return };
    let d = p.join("full");
    for (ckpt, kernels) in ["e2psc_x3_checkpoint-epoch1.pth", "e2psc_x3_state_dict.pth"]
        .into_iter()
        .flat_map(|c| each_isa().map(move |k| (c, k)))
    {
        let net = E2p::with_kernels(&load(&d.join(ckpt)).unwrap(), kernels).unwrap();
        assert!(net.sin_cos);
        let mut state = E2pState::default();
        for k in 0..2 {
            let out = net
                .step(&input(&d.join(format!("e2psc_input_step{k}.npy"))), &mut state)
                .unwrap();
            close(
                &format!("e2psc {kernels} {k} i"),
                &out.i.data,
                &npy(&d.join(format!("e2psc_out_i_step{k}.npy"))).1,
                1e-5,
            );
            close(
                &format!("e2psc {kernels} {k} [s, c]"),
                &out.a.data,
                &npy(&d.join(format!("e2psc_out_a_step{k}.npy"))).1,
                1e-5,
            );
            close(
                &format!("e2psc {kernels} {k} d"),
                &out.d.data,
                &npy(&d.join(format!("e2psc_out_d_step{k}.npy"))).1,
                1e-5,
            );
            let a01 = out.aolp_unit();
            let want = npy(&d.join(format!("e2psc_out_a01_step{k}.npy"))).1;
            let worst = a01
                .data
                .iter()
                .zip(&want)
                .map(|(a, b)| {
                    let x = (a - b).abs();
                    x.min(1.0 - x)
                })
                .fold(0.0, f32::max);
            assert!(worst <= 2e-4, "e2psc {kernels} {k} a01: {worst}");
            let pol = out.to_polarization();
            assert!(
                pol.dolp.iter().all(|v| (0.0..=1.0).contains(v))
                    && pol.aolp.iter().all(|v| v.abs() <= std::f32::consts::FRAC_PI_2 + 1e-6)
            );
        }
    }
}

#[test]
fn firenet_matches_upstream_on_both_sets() {
    use polfuse_e2p::nets::firenet::{FireNet, FireNetState};
    let Some(p) = parity() else { return };
    let sd = load(&p.join("../weights/firenet_1000.pth.tar")).unwrap();
    for (kernels, (set, steps, tol)) in
        each_isa().flat_map(|k| [("small", 3, 1e-4f32), ("full", 4, 1e-5)].map(|s| (k, s)))
    {
        let net = FireNet::with_kernels(&sd, kernels).unwrap();
        let d = p.join(set);
        let mut state: FireNetState = Default::default();
        let mut shape = (0, 0);
        for k in 0..steps {
            let path = d.join(format!("firenet_input_step{k}.npy"));
            let x = if path.is_file() {
                input(&path)
            } else {
                Tensor::zeros(5, shape.0, shape.1)
            };
            shape = (x.h, x.w);
            let out = net.step(&x, &mut state).unwrap();
            close(
                &format!("firenet {kernels} {set} step {k}"),
                &out.data,
                &npy(&d.join(format!("firenet_out_step{k}.npy"))).1,
                tol,
            );
        }
        if set == "small" {
            let (_, want) = npy(&d.join("firenet_states_after_step2.npy"));
            let half = want.len() / 2;
            close("firenet head state", &state.head.data, &want[..half], tol);
            close("firenet resblock state", &state.res0.data, &want[half..], tol);
        }
    }
}

#[test]
fn polarization_firenet_matches_upstream() {
    use polfuse_e2p::nets::firenet::{PolarizationFireNet, PolarizationFireNetState};
    let Some(p) = parity() else { return };
    let d = p.join("small");
    let net = PolarizationFireNet::new(
        &load(&p.join("../weights/firenet_1000.pth.tar")).unwrap(),
        polfuse_io::MosaicLayout::E2P,
        polfuse_io::SensorGeometry { width: 80, height: 64 },
    )
    .unwrap();
    let mut state = PolarizationFireNetState::default();
    for k in 0..3 {
        let ev = npy_events(&d.join(format!("e2p_events_step{k}.npy")));
        let out = net.step(&ev, &mut state).unwrap();
        for (c, angle) in [0, 45, 90, 135].iter().enumerate() {
            close(
                &format!("polfirenet {angle} step {k}"),
                &out.channels[c].data,
                &npy(&d.join(format!("polfirenet_{angle}_out_step{k}.npy"))).1,
                1e-4,
            );
        }
        let want = u8npy(&d.join(format!("polfirenet_iad_uint8_step{k}.npy")));
        let n = 32 * 40;
        for (j, got) in [&out.intensity, &out.aolp, &out.dolp].iter().enumerate() {
            let off: Vec<usize> = (0..n).filter(|&i| got[i] != want[j * n + i]).collect();
            // Exact except on 1/255 boundaries (float rounding of the raw outputs).
            assert!(off.len() <= n / 100, "step {k} plane {j}: {} pixels differ", off.len());
            assert!(
                off.iter().all(|&i| (got[i] as i32 - want[j * n + i] as i32).abs() <= 1),
                "step {k} plane {j}"
            );
        }
    }
}
