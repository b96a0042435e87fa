//! Activations: ReLU, sigmoid and tanh, on slices and (for the direct convolution's epilogue) on AVX-512
//! vectors. The vector exp reduces x = n·ln 2 + r with |r| ≤ ln 2 / 2, evaluates a degree-6 polynomial
//! for e^r (relative error below 2e-7 on that range) and scales by 2^n with `vscalefps`, which gives 0
//! and +inf at the ends of the range instead of wrapping. sigmoid(x) = 1 / (1 + e^−x) and
//! tanh(x) = sign(x)·(1 − 2 / (e^{2|x|} + 1)) then have absolute errors of a few 1e-8. The AVX2 versions
//! (8 lanes) use the same reduction and polynomial, clamp x to [−87, 88] and build 2^n in the exponent
//! bits; below −87 e^x is then 1.6e-38 instead of less, which changes neither sigmoid nor tanh.

use super::Isa;
#[cfg(target_arch = "x86_64")]
use std::arch::x86_64::*;

/// ln 2 in two parts for the reduction r = x − n·ln 2 (Cody–Waite), shared by both vector widths.
#[cfg(target_arch = "x86_64")]
const LN2_HI: f32 = 0.693_145_75;
#[cfg(target_arch = "x86_64")]
const LN2_LO: f32 = 1.428_606_8e-6;
/// The degree-6 Taylor polynomial of e^r, highest coefficient first (Horner).
#[cfg(target_arch = "x86_64")]
const EXP_POLY: [f32; 7] = [1.0 / 720.0, 1.0 / 120.0, 1.0 / 24.0, 1.0 / 6.0, 0.5, 1.0, 1.0];

/// An activation applied to a layer's output.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Act {
    /// The identity.
    None,
    /// max(0, x).
    Relu,
    /// 1 / (1 + e^−x).
    Sigmoid,
    /// tanh(x).
    Tanh,
}

impl Act {
    /// Applies the activation to every element of `x`, with `isa`'s vector code (libm's functions on
    /// the portable path).
    pub fn apply(self, isa: Isa, x: &mut [f32]) {
        if self == Act::None {
            return;
        }
        #[cfg(target_arch = "x86_64")]
        match isa {
            Isa::Avx512 if Isa::Avx512.is_available() => {
                // SAFETY: AVX-512F is present (checked on the line above, a cached detection).
                unsafe { apply_avx512(self, x) };
                return;
            }
            Isa::Avx2 if Isa::Avx2.is_available() => {
                // SAFETY: AVX2 and FMA are present (checked on the line above).
                unsafe { apply_avx2(self, x) };
                return;
            }
            _ => {}
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = isa;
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
    pub fn apply_par(self, isa: Isa, x: &mut [f32]) {
        use rayon::prelude::*;
        if self != Act::None {
            x.par_chunks_mut(1 << 14).for_each(|c| self.apply(isa, c));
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

/// The activation of one AVX2 vector.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
pub(crate) fn vec256(act: Act, x: __m256) -> __m256 {
    match act {
        Act::None => x,
        Act::Relu => _mm256_max_ps(x, _mm256_setzero_ps()),
        Act::Sigmoid => {
            let one = _mm256_set1_ps(1.0);
            _mm256_div_ps(one, _mm256_add_ps(one, exp256(_mm256_sub_ps(_mm256_setzero_ps(), x))))
        }
        Act::Tanh => {
            let sign = _mm256_set1_ps(-0.0);
            let ax = _mm256_andnot_ps(sign, x);
            let e = exp256(_mm256_add_ps(ax, ax));
            let one = _mm256_set1_ps(1.0);
            let t = _mm256_sub_ps(one, _mm256_div_ps(_mm256_set1_ps(2.0), _mm256_add_ps(e, one)));
            _mm256_or_ps(t, _mm256_and_ps(sign, x))
        }
    }
}

/// e^x for every lane of an AVX2 vector, x clamped to [−87, 88].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
pub(crate) fn exp256(x: __m256) -> __m256 {
    let x = _mm256_max_ps(_mm256_min_ps(x, _mm256_set1_ps(88.0)), _mm256_set1_ps(-87.0));
    let n = _mm256_round_ps::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(_mm256_mul_ps(
        x,
        _mm256_set1_ps(std::f32::consts::LOG2_E),
    ));
    let r = _mm256_fnmadd_ps(n, _mm256_set1_ps(LN2_HI), x);
    let r = _mm256_fnmadd_ps(n, _mm256_set1_ps(LN2_LO), r);
    let mut p = _mm256_set1_ps(EXP_POLY[0]);
    for c in &EXP_POLY[1..] {
        p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(*c));
    }
    // 2^n for n in [−126, 127], in the exponent field.
    let bits = _mm256_slli_epi32::<23>(_mm256_add_epi32(_mm256_cvtps_epi32(n), _mm256_set1_epi32(127)));
    _mm256_mul_ps(p, _mm256_castsi256_ps(bits))
}

/// # Safety
/// The CPU must have AVX2 and FMA. Every load and store stays inside `x` (whole chunks, then a copy
/// of the tail through a local buffer).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn apply_avx2(act: Act, x: &mut [f32]) {
    let mut chunks = x.chunks_exact_mut(8);
    for c in &mut chunks {
        // SAFETY: c has 8 elements.
        unsafe {
            let v = _mm256_loadu_ps(c.as_ptr());
            _mm256_storeu_ps(c.as_mut_ptr(), vec256(act, v));
        }
    }
    for v in chunks.into_remainder() {
        let mut buf = [0.0f32; 8];
        buf[0] = *v;
        // SAFETY: buf has 8 elements.
        unsafe {
            let y = vec256(act, _mm256_loadu_ps(buf.as_ptr()));
            _mm256_storeu_ps(buf.as_mut_ptr(), y);
        }
        *v = buf[0];
    }
}

/// # Safety
/// The CPU must have AVX-512F. Every load and store stays inside `x` (whole chunks, then the tail
/// under a mask).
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
    let r = _mm512_fnmadd_ps(n, _mm512_set1_ps(LN2_HI), x);
    let r = _mm512_fnmadd_ps(n, _mm512_set1_ps(LN2_LO), r);
    let mut p = _mm512_set1_ps(EXP_POLY[0]);
    for c in &EXP_POLY[1..] {
        p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(*c));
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

    /// Checks `apply` (one vector path's activations) and `exp` (its exp of one value) against libm:
    /// sigmoid within 1e-7, tanh within 2e-7, ReLU exactly, on ±200 in steps of 1e-3 and `extra`;
    /// exp to a relative 4e-7 on −87..88.
    fn check_against_libm(apply: impl Fn(Act, &mut [f32]), exp: impl Fn(f32) -> f32, extra: &[f32]) {
        let xs: Vec<f32> = (-200_000..=200_000)
            .map(|i| i as f32 * 1e-3)
            .chain(extra.iter().copied())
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
            apply(act, &mut y);
            for (&x, &y) in xs.iter().zip(&y) {
                let want = f(x as f64);
                assert!((y as f64 - want).abs() <= tol, "{act:?}({x}) = {y}, want {want}");
            }
        }
        for x in (-870..=880).map(|i| i as f32 * 0.1) {
            let (e, want) = (exp(x), (x as f64).exp());
            assert!(((e as f64 - want) / want).abs() < 4e-7, "exp({x}) = {e}, want {want}");
        }
    }

    #[test]
    fn avx2_activations_match_libm() {
        if !Isa::Avx2.is_available() {
            eprintln!("NOTE: no AVX2 here; nothing to check");
            return;
        }
        check_against_libm(
            |act, y| act.apply(Isa::Avx2, y),
            // SAFETY: AVX2 and FMA checked above; the store fills the local 8-lane array.
            |x| unsafe {
                let mut out = [0.0f32; 8];
                _mm256_storeu_ps(out.as_mut_ptr(), exp256(_mm256_set1_ps(x)));
                out[0]
            },
            &[f32::MAX, -f32::MAX, 87.5, -87.5, 1e-30, -1e-30],
        );
    }

    #[test]
    fn vector_activations_match_libm() {
        if !Isa::Avx512.is_available() {
            eprintln!("NOTE: no AVX-512 here; the scalar path is libm itself");
            return;
        }
        // SAFETY: AVX-512F checked above.
        check_against_libm(
            |act, y| act.apply(Isa::Avx512, y),
            |x| unsafe {
                let mut out = [0.0f32; 16];
                _mm512_storeu_ps(out.as_mut_ptr(), exp(_mm512_set1_ps(x)));
                out[0]
            },
            &[f32::MAX, -f32::MAX],
        );
    }
}
