//! Direct stride-1 convolution with AVX-512, without an im2col matrix.
//!
//! The input (one or more tensors, concatenated along channels) is copied once into a zero-bordered
//! buffer whose row stride `wp` is the output width rounded up to 16 lanes plus `k − 1`. Output pixel
//! (oy, ox) then reads input (oy + ky, ox + kx) of that buffer with no bounds test, so a vector of 16
//! outputs along a row is one unaligned load per (channel, ky, kx). The micro-kernel holds NV such
//! vectors for OCB = 8 output channels in 24 accumulators and multiplies each loaded vector with 8
//! broadcast weights, from weights packed as [block][in channel][ky][kx][8]. The last vector of a row
//! is stored masked. Work is split over groups of output vectors with rayon.
//!
//! `rows` restricts the computation to a set of output row ranges and column ranges (the sparse mode of
//! the networks); everything outside keeps the values already in the output tensor.

use super::{Act, Tensor, View};
use rayon::prelude::*;
use std::arch::x86_64::*;

const LANES: usize = 16;
const OCB: usize = 8;
const NV: usize = 3;

/// Weights packed for the micro-kernel, with the layer's geometry.
#[derive(Debug, Clone)]
pub struct Packed {
    pub out_c: usize,
    pub in_c: usize,
    pub k: usize,
    /// (left, right, top, bottom) zero padding.
    pub pad: (usize, usize, usize, usize),
    /// [block][in][ky][kx][OCB], zero for the channels past `out_c` in the last block.
    w: Vec<f32>,
    /// `out_c` rounded up to OCB, zero past `out_c`.
    bias: Vec<f32>,
}

/// True when this CPU runs the AVX-512 kernel.
pub fn available() -> bool {
    std::is_x86_feature_detected!("avx512f")
}

impl Packed {
    /// Packs `weight` (out, in, k, k) and `bias`.
    pub fn new(
        out_c: usize,
        in_c: usize,
        k: usize,
        pad: (usize, usize, usize, usize),
        weight: &[f32],
        bias: &[f32],
    ) -> Self {
        let blocks = out_c.div_ceil(OCB);
        let kk = k * k;
        let mut w = vec![0.0; blocks * in_c * kk * OCB];
        for o in 0..out_c {
            let (b, j) = (o / OCB, o % OCB);
            for i in 0..in_c {
                for t in 0..kk {
                    w[((b * in_c + i) * kk + t) * OCB + j] = weight[(o * in_c + i) * kk + t];
                }
            }
        }
        let mut b = bias.to_vec();
        b.resize(blocks * OCB, 0.0);
        Self {
            out_c,
            in_c,
            k,
            pad,
            w,
            bias: b,
        }
    }

    fn out_size(&self, h: usize, w: usize) -> (usize, usize) {
        let (l, r, t, b) = self.pad;
        (h + t + b + 1 - self.k, w + l + r + 1 - self.k)
    }

    /// Convolves the channel concatenation of `parts` into `out` (out_c × oh × ow, allocated here when
    /// its shape differs), adds `res` (same shape as `out`) when given, then applies `act`. `region`,
    /// when given, lists the rectangles of the output to compute; the rest of `out` is left as it was.
    pub fn forward_into(
        &self,
        parts: &[View],
        out: &mut Tensor,
        res: Option<&Tensor>,
        region: Option<&[Rect]>,
        act: Act,
    ) {
        let (h, w) = (parts[0].t.h, parts[0].t.w);
        assert_eq!(
            parts.iter().map(|v| v.c).sum::<usize>(),
            self.in_c,
            "conv input channels"
        );
        let (oh, ow) = self.out_size(h, w);
        if (out.c, out.h, out.w) != (self.out_c, oh, ow) {
            *out = Tensor::zeros(self.out_c, oh, ow);
        }
        let full = [Rect {
            y0: 0,
            y1: oh,
            x0: 0,
            x1: ow,
        }];
        let region = region.unwrap_or(&full);
        if region.is_empty() {
            return;
        }
        let nvx = ow.div_ceil(LANES);
        let wp = nvx * LANES + self.k - 1;
        let hp = oh + self.k - 1;
        PAD.with(|cell| {
            let mut buf = cell.borrow_mut();
            let need = self.in_c * hp * wp;
            if buf.len() < need {
                buf.resize(need, 0.0);
            }
            let buf = &mut buf[..need];
            // The buffer windows the vectors of the region read: rows oy..oy + k − 1 and columns
            // ox..ox + 15 + k − 1 of their rects, widened to whole vectors.
            let windows: Option<Vec<Rect>> = (region.len() > 1 || region[0] != full[0]).then(|| {
                region
                    .iter()
                    .map(|r| Rect {
                        y0: r.y0.min(oh),
                        y1: r.y1.min(oh) + self.k - 1,
                        x0: r.x0.min(ow) / LANES * LANES,
                        x1: (r.x1.min(ow).div_ceil(LANES) * LANES + self.k - 1).min(wp),
                    })
                    .collect()
            });
            fill_padded(parts, self.pad, hp, wp, buf, windows.as_deref());
            // The output vectors to compute: (oy, first column), in the given rectangles.
            let mut vecs = Vec::new();
            for r in region {
                let (x0, x1) = (r.x0.min(ow), r.x1.min(ow));
                for oy in r.y0..r.y1.min(oh) {
                    let mut x = x0 / LANES * LANES;
                    while x < x1 {
                        vecs.push((oy, x));
                        x += LANES;
                    }
                }
            }
            if region.len() > 1 {
                vecs.sort_unstable();
                vecs.dedup();
            }
            let k = self.k;
            let offsets = (0..self.in_c * k * k)
                .map(|t| (t / (k * k)) * hp * wp + (t % (k * k) / k) * wp + t % k)
                .collect();
            if let Some(r) = res {
                assert_eq!((r.c, r.h, r.w), (self.out_c, oh, ow), "residual shape");
            }
            let geo = Geo {
                wp,
                oh,
                ow,
                offsets,
                act,
                res: res.map(|r| r.data.as_ptr()),
            };
            let out_ptr = SendPtr(out.data.as_mut_ptr());
            let buf: &[f32] = buf;
            let chunk = (vecs.len() / (rayon::current_num_threads() * 8)).max(NV * 4);
            vecs.par_chunks(chunk).for_each(|vs| {
                let o = out_ptr;
                // SAFETY: `available()` was checked by the caller (Conv2d); every vector is inside the
                // padded buffer by construction of wp and hp, and each output element is written by the
                // one task that owns its vector.
                unsafe { run_vectors(self, &geo, buf, vs, o.0) }
            });
        });
    }
}

/// A rectangle of output pixels: rows y0..y1, columns x0..x1.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rect {
    pub y0: usize,
    pub y1: usize,
    pub x0: usize,
    pub x1: usize,
}

#[derive(Clone, Copy)]
struct SendPtr(*mut f32);
// SAFETY: tasks write disjoint output elements (see forward_into).
unsafe impl Send for SendPtr {}
unsafe impl Sync for SendPtr {}

struct Geo {
    wp: usize,
    oh: usize,
    ow: usize,
    /// Buffer offset of tap (channel, ky, kx), in the packed weights' order.
    offsets: Vec<usize>,
    act: Act,
    /// Added before the activation: an out_c × oh × ow tensor.
    res: Option<*const f32>,
}

// SAFETY: `res` points to a tensor that outlives the convolution and is only read.
unsafe impl Sync for Geo {}

thread_local! {
    /// The padded input buffer, reused between convolutions and steps (it only grows).
    static PAD: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Copies the concatenation of `parts` into `buf` (C × hp × wp) with `pad` zeros before, zeros after.
fn fill_padded(
    parts: &[View],
    pad: (usize, usize, usize, usize),
    hp: usize,
    wp: usize,
    buf: &mut [f32],
    windows: Option<&[Rect]>,
) {
    let (l, _, t, _) = pad;
    let planes: Vec<(&Tensor, usize)> = parts
        .iter()
        .flat_map(|p| (p.c0..p.c0 + p.c).map(move |c| (p.t, c)))
        .collect();
    let all = [Rect {
        y0: 0,
        y1: hp,
        x0: 0,
        x1: wp,
    }];
    let windows = windows.unwrap_or(&all);
    buf.par_chunks_mut(hp * wp).zip(planes).for_each(|(dst, (src, c))| {
        let (h, w) = (src.h, src.w);
        let s = &src.data[c * h * w..(c + 1) * h * w];
        for win in windows {
            for y in win.y0..win.y1 {
                let row = &mut dst[y * wp + win.x0..y * wp + win.x1];
                let sy = y as isize - t as isize;
                if sy < 0 || sy as usize >= h {
                    row.fill(0.0);
                    continue;
                }
                // Buffer columns win.x0.. hold input columns (x − l); split into zeros, data, zeros.
                let lo = l.saturating_sub(win.x0).min(row.len());
                let hi = (l + w).saturating_sub(win.x0).min(row.len()).max(lo);
                row[..lo].fill(0.0);
                let first = win.x0 + lo - l;
                row[lo..hi].copy_from_slice(&s[sy as usize * w + first..sy as usize * w + first + hi - lo]);
                row[hi..].fill(0.0);
            }
        }
    });
}

#[target_feature(enable = "avx512f")]
unsafe fn run_vectors(p: &Packed, g: &Geo, buf: &[f32], vs: &[(usize, usize)], out: *mut f32) {
    let blocks = p.out_c.div_ceil(OCB);
    let mut i = 0;
    while i < vs.len() {
        let n = (vs.len() - i).min(NV);
        for b in 0..blocks {
            // SAFETY: as in forward_into.
            unsafe {
                match n {
                    3 => block::<3>(p, g, buf, &vs[i..i + 3], b, out),
                    2 => block::<2>(p, g, buf, &vs[i..i + 2], b, out),
                    _ => block::<1>(p, g, buf, &vs[i..i + 1], b, out),
                }
            }
        }
        i += n;
    }
}

/// N output vectors × one block of OCB channels. The loops index the accumulators with constant
/// bounds so that they stay in registers (an iterator over a runtime count spilled them).
#[allow(clippy::needless_range_loop)]
#[target_feature(enable = "avx512f")]
#[inline]
unsafe fn block<const N: usize>(p: &Packed, g: &Geo, buf: &[f32], vs: &[(usize, usize)], b: usize, out: *mut f32) {
    let mut acc = [[_mm512_setzero_ps(); OCB]; N];
    for (a, j) in acc.iter_mut().flat_map(|v| v.iter_mut().zip(0..OCB)) {
        *a = _mm512_set1_ps(p.bias[b * OCB + j]);
    }
    let src = buf.as_ptr();
    let mut ptr = [src; N];
    for (v, &(oy, ox)) in vs.iter().enumerate() {
        // SAFETY: inside the padded buffer (see the module comment).
        ptr[v] = unsafe { src.add(oy * g.wp + ox) };
    }
    let wblock = &p.w[b * g.offsets.len() * OCB..(b + 1) * g.offsets.len() * OCB];
    for (&off, w) in g.offsets.iter().zip(wblock.chunks_exact(OCB)) {
        let mut x = [_mm512_setzero_ps(); N];
        for v in 0..N {
            // SAFETY: ptr[v] + off + 15 < in_c·plane (see the module comment).
            x[v] = unsafe { _mm512_loadu_ps(ptr[v].add(off)) };
        }
        for j in 0..OCB {
            let wj = _mm512_set1_ps(w[j]);
            for v in 0..N {
                acc[v][j] = _mm512_fmadd_ps(x[v], wj, acc[v][j]);
            }
        }
    }
    let oc_n = (p.out_c - b * OCB).min(OCB);
    for (v, &(oy, ox)) in vs.iter().enumerate() {
        let n = (g.ow - ox).min(LANES);
        let mask: __mmask16 = if n == LANES { 0xffff } else { (1u16 << n) - 1 };
        for j in 0..OCB {
            if j < oc_n {
                let o = b * OCB + j;
                // SAFETY: (o, oy, ox..ox+n) is inside the out_c × oh × ow output.
                let at = (o * g.oh + oy) * g.ow + ox;
                let mut y = acc[v][j];
                if let Some(r) = g.res {
                    y = _mm512_add_ps(y, unsafe { _mm512_maskz_loadu_ps(mask, r.add(at)) });
                }
                unsafe { _mm512_mask_storeu_ps(out.add(at), mask, g.act.vec(y)) };
            }
        }
    }
}
