//! Direct stride-1 convolution with AVX-512 (`avx512`) or AVX2 (`avx2`), without an im2col matrix.
//!
//! The input (one or more tensors, concatenated along channels) is copied once into a zero-bordered
//! buffer whose row stride `wp` is the output width rounded up to 16 lanes plus `k − 1`. Output pixel
//! (oy, ox) then reads input (oy + ky, ox + kx) of that buffer with no bounds test, so a vector of 16
//! outputs along a row is one unaligned load per (channel, ky, kx). The micro-kernel holds up to 3 such
//! vectors for 8 output channels in 24 accumulators and multiplies each loaded vector with 8 broadcast
//! weights, from weights packed as `[block][in channel][ky][kx][8]`. The last vector of a row is stored
//! masked; a residual tensor and an activation are applied on the way out. Work is split over groups of
//! output vectors with rayon.
//!
//! With a region (disjoint rectangles whose columns start at multiples of 16, as the sparse tiles do),
//! only those outputs are computed and the rest of the output keeps its values. Each piece of at most
//! 16 rows by 48 columns gets its own small padded copy of the input it reads, which stays in cache
//! while every output channel is computed from it.

use crate::engine::{Act, Isa, Kernels, Tensor, View};
use rayon::prelude::*;

#[cfg(target_arch = "x86_64")]
mod avx2;
#[cfg(target_arch = "x86_64")]
mod avx512;

pub(super) const LANES: usize = 16;
pub(super) const OCB: usize = 8;
const NV: usize = 3;

/// Weights packed for the micro-kernel, with the layer's geometry.
#[derive(Debug, Clone)]
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
pub struct Packed {
    /// Output channels.
    pub out_c: usize,
    /// Input channels.
    pub in_c: usize,
    /// Kernel side.
    pub k: usize,
    /// (left, right, top, bottom) zero padding.
    pub pad: (usize, usize, usize, usize),
    /// [block][in][ky][kx][OCB], zero for the channels past `out_c` in the last block.
    pub(super) w: Vec<f32>,
    /// `out_c` rounded up to OCB, zero past `out_c`.
    pub(super) bias: Vec<f32>,
    /// The Winograd F(2x2, 3x3) weights, for the 3x3 layers with padding 1 where that kernel runs.
    wino: Option<Vec<f32>>,
    /// The instruction set of the kernels that run these weights (never `Portable`).
    pub(super) isa: Isa,
}

impl Packed {
    /// Packs `weight` (out, in, k, k) and `bias` for `kernels`, whose instruction set is a vector one
    /// this CPU has ([`Kernels::new`] checked it).
    pub fn new(
        out_c: usize,
        in_c: usize,
        k: usize,
        pad: (usize, usize, usize, usize),
        weight: &[f32],
        bias: &[f32],
        kernels: Kernels,
    ) -> Self {
        assert!(kernels.isa() != Isa::Portable, "no direct kernel for the portable path");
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
        let wino = (kernels.winograd() && super::winograd::applies(k, pad, in_c, out_c))
            .then(|| super::winograd::transform_weights(out_c, in_c, weight));
        Self {
            out_c,
            in_c,
            k,
            pad,
            w,
            bias: b,
            wino,
            isa: kernels.isa(),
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
        out.ensure(self.out_c, oh, ow);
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
        if let Some(r) = res {
            assert_eq!((r.c, r.h, r.w), (self.out_c, oh, ow), "residual shape");
        }
        let out_ptr = SendPtr(out.data.as_mut_ptr());
        let geo = |offsets: &[usize]| Geo {
            oh,
            ow,
            offsets: offsets.as_ptr(),
            taps: offsets.len(),
            act,
            res: res.map(|r| r.data.as_ptr()),
        };
        let (in_c, k) = (self.in_c, self.k);
        // Buffer offset of each tap, for planes of `plane` values and rows of `wp`.
        let offsets = move |plane: usize, wp: usize, out: &mut Vec<usize>| {
            out.clear();
            out.extend((0..in_c * k * k).map(|t| (t / (k * k)) * plane + (t % (k * k) / k) * wp + t % k));
        };
        if let (Some(u), true) = (
            &self.wino,
            region.len() == 1 && region[0] == full[0] && oh >= 2 && ow >= 2 * LANES,
        ) {
            super::winograd::forward(self, u, parts, out, res, act);
            return;
        }
        if region.len() == 1 && region[0] == full[0] {
            // Dense: one padded copy of the whole input, vectors along the rows.
            let nvx = ow.div_ceil(LANES);
            let wp = nvx * LANES + k - 1;
            let hp = oh + k - 1;
            PAD.with(|cell| {
                let mut buf = cell.borrow_mut();
                let need = self.in_c * hp * wp;
                if buf.len() < need {
                    buf.resize(need, 0.0);
                }
                let buf = &mut buf[..need];
                fill_padded(parts, self.pad, 0, 0, hp, wp, buf);
                OFFSETS.with(|offs| {
                    let mut offs = offs.borrow_mut();
                    offsets(hp * wp, wp, &mut offs);
                    let g = geo(&offs);
                    let buf: &[f32] = buf;
                    // Vector j is output row j / nvx, columns from (j % nvx)·LANES.
                    let total = oh * nvx;
                    let chunk = (total / (rayon::current_num_threads() * 8)).max(NV * 4);
                    (0..total.div_ceil(chunk)).into_par_iter().for_each(|ci| {
                        VECTORS.with(|vs| {
                            let mut vs = vs.borrow_mut();
                            vs.clear();
                            vs.extend((ci * chunk..total.min((ci + 1) * chunk)).map(|j| {
                                let (oy, v) = (j / nvx, j % nvx);
                                (oy * wp + v * LANES, oy, v * LANES)
                            }));
                            let o = out_ptr;
                            // SAFETY: `p.isa` is present (see `run_vectors`); every vector is
                            // inside the padded buffer by construction of wp and hp, and each output
                            // element is written by the one task that owns its vector.
                            unsafe { run_vectors(self, &g, buf, &vs, o.0) }
                        })
                    });
                })
            });
            return;
        }
        // Pieces of different rects must not share output vectors (each is written by one task).
        let used = |r: &&Rect| r.y0 < r.y1.min(oh) && r.x0 < r.x1.min(ow);
        for (i, a) in region.iter().enumerate().filter(|(_, r)| used(r)) {
            assert!(
                a.x0.is_multiple_of(LANES),
                "region columns must start at multiples of {LANES}"
            );
            for b in region[..i].iter().filter(used) {
                let overlap = a.y0 < b.y1 && b.y0 < a.y1 && a.x0 < b.x1 && b.x0 < a.x1;
                assert!(!overlap, "region rects overlap: {a:?} {b:?}");
            }
        }
        // Sparse: each piece (at most 16 rows by 3 vectors of a rect) gets its own small padded copy,
        // which stays in cache while all output channels are computed from it. Where Winograd runs,
        // the whole PIECE_W-column spans of rects from even rows are its pieces instead (flagged).
        let pw = super::winograd::PIECE_W;
        let split = |r: &Rect| match self.wino {
            Some(_) if r.y0.is_multiple_of(2) => r.x0 + r.x1.min(ow).saturating_sub(r.x0) / pw * pw,
            _ => r.x0,
        };
        PIECES.with(|pieces| {
            let mut pieces = pieces.borrow_mut();
            pieces.clear();
            pieces.extend(region.iter().flat_map(|r| {
                let (y1, x1) = (r.y1.min(oh), r.x1.min(ow));
                let xs = split(r);
                let x0 = xs.min(ow) / LANES * LANES;
                (r.y0..y1).step_by(16).flat_map(move |y| {
                    let rows = move |x0: usize, x1: usize| Rect {
                        y0: y,
                        y1: (y + 16).min(y1),
                        x0,
                        x1,
                    };
                    let wino = (r.x0..xs).step_by(pw).map(move |x| (rows(x, x + pw), true));
                    let direct = (x0..x1)
                        .step_by(NV * LANES)
                        .map(move |x| (rows(x, (x + NV * LANES).min(x1)), false));
                    wino.chain(direct)
                })
            }));
            pieces.par_iter().for_each(|&(pc, wino)| {
                if wino {
                    let u = self.wino.as_deref().expect("flagged only with Winograd weights");
                    let o = out_ptr;
                    super::winograd::piece(self, u, parts, o, res, (oh, ow), act, pc);
                    return;
                }
                LOCAL.with(|cell| {
                    let nv = (pc.x1 - pc.x0).div_ceil(LANES);
                    let (lh, lwp) = (pc.y1 - pc.y0 + k - 1, nv * LANES + k - 1);
                    let mut buf = cell.borrow_mut();
                    let need = self.in_c * lh * lwp;
                    if buf.len() < need {
                        buf.resize(need, 0.0);
                    }
                    let buf = &mut buf[..need];
                    fill_padded(parts, self.pad, pc.y0, pc.x0, lh, lwp, buf);
                    VECTORS.with(|vs| {
                        OFFSETS.with(|offs| {
                            let (mut vs, mut offs) = (vs.borrow_mut(), offs.borrow_mut());
                            vs.clear();
                            vs.extend((pc.y0..pc.y1).flat_map(|oy| {
                                (0..nv).map(move |v| ((oy - pc.y0) * lwp + v * LANES, oy, pc.x0 + v * LANES))
                            }));
                            offsets(lh * lwp, lwp, &mut offs);
                            let g = geo(&offs);
                            let o = out_ptr;
                            // SAFETY: as for the dense case, with the piece's buffer; pieces of disjoint
                            // rects write disjoint outputs.
                            unsafe { run_vectors(self, &g, buf, &vs, o.0) }
                        })
                    })
                })
            });
        });
    }
}

/// A rectangle of output pixels: rows y0..y1, columns x0..x1.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rect {
    /// First row.
    pub y0: usize,
    /// Row past the last.
    pub y1: usize,
    /// First column.
    pub x0: usize,
    /// Column past the last.
    pub x1: usize,
}

#[derive(Clone, Copy)]
pub(super) struct SendPtr(pub(super) *mut f32);
// SAFETY: tasks write disjoint output elements (see forward_into).
unsafe impl Send for SendPtr {}
// SAFETY: as for Send: no two tasks touch the same element.
unsafe impl Sync for SendPtr {}

#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
pub(super) struct Geo {
    pub(super) oh: usize,
    pub(super) ow: usize,
    /// Buffer offset of tap (channel, ky, kx), in the packed weights' order: `taps` values, in a list
    /// the convolution keeps alive while its kernels run.
    offsets: *const usize,
    taps: usize,
    pub(super) act: Act,
    /// Added before the activation: an out_c × oh × ow tensor.
    pub(super) res: Option<*const f32>,
}

// SAFETY: `res` and `offsets` point to data that outlives the convolution and is only read.
unsafe impl Sync for Geo {}

impl Geo {
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    pub(super) fn offsets(&self) -> &[usize] {
        // SAFETY: see the field: the list outlives every use of the Geo built from it.
        unsafe { std::slice::from_raw_parts(self.offsets, self.taps) }
    }
}

thread_local! {
    /// The padded input buffer, reused between convolutions and steps (it only grows).
    static PAD: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
    /// Each worker's buffer for the pieces of sparse regions.
    static LOCAL: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
    /// Tap offsets and output vectors of the running task, and a region's pieces: the lists a
    /// convolution builds, kept so that a steady step allocates nothing.
    static OFFSETS: std::cell::RefCell<Vec<usize>> = const { std::cell::RefCell::new(Vec::new()) };
    static VECTORS: std::cell::RefCell<Vec<(usize, usize, usize)>> = const { std::cell::RefCell::new(Vec::new()) };
    static PIECES: std::cell::RefCell<Vec<(Rect, bool)>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Copies the concatenation of `parts` into `buf` (C × hp × wp) with `pad` zeros before, zeros after.
/// Copies the concatenation of `parts` into `buf` (C planes of hp × wp): buffer (y, x) holds padded
/// input (y0 + y, x0 + x), that is input (y0 + y − top, x0 + x − left), or 0 outside the input.
fn fill_padded(
    parts: &[View],
    pad: (usize, usize, usize, usize),
    y0: usize,
    x0: usize,
    hp: usize,
    wp: usize,
    buf: &mut [f32],
) {
    let (l, _, t, _) = pad;
    // Plane i of the concatenation: (tensor, channel).
    let plane = |mut i: usize| {
        for p in parts {
            if i < p.c {
                return (p.t, p.c0 + i);
            }
            i -= p.c;
        }
        unreachable!("plane index within the input channels")
    };
    let fill = |dst: &mut [f32], (src, c): (&Tensor, usize)| {
        let (h, w) = (src.h, src.w);
        let s = &src.data[c * h * w..(c + 1) * h * w];
        // Buffer columns lo..hi hold input columns x0 + x − l.
        let lo = l.saturating_sub(x0).min(wp);
        let hi = (l + w).saturating_sub(x0).min(wp).max(lo);
        for (y, row) in dst.chunks_exact_mut(wp).enumerate() {
            let sy = (y0 + y) as isize - t as isize;
            if sy < 0 || sy as usize >= h {
                row.fill(0.0);
                continue;
            }
            row[..lo].fill(0.0);
            let first = sy as usize * w + x0 + lo - l;
            row[lo..hi].copy_from_slice(&s[first..first + hi - lo]);
            row[hi..].fill(0.0);
        }
    };
    if hp * wp * parts.iter().map(|p| p.c).sum::<usize>() > 1 << 16 && rayon::current_thread_index().is_none() {
        buf.par_chunks_mut(hp * wp)
            .enumerate()
            .for_each(|(i, d)| fill(d, plane(i)));
    } else {
        buf.chunks_mut(hp * wp).enumerate().for_each(|(i, d)| fill(d, plane(i)));
    }
}

/// Off x86-64 no `Packed` is ever built (only `Portable` is available there), so this is never called.
///
/// # Safety
/// None needed: it only panics.
#[cfg(not(target_arch = "x86_64"))]
unsafe fn run_vectors(_: &Packed, _: &Geo, _: &[f32], _: &[(usize, usize, usize)], _: *mut f32) {
    unreachable!("the direct kernel runs only with a vector instruction set")
}

/// Runs the vectors with the kernel of `p`'s instruction set.
///
/// # Safety
/// `buf` and `out` as for [`avx512::run_vectors`].
#[cfg(target_arch = "x86_64")]
unsafe fn run_vectors(p: &Packed, g: &Geo, buf: &[f32], vs: &[(usize, usize, usize)], out: *mut f32) {
    // SAFETY: `p.isa` is present on this CPU (`Kernels::new` checked it before `Packed::new`); the rest
    // as in forward_into.
    unsafe {
        match p.isa {
            Isa::Avx512 => avx512::run_vectors(p, g, buf, vs, out),
            Isa::Avx2 => avx2::run_vectors(p, g, buf, vs, out),
            Isa::Portable => unreachable!("no Packed is built for the portable path"),
        }
    }
}
