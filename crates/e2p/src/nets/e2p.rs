//! E2P, class `V16` of Mei et al., "Deep Polarization Reconstruction with PDAVIS Events" (CVPR 2023),
//! and its E2PSC sin/cos variant, exactly as published (`e2p.md` §2): per branch (i, a, d) an RPPP head,
//! ConvGRU, residual block, a second ConvGRU and residual block, joined twice by Fusion_Weight_IAD, then
//! a 3x3 prediction conv with no activation. Field names follow the state_dict keys.

use super::blocks::{Active, ConvGru, GruWork, ResidualBlock};
use crate::checkpoint::StateDict;
use crate::engine::ops::{max_pool_into, space_to_depth, upsample_bilinear_into};
use crate::engine::{tiles, Act, Conv2d, Kernels, Rect, Tensor, View};
use crate::error::{Error, Result};

const C: usize = 32;
const BINS: usize = 5;

/// The RPPP head: five receptive-field patterns of one macro-pixel (stride-2 convolutions, 2x2 and
/// 3x3 with asymmetric padding), concatenated, then 1x1.
struct Rppp {
    patterns: [Conv2d; 5],
    conv: Conv2d,
}

impl Rppp {
    fn new(sd: &StateDict, p: &str, k: Kernels) -> Result<Self> {
        let pads = [(1, 0, 1, 0), (0, 1, 1, 0), (1, 0, 0, 1), (0, 1, 0, 1)];
        let pat = |i: usize| -> Result<Conv2d> {
            let c = if i == 0 {
                Conv2d::load(sd, &format!("{p}.pattern0.0"), BINS, 8, 2, 2, (0, 0, 0, 0))
            } else {
                Conv2d::load(sd, &format!("{p}.pattern{i}.0"), BINS, 8, 3, 2, pads[i - 1])
            };
            Ok(c?.with_kernels(k))
        };
        Ok(Self {
            patterns: [pat(0)?, pat(1)?, pat(2)?, pat(3)?, pat(4)?],
            conv: Conv2d::load_sym(sd, &format!("{p}.conv.0"), 40, C, 1, 1, 0)?.with_kernels(k),
        })
    }

    /// The five patterns as one 3x3 stride-1 convolution of the space-to-depth input (20 channels,
    /// `space_to_depth`): full-resolution tap (2·oy + ky − top, 2·ox + kx − left) is cell offset
    /// ⌊(ky − top)/2⌋ ∈ {−1, 0, 1} with phase (ky − top) mod 2. Weights (40, 20, 3, 3) and bias (40).
    fn s2d_weights(&self) -> (Vec<f32>, Vec<f32>) {
        let mut w = vec![0.0f32; 40 * 4 * BINS * 9];
        let mut bias = Vec::with_capacity(40);
        for (i, c) in self.patterns.iter().enumerate() {
            let (l, _, t, _) = c.pad;
            for o in 0..8 {
                for b in 0..BINS {
                    for ky in 0..c.k {
                        for kx in 0..c.k {
                            let (dy, dx) = (ky as isize - t as isize, kx as isize - l as isize);
                            let (sy, py) = (dy.div_euclid(2), dy.rem_euclid(2));
                            let (sx, px) = (dx.div_euclid(2), dx.rem_euclid(2));
                            let ch = b * 4 + (py * 2 + px) as usize;
                            let tap = ((sy + 1) * 3 + sx + 1) as usize;
                            w[((i * 8 + o) * 4 * BINS + ch) * 9 + tap] =
                                c.weight[((o * BINS + b) * c.k + ky) * c.k + kx];
                        }
                    }
                }
            }
            bias.extend_from_slice(&c.bias);
        }
        (w, bias)
    }

    /// The head as published (strided convolutions), for tests of the space-to-depth form.
    #[cfg(test)]
    fn forward_reference(&self, x: &Tensor) -> Tensor {
        let outs: Vec<Tensor> = self
            .patterns
            .iter()
            .map(|c| c.forward_act(&[x.into()], Act::Relu))
            .collect();
        let views: Vec<View> = outs.iter().map(View::from).collect();
        self.conv.forward_act(&views, Act::Relu)
    }
}

/// The three heads' patterns as one convolution of the space-to-depth input to 120 channels, for each
/// parity of the input height and width (index 2·(H odd) + (W odd)): the right or bottom zero padding
/// is 1 for an even size and 0 for an odd one, so the output is ⌊H/2⌋×⌊W/2⌋ as upstream.
fn stacked_heads(heads: [&Rppp; 3], k: Kernels) -> [Conv2d; 4] {
    let (mut w, mut b) = (Vec::new(), Vec::new());
    for h in heads {
        let (hw, hb) = h.s2d_weights();
        w.extend(hw);
        b.extend(hb);
    }
    [(1, 1), (0, 1), (1, 0), (0, 0)]
        .map(|(r, bo)| Conv2d::new(120, 4 * BINS, 3, 1, (1, r, 1, bo), w.clone(), b.clone()).with_kernels(k))
}

/// Fusion_Weight_IAD: a per-channel, per-pixel sigmoid gate on the 96 concatenated channels.
struct FusionWeight {
    conv1: Conv2d,
    conv2: Conv2d,
    conv3: Conv2d,
    conv4: Conv2d,
}

impl FusionWeight {
    fn new(sd: &StateDict, p: &str, k: Kernels) -> Result<Self> {
        Ok(Self {
            conv1: Conv2d::load_sym(sd, &format!("{p}.conv1.0"), 3 * C, C, 1, 1, 0)?.with_kernels(k),
            conv2: Conv2d::load_sym(sd, &format!("{p}.conv2.0"), C, C, 4, 2, 1)?.with_kernels(k),
            conv3: Conv2d::load_sym(sd, &format!("{p}.conv3.0"), C, C, 3, 1, 1)?.with_kernels(k),
            conv4: Conv2d::load_sym(sd, &format!("{p}.conv4"), C, 3 * C, 1, 1, 0)?.with_kernels(k),
        })
    }

    /// The gate for the concatenation of `parts`, into `out`, on the active rects (`c1`, the 1x1
    /// layer's output, is kept: it is exact where its input did not change; the pooled branch runs
    /// on all of it).
    fn weights_into(&self, parts: [&Tensor; 3], out: &mut Tensor, fw: &mut FusionWork, act: &Active) {
        let views = parts.map(View::from);
        self.conv1.forward_into(&views, &mut fw.c1, None, act.rects, Act::Relu);
        let c1 = &fw.c1;
        self.conv2.forward_into(&[c1.into()], &mut fw.c2, None, None, Act::Relu);
        max_pool_into(&fw.c2, 4, &mut fw.pooled);
        self.conv3
            .forward_into(&[(&fw.pooled).into()], &mut fw.c3, None, None, Act::Relu);
        upsample_bilinear_into(&fw.c3, c1.h, c1.w, &mut fw.up);
        let up = &fw.up;
        fw.sum.ensure(c1.c, c1.h, c1.w);
        tiles::for_rows(act.tiles, &mut fw.sum.data, (c1.c, c1.h, c1.w), false, |s, seg| {
            let n = seg.len();
            for ((v, a), b) in seg.iter_mut().zip(&c1.data[s..s + n]).zip(&up.data[s..s + n]) {
                *v = a + b;
            }
            0.0
        });
        self.conv4
            .forward_into(&[(&fw.sum).into()], out, None, act.rects, Act::Sigmoid);
    }
}

/// A Fusion_Weight_IAD's kept tensors.
#[derive(Debug, Clone, Default)]
struct FusionWork {
    c1: Tensor,
    c2: Tensor,
    pooled: Tensor,
    c3: Tensor,
    up: Tensor,
    sum: Tensor,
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
    /// The intensity branch's states.
    pub i: [Option<Tensor>; 2],
    /// The AoLP branch's states.
    pub a: [Option<Tensor>; 2],
    /// The DoLP branch's states.
    pub d: [Option<Tensor>; 2],
    work: Option<Box<Work>>,
    /// Tiles the caller wants computed ([`E2pState::want_tiles`]).
    wanted: Option<Vec<bool>>,
}

impl E2pState {
    /// Writes the six recurrent states for a checkpoint. The kept intermediates are not saved: the
    /// first step after [`E2pState::restore`] is computed dense (exactly what a dense run computes).
    pub fn save(&self, w: &mut polfuse_io::output::snapshot::SnapshotWriter) {
        for s in self.i.iter().chain(&self.a).chain(&self.d) {
            w.bool(s.is_some());
            if let Some(t) = s {
                t.save(w);
            }
        }
    }

    /// Reads what [`E2pState::save`] wrote.
    pub fn restore(r: &mut polfuse_io::output::snapshot::SnapshotReader) -> polfuse_io::Result<Self> {
        let mut s = E2pState::default();
        for slot in s.i.iter_mut().chain(s.a.iter_mut()).chain(s.d.iter_mut()) {
            *slot = if r.bool()? { Some(Tensor::load(r)?) } else { None };
        }
        Ok(s)
    }

    /// Limits the next steps to the tiles marked true (16x16 at half resolution, row-major over the
    /// tile grid, which [`E2pState::tile_grid`] gives), grown by the sparsity's halo and intersected with
    /// what the sparsity settings would compute; `None` computes what those settings say. A tile left
    /// out keeps its state and output, as sparse execution keeps them. The first step of a fresh state,
    /// or after a change of size, computes every tile whatever the mask.
    pub fn want_tiles(&mut self, mask: Option<Vec<bool>>) {
        self.wanted = mask;
    }

    /// The tile grid (rows, columns) of a `height`×`width` input.
    pub fn tile_grid(height: usize, width: usize) -> (usize, usize) {
        tiles::grid(height / 2, width / 2)
    }

    /// Tiles (16x16 at half resolution) computed by the last step, and all tiles.
    pub fn last_active(&self) -> (usize, usize) {
        self.work.as_ref().map_or((0, 0), |w| (w.computed, w.rate.len()))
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
    /// The input in space-to-depth form, and its values each tile was last computed from.
    xs: Tensor,
    xs_used: Tensor,
    /// The three heads' pattern outputs (120 channels).
    patterns: Tensor,
    w1: Tensor,
    w2: Tensor,
    fw1: FusionWork,
    fw2: FusionWork,
    /// Per tile, the largest mean |state change| (over the six recurrent states) of the last step
    /// that computed it: the rate at which its state is taken to go on changing.
    rate: Vec<f32>,
    /// Per tile, the change the skipped steps since it was last computed are taken to have left out
    /// (the sum of its rate over them).
    owed: Vec<f32>,
    /// Tiles computed by the last step.
    computed: usize,
}

/// Raw network outputs (no activation): i, a (1 channel; 2 [sin, cos] for E2PSC) and d, at half
/// resolution.
#[derive(Debug, Clone)]
pub struct E2pOutput {
    /// Intensity.
    pub i: Tensor,
    /// AoLP encoding.
    pub a: Tensor,
    /// DoLP.
    pub d: Tensor,
}

/// Named sub-module outputs of one step, for parity checks.
#[derive(Debug, Clone, Default)]
pub struct E2pDebug {
    /// (sub-module name, output) pairs in step order.
    pub tensors: Vec<(String, Tensor)>,
}

/// Sparse execution. A step computes only the tiles whose input changed by more than
/// `input_tolerance` (mean |Δ| of the voxel grid over the tile, against the values the tile was last
/// computed with; 0: any event) or whose recurrent state is due: its last computed step moved it by a
/// mean |Δ| (its rate), each skipped step is taken to leave that much out, and the tile is computed
/// again before the left-out change would pass `tolerance`. The set is grown by `halo` tiles for the
/// receptive field. The other tiles keep their states
/// and outputs. The pooled branch of the two Fusion_Weight gates runs on the whole map. A `tolerance`
/// of 0 computes every tile: the dense, exact network.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sparsity {
    /// Skip tiles whose state would move less than this (mean |Δ|); 0 computes every tile.
    pub tolerance: f32,
    /// Compute tiles whose voxel input moved more than this (0: any event).
    pub input_tolerance: f32,
    /// Tiles of halo added around the computed set.
    pub halo: usize,
}

impl Default for Sparsity {
    fn default() -> Self {
        Self {
            tolerance: 0.0,
            input_tolerance: 0.0,
            halo: 1,
        }
    }
}

/// How E2P's AoLP output a (an encoding of AoLP/π + ½) becomes an angle.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum AolpOutput {
    /// Clipped to [0, 1] first, as upstream's `torch2cv2` does before every published figure.
    #[default]
    Clip,
    /// Taken modulo 1, as the angle's period says (a value just past 1 is an angle just past −90°).
    Wrap,
}

/// The E2P network (V16, or E2PSC with its sin/cos AoLP head), with its weights.
pub struct E2p {
    branches: [Branch; 3],
    /// The heads' patterns as one convolution, per input size parity (`stacked_heads`).
    heads: [Conv2d; 4],
    fusion1: FusionWeight,
    fusion2: FusionWeight,
    /// True for the E2PSC variant (2-channel AoLP head).
    pub sin_cos: bool,
    /// Dense by default.
    pub sparsity: Sparsity,
    /// The AoLP post-processing of [`E2pOutput::to_polarization`] callers should apply.
    pub aolp_output: AolpOutput,
}

impl E2p {
    /// Builds the network from a V16 or E2PSC state dict (told apart by `pred_a`'s shape), with the
    /// best kernels of this CPU.
    pub fn new(sd: &StateDict) -> Result<Self> {
        Self::with_kernels(sd, Kernels::best())
    }

    /// As [`E2p::new`], running `kernels` (results differ by rounding only).
    pub fn with_kernels(sd: &StateDict, kernels: Kernels) -> Result<Self> {
        let k = kernels;
        let sin_cos = sd.get("pred_a.weight").is_some_and(|t| t.shape.first() == Some(&2));
        let branch = |b: &str| -> Result<Branch> {
            let out = if b == "a" && sin_cos { 2 } else { 1 };
            Ok(Branch {
                head: Rppp::new(sd, &format!("head_{b}"), k)?,
                g1: ConvGru::new(sd, &format!("G1_{b}"), C, k)?,
                r1: ResidualBlock::new(sd, &format!("R1_{b}"), C, k)?,
                g2: ConvGru::new(sd, &format!("G2_{b}"), C, k)?,
                r2: ResidualBlock::new(sd, &format!("R2_{b}"), C, k)?,
                pred: Conv2d::load_sym(sd, &format!("pred_{b}"), C, out, 3, 1, 1)?.with_kernels(k),
            })
        };
        let branches = [branch("i")?, branch("a")?, branch("d")?];
        Ok(Self {
            heads: stacked_heads([&branches[0].head, &branches[1].head, &branches[2].head], k),
            branches,
            fusion1: FusionWeight::new(sd, "fusion_weight1", k)?,
            fusion2: FusionWeight::new(sd, "fusion_weight2", k)?,
            sin_cos,
            sparsity: Sparsity::default(),
            aolp_output: AolpOutput::default(),
        })
    }

    /// One recurrent step on a 5×H×W voxel grid (H, W ≥ 16); updates `state`. The same signature as
    /// [`FireNet::step`](super::firenet::FireNet::step) and
    /// [`PolarizationFireNet::step`](super::firenet::PolarizationFireNet::step): the network's input,
    /// the caller's state, the outputs.
    pub fn step(&self, x: &Tensor, state: &mut E2pState) -> Result<E2pOutput> {
        self.run(x, state, None)
    }

    /// As [`E2p::step`], recording every sub-module's output in `debug` (for parity checks).
    pub fn step_debug(&self, x: &Tensor, state: &mut E2pState, debug: &mut E2pDebug) -> Result<E2pOutput> {
        self.run(x, state, Some(debug))
    }

    fn run(&self, x: &Tensor, state: &mut E2pState, mut debug: Option<&mut E2pDebug>) -> Result<E2pOutput> {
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
        space_to_depth(x, &mut work.xs);
        let (gy, gx) = tiles::grid(hh, hw);
        if let Some(m) = &state.wanted {
            if m.len() != gy * gx {
                return Err(Error::Input(format!(
                    "a tile mask of {} tiles for a grid of {gy}x{gx}",
                    m.len()
                )));
            }
        }
        let tiles = self.active_tiles(&work, fresh, hh, hw, state.wanted.as_deref());
        let rects = tiles::spans(&tiles);
        let n_tiles = tiles::grid(hh, hw).0 * tiles::grid(hh, hw).1;
        let act = Active {
            tiles: &tiles,
            rects: (tiles.len() < n_tiles).then_some(&rects[..]),
            track: self.sparsity.tolerance > 0.0,
        };
        let xs = &work.xs;
        if act.track {
            work.xs_used.ensure(xs.c, xs.h, xs.w);
            tiles::for_rows(&tiles, &mut work.xs_used.data, (xs.c, xs.h, xs.w), false, |s, seg| {
                seg.copy_from_slice(&xs.data[s..s + seg.len()]);
                0.0
            });
        } else {
            // Dense steps need no record of the input; a later sparse step then starts dense.
            work.xs_used = Tensor::default();
        }
        let heads = &self.heads[2 * (x.h % 2) + x.w % 2];
        heads.forward_into(&[xs.into()], &mut work.patterns, None, act.rects, Act::Relu);
        let mut delta = vec![0.0f32; tiles.len()];
        let mut track = |d: Vec<f32>| delta.iter_mut().zip(d).for_each(|(a, b)| *a = a.max(b));
        for (k, b) in self.branches.iter().enumerate() {
            let (bw, st) = (&mut work.b[k], &mut states[k]);
            let pat = work.patterns.view(40 * k..40 * (k + 1));
            b.head
                .conv
                .forward_into(&[pat], &mut bw.head, None, act.rects, Act::Relu);
            record(format!("head_{}", names[k]), &bw.head);
            let h1 = st[0].as_mut().expect("set above");
            track(b.g1.step((&bw.head).into(), h1, &mut bw.g1, &act));
            record(format!("G1_{}", names[k]), h1);
            b.r1.step(h1, &mut bw.r1, &mut bw.r1_t, act.rects);
            record(format!("R1_{}", names[k]), &bw.r1);
        }
        let r1 = [&work.b[0].r1, &work.b[1].r1, &work.b[2].r1];
        self.fusion1.weights_into(r1, &mut work.w1, &mut work.fw1, &act);
        record("fusion_weight1".into(), &work.w1);
        for (k, b) in self.branches.iter().enumerate() {
            let bw = &mut work.b[k];
            gate(&bw.r1, &work.w1, k, &mut bw.x1, &tiles);
            let h2 = states[k][1].as_mut().expect("set above");
            track(b.g2.step((&bw.x1).into(), h2, &mut bw.g2, &act));
            record(format!("G2_{}", names[k]), h2);
            b.r2.step(h2, &mut bw.r2, &mut bw.r2_t, act.rects);
            record(format!("R2_{}", names[k]), &bw.r2);
        }
        let r2 = [&work.b[0].r2, &work.b[1].r2, &work.b[2].r2];
        self.fusion2.weights_into(r2, &mut work.w2, &mut work.fw2, &act);
        record("fusion_weight2".into(), &work.w2);
        for (k, b) in self.branches.iter().enumerate() {
            let bw = &mut work.b[k];
            gate(&bw.r2, &work.w2, k, &mut bw.x2, &tiles);
            b.pred
                .forward_into(&[(&bw.x2).into()], &mut bw.out, None, act.rects, Act::None);
        }
        if work.rate.len() != n_tiles {
            (work.rate, work.owed) = (vec![0.0; n_tiles], vec![0.0; n_tiles]);
        }
        for (o, r) in work.owed.iter_mut().zip(&work.rate) {
            *o += r;
        }
        for (&(t, _), d) in tiles.iter().zip(delta) {
            (work.rate[t], work.owed[t]) = (d, 0.0);
        }
        work.computed = tiles.len();
        let out = E2pOutput {
            i: work.b[0].out.clone(),
            a: work.b[1].out.clone(),
            d: work.b[2].out.clone(),
        };
        state.work = Some(work);
        Ok(out)
    }

    /// The tiles this step computes: all of them on a fresh state or a new size, or when dense without
    /// a mask; else those whose input moved or whose state is due (see `Work::owed`; every tile when
    /// dense), and among them those `wanted` (when given), grown by the halo.
    fn active_tiles(
        &self,
        work: &Work,
        fresh: bool,
        hh: usize,
        hw: usize,
        wanted: Option<&[bool]>,
    ) -> Vec<(usize, Rect)> {
        let (gy, gx) = tiles::grid(hh, hw);
        let sp = self.sparsity;
        if fresh || work.rate.len() != gy * gx {
            return tiles::all(hh, hw);
        }
        let tracked = sp.tolerance > 0.0 && work.xs_used.data.len() == work.xs.data.len();
        let mut seed: Vec<bool> = if tracked {
            let all = tiles::all(hh, hw);
            let (xs, used) = (&work.xs, &work.xs_used);
            let moved = tiles::mean_abs_diff(&all, &xs.data, &used.data, xs.c, xs.h, xs.w);
            // A tile is due when the change it is owed plus one more step at its rate passes the
            // tolerance, or when its input moved.
            (0..gy * gx)
                .map(|t| work.owed[t] + work.rate[t] > sp.tolerance || moved[t] > sp.input_tolerance)
                .collect()
        } else if wanted.is_some() {
            vec![true; gy * gx]
        } else {
            return tiles::all(hh, hw);
        };
        if let Some(m) = wanted {
            seed.iter_mut().zip(m).for_each(|(s, &w)| *s &= w);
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
    out.ensure(x.c, x.h, x.w);
    let wk = &w.data[k * x.data.len()..(k + 1) * x.data.len()];
    tiles::for_rows(tiles, &mut out.data, (x.c, x.h, x.w), false, |s, seg| {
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

    /// [`E2pOutput::to_polarization_with`] the upstream post-processing, [`AolpOutput::Clip`].
    pub fn to_polarization(&self) -> polfuse_io::PolarizationImage {
        self.to_polarization_with(AolpOutput::Clip)
    }

    /// Physical units on the macro-pixel grid: intensity = i clamped at 0 (the raw output is
    /// unbounded; a negative intensity is not physical), AoLP = π·(a − ½) radians folded into
    /// (−π/2, π/2] with the raw a clipped to [0, 1] or wrapped (`aolp`), DoLP = d clamped to [0, 1];
    /// non-finite values become 0.
    pub fn to_polarization_with(&self, aolp: AolpOutput) -> polfuse_io::PolarizationImage {
        let mut a = self.aolp_unit();
        if aolp == AolpOutput::Clip {
            a.data.iter_mut().for_each(|v| *v = v.clamp(0.0, 1.0));
        }
        let (w, h) = (self.i.w, self.i.h);
        let mut img = polfuse_io::PolarizationImage::zeros(w, h);
        let finite = |v: f32| if v.is_finite() { v } else { 0.0 };
        for k in 0..w * h {
            img.intensity[k] = finite(self.i.data[k]).max(0.0);
            let mut phi = polfuse_io::polarization::unit_to_aolp(finite(a.data[k]) as f64);
            phi = polfuse_io::polarization::aolp_of((2.0 * phi).cos(), (2.0 * phi).sin());
            img.aolp[k] = phi as f32;
            img.dolp[k] = finite(self.d.data[k]).clamp(0.0, 1.0);
        }
        img
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::checkpoint::WeightTensor as Named;

    #[test]
    fn aolp_outputs_are_clipped_as_upstream_or_wrapped() {
        let t = |v: Vec<f32>| Tensor::from_vec(1, 1, v.len(), v);
        let out = E2pOutput {
            i: t(vec![0.5; 4]),
            a: t(vec![-0.1, 0.25, 1.2, f32::NAN]),
            d: t(vec![0.5; 4]),
        };
        let pi = std::f32::consts::PI;
        let clip = out.to_polarization().aolp;
        let wrap = out.to_polarization_with(AolpOutput::Wrap).aolp;
        // Clipped: −0.1 → 0 → −90°, folded to +90°; 1.2 → 1 → +90°.
        let want_clip = [pi / 2.0, -pi / 4.0, pi / 2.0, -pi / 2.0 + pi];
        // Wrapped: −0.1 → 0.9 → +72°; 1.2 → 0.2 → −54°. NaN counts as 0 → −90° → +90°.
        let want_wrap = [0.4 * pi, -pi / 4.0, -0.3 * pi, pi / 2.0];
        for k in 0..4 {
            assert!((clip[k] - want_clip[k]).abs() < 1e-5, "clip {k}: {}", clip[k]);
            assert!((wrap[k] - want_wrap[k]).abs() < 1e-5, "wrap {k}: {}", wrap[k]);
        }
    }

    fn random_head(seed: u64) -> Rppp {
        let mut r = polfuse_io::testing::XorShift::new(seed);
        let mut rnd = |shape: Vec<usize>| {
            let n = shape.iter().product();
            let data = (0..n).map(|_| (r.below(2001) as f32 - 1000.0) / 2000.0).collect();
            Named { shape, data }
        };
        let mut sd = StateDict::default();
        for i in 0..5 {
            let k = if i == 0 { 2 } else { 3 };
            sd.tensors
                .push((format!("h.pattern{i}.0.weight"), rnd(vec![8, BINS, k, k])));
            sd.tensors.push((format!("h.pattern{i}.0.bias"), rnd(vec![8])));
        }
        sd.tensors.push(("h.conv.0.weight".into(), rnd(vec![C, 40, 1, 1])));
        sd.tensors.push(("h.conv.0.bias".into(), rnd(vec![C])));
        Rppp::new(&sd, "h", Kernels::best()).unwrap()
    }

    /// The space-to-depth head equals the published strided one, for every parity of the input size.
    #[test]
    fn space_to_depth_head_matches_the_strided_patterns() {
        let heads: Vec<Rppp> = (0..3).map(random_head).collect();
        let stacked = stacked_heads([&heads[0], &heads[1], &heads[2]], Kernels::best());
        let mut r = polfuse_io::testing::XorShift::new(9);
        for (h, w) in [(20, 22), (21, 22), (20, 23), (21, 25)] {
            let x = Tensor::from_vec(BINS, h, w, (0..BINS * h * w).map(|_| r.below(5) as f32 - 2.0).collect());
            let mut xs = Tensor::default();
            space_to_depth(&x, &mut xs);
            let pat = stacked[2 * (h % 2) + w % 2].forward_act(&[(&xs).into()], Act::Relu);
            for (k, head) in heads.iter().enumerate() {
                let want = head.forward_reference(&x);
                let got = head.conv.forward_act(&[pat.view(40 * k..40 * (k + 1))], Act::Relu);
                assert_eq!((got.h, got.w), (h / 2, w / 2), "{h}x{w}");
                let d = got
                    .data
                    .iter()
                    .zip(&want.data)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f32::max);
                assert!(d < 1e-5, "{h}x{w} head {k}: max |diff| {d}");
            }
        }
    }
}
