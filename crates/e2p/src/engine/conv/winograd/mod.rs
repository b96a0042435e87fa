//! Winograd F(2x2, 3x3) for the dense 3x3 stride-1 convolutions with padding 1 (Lavin & Gray, 2016),
//! with AVX-512, or AVX2 + FMA (`avx2`): 16 multiplications give a 2x2 block of outputs where the direct kernel needs 36, so
//! the layers that dominate an E2P step (the ConvGRU gates and residual blocks) need 2.25 times fewer
//! multiply-adds.
//!
//! For each 4x4 input tile d (stride 2), V = Bᵀ d B; for each output channel o and input channel i,
//! U = G g Gᵀ of the 3x3 kernel g (done once, at load); then M = Σᵢ U ⊙ V, sixteen independent sums
//! over the input channels, and the 2x2 output is Aᵀ M A. A vector holds 16 tiles along a row, so the
//! sums over channels run like the direct kernel's: three tile vectors times eight output channels in
//! 24 accumulators, one broadcast weight per multiply-add. The transforms only add and subtract, and
//! they are shared by all output (input) channels. Each task takes one row of tiles and up to three
//! tile vectors; its transformed inputs and sums stay in its own scratch. The sums run with ξ
//! outermost, so that one ξ's transformed inputs stay in L1 for every block of output channels.
//!
//! Measured on 2 AVX-512 threads: a 64->64 gate at 130x173 takes 4.1 ms instead of 6.1 with the direct
//! kernel, and a dense 260x346 E2P step about 110 ms instead of 146 (`POLFUSE_WINOGRAD=0|1 cargo bench
//! -p polfuse-e2p --bench e2p_step`, same machine, one after the other); reading the input directly
//! instead of from a padded copy saves about 4 % more. The AVX-512 task is in `avx512`; the AVX2 one
//! (`avx2`) has its own blocking of the sums (see there).
//!
//! The input transform reads the input tensors directly, with masked loads at the borders (zero
//! padding without a padded copy). It prefetches each task's rows of the input channel four ahead, and
//! the output transform the rows of the next block of output channels: one stream per channel and row
//! is more than the hardware prefetchers follow. Together that takes a dense step from 99–103 ms to
//! 94–97 (three alternating pairs of the e2p_step bench).
//!
//! Sparse regions run the whole 64-column spans of their rects (from even rows) as Winograd pieces,
//! and the rest on the direct kernel, whose 16-column vectors fit single 16x16 tiles better than a
//! 16-tile vector does.
//!
//! The rounding differs from the direct sum's by a few units in the last place (the transforms scale by
//! ½ and add before the products); the parity tests hold with either. A layer's [`Kernels`] turn it
//! off, to compare (the benches' `POLFUSE_WINOGRAD=0`).
//!
//! [`Kernels`]: crate::engine::Kernels

use super::direct::{Packed, Rect, SendPtr, LANES, OCB};
use crate::engine::{Act, Isa, Tensor, View};
use rayon::prelude::*;
#[cfg(target_arch = "x86_64")]
use std::arch::x86_64::{_mm_prefetch, _MM_HINT_ET0, _MM_HINT_T0};

#[cfg(target_arch = "x86_64")]
mod avx2;
#[cfg(target_arch = "x86_64")]
mod avx512;

/// Tile vectors per task (as the direct kernel's vectors per block).
const NT: usize = 3;
/// Transformed values per tile.
const XI: usize = 16;

/// How many input channels ahead the input transform prefetches.
const PREFETCH_CH: usize = 4;

/// Values between V[ξ] and V[ξ + 1]: one vector more than they hold, so that the sixteen stores of a
/// tile's transform do not all fall in one L1 set (the plain stride is a multiple of 4 KB).
fn v_stride(in_c: usize) -> usize {
    in_c * NT * LANES + LANES
}

/// Whether Winograd suits a layer of this shape (where its kernels say Winograd, `Packed::new`).
pub(super) fn applies(k: usize, pad: (usize, usize, usize, usize), in_c: usize, out_c: usize) -> bool {
    k == 3 && pad == (1, 1, 1, 1) && in_c >= 8 && out_c >= 8
}

/// U = G g Gᵀ of every (output, input) kernel, packed as [block][ξ][in][OCB] (zero past out_c).
#[allow(clippy::needless_range_loop)]
pub(super) fn transform_weights(out_c: usize, in_c: usize, weight: &[f32]) -> Vec<f32> {
    let blocks = out_c.div_ceil(OCB);
    let mut u = vec![0.0f32; blocks * XI * in_c * OCB];
    for o in 0..out_c {
        for i in 0..in_c {
            let g = |r: usize, c: usize| weight[(o * in_c + i) * 9 + r * 3 + c] as f64;
            // G = [[1, 0, 0], [½, ½, ½], [½, −½, ½], [0, 0, 1]]; rows of G g, then (G g) Gᵀ.
            let mut gg = [[0.0f64; 3]; 4];
            for c in 0..3 {
                let (a, b, d) = (g(0, c), g(1, c), g(2, c));
                gg[0][c] = a;
                gg[1][c] = 0.5 * (a + b + d);
                gg[2][c] = 0.5 * (a - b + d);
                gg[3][c] = d;
            }
            for (r, row) in gg.iter().enumerate() {
                let (a, b, d) = (row[0], row[1], row[2]);
                let cols = [a, 0.5 * (a + b + d), 0.5 * (a - b + d), d];
                for (c, &v) in cols.iter().enumerate() {
                    let xi = r * 4 + c;
                    u[((o / OCB * XI + xi) * in_c + i) * OCB + o % OCB] = v as f32;
                }
            }
        }
    }
    u
}

thread_local! {
    /// Each worker's transformed tiles and sums, kept between calls.
    static SCRATCH: std::cell::RefCell<(Vec<f32>, Vec<f32>)> = const { std::cell::RefCell::new((Vec::new(), Vec::new())) };
}

/// The whole output of `p` (a 3x3, padding 1 layer with Winograd weights) from the concatenation of
/// `parts`, plus `res`, then `act`. `out` has the output shape already, which is the input's.
pub(super) fn forward(p: &Packed, wino: &[f32], parts: &[View], out: &mut Tensor, res: Option<&Tensor>, act: Act) {
    let (oh, ow) = (out.h, out.w);
    let whole = Rect {
        y0: 0,
        y1: oh,
        x0: 0,
        x1: ow,
    };
    let target = Target {
        out: SendPtr(out.data.as_mut_ptr()),
        res,
        oh,
        ow,
        act,
    };
    let nvt = ow.div_ceil(2).div_ceil(LANES);
    let groups = nvt.div_ceil(NT);
    (0..oh.div_ceil(2) * groups).into_par_iter().for_each(|task| {
        let (ty, g) = (task / groups, task % groups);
        // SAFETY: `p.isa` is present on this CPU (`Kernels::new`); tasks write disjoint tiles.
        unsafe { tiles(p, wino, parts, whole, ty, g * NT, (nvt - g * NT).min(NT), &target) };
    });
}

/// Width of the pieces of a sparse region that Winograd computes: two tile vectors. Narrower rects
/// would leave most of a 16-tile vector idle, and the direct kernel takes them.
pub(super) const PIECE_W: usize = 4 * LANES;

/// One piece of a sparse region (at most 16 rows by [`PIECE_W`] columns, from an even row). The rest
/// of the output is left alone; pieces of concurrent calls must be disjoint.
#[allow(clippy::too_many_arguments)]
pub(super) fn piece(
    p: &Packed,
    wino: &[f32],
    parts: &[View],
    out: SendPtr,
    res: Option<&Tensor>,
    (oh, ow): (usize, usize),
    act: Act,
    pc: Rect,
) {
    let target = Target { out, res, oh, ow, act };
    let nvt = (pc.x1 - pc.x0).div_ceil(2).div_ceil(LANES);
    for ty in 0..(pc.y1 - pc.y0).div_ceil(2) {
        for v0 in (0..nvt).step_by(NT) {
            // SAFETY: `p.isa` is present on this CPU (`Kernels::new`); the caller's pieces are disjoint.
            unsafe { tiles(p, wino, parts, pc, ty, v0, (nvt - v0).min(NT), &target) };
        }
    }
}

/// Lanes of a 16-wide load from column `start` that fall inside a row of `w` columns.
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
fn column_mask(start: isize, w: usize) -> u16 {
    let lo = (-start).clamp(0, 16) as u32;
    let hi = (w as isize - start).clamp(0, 16) as u32;
    if hi <= lo {
        return 0;
    }
    (((1u32 << hi) - 1) & !((1u32 << lo) - 1)) as u16
}

/// Where the outputs go: the output tensor (oh x ow per channel), the residual, the activation.
struct Target<'a> {
    out: SendPtr,
    res: Option<&'a Tensor>,
    oh: usize,
    ow: usize,
    act: Act,
}

/// Tile row `ty` and tile vectors `v0..v0 + nv` of the outputs `rect`, from the input `parts`.
///
/// # Safety
/// `p.isa` present on this CPU (AVX-512 or AVX2); rects of concurrent calls are disjoint.
#[allow(clippy::too_many_arguments)]
unsafe fn tiles(
    p: &Packed,
    wino: &[f32],
    parts: &[View],
    rect: Rect,
    ty: usize,
    v0: usize,
    nv: usize,
    target: &Target,
) {
    SCRATCH.with(|s| {
        let (v, m) = &mut *s.borrow_mut();
        v.resize(XI * v_stride(p.in_c), 0.0);
        m.resize(p.out_c.div_ceil(OCB) * XI * OCB * NT * LANES, 0.0);
        let job = Job {
            p,
            wino,
            parts,
            rect,
            oh: target.oh,
            ow: target.ow,
            ty,
            v0,
            act: target.act,
            res: target.res.map(|r| r.data.as_ptr()),
        };
        let o = target.out;
        // SAFETY: as stated for `tiles`; input loads are masked to the input, and this task writes
        // only its own rows 2ty, 2ty+1 and tile columns of `rect`.
        #[cfg(target_arch = "x86_64")]
        if p.isa == Isa::Avx2 {
            // SAFETY: as above, with the AVX2 kernel, which this CPU has (`Kernels::new`).
            unsafe {
                match nv {
                    3 => avx2::run::<3>(&job, v, m, o.0),
                    2 => avx2::run::<2>(&job, v, m, o.0),
                    _ => avx2::run::<1>(&job, v, m, o.0),
                }
            }
            return;
        }
        // SAFETY: as above, with the AVX-512 kernel: `p.isa` is AVX-512, which this CPU has (`Kernels::new`).
        unsafe {
            match nv {
                3 => job.run::<3>(v, m, o.0),
                2 => job.run::<2>(v, m, o.0),
                _ => job.run::<1>(v, m, o.0),
            }
        }
    })
}

/// One task: tile row `ty`, tile vectors v0.. (up to NT) of the outputs `rect` (tile row 0 starts at
/// the rect's top row), from the concatenation of `parts`.
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
struct Job<'a> {
    p: &'a Packed,
    wino: &'a [f32],
    parts: &'a [View<'a>],
    rect: Rect,
    /// The whole output's size, which is the input's.
    oh: usize,
    ow: usize,
    ty: usize,
    v0: usize,
    act: Act,
    res: Option<*const f32>,
}

impl Job<'_> {
    /// # Safety
    /// Never called off x86-64 (no `Packed` is built there); it only panics.
    #[cfg(not(target_arch = "x86_64"))]
    unsafe fn run<const N: usize>(&self, _: &mut [f32], _: &mut [f32], _: *mut f32) {
        unreachable!("Winograd runs only with AVX-512 or AVX2")
    }
}

/// The prefetches both instruction sets' tasks use.
#[cfg(target_arch = "x86_64")]
impl Job<'_> {
    /// Asks for the input rows of this task in the channel plane `plane`, ahead of the transform: the
    /// hardware prefetchers cannot follow one stream per channel and row.
    #[cfg(target_arch = "x86_64")]
    #[inline]
    pub(super) fn prefetch_inputs<const N: usize>(&self, plane: *const f32) {
        let x = (self.rect.x0 + 2 * LANES * self.v0) as isize - 1;
        for r in 0..4 {
            let iy = (self.rect.y0 + 2 * self.ty + r) as isize - 1;
            if iy < 0 || iy as usize >= self.oh {
                continue;
            }
            let row = plane.wrapping_offset(iy * self.ow as isize + x);
            for k in (0..N * 2 * LANES + 2).step_by(LANES) {
                // SAFETY: a prefetch never faults, wherever the address points.
                unsafe { _mm_prefetch::<_MM_HINT_T0>(row.wrapping_add(k) as *const i8) };
            }
        }
    }

    /// Asks for the output rows (and the residual's) of block `b` ahead of their stores.
    #[cfg(target_arch = "x86_64")]
    #[inline]
    pub(super) fn prefetch_outputs<const N: usize>(&self, b: usize, out: *mut f32) {
        // Empty past the last block.
        let oc = b * OCB..(b * OCB + OCB).min(self.p.out_c);
        let ox0 = self.rect.x0 + 2 * LANES * self.v0;
        let ox1 = (ox0 + N * 2 * LANES).min(self.rect.x1);
        for o in oc {
            for r in 0..2 {
                let oy = self.rect.y0 + 2 * self.ty + r;
                if oy >= self.rect.y1 {
                    break;
                }
                for ox in (ox0..ox1).step_by(LANES) {
                    let pos = (o * self.oh + oy) * self.ow + ox;
                    // SAFETY: a prefetch never faults, wherever the address points.
                    unsafe { _mm_prefetch::<_MM_HINT_ET0>(out.wrapping_add(pos) as *const i8) };
                    if let Some(res) = self.res {
                        // SAFETY: as above.
                        unsafe { _mm_prefetch::<_MM_HINT_T0>(res.wrapping_add(pos) as *const i8) };
                    }
                }
            }
        }
    }
}
