//! The recurrent and residual blocks E2P and FireNet share, computed in place on a set of tiles with
//! their intermediate tensors kept between steps (so a step allocates nothing once they exist, and the
//! tiles skipped by sparse execution keep their last values).

use crate::checkpoint::StateDict;
use crate::engine::{tiles, Act, Conv2d, Kernels, Rect, Tensor, View};
use crate::error::Result;

/// The tiles a step computes: (index, rect) pairs, each index once, and the same as rects for the
/// convolutions (None = all of the map).
pub(crate) struct Active<'a> {
    pub tiles: &'a [(usize, Rect)],
    pub rects: Option<&'a [Rect]>,
    /// Whether the per-tile state changes are wanted (sparse execution).
    pub track: bool,
}

/// ConvGRU: z = σ(update[x, h]), r = σ(reset[x, h]), n = tanh(out[x, h⊙r]), h' = h⊙(1 − z) + n⊙z. The
/// update and reset gates see the same input, so they run as one convolution with both weight sets.
pub(crate) struct ConvGru {
    update_reset: Conv2d,
    out: Conv2d,
    c: usize,
}

/// A ConvGRU's intermediate tensors.
#[derive(Debug, Clone, Default)]
pub(crate) struct GruWork {
    zr: Tensor,
    hr: Tensor,
    n: Tensor,
}

impl ConvGru {
    pub(crate) fn new(sd: &StateDict, p: &str, c: usize, k: Kernels) -> Result<Self> {
        let g = |n: &str| {
            Ok::<_, crate::Error>(Conv2d::load_sym(sd, &format!("{p}.{n}"), 2 * c, c, 3, 1, 1)?.with_kernels(k))
        };
        let (u, r) = (g("update_gate")?, g("reset_gate")?);
        Ok(Self {
            update_reset: u.stacked(&r),
            out: g("out_gate")?,
            c,
        })
    }

    /// Updates the state `h` (c×H×W, zeros for a fresh sequence) from `x` on the active tiles; returns
    /// the mean |Δh| of each tile, in the order of `act.tiles`.
    pub(crate) fn step(&self, x: View, h: &mut Tensor, w: &mut GruWork, act: &Active) -> Vec<f32> {
        let (c, hh, ww) = (self.c, h.h, h.w);
        self.update_reset
            .forward_into(&[x, (&*h).into()], &mut w.zr, None, act.rects, Act::Sigmoid);
        w.hr.ensure(c, hh, ww);
        let plane = c * hh * ww;
        let r = &w.zr.data[plane..];
        let hd = &h.data;
        tiles::for_rows(act.tiles, &mut w.hr.data, (c, hh, ww), false, |s, seg| {
            let n = seg.len();
            for ((v, h), r) in seg.iter_mut().zip(&hd[s..s + n]).zip(&r[s..s + n]) {
                *v = h * r;
            }
            0.0
        });
        self.out
            .forward_into(&[x, (&w.hr).into()], &mut w.n, None, act.rects, Act::Tanh);
        let (z, n) = (&w.zr.data[..plane], &w.n.data);
        tiles::for_rows(act.tiles, &mut h.data, (c, hh, ww), act.track, |s, seg| {
            // Sixteen partial sums, so that the loop vectorises (one f32 sum in order would not).
            let mut m = [0.0f32; 16];
            let len = seg.len();
            for (k, ((v, z), n)) in seg.iter_mut().zip(&z[s..s + len]).zip(&n[s..s + len]).enumerate() {
                let new = *v * (1.0 - z) + n * z;
                m[k % 16] += (new - *v).abs();
                *v = new;
            }
            m.iter().sum()
        })
    }
}

/// out = ReLU(conv2(ReLU(conv1(x))) + x).
pub(crate) struct ResidualBlock {
    conv1: Conv2d,
    conv2: Conv2d,
}

impl ResidualBlock {
    pub(crate) fn new(sd: &StateDict, p: &str, c: usize, k: Kernels) -> Result<Self> {
        Ok(Self {
            conv1: Conv2d::load_sym(sd, &format!("{p}.conv1"), c, c, 3, 1, 1)?.with_kernels(k),
            conv2: Conv2d::load_sym(sd, &format!("{p}.conv2"), c, c, 3, 1, 1)?.with_kernels(k),
        })
    }

    /// Computes the block on the active rects into `out`, with `t` for the inner activation.
    pub(crate) fn step(&self, x: &Tensor, out: &mut Tensor, t: &mut Tensor, rects: Option<&[Rect]>) {
        self.conv1.forward_into(&[x.into()], t, None, rects, Act::Relu);
        self.conv2.forward_into(&[(&*t).into()], out, Some(x), rects, Act::Relu);
    }
}
