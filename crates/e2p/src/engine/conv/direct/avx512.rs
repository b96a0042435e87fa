//! The direct convolution's AVX-512 micro-kernel: up to three 16-pixel output vectors by 8 output
//! channels in 24 zmm accumulators, one unaligned load per tap and vector, 8 broadcast weights per
//! load; the residual and the activation are applied in registers before the masked store.

use super::{Geo, Packed, LANES, NV, OCB};
use std::arch::x86_64::*;

/// The AVX-512 kernel over the vectors `vs`, in groups of up to three.
///
/// # Safety
/// The CPU must have AVX-512F. `buf` must be the padded input `forward_into` prepares (every tap of
/// every vector in `vs` inside it), and `out` must point to an output of `g`'s shape, of which the
/// vectors `vs` are written (masked at the right edge) and nothing else.
#[target_feature(enable = "avx512f")]
pub(super) unsafe fn run_vectors(p: &Packed, g: &Geo, buf: &[f32], vs: &[(usize, usize, usize)], out: *mut f32) {
    let blocks = p.out_c.div_ceil(OCB);
    let mut i = 0;
    while i < vs.len() {
        // Groups of 3, ending in two groups of 2 rather than one lone vector (which is load-bound).
        let left = vs.len() - i;
        let n = if left == 4 { 2 } else { left.min(NV) };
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
///
/// # Safety
/// As [`run_vectors`], for the N vectors `vs` and output block `b`.
#[allow(clippy::needless_range_loop)]
#[target_feature(enable = "avx512f")]
#[inline]
unsafe fn block<const N: usize>(
    p: &Packed,
    g: &Geo,
    buf: &[f32],
    vs: &[(usize, usize, usize)],
    b: usize,
    out: *mut f32,
) {
    let mut acc = [[_mm512_setzero_ps(); OCB]; N];
    for (a, j) in acc.iter_mut().flat_map(|v| v.iter_mut().zip(0..OCB)) {
        *a = _mm512_set1_ps(p.bias[b * OCB + j]);
    }
    let src = buf.as_ptr();
    let mut ptr = [src; N];
    for (v, &(at, _, _)) in vs.iter().enumerate() {
        // SAFETY: inside the padded buffer (see the module comment).
        ptr[v] = unsafe { src.add(at) };
    }
    let wblock = &p.w[b * g.offsets().len() * OCB..(b + 1) * g.offsets().len() * OCB];
    for (&off, w) in g.offsets().iter().zip(wblock.chunks_exact(OCB)) {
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
    for (v, &(_, oy, ox)) in vs.iter().enumerate() {
        let n = (g.ow - ox).min(LANES);
        let mask: __mmask16 = if n == LANES { 0xffff } else { (1u16 << n) - 1 };
        for j in 0..OCB {
            if j < oc_n {
                let o = b * OCB + j;
                // SAFETY: (o, oy, ox..ox+n) is inside the out_c × oh × ow output.
                let at = (o * g.oh + oy) * g.ow + ox;
                let mut y = acc[v][j];
                if let Some(r) = g.res {
                    // SAFETY: the residual has the output's shape; lanes past n are masked.
                    y = _mm512_add_ps(y, unsafe { _mm512_maskz_loadu_ps(mask, r.add(at)) });
                }
                // SAFETY: (o, oy, ox..ox + n) is inside the output; lanes past n are not written.
                unsafe { _mm512_mask_storeu_ps(out.add(at), mask, g.act.vec(y)) };
            }
        }
    }
}
