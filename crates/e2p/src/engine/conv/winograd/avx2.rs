//! The Winograd task for CPUs with AVX2 and FMA but no AVX-512: the same tiles, layouts and transforms
//! as the parent module, each 16-tile vector held as two halves of 8 lanes. The sums over input
//! channels take two halves (16 tiles) by six output channels, then all halves by the last two, in
//! at most 12 accumulators (`sums6`, `sums2`), so that nothing spills from the 16 ymm registers; the activation is applied in registers before the store, as the direct AVX2
//! kernel does.

use super::{column_mask, v_stride, Job, LANES, NT, OCB, PREFETCH_CH, XI};
use crate::engine::act::vec256;
use std::arch::x86_64::*;

/// An AVX2 lane mask for the lanes `bits` (one bit per lane) of an 8-lane load.
#[target_feature(enable = "avx2,fma")]
fn lanes(bits: u16) -> __m256i {
    let idx = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
    let m = _mm256_and_si256(_mm256_set1_epi32(bits as i32), idx);
    _mm256_cmpeq_epi32(m, idx)
}

/// Evens and odds of the 16 values in (a, b).
#[target_feature(enable = "avx2,fma")]
fn deinterleave(a: __m256, b: __m256) -> (__m256, __m256) {
    let ev = _mm256_shuffle_ps::<0b10_00_10_00>(a, b);
    let od = _mm256_shuffle_ps::<0b11_01_11_01>(a, b);
    let fix = |x: __m256| _mm256_castpd_ps(_mm256_permute4x64_pd::<0b11_01_10_00>(_mm256_castps_pd(x)));
    (fix(ev), fix(od))
}

/// As `Job::run` (AVX-512), with AVX2.
///
/// # Safety
/// AVX2 and FMA; as for `Job::run`.
#[allow(clippy::needless_range_loop)]
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn run<const N: usize>(job: &Job, v: &mut [f32], m: &mut [f32], out: *mut f32) {
    let in_c = job.p.in_c;
    let (h, w) = (job.oh, job.ow);
    let stride = v_stride(in_c);
    let mut i = 0;
    for part in job.parts {
        for ch in part.c0..part.c0 + part.c {
            let plane = part.t.data[ch * h * w..(ch + 1) * h * w].as_ptr();
            if ch + PREFETCH_CH < part.c0 + part.c {
                job.prefetch_inputs::<N>(plane.wrapping_add(PREFETCH_CH * h * w));
            }
            for n in 0..N {
                // SAFETY: V[ξ][i][n] for every ξ is inside v (see the parent's `tiles`).
                let vb = unsafe { v.as_mut_ptr().add((i * NT + n) * LANES) };
                let x = (job.rect.x0 + 2 * LANES * (job.v0 + n)) as isize - 1;
                // Eight loads of 8 per row: columns x + 8k and x + 2 + 8k, k < 4.
                let mut mk = [_mm256_setzero_si256(); 8];
                for k in 0..4 {
                    mk[k] = lanes(column_mask(x + 8 * k as isize, w) & 0xff);
                    mk[4 + k] = lanes(column_mask(x + 2 + 8 * k as isize, w) & 0xff);
                }
                // e[row][col combination][half]
                let mut e = [[[_mm256_setzero_ps(); 2]; 4]; 4];
                for (r, er) in e.iter_mut().enumerate() {
                    let iy = (job.rect.y0 + 2 * job.ty + r) as isize - 1;
                    if iy < 0 || iy as usize >= h {
                        continue;
                    }
                    let row = plane.wrapping_offset(iy * w as isize + x);
                    let mut a = [_mm256_setzero_ps(); 8];
                    for k in 0..4 {
                        // SAFETY: masked loads touch only lanes inside the plane.
                        a[k] = unsafe { _mm256_maskload_ps(row.wrapping_add(8 * k), mk[k]) };
                        // SAFETY: as above, with the mask of the lanes shifted by 2.
                        a[4 + k] = unsafe { _mm256_maskload_ps(row.wrapping_add(2 + 8 * k), mk[4 + k]) };
                    }
                    for half in 0..2 {
                        let (d0, d1) = deinterleave(a[2 * half], a[2 * half + 1]);
                        let (d2, d3) = deinterleave(a[4 + 2 * half], a[4 + 2 * half + 1]);
                        er[0][half] = _mm256_sub_ps(d0, d2);
                        er[1][half] = _mm256_add_ps(d1, d2);
                        er[2][half] = _mm256_sub_ps(d2, d1);
                        er[3][half] = _mm256_sub_ps(d1, d3);
                    }
                }
                for c in 0..4 {
                    for half in 0..2 {
                        let t = [
                            _mm256_sub_ps(e[0][c][half], e[2][c][half]),
                            _mm256_add_ps(e[1][c][half], e[2][c][half]),
                            _mm256_sub_ps(e[2][c][half], e[1][c][half]),
                            _mm256_sub_ps(e[1][c][half], e[3][c][half]),
                        ];
                        for (r, &x) in t.iter().enumerate() {
                            // SAFETY: see vb.
                            unsafe { _mm256_storeu_ps(vb.add((r * 4 + c) * stride + 8 * half), x) };
                        }
                    }
                }
            }
            i += 1;
        }
    }
    let blocks = job.p.out_c.div_ceil(OCB);
    for xi in 0..XI {
        // SAFETY: inside v and the weights (see the parent).
        let vx = unsafe { v.as_ptr().add(xi * stride) };
        for b in 0..blocks {
            // SAFETY: the weights hold blocks·XI·in_c·OCB values: block (b, ξ) starts inside them.
            let u = unsafe { job.wino.as_ptr().add((b * XI + xi) * in_c * OCB) };
            // SAFETY: m holds blocks·XI·OCB·NT·16 values: block (b, ξ) starts inside it.
            let mb = unsafe { m.as_mut_ptr().add((b * XI + xi) * OCB * NT * LANES) };
            // Output channels 0..6 for each 16-tile vector, then 6..8 for all of them at once.
            for n in 0..N {
                // SAFETY: halves 2n, 2n + 1 are inside this task's tile vectors.
                unsafe { sums6(vx, u, mb, 2 * n, in_c) };
            }
            // SAFETY: as above.
            unsafe { sums2::<N>(vx, u, mb, in_c) };
        }
    }
    for b in 0..blocks {
        job.prefetch_outputs::<N>(b + 1, out);
        // SAFETY: as for run.
        unsafe { output::<N>(job, &m[b * XI * OCB * NT * LANES..], b, out) };
    }
}

/// M = Σᵢ U·V for output channels 0..6 of a block and the halves `h0`, `h0 + 1` (16 tiles): 12
/// accumulators, 2 inputs and the broadcast weight in 15 ymm registers, so that nothing is spilled
/// (three halves by four channels need all 16, and the compiler then keeps an accumulator on the
/// stack, which chains each input channel's sums through memory).
///
/// # Safety
/// AVX2 and FMA; `vx`, `u` and `mb` point at one ξ's inputs, weights and sums of a block.
#[allow(clippy::needless_range_loop)]
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn sums6(vx: *const f32, u: *const f32, mb: *mut f32, h0: usize, in_c: usize) {
    let mut acc = [[_mm256_setzero_ps(); 6]; 2];
    for i in 0..in_c {
        // SAFETY: V[ξ][i] holds NT·16 values; halves h0, h0 + 1 are among them.
        let at = unsafe { vx.add(i * NT * LANES + 8 * h0) };
        // SAFETY: halves h0 and h0 + 1 (16 values from `at`) are inside V[ξ][i].
        let x = unsafe { [_mm256_loadu_ps(at), _mm256_loadu_ps(at.add(8))] };
        for j in 0..6 {
            // SAFETY: U[b][ξ][i] holds OCB weights.
            let wj = unsafe { _mm256_broadcast_ss(&*u.add(i * OCB + j)) };
            for h in 0..2 {
                acc[h][j] = _mm256_fmadd_ps(x[h], wj, acc[h][j]);
            }
        }
    }
    for j in 0..6 {
        for h in 0..2 {
            // SAFETY: M[b][ξ] holds OCB·NT·16 sums; (channel j, half h0 + h) is one of them.
            unsafe { _mm256_storeu_ps(mb.add(j * NT * LANES + 8 * (h0 + h)), acc[h][j]) };
        }
    }
}

/// As `sums6` for output channels 6 and 7 and all 2N halves: 4N accumulators, the two broadcast
/// weights and one input at a time.
///
/// # Safety
/// As for `sums6`.
#[allow(clippy::needless_range_loop)]
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn sums2<const N: usize>(vx: *const f32, u: *const f32, mb: *mut f32, in_c: usize) {
    let mut acc = [[_mm256_setzero_ps(); 2]; 6];
    for i in 0..in_c {
        // SAFETY: as for `sums6`.
        let (w6, w7) = unsafe {
            (
                _mm256_broadcast_ss(&*u.add(i * OCB + 6)),
                _mm256_broadcast_ss(&*u.add(i * OCB + 7)),
            )
        };
        // SAFETY: as for `sums6`: channel i's NT·16 values of this ξ lie inside v.
        let at = unsafe { vx.add(i * NT * LANES) };
        for h in 0..2 * N {
            // SAFETY: 8·h + 8 ≤ 16·N ≤ NT·16, inside channel i's values.
            let x = unsafe { _mm256_loadu_ps(at.add(8 * h)) };
            acc[h][0] = _mm256_fmadd_ps(x, w6, acc[h][0]);
            acc[h][1] = _mm256_fmadd_ps(x, w7, acc[h][1]);
        }
    }
    for h in 0..2 * N {
        for j in 0..2 {
            // SAFETY: as for `sums6`.
            unsafe { _mm256_storeu_ps(mb.add((6 + j) * NT * LANES + 8 * h), acc[h][j]) };
        }
    }
}

/// As `Job::output` (AVX-512), with AVX2.
///
/// # Safety
/// The CPU must have AVX2 and FMA; `m`, `b` and `out` as for `Job::output`.
#[allow(clippy::needless_range_loop)]
#[target_feature(enable = "avx2,fma")]
unsafe fn output<const N: usize>(job: &Job, m: &[f32], b: usize, out: *mut f32) {
    let oc_n = (job.p.out_c - b * OCB).min(OCB);
    let at = |xi: usize, j: usize, n: usize, half: usize| {
        // SAFETY: inside m.
        unsafe { _mm256_loadu_ps(m.as_ptr().add(((xi * OCB + j) * NT + n) * LANES + 8 * half)) }
    };
    for j in 0..oc_n {
        let o = b * OCB + j;
        let bias = _mm256_set1_ps(job.p.bias[o]);
        for n in 0..N {
            for half in 0..2 {
                let mut pr = [[_mm256_setzero_ps(); 4]; 2];
                for c in 0..4 {
                    let (m0, m1, m2, m3) = (
                        at(c, j, n, half),
                        at(4 + c, j, n, half),
                        at(8 + c, j, n, half),
                        at(12 + c, j, n, half),
                    );
                    pr[0][c] = _mm256_add_ps(_mm256_add_ps(m0, m1), m2);
                    pr[1][c] = _mm256_sub_ps(_mm256_sub_ps(m1, m2), m3);
                }
                // This half's 8 tiles are 16 output columns.
                let ox0 = job.rect.x0 + 2 * LANES * (job.v0 + n) + LANES * half;
                for (r, row) in pr.iter().enumerate() {
                    let oy = job.rect.y0 + 2 * job.ty + r;
                    if oy >= job.rect.y1 {
                        break;
                    }
                    let y0 = _mm256_add_ps(_mm256_add_ps(_mm256_add_ps(row[0], row[1]), row[2]), bias);
                    let y1 = _mm256_add_ps(_mm256_sub_ps(_mm256_sub_ps(row[1], row[2]), row[3]), bias);
                    let (lo, hi) = (_mm256_unpacklo_ps(y0, y1), _mm256_unpackhi_ps(y0, y1));
                    let cols = [
                        _mm256_permute2f128_ps::<0x20>(lo, hi),
                        _mm256_permute2f128_ps::<0x31>(lo, hi),
                    ];
                    for (k, &y) in cols.iter().enumerate() {
                        let ox = ox0 + 8 * k;
                        if ox >= job.rect.x1 {
                            break;
                        }
                        let cnt = (job.rect.x1 - ox).min(8);
                        let mask = lanes(((1u32 << cnt) - 1) as u16);
                        let pos = (o * job.oh + oy) * job.ow + ox;
                        let mut y = y;
                        if let Some(r) = job.res {
                            // SAFETY: the residual has the output's shape.
                            y = _mm256_add_ps(y, unsafe { _mm256_maskload_ps(r.add(pos), mask) });
                        }
                        // SAFETY: (o, oy, ox..ox + cnt) is inside the output, and only this task
                        // writes it.
                        unsafe {
                            _mm256_maskstore_ps(out.add(pos), mask, vec256(job.act, y));
                        }
                    }
                }
            }
        }
    }
}
