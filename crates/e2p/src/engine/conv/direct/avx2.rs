//! The direct convolution's micro-kernel for CPUs with AVX2 and FMA but no AVX-512: the same padded
//! buffers, packed weights and 16-pixel output vectors as the AVX-512 kernel, each vector done as two halves of
//! 8 lanes with 8 output channels in 8 accumulators (16 ymm registers in all). The activation is
//! applied in registers before the store (`act::vec256`).

use super::{Geo, Packed, OCB};
use crate::engine::act::vec256;
use std::arch::x86_64::*;

/// Computes the vectors `vs` ((buffer offset, oy, ox) each) for every output channel.
///
/// # Safety
/// The CPU must have AVX2 and FMA. `buf` must be the padded input `forward_into` prepares (every tap of
/// every vector in `vs` inside it), and `out` must point to an output of `g`'s shape, of which the
/// vectors `vs` are written (masked at the right edge) and nothing else.
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn run_vectors(p: &Packed, g: &Geo, buf: &[f32], vs: &[(usize, usize, usize)], out: *mut f32) {
    let blocks = p.out_c.div_ceil(OCB);
    for &v in vs {
        for b in 0..blocks {
            for half in 0..2 {
                // SAFETY: as for the AVX-512 kernel; a half is inside its 16-pixel vector.
                unsafe { half_block(p, g, buf, v, b, half, out) };
            }
        }
    }
}

/// Eight pixels (half `half` of the vector at `v`) × one block of 8 output channels.
///
/// # Safety
/// As [`run_vectors`], for the one vector `v`, block `b` and half `half` (0 or 1).
#[allow(clippy::needless_range_loop)]
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn half_block(
    p: &Packed,
    g: &Geo,
    buf: &[f32],
    (at, oy, ox): (usize, usize, usize),
    b: usize,
    half: usize,
    out: *mut f32,
) {
    let x0 = ox + 8 * half;
    if x0 >= g.ow {
        return;
    }
    let n = (g.ow - x0).min(8);
    let mut acc = [_mm256_setzero_ps(); OCB];
    for j in 0..OCB {
        acc[j] = _mm256_set1_ps(p.bias[b * OCB + j]);
    }
    // SAFETY: the buffer holds at + off + 15 for every tap (see `direct`), so at + 8·half + off + 7 too.
    let src = unsafe { buf.as_ptr().add(at + 8 * half) };
    let taps = g.offsets().len();
    let wblock = &p.w[b * taps * OCB..(b + 1) * taps * OCB];
    for (&off, w) in g.offsets().iter().zip(wblock.chunks_exact(OCB)) {
        // SAFETY: src + off + 7 is inside the buffer (above).
        let x = unsafe { _mm256_loadu_ps(src.add(off)) };
        for j in 0..OCB {
            acc[j] = _mm256_fmadd_ps(x, _mm256_set1_ps(w[j]), acc[j]);
        }
    }
    let lanes = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    let mask = _mm256_cmpgt_epi32(_mm256_set1_epi32(n as i32), lanes);
    let oc_n = (p.out_c - b * OCB).min(OCB);
    for j in 0..OCB {
        if j < oc_n {
            let o = b * OCB + j;
            let at = (o * g.oh + oy) * g.ow + x0;
            let mut y = acc[j];
            if let Some(r) = g.res {
                // SAFETY: (o, oy, x0..x0 + n) is inside the residual, which has the output's shape.
                y = _mm256_add_ps(y, unsafe { _mm256_maskload_ps(r.add(at), mask) });
            }
            // SAFETY: (o, oy, x0..x0 + n) is inside the output; lanes past n are not written.
            unsafe {
                _mm256_maskstore_ps(out.add(at), mask, vec256(g.act, y));
            }
        }
    }
}
