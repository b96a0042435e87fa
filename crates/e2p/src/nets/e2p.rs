//! E2P, class `V16` of Mei et al., "Deep Polarization Reconstruction with PDAVIS Events" (CVPR 2023),
//! and its E2PSC sin/cos variant, exactly as published (`e2p.md` §2): per branch (i, a, d) an RPPP head,
//! ConvGRU, residual block, a second ConvGRU and residual block, joined twice by Fusion_Weight_IAD, then
//! a 3x3 prediction conv with no activation. Field names follow the state_dict keys.

use super::blocks::{ensure, Active, ConvGru, GruWork, ResidualBlock};
use crate::checkpoint::StateDict;
use crate::engine::direct::Rect;
use crate::engine::ops::{add, max_pool, relu, upsample_bilinear};
use crate::engine::{tiles, Act, Conv2d, Tensor, View};
use crate::error::{Error, Result};

const C: usize = 32;
const BINS: usize = 5;

/// The RPPP head: five receptive-field patterns of one macro-pixel, concatenated, then 1x1.
struct Rppp {
    patterns: [Conv2d; 5],
    conv: Conv2d,
}

impl Rppp {
    fn new(sd: &StateDict, p: &str) -> Result<Self> {
        let pads = [(1, 0, 1, 0), (0, 1, 1, 0), (1, 0, 0, 1), (0, 1, 0, 1)];
        let pat = |i: usize| -> Result<Conv2d> {
            if i == 0 {
                Conv2d::load(sd, &format!("{p}.pattern0.0"), BINS, 8, 2, 2, (0, 0, 0, 0))
            } else {
                Conv2d::load(sd, &format!("{p}.pattern{i}.0"), BINS, 8, 3, 2, pads[i - 1])
            }
        };
        Ok(Self {
            patterns: [pat(0)?, pat(1)?, pat(2)?, pat(3)?, pat(4)?],
            conv: Conv2d::load_sym(sd, &format!("{p}.conv.0"), 40, C, 1, 1, 0)?,
        })
    }

    fn forward_into(&self, x: &Tensor, out: &mut Tensor) {
        let outs: Vec<Tensor> = self.patterns.iter().map(|c| relu(c.forward(x))).collect();
        let views: Vec<View> = outs.iter().map(View::from).collect();
        self.conv.forward_into(&views, out, None, None, Act::Relu);
    }
}

/// Fusion_Weight_IAD: a per-channel, per-pixel sigmoid gate on the 96 concatenated channels.
struct FusionWeight {
    conv1: Conv2d,
    conv2: Conv2d,
    conv3: Conv2d,
    conv4: Conv2d,
}

impl FusionWeight {
    fn new(sd: &StateDict, p: &str) -> Result<Self> {
        Ok(Self {
            conv1: Conv2d::load_sym(sd, &format!("{p}.conv1.0"), 3 * C, C, 1, 1, 0)?,
            conv2: Conv2d::load_sym(sd, &format!("{p}.conv2.0"), C, C, 4, 2, 1)?,
            conv3: Conv2d::load_sym(sd, &format!("{p}.conv3.0"), C, C, 3, 1, 1)?,
            conv4: Conv2d::load_sym(sd, &format!("{p}.conv4"), C, 3 * C, 1, 1, 0)?,
        })
    }

    /// The gate for the concatenation of `parts`, into `out`.
    fn weights_into(&self, parts: [&Tensor; 3], out: &mut Tensor) {
        let views = parts.map(View::from);
        let c1 = self.conv1.forward_act(&views, Act::Relu);
        let c2 = self.conv2.forward_act(&[(&c1).into()], Act::Relu);
        let c3 = self.conv3.forward_act(&[(&max_pool(&c2, 4)).into()], Act::Relu);
        let up = upsample_bilinear(&c3, c1.h, c1.w);
        self.conv4
            .forward_into(&[(&add(&c1, &up)).into()], out, None, None, Act::Sigmoid);
    }
}

struct Branch {
    head: Rppp,
    g1: ConvGru,
    r1: ResidualBlock,
    g2: ConvGru,
    r2: ResidualBlock,
    pred: Conv2d,
}

/// Recurrent state: [G1, G2] per branch, None before the first step and after a reset (set the
/// fields to None, or start from `E2pState::default()`). It also keeps the step's intermediate tensors,
/// so that steps allocate nothing and sparse execution can keep what it skips; a clone carries them.
#[derive(Debug, Clone, Default)]
pub struct E2pState {
    pub i: [Option<Tensor>; 2],
    pub a: [Option<Tensor>; 2],
    pub d: [Option<Tensor>; 2],
    work: Option<Box<Work>>,
}

impl E2pState {
    /// Tiles (16x16 at half resolution) computed by the last step, and all tiles.
    pub fn last_active(&self) -> (usize, usize) {
        self.work.as_ref().map_or((0, 0), |w| (w.computed, w.delta.len()))
    }
}

#[derive(Debug, Clone, Default)]
struct BranchWork {
    head: Tensor,
    g1: GruWork,
    r1: Tensor,
    r1_t: Tensor,
    x1: Tensor,
    g2: GruWork,
    r2: Tensor,
    r2_t: Tensor,
    x2: Tensor,
    out: Tensor,
}

#[derive(Debug, Clone, Default)]
struct Work {
    b: [BranchWork; 3],
    w1: Tensor,
    w2: Tensor,
    /// The previous step's input, to find the tiles whose input changed.
    prev_x: Tensor,
    /// Per tile, the largest state change of the last step (0 where it was skipped).
    delta: Vec<f32>,
    /// Tiles computed by the last step.
    computed: usize,
}

/// Raw network outputs (no activation): i, a (1 channel; 2 [sin, cos] for E2PSC) and d, at half
/// resolution.
#[derive(Debug, Clone)]
pub struct E2pOutput {
    pub i: Tensor,
    pub a: Tensor,
    pub d: Tensor,
}

/// Named sub-module outputs of one step, for parity checks.
#[derive(Debug, Clone, Default)]
pub struct E2pDebug {
    pub tensors: Vec<(String, Tensor)>,
}

/// Sparse execution: a step computes only the tiles whose input changed since the previous step or
/// whose state changed by more than `tolerance` in the previous step, grown by `halo` tiles for the
/// receptive field; the others keep their state and outputs. A tolerance of 0 computes every tile.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sparsity {
    pub tolerance: f32,
    pub halo: usize,
}

impl Default for Sparsity {
    fn default() -> Self {
        Self {
            tolerance: 0.0,
            halo: 1,
        }
    }
}

/// The E2P network.
pub struct E2p {
    branches: [Branch; 3],
    fusion1: FusionWeight,
    fusion2: FusionWeight,
    /// True for the E2PSC variant (2-channel AoLP head).
    pub sin_cos: bool,
    /// Dense by default.
    pub sparsity: Sparsity,
}

impl E2p {
    /// Builds the network from a V16 or E2PSC state dict (told apart by `pred_a`'s shape).
    pub fn new(sd: &StateDict) -> Result<Self> {
        let sin_cos = sd.get("pred_a.weight").is_some_and(|t| t.shape.first() == Some(&2));
        let branch = |b: &str| -> Result<Branch> {
            let out = if b == "a" && sin_cos { 2 } else { 1 };
            Ok(Branch {
                head: Rppp::new(sd, &format!("head_{b}"))?,
                g1: ConvGru::new(sd, &format!("G1_{b}"), C)?,
                r1: ResidualBlock::new(sd, &format!("R1_{b}"), C)?,
                g2: ConvGru::new(sd, &format!("G2_{b}"), C)?,
                r2: ResidualBlock::new(sd, &format!("R2_{b}"), C)?,
                pred: Conv2d::load_sym(sd, &format!("pred_{b}"), C, out, 3, 1, 1)?,
            })
        };
        Ok(Self {
            branches: [branch("i")?, branch("a")?, branch("d")?],
            fusion1: FusionWeight::new(sd, "fusion_weight1")?,
            fusion2: FusionWeight::new(sd, "fusion_weight2")?,
            sin_cos,
            sparsity: Sparsity::default(),
        })
    }

    /// One recurrent step on a 5×H×W voxel grid (H, W ≥ 16); updates `state`.
    pub fn step(&self, x: &Tensor, state: &mut E2pState, mut debug: Option<&mut E2pDebug>) -> Result<E2pOutput> {
        if x.c != BINS || x.h < 16 || x.w < 16 {
            return Err(Error::Input(format!(
                "E2P needs a 5xHxW voxel grid with H, W >= 16, got {}x{}x{}",
                x.c, x.h, x.w
            )));
        }
        let (hh, hw) = (x.h / 2, x.w / 2);
        let mut record = |name: String, t: &Tensor| {
            if let Some(d) = debug.as_deref_mut() {
                d.tensors.push((name, t.clone()));
            }
        };
        let names = ["i", "a", "d"];
        let mut work = state.work.take().unwrap_or_default();
        let fresh = [&state.i, &state.a, &state.d]
            .iter()
            .any(|s| s.iter().any(|t| t.is_none()));
        let mut states = [&mut state.i, &mut state.a, &mut state.d];
        for st in states.iter_mut() {
            for h in st.iter_mut() {
                let h = h.get_or_insert_with(|| Tensor::zeros(C, hh, hw));
                if (h.c, h.h, h.w) != (C, hh, hw) {
                    return Err(Error::Input(format!(
                        "E2P state is {}x{}x{}, the input needs {C}x{hh}x{hw}",
                        h.c, h.h, h.w
                    )));
                }
            }
        }
        let tiles = self.active_tiles(x, &work, fresh, hh, hw);
        let rects: Vec<Rect> = tiles.iter().map(|t| t.1).collect();
        let dense = tiles.len() == tiles::grid(hh, hw).0 * tiles::grid(hh, hw).1;
        let act = Active {
            tiles: &tiles,
            rects: (!dense).then_some(&rects[..]),
        };
        let mut delta = vec![0.0f32; tiles.len()];
        let mut track = |d: Vec<f32>| delta.iter_mut().zip(d).for_each(|(a, b)| *a = a.max(b));
        for (k, b) in self.branches.iter().enumerate() {
            let (bw, st) = (&mut work.b[k], &mut states[k]);
            b.head.forward_into(x, &mut bw.head);
            record(format!("head_{}", names[k]), &bw.head);
            let h1 = st[0].as_mut().expect("set above");
            track(b.g1.step((&bw.head).into(), h1, &mut bw.g1, &act));
            record(format!("G1_{}", names[k]), h1);
            b.r1.step(h1, &mut bw.r1, &mut bw.r1_t, act.rects);
            record(format!("R1_{}", names[k]), &bw.r1);
        }
        let w1 = &mut work.w1;
        self.fusion1
            .weights_into([&work.b[0].r1, &work.b[1].r1, &work.b[2].r1], w1);
        record("fusion_weight1".into(), w1);
        for (k, b) in self.branches.iter().enumerate() {
            let bw = &mut work.b[k];
            gate(&bw.r1, &work.w1, k, &mut bw.x1, &tiles);
            let h2 = states[k][1].as_mut().expect("set above");
            track(b.g2.step((&bw.x1).into(), h2, &mut bw.g2, &act));
            record(format!("G2_{}", names[k]), h2);
            b.r2.step(h2, &mut bw.r2, &mut bw.r2_t, act.rects);
            record(format!("R2_{}", names[k]), &bw.r2);
        }
        self.fusion2
            .weights_into([&work.b[0].r2, &work.b[1].r2, &work.b[2].r2], &mut work.w2);
        record("fusion_weight2".into(), &work.w2);
        for (k, b) in self.branches.iter().enumerate() {
            let bw = &mut work.b[k];
            gate(&bw.r2, &work.w2, k, &mut bw.x2, &tiles);
            b.pred
                .forward_into(&[(&bw.x2).into()], &mut bw.out, None, act.rects, Act::None);
        }
        let n_tiles = tiles::grid(hh, hw).0 * tiles::grid(hh, hw).1;
        work.delta = vec![0.0; n_tiles];
        for (&(t, _), d) in tiles.iter().zip(delta) {
            work.delta[t] = d;
        }
        work.computed = tiles.len();
        ensure(&mut work.prev_x, x.c, x.h, x.w);
        work.prev_x.data.copy_from_slice(&x.data);
        let out = E2pOutput {
            i: work.b[0].out.clone(),
            a: work.b[1].out.clone(),
            d: work.b[2].out.clone(),
        };
        state.work = Some(work);
        Ok(out)
    }

    /// The tiles this step computes: all of them when dense, on a fresh state or a new size; else those
    /// whose input changed or whose state moved more than the tolerance, grown by the halo.
    fn active_tiles(&self, x: &Tensor, work: &Work, fresh: bool, hh: usize, hw: usize) -> Vec<(usize, Rect)> {
        let (gy, gx) = tiles::grid(hh, hw);
        let sp = self.sparsity;
        if sp.tolerance <= 0.0 || fresh || work.delta.len() != gy * gx || work.prev_x.data.len() != x.data.len() {
            return tiles::all(hh, hw);
        }
        let mut seed = vec![false; gy * gx];
        let plane = x.h * x.w;
        for (t, s) in seed.iter_mut().enumerate() {
            if work.delta[t] > sp.tolerance {
                *s = true;
                continue;
            }
            let r = tiles::rect(hh, hw, t);
            // The input pixels this tile's head reads (2x2 cells, one more at an odd edge).
            let (y1, x1) = (
                if r.y1 == hh { x.h } else { 2 * r.y1 },
                if r.x1 == hw { x.w } else { 2 * r.x1 },
            );
            *s = (0..x.c).any(|c| {
                (2 * r.y0..y1).any(|y| {
                    let at = c * plane + y * x.w;
                    x.data[at + 2 * r.x0..at + x1] != work.prev_x.data[at + 2 * r.x0..at + x1]
                })
            });
        }
        let h = sp.halo as isize;
        (0..gy * gx)
            .filter(|&t| {
                let (ty, tx) = ((t / gx) as isize, (t % gx) as isize);
                (-h..=h).any(|dy| {
                    (-h..=h).any(|dx| {
                        let (y, x) = (ty + dy, tx + dx);
                        y >= 0 && x >= 0 && y < gy as isize && x < gx as isize && seed[y as usize * gx + x as usize]
                    })
                })
            })
            .map(|t| (t, tiles::rect(hh, hw, t)))
            .collect()
    }
}

/// out = x ⊙ w[k·C..(k+1)·C] on the tiles (out takes x's shape).
fn gate(x: &Tensor, w: &Tensor, k: usize, out: &mut Tensor, tiles: &[(usize, Rect)]) {
    ensure(out, x.c, x.h, x.w);
    let wk = &w.data[k * x.data.len()..(k + 1) * x.data.len()];
    tiles::for_rows(tiles, &mut out.data, x.c, x.h, x.w, |s, seg| {
        let n = seg.len();
        for ((v, x), w) in seg.iter_mut().zip(&x.data[s..s + n]).zip(&wk[s..s + n]) {
            *v = x * w;
        }
        0.0
    });
}

impl E2pOutput {
    /// The AoLP output in the [0, 1] encoding: `a` itself for V16, atan2(s, c + 1e-6)/(2π) + 0.5 (in f32)
    /// for E2PSC's [sin, cos] pair.
    pub fn aolp_unit(&self) -> Tensor {
        if self.a.c == 2 {
            let plane = self.a.h * self.a.w;
            let (s, c) = self.a.data.split_at(plane);
            let data = s
                .iter()
                .zip(c)
                .map(|(&s, &c)| s.atan2(c + 1e-6) / (2.0 * std::f32::consts::PI) + 0.5)
                .collect();
            Tensor::from_vec(1, self.a.h, self.a.w, data)
        } else {
            self.a.clone()
        }
    }

    /// Physical units on the macro-pixel grid: intensity = i, AoLP = π·(a − ½) radians folded into
    /// (−π/2, π/2], DoLP = d clamped to [0, 1]; non-finite values become 0.
    pub fn to_polarization(&self) -> polfuse_io::PolarizationImage {
        let a = self.aolp_unit();
        let (w, h) = (self.i.w, self.i.h);
        let mut img = polfuse_io::PolarizationImage::zeros(w, h);
        let finite = |v: f32| if v.is_finite() { v } else { 0.0 };
        for k in 0..w * h {
            img.intensity[k] = finite(self.i.data[k]);
            let mut phi = polfuse_io::polarization::unit_to_aolp(finite(a.data[k]) as f64);
            phi = polfuse_io::polarization::aolp_of((2.0 * phi).cos(), (2.0 * phi).sin());
            img.aolp[k] = phi as f32;
            img.dolp[k] = finite(self.d.data[k]).clamp(0.0, 1.0);
        }
        img
    }
}
