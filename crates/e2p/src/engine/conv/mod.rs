//! 2-D convolution (cross-correlation, as `nn.Conv2d`), with stride and asymmetric zero padding
//! (left, right, top, bottom), as im2col + `gemm`: `out[o, p] = bias[o] + Σ_k W[o, k]·col[k, p]`.
//! 1x1 stride-1 convolutions skip im2col; larger stride-1 kernels run the direct AVX-512 or AVX2
//! kernel of `direct` (and Winograd, `winograd`, for 3x3 with padding 1) when the layer's
//! [`Kernels`] say so.

mod direct;
mod winograd;

use super::{Act, Isa, Kernels, Tensor, View};
use crate::checkpoint::StateDict;
use crate::error::Result;
use direct::Packed;
pub use direct::Rect;

/// A convolution layer with its weights.
#[derive(Debug, Clone)]
pub struct Conv2d {
    /// Output channels.
    pub out_c: usize,
    /// Input channels.
    pub in_c: usize,
    /// Kernel side (square kernels).
    pub k: usize,
    /// Stride in both directions.
    pub stride: usize,
    /// (left, right, top, bottom).
    pub pad: (usize, usize, usize, usize),
    /// Weights, laid out (out, in, ky, kx) as PyTorch holds them.
    pub weight: Vec<f32>,
    /// One bias per output channel.
    pub bias: Vec<f32>,
    /// The kernels it runs.
    kernels: Kernels,
    /// The direct kernel's packed weights, for stride-1 layers with a vector instruction set.
    packed: Option<Packed>,
}

impl Conv2d {
    /// Loads `{prefix}.weight` (out, in, k, k) and `{prefix}.bias` (out).
    pub fn load(
        sd: &StateDict,
        prefix: &str,
        in_c: usize,
        out_c: usize,
        k: usize,
        stride: usize,
        pad: (usize, usize, usize, usize),
    ) -> Result<Self> {
        let w = sd.expect(&format!("{prefix}.weight"), &[out_c, in_c, k, k])?;
        let b = sd.expect(&format!("{prefix}.bias"), &[out_c])?;
        Ok(Self::new(out_c, in_c, k, stride, pad, w.data.clone(), b.data.clone()))
    }

    /// A layer from its geometry and weights (out, in, k, k) and bias (out), with the best kernels of
    /// this CPU ([`Conv2d::with_kernels`] chooses others).
    pub fn new(
        out_c: usize,
        in_c: usize,
        k: usize,
        stride: usize,
        pad: (usize, usize, usize, usize),
        weight: Vec<f32>,
        bias: Vec<f32>,
    ) -> Self {
        assert_eq!(weight.len(), out_c * in_c * k * k, "conv weight size");
        assert_eq!(bias.len(), out_c, "conv bias size");
        let kernels = Kernels::best();
        Self {
            packed: Self::pack(out_c, in_c, k, stride, pad, &weight, &bias, kernels),
            out_c,
            in_c,
            k,
            stride,
            pad,
            weight,
            bias,
            kernels,
        }
    }

    /// This layer with the kernels `kernels` (its weights packed again for them when they differ).
    pub fn with_kernels(mut self, kernels: Kernels) -> Self {
        if kernels != self.kernels {
            self.packed = Self::pack(
                self.out_c,
                self.in_c,
                self.k,
                self.stride,
                self.pad,
                &self.weight,
                &self.bias,
                kernels,
            );
            self.kernels = kernels;
        }
        self
    }

    /// The kernels it runs.
    pub fn kernels(&self) -> Kernels {
        self.kernels
    }

    /// The direct kernel's weights, where it runs: stride 1 with a vector instruction set.
    #[allow(clippy::too_many_arguments)]
    fn pack(
        out_c: usize,
        in_c: usize,
        k: usize,
        stride: usize,
        pad: (usize, usize, usize, usize),
        weight: &[f32],
        bias: &[f32],
        kernels: Kernels,
    ) -> Option<Packed> {
        (stride == 1 && kernels.isa() != Isa::Portable).then(|| Packed::new(out_c, in_c, k, pad, weight, bias, kernels))
    }

    /// This layer followed by `other` (same input and geometry) as one layer with both output sets.
    pub fn stacked(&self, other: &Conv2d) -> Conv2d {
        assert_eq!(
            (self.in_c, self.k, self.stride, self.pad),
            (other.in_c, other.k, other.stride, other.pad)
        );
        let weight = [self.weight.as_slice(), &other.weight].concat();
        let bias = [self.bias.as_slice(), &other.bias].concat();
        Conv2d::new(
            self.out_c + other.out_c,
            self.in_c,
            self.k,
            self.stride,
            self.pad,
            weight,
            bias,
        )
        .with_kernels(self.kernels)
    }

    /// Symmetric padding `p`.
    pub fn load_sym(
        sd: &StateDict,
        prefix: &str,
        in_c: usize,
        out_c: usize,
        k: usize,
        stride: usize,
        p: usize,
    ) -> Result<Self> {
        Self::load(sd, prefix, in_c, out_c, k, stride, (p, p, p, p))
    }

    /// Output size for an input of `h`×`w`.
    pub fn out_size(&self, h: usize, w: usize) -> (usize, usize) {
        let (l, r, t, b) = self.pad;
        (
            (h + t + b - self.k) / self.stride + 1,
            (w + l + r - self.k) / self.stride + 1,
        )
    }

    /// Applies the convolution.
    pub fn forward(&self, x: &Tensor) -> Tensor {
        self.forward_act(&[x.into()], Act::None)
    }

    /// Applies the convolution and then `act` to the channel concatenation of `parts`, without
    /// building it where the direct kernel runs.
    pub fn forward_act(&self, parts: &[View], act: Act) -> Tensor {
        let mut out = Tensor::zeros(0, 0, 0);
        self.forward_into(parts, &mut out, None, None, act);
        out
    }

    /// As `forward_act`, into `out` (reshaped when needed), adding `res` (out's shape) before the
    /// activation when given. With `region`, only those output rectangles are written (the direct
    /// kernel computes only them; the portable path computes all and copies them).
    pub fn forward_into(
        &self,
        parts: &[View],
        out: &mut Tensor,
        res: Option<&Tensor>,
        region: Option<&[Rect]>,
        act: Act,
    ) {
        if let Some(p) = &self.packed {
            p.forward_into(parts, out, res, region, act);
            return;
        }
        // The portable path computes the whole map; with a region, only the rects are copied out, so
        // that everything else keeps its values as on the direct path.
        SCRATCH.with(|cell| {
            let (whole, joined) = &mut *cell.borrow_mut();
            let dst = if region.is_some() { &mut *whole } else { &mut *out };
            match parts {
                [v] if v.c0 == 0 && v.c == v.t.c => self.gemm_into(v.t, dst),
                _ => {
                    super::ops::cat_into(parts, joined);
                    self.gemm_into(joined, dst)
                }
            }
            if let Some(r) = res {
                assert_eq!(r.data.len(), dst.data.len(), "residual shape");
                dst.data.iter_mut().zip(&r.data).for_each(|(a, b)| *a += b);
            }
            act.apply_par(self.kernels.isa(), &mut dst.data);
            if let Some(rects) = region {
                out.ensure(whole.c, whole.h, whole.w);
                let (h, w) = (whole.h, whole.w);
                for r in rects {
                    let (x0, x1) = (r.x0.min(w), r.x1.min(w));
                    for c in 0..whole.c {
                        for y in r.y0..r.y1.min(h) {
                            let at = (c * h + y) * w;
                            out.data[at + x0..at + x1].copy_from_slice(&whole.data[at + x0..at + x1]);
                        }
                    }
                }
            }
        })
    }

    #[cfg(test)]
    fn forward_gemm(&self, x: &Tensor) -> Tensor {
        let mut out = Tensor::default();
        self.gemm_into(x, &mut out);
        out
    }

    /// im2col + gemm into `out` (reshaped when needed, its buffer reused otherwise).
    fn gemm_into(&self, x: &Tensor, out: &mut Tensor) {
        assert_eq!(x.c, self.in_c, "conv input channels");
        let (oh, ow) = self.out_size(x.h, x.w);
        let p = oh * ow;
        let kk = self.in_c * self.k * self.k;
        out.ensure(self.out_c, oh, ow);
        for (o, plane) in out.data.chunks_exact_mut(p).enumerate() {
            plane.iter_mut().for_each(|v| *v = self.bias[o]);
        }
        let direct = self.k == 1 && self.stride == 1 && self.pad == (0, 0, 0, 0);
        COL.with(|cell| {
            let mut buf = cell.borrow_mut();
            let col: &[f32] = if direct {
                &x.data
            } else {
                let n = kk * p;
                if buf.len() < n {
                    buf.resize(n, 0.0);
                }
                im2col(x, self.k, self.stride, self.pad, oh, ow, &mut buf[..n]);
                &buf[..n]
            };
            self.gemm(col, out, p, kk);
        });
    }

    fn gemm(&self, col: &[f32], out: &mut Tensor, p: usize, kk: usize) {
        let threads = rayon::current_num_threads();
        let par = if self.out_c * p * kk > 1 << 20 && threads > 1 {
            gemm::Parallelism::Rayon(threads)
        } else {
            gemm::Parallelism::None
        };
        // SAFETY: the three buffers have exactly m×n, m×k and k×n elements with the row strides given,
        // and `out` is not aliased by the inputs.
        unsafe {
            gemm::gemm(
                self.out_c,
                p,
                kk,
                out.data.as_mut_ptr(),
                1,
                p as isize,
                true,
                self.weight.as_ptr(),
                1,
                kk as isize,
                col.as_ptr(),
                1,
                p as isize,
                1.0f32,
                1.0f32,
                false,
                false,
                false,
                par,
            );
        }
    }
}

thread_local! {
    /// The im2col buffer, reused between convolutions and steps (it only grows).
    static COL: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
    /// The portable path's whole-map output (for regions) and concatenated input, reused likewise.
    static SCRATCH: std::cell::RefCell<(Tensor, Tensor)> = std::cell::RefCell::new(Default::default());
}

/// Writes every element of `col` (C·k·k rows of oh·ow), zeros where the window is in the padding, so a
/// reused buffer needs no clearing.
fn im2col(x: &Tensor, k: usize, s: usize, pad: (usize, usize, usize, usize), oh: usize, ow: usize, col: &mut [f32]) {
    let (l, _, t, _) = pad;
    let p = oh * ow;
    use rayon::prelude::*;
    col.par_chunks_mut(k * k * p).enumerate().for_each(|(c, rows)| {
        let src = &x.data[c * x.h * x.w..(c + 1) * x.h * x.w];
        for ky in 0..k {
            for kx in 0..k {
                let row = &mut rows[(ky * k + kx) * p..(ky * k + kx + 1) * p];
                // Valid output columns for this kx: ix = ox·s + kx − l inside [0, W).
                let lo = (l.saturating_sub(kx)).div_ceil(s).min(ow);
                let hi = if x.w + l > kx {
                    ((x.w + l - kx - 1) / s + 1).min(ow)
                } else {
                    0
                };
                for oy in 0..oh {
                    let line = &mut row[oy * ow..(oy + 1) * ow];
                    let iy = (oy * s + ky) as isize - t as isize;
                    if iy < 0 || iy >= x.h as isize || lo >= hi {
                        line.fill(0.0);
                        continue;
                    }
                    line[..lo].fill(0.0);
                    line[hi..].fill(0.0);
                    let srow = &src[iy as usize * x.w..(iy as usize + 1) * x.w];
                    let dst = &mut line[lo..hi];
                    let first = lo * s + kx - l;
                    if s == 1 {
                        dst.copy_from_slice(&srow[first..first + (hi - lo)]);
                    } else {
                        for (j, d) in dst.iter_mut().enumerate() {
                            *d = srow[first + j * s];
                        }
                    }
                }
            }
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `n` values in [−1, 1] in steps of 1e-3.
    fn uniform(r: &mut polfuse_io::testing::XorShift, n: usize) -> Vec<f32> {
        (0..n).map(|_| (r.below(2001) as f32 - 1000.0) / 1000.0).collect()
    }

    fn max_diff(a: &Tensor, b: &Tensor) -> f32 {
        a.data
            .iter()
            .zip(&b.data)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f32::max)
    }

    /// Direct convolution for reference.
    fn naive(c: &Conv2d, x: &Tensor) -> Tensor {
        let (oh, ow) = c.out_size(x.h, x.w);
        let mut out = Tensor::zeros(c.out_c, oh, ow);
        for o in 0..c.out_c {
            for oy in 0..oh {
                for ox in 0..ow {
                    let mut acc = c.bias[o] as f64;
                    for i in 0..c.in_c {
                        for ky in 0..c.k {
                            for kx in 0..c.k {
                                let iy = (oy * c.stride + ky) as isize - c.pad.2 as isize;
                                let ix = (ox * c.stride + kx) as isize - c.pad.0 as isize;
                                if iy >= 0 && ix >= 0 && (iy as usize) < x.h && (ix as usize) < x.w {
                                    acc += c.weight[((o * c.in_c + i) * c.k + ky) * c.k + kx] as f64
                                        * x.data[(i * x.h + iy as usize) * x.w + ix as usize] as f64;
                                }
                            }
                        }
                    }
                    out.data[(o * oh + oy) * ow + ox] = acc as f32;
                }
            }
        }
        out
    }

    #[test]
    fn matches_direct_convolution() {
        let mut r = polfuse_io::testing::XorShift::new(3);
        let mut rnd = |n: usize| uniform(&mut r, n);
        for (k, s, pad, h, w) in [
            (3, 1, (1, 1, 1, 1), 7, 9),
            (3, 2, (1, 0, 1, 0), 8, 11),
            (2, 2, (0, 0, 0, 0), 9, 9),
            (4, 2, (1, 1, 1, 1), 10, 13),
            (1, 1, (0, 0, 0, 0), 5, 6),
        ] {
            let (ic, oc) = (3, 4);
            let conv = Conv2d::new(oc, ic, k, s, pad, rnd(oc * ic * k * k), rnd(oc));
            let x = Tensor::from_vec(ic, h, w, rnd(ic * h * w));
            let (g, b) = (conv.forward_gemm(&x), naive(&conv, &x));
            assert_eq!((g.h, g.w), (b.h, b.w));
            let dg = max_diff(&g, &b);
            assert!(dg < 1e-5, "gemm path k {k} s {s} pad {pad:?}: {dg}");
            for kernels in Kernels::every() {
                let a = conv.clone().with_kernels(kernels).forward(&x);
                assert_eq!((a.h, a.w), (b.h, b.w));
                let d = max_diff(&a, &b);
                assert!(d < 1e-5, "{kernels}: k {k} s {s} pad {pad:?}: {d}");
            }
        }
    }

    /// The dense 3x3 layers with padding 1 (Winograd F(2x2, 3x3) where AVX-512 runs it, else the direct
    /// or gemm path) against the f64 reference: odd heights, widths around the 32-column tile vector,
    /// channel counts off the blocks of 8, concatenated inputs, a residual and each activation.
    #[test]
    fn padded_3x3_layers_match_the_reference() {
        let mut r = polfuse_io::testing::XorShift::new(11);
        let mut rnd = |n: usize| uniform(&mut r, n);
        for (ic, oc, h, w) in [
            (8, 1, 2, 32),
            (8, 8, 2, 32),
            (13, 9, 7, 33),
            (16, 8, 3, 31),
            (64, 32, 16, 64),
            (40, 17, 31, 97),
        ] {
            let conv = Conv2d::new(oc, ic, 3, 1, (1, 1, 1, 1), rnd(oc * ic * 9), rnd(oc));
            let x = Tensor::from_vec(ic, h, w, rnd(ic * h * w));
            let (a, b) = (Tensor::from_vec(5, h, w, x.data[..5 * h * w].to_vec()), x.view(5..ic));
            let reference = naive(&conv, &x);
            let res = Tensor::from_vec(oc, h, w, rnd(oc * h * w));
            // Products of values within ±1: the sums are at most 9·ic, their f32 rounding far less.
            let tol = 2e-6 * ic as f32;
            for (kernels, act) in Kernels::every()
                .into_iter()
                .flat_map(|k| [Act::None, Act::Relu, Act::Sigmoid].map(|a| (k, a)))
            {
                let conv = conv.clone().with_kernels(kernels);
                let mut out = Tensor::default();
                conv.forward_into(&[View::from(&a), b], &mut out, Some(&res), None, act);
                let mut want = reference.clone();
                for (v, q) in want.data.iter_mut().zip(&res.data) {
                    *v += q;
                }
                act.apply(Isa::Portable, &mut want.data);
                assert_eq!((out.c, out.h, out.w), (oc, h, w));
                let d = max_diff(&out, &want);
                assert!(d < tol, "{kernels}: {ic}->{oc} at {h}x{w}, {act:?}: {d}");
            }
        }
    }

    /// Regions of a layer Winograd runs (3x3, padding 1, 8+ channels): spans of 64 columns from even
    /// rows run as Winograd pieces, the rest of a rect and rects from odd rows on the direct kernel;
    /// all get the dense values (whole Winograd pieces bit for bit), and nothing outside the rects
    /// changes.
    #[test]
    fn winograd_regions_compute_only_their_rects() {
        let mut r = polfuse_io::testing::XorShift::new(9);
        let mut rnd = |n: usize| uniform(&mut r, n);
        let base = Conv2d::new(12, 10, 3, 1, (1, 1, 1, 1), rnd(12 * 10 * 9), rnd(12));
        let (h, w) = (37, 101);
        let x = Tensor::from_vec(10, h, w, rnd(10 * h * w));
        let res = Tensor::from_vec(12, h, w, rnd(12 * h * w));
        let parts = [x.view(0..6), x.view(6..10)];
        let rect = |y0, y1, x0, x1| Rect { y0, y1, x0, x1 };
        // Whole Winograd pieces give the dense Winograd values bit for bit (same tiles, same sums).
        let exact = vec![rect(0, 16, 0, 64), rect(16, 37, 32, 96)];
        let mixed = vec![rect(2, 9, 0, 101), rect(20, 30, 64, 80), rect(11, 14, 16, 96)];
        for (kernels, rects, exact) in Kernels::every()
            .into_iter()
            .flat_map(|k| [(k, exact.clone(), k.isa() != Isa::Portable), (k, mixed.clone(), false)])
        {
            let conv = base.clone().with_kernels(kernels);
            let mut dense = Tensor::default();
            conv.forward_into(&parts, &mut dense, Some(&res), None, Act::Tanh);
            let mut out = Tensor::from_vec(12, h, w, vec![7.0; 12 * h * w]);
            conv.forward_into(&parts, &mut out, Some(&res), Some(&rects), Act::Tanh);
            for o in 0..12 {
                for yy in 0..h {
                    for xx in 0..w {
                        let i = (o * h + yy) * w + xx;
                        if rects
                            .iter()
                            .any(|r| (r.y0..r.y1).contains(&yy) && (r.x0..r.x1).contains(&xx))
                        {
                            let d = (out.data[i] - dense.data[i]).abs();
                            assert!(
                                if exact { d == 0.0 } else { d < 1e-5 },
                                "{kernels}: ({o}, {yy}, {xx}): {d}"
                            );
                        } else {
                            assert_eq!(out.data[i], 7.0, "{kernels}: ({o}, {yy}, {xx}) outside the region");
                        }
                    }
                }
            }
        }
    }

    /// With a region, the rects get the dense values and everything else keeps what it held.
    #[test]
    fn region_computes_only_its_rects() {
        let mut r = polfuse_io::testing::XorShift::new(5);
        let mut rnd = |n: usize| uniform(&mut r, n);
        for (k, pad) in [(3, (1, 1, 1, 1)), (1, (0, 0, 0, 0)), (3, (1, 0, 1, 0))] {
            let base = Conv2d::new(9, 6, k, 1, pad, rnd(9 * 6 * k * k), rnd(9));
            let (x, y) = (
                Tensor::from_vec(4, 37, 41, rnd(4 * 37 * 41)),
                Tensor::from_vec(2, 37, 41, rnd(2 * 37 * 41)),
            );
            let parts = [View::from(&x), y.view(0..2)];
            for kernels in Kernels::every() {
                let conv = base.clone().with_kernels(kernels);
                let dense = conv.forward_act(&parts, Act::Tanh);
                let rects = [
                    Rect {
                        y0: 0,
                        y1: 5,
                        x0: 16,
                        x1: 32,
                    },
                    Rect {
                        y0: 20,
                        y1: 37,
                        x0: 32,
                        x1: 48,
                    },
                    Rect {
                        y0: 7,
                        y1: 9,
                        x0: 0,
                        x1: 16,
                    },
                ];
                let mut out = Tensor::from_vec(dense.c, dense.h, dense.w, vec![7.0; dense.data.len()]);
                conv.forward_into(&parts, &mut out, None, Some(&rects), Act::Tanh);
                for o in 0..dense.c {
                    for yy in 0..dense.h {
                        for xx in 0..dense.w {
                            let i = (o * dense.h + yy) * dense.w + xx;
                            let inside = rects
                                .iter()
                                .any(|r| (r.y0..r.y1).contains(&yy) && (r.x0..r.x1).contains(&xx));
                            if inside {
                                assert!(
                                    (out.data[i] - dense.data[i]).abs() < 1e-6,
                                    "{kernels}: k {k} ({o}, {yy}, {xx})"
                                );
                            } else {
                                assert_eq!(
                                    out.data[i], 7.0,
                                    "{kernels}: k {k} ({o}, {yy}, {xx}) outside the region"
                                );
                            }
                        }
                    }
                }
            }
        }
    }
}
