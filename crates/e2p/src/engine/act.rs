//! Activations: ReLU, sigmoid and tanh, on slices and (for the direct convolution's epilogue) on AVX-512
//! vectors. The vector exp reduces x = n·ln 2 + r with |r| ≤ ln 2 / 2, evaluates a degree-6 polynomial
//! for e^r (relative error below 2e-7 on that range) and scales by 2^n with `vscalefps`, which gives 0
//! and +inf at the ends of the range instead of wrapping. sigmoid(x) = 1 / (1 + e^−x) and
//! tanh(x) = sign(x)·(1 − 2 / (e^{2|x|} + 1)) then have absolute errors of a few 1e-8.

#[cfg(target_arch = "x86_64")]
use std::arch::x86_64::*;

/// An activation applied to a layer's output.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Act {
    None,
    Relu,
    Sigmoid,
    Tanh,
}

impl Act {
    /// Applies the activation to every element of `x`.
    pub fn apply(self, x: &mut [f32]) {
        if self == Act::None {
            return;
        }
        #[cfg(target_arch = "x86_64")]
        if super::direct::kernel() == super::direct::Kernel::Avx512 {
            // SAFETY: AVX-512F is present.
            unsafe { apply_avx512(self, x) };
            return;
        }
        {
            let f: fn(f32) -> f32 = match self {
                Act::None => |v| v,
                Act::Relu => |v| v.max(0.0),
                Act::Sigmoid => |v| 1.0 / (1.0 + (-v).exp()),
                Act::Tanh => f32::tanh,
            };
            x.iter_mut().for_each(|v| *v = f(*v));
        }
    }

    /// As `apply`, in parallel chunks.
    pub fn apply_par(self, x: &mut [f32]) {
        use rayon::prelude::*;
        if self != Act::None {
            x.par_chunks_mut(1 << 14).for_each(|c| self.apply(c));
        }
    }

    /// The activation of one vector.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    #[inline]
    pub(crate) fn vec(self, x: __m512) -> __m512 {
        match self {
            Act::None => x,
            Act::Relu => _mm512_max_ps(x, _mm512_setzero_ps()),
            Act::Sigmoid => sigmoid(x),
            Act::Tanh => tanh(x),
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn apply_avx512(act: Act, x: &mut [f32]) {
    let mut chunks = x.chunks_exact_mut(16);
    for c in &mut chunks {
        // SAFETY: c has 16 elements.
        unsafe {
            let v = _mm512_loadu_ps(c.as_ptr());
            _mm512_storeu_ps(c.as_mut_ptr(), act.vec(v));
        }
    }
    let rest = chunks.into_remainder();
    let mask: __mmask16 = ((1u32 << rest.len()) - 1) as u16;
    // SAFETY: the mask covers exactly the remaining elements.
    unsafe {
        let v = _mm512_maskz_loadu_ps(mask, rest.as_ptr());
        _mm512_mask_storeu_ps(rest.as_mut_ptr(), mask, act.vec(v));
    }
}

/// e^x for every lane (0 below −104, +inf above 88.7).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[inline]
pub(crate) fn exp(x: __m512) -> __m512 {
    let x = _mm512_max_ps(_mm512_min_ps(x, _mm512_set1_ps(100.0)), _mm512_set1_ps(-110.0));
    let n = _mm512_roundscale_ps::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(_mm512_mul_ps(
        x,
        _mm512_set1_ps(std::f32::consts::LOG2_E),
    ));
    // r = x − n·ln 2 in two parts (Cody–Waite).
    let r = _mm512_fnmadd_ps(n, _mm512_set1_ps(0.693_145_75), x);
    let r = _mm512_fnmadd_ps(n, _mm512_set1_ps(1.428_606_8e-6), r);
    let mut p = _mm512_set1_ps(1.0 / 720.0);
    for c in [1.0 / 120.0, 1.0 / 24.0, 1.0 / 6.0, 0.5, 1.0, 1.0] {
        p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(c));
    }
    _mm512_scalef_ps(p, n)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[inline]
fn sigmoid(x: __m512) -> __m512 {
    let one = _mm512_set1_ps(1.0);
    _mm512_div_ps(one, _mm512_add_ps(one, exp(_mm512_sub_ps(_mm512_setzero_ps(), x))))
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[inline]
fn tanh(x: __m512) -> __m512 {
    let sign = _mm512_set1_epi32(i32::MIN);
    let bits = _mm512_castps_si512(x);
    let ax = _mm512_castsi512_ps(_mm512_andnot_si512(sign, bits));
    let e = exp(_mm512_add_ps(ax, ax));
    let one = _mm512_set1_ps(1.0);
    let t = _mm512_sub_ps(one, _mm512_div_ps(_mm512_set1_ps(2.0), _mm512_add_ps(e, one)));
    _mm512_castsi512_ps(_mm512_or_si512(_mm512_castps_si512(t), _mm512_and_si512(sign, bits)))
}

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::*;

    #[test]
    fn vector_activations_match_libm() {
        if super::super::direct::kernel() != super::super::direct::Kernel::Avx512 {
            eprintln!("NOTE: no AVX-512 here; the scalar path is libm itself");
            return;
        }
        let xs: Vec<f32> = (-200_000..=200_000)
            .map(|i| i as f32 * 1e-3)
            .chain([f32::MAX, -f32::MAX])
            .collect();
        for (act, f, tol) in [
            (
                Act::Sigmoid,
                (|v: f64| 1.0 / (1.0 + (-v).exp())) as fn(f64) -> f64,
                1e-7,
            ),
            (Act::Tanh, f64::tanh, 2e-7),
            (Act::Relu, |v: f64| v.max(0.0), 0.0),
        ] {
            let mut y = xs.clone();
            act.apply(&mut y);
            for (&x, &y) in xs.iter().zip(&y) {
                let want = f(x as f64);
                assert!((y as f64 - want).abs() <= tol, "{act:?}({x}) = {y}, want {want}");
            }
        }
        // exp itself: relative error.
        let v: Vec<f32> = (-870..=880).map(|i| i as f32 * 0.1).collect();
        for c in v.chunks(16) {
            let mut buf = [0.0f32; 16];
            buf[..c.len()].copy_from_slice(c);
            // SAFETY: AVX-512F checked above.
            let e = unsafe {
                let mut out = [0.0f32; 16];
                _mm512_storeu_ps(out.as_mut_ptr(), exp(_mm512_loadu_ps(buf.as_ptr())));
                out
            };
            for (x, e) in buf.iter().zip(e).take(c.len()) {
                let want = (*x as f64).exp();
                assert!(((e as f64 - want) / want).abs() < 4e-7, "exp({x}) = {e}, want {want}");
            }
        }
    }
}
