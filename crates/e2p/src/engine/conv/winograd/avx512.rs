//! The Winograd task with AVX-512: the input transform of N tile vectors (16 lanes each, even and odd
//! columns split with one permute), the sums over input channels in 3 x 8 accumulators with ξ
//! outermost, and the output transform with bias, residual and activation, stored masked.

use super::{column_mask, v_stride, Job, LANES, NT, OCB, PREFETCH_CH, XI};
use std::arch::x86_64::*;

impl Job<'_> {
    /// # Safety
    /// The CPU must have AVX-512F; `v` and `m` must be sized as `tiles` sizes them for N tile
    /// vectors; `out` must point to the whole output map, of which this job writes only its own tile
    /// row and columns, and `res`, when set, to a residual of the output's shape.
    #[allow(clippy::needless_range_loop)]
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn run<const N: usize>(&self, v: &mut [f32], m: &mut [f32], out: *mut f32) {
        let in_c = self.p.in_c;
        // Input transform of N tile vectors for every input channel: V[ξ][i][n][16].
        let even = _mm512_set_epi32(30, 28, 26, 24, 22, 20, 18, 16, 14, 12, 10, 8, 6, 4, 2, 0);
        let odd = _mm512_set_epi32(31, 29, 27, 25, 23, 21, 19, 17, 15, 13, 11, 9, 7, 5, 3, 1);
        let (h, w) = (self.oh, self.ow);
        let stride = v_stride(in_c);
        let mut i = 0;
        for part in self.parts {
            for ch in part.c0..part.c0 + part.c {
                let plane = part.t.data[ch * h * w..(ch + 1) * h * w].as_ptr();
                if ch + PREFETCH_CH < part.c0 + part.c {
                    self.prefetch_inputs::<N>(plane.wrapping_add(PREFETCH_CH * h * w));
                }
                for n in 0..N {
                    // SAFETY: V[ξ][i][n] for every ξ is inside v, which holds XI·in_c·NT·16 values.
                    let vb = unsafe { v.as_mut_ptr().add((i * NT + n) * LANES) };
                    // Tile t of this vector reads input columns 2t − 1 .. 2t + 2 (zero outside).
                    let x = (self.rect.x0 + 2 * LANES * (self.v0 + n)) as isize - 1;
                    let mk = [0, LANES as isize, 2, 2 + LANES as isize].map(|o| column_mask(x + o, w));
                    let mut e = [[_mm512_setzero_ps(); 4]; 4];
                    for (r, er) in e.iter_mut().enumerate() {
                        let iy = (self.rect.y0 + 2 * self.ty + r) as isize - 1;
                        if iy < 0 || iy as usize >= h {
                            continue;
                        }
                        // The pointer may lie before or past the row; only lanes inside it are read.
                        let row = plane.wrapping_offset(iy * w as isize + x);
                        // SAFETY: masked loads touch only lanes inside the plane.
                        let (a0, a1, b0, b1) = unsafe {
                            (
                                _mm512_maskz_loadu_ps(mk[0], row),
                                _mm512_maskz_loadu_ps(mk[1], row.wrapping_add(LANES)),
                                _mm512_maskz_loadu_ps(mk[2], row.wrapping_add(2)),
                                _mm512_maskz_loadu_ps(mk[3], row.wrapping_add(2 + LANES)),
                            )
                        };
                        let d0 = _mm512_permutex2var_ps(a0, even, a1);
                        let d1 = _mm512_permutex2var_ps(a0, odd, a1);
                        let d2 = _mm512_permutex2var_ps(b0, even, b1);
                        let d3 = _mm512_permutex2var_ps(b0, odd, b1);
                        // Bᵀ = [[1, 0, −1, 0], [0, 1, 1, 0], [0, −1, 1, 0], [0, 1, 0, −1]] along the row.
                        *er = [
                            _mm512_sub_ps(d0, d2),
                            _mm512_add_ps(d1, d2),
                            _mm512_sub_ps(d2, d1),
                            _mm512_sub_ps(d1, d3),
                        ];
                    }
                    for c in 0..4 {
                        let t = [
                            _mm512_sub_ps(e[0][c], e[2][c]),
                            _mm512_add_ps(e[1][c], e[2][c]),
                            _mm512_sub_ps(e[2][c], e[1][c]),
                            _mm512_sub_ps(e[1][c], e[3][c]),
                        ];
                        for (r, &x) in t.iter().enumerate() {
                            // SAFETY: see vb.
                            unsafe { _mm512_storeu_ps(vb.add((r * 4 + c) * stride), x) };
                        }
                    }
                }
                i += 1;
            }
        }
        // M[b][ξ][j][n] = Σᵢ U[b][ξ][i][j]·V[ξ][i][n], ξ outermost so that V[ξ] stays in L1 for every
        // block of output channels.
        let blocks = self.p.out_c.div_ceil(OCB);
        for xi in 0..XI {
            // SAFETY: v holds XI·stride values, so the offset stays inside it.
            let vx = unsafe { v.as_ptr().add(xi * stride) };
            for b in 0..blocks {
                let mut acc = [[_mm512_setzero_ps(); OCB]; N];
                let u = &self.wino[(b * XI + xi) * in_c * OCB..(b * XI + xi + 1) * in_c * OCB];
                for (i, w) in u.chunks_exact(OCB).enumerate() {
                    let mut x = [_mm512_setzero_ps(); N];
                    for (n, xn) in x.iter_mut().enumerate() {
                        // SAFETY: inside v (see above).
                        *xn = unsafe { _mm512_loadu_ps(vx.add((i * NT + n) * LANES)) };
                    }
                    for (j, &wj) in w.iter().enumerate() {
                        let wj = _mm512_set1_ps(wj);
                        for n in 0..N {
                            acc[n][j] = _mm512_fmadd_ps(x[n], wj, acc[n][j]);
                        }
                    }
                }
                // SAFETY: m holds blocks·XI·OCB·NT·16 values, so block (b, ξ) starts inside it.
                let mb = unsafe { m.as_mut_ptr().add((b * XI + xi) * OCB * NT * LANES) };
                for (n, an) in acc.iter().enumerate() {
                    for (j, &a) in an.iter().enumerate() {
                        // SAFETY: m holds blocks·XI·OCB·NT·16 values.
                        unsafe { _mm512_storeu_ps(mb.add((j * NT + n) * LANES), a) };
                    }
                }
            }
        }
        for b in 0..blocks {
            self.prefetch_outputs::<N>(b + 1, out);
            // SAFETY: as for run.
            unsafe { self.output::<N>(&m[b * XI * OCB * NT * LANES..], b, out) };
        }
    }

    /// Y = Aᵀ M A for block `b`, plus bias and residual, then the activation, stored (masked at the
    /// right and bottom edges).
    /// # Safety
    /// As [`Job::run`], which calls it with its own `m` and output block `b`.
    #[allow(clippy::needless_range_loop)]
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    unsafe fn output<const N: usize>(&self, m: &[f32], b: usize, out: *mut f32) {
        let lo = _mm512_set_epi32(23, 7, 22, 6, 21, 5, 20, 4, 19, 3, 18, 2, 17, 1, 16, 0);
        let hi = _mm512_set_epi32(31, 15, 30, 14, 29, 13, 28, 12, 27, 11, 26, 10, 25, 9, 24, 8);
        let oc_n = (self.p.out_c - b * OCB).min(OCB);
        let at = |xi: usize, j: usize, n: usize| {
            // SAFETY: inside m.
            unsafe { _mm512_loadu_ps(m.as_ptr().add(((xi * OCB + j) * NT + n) * LANES)) }
        };
        for j in 0..oc_n {
            let o = b * OCB + j;
            let bias = _mm512_set1_ps(self.p.bias[o]);
            for n in 0..N {
                // Aᵀ = [[1, 1, 1, 0], [0, 1, −1, −1]], first down the rows of M, then along them.
                let mut pr = [[_mm512_setzero_ps(); 4]; 2];
                for c in 0..4 {
                    let (m0, m1, m2, m3) = (at(c, j, n), at(4 + c, j, n), at(8 + c, j, n), at(12 + c, j, n));
                    pr[0][c] = _mm512_add_ps(_mm512_add_ps(m0, m1), m2);
                    pr[1][c] = _mm512_sub_ps(_mm512_sub_ps(m1, m2), m3);
                }
                let ox0 = self.rect.x0 + 2 * LANES * (self.v0 + n);
                for (r, row) in pr.iter().enumerate() {
                    let oy = self.rect.y0 + 2 * self.ty + r;
                    if oy >= self.rect.y1 {
                        break;
                    }
                    let y0 = _mm512_add_ps(_mm512_add_ps(_mm512_add_ps(row[0], row[1]), row[2]), bias);
                    let y1 = _mm512_add_ps(_mm512_sub_ps(_mm512_sub_ps(row[1], row[2]), row[3]), bias);
                    for (half, idx) in [lo, hi].into_iter().enumerate() {
                        let ox = ox0 + half * LANES;
                        if ox >= self.rect.x1 {
                            break;
                        }
                        let cnt = (self.rect.x1 - ox).min(LANES);
                        let mask: __mmask16 = if cnt == LANES { 0xffff } else { (1u16 << cnt) - 1 };
                        let mut y = _mm512_permutex2var_ps(y0, idx, y1);
                        let pos = (o * self.oh + oy) * self.ow + ox;
                        if let Some(r) = self.res {
                            // SAFETY: the residual has the output's shape.
                            y = _mm512_add_ps(y, unsafe { _mm512_maskz_loadu_ps(mask, r.add(pos)) });
                        }
                        // SAFETY: (o, oy, ox..ox+cnt) is inside the output, and only this task writes it.
                        unsafe { _mm512_mask_storeu_ps(out.add(pos), mask, self.act.vec(y)) };
                    }
                }
            }
        }
    }
}
