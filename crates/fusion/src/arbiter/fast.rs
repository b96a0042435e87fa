//! Branch-free f32 elementary functions for the arbiter's per-macro-pixel passes, written so that
//! loops over slices of them vectorise (no calls into libm, selects instead of branches). Each is
//! within a few f32 ulps of the correctly rounded value on the domain the arbiter uses (checked against
//! the standard library in the tests below), which is far below the 1/255 steps of the data it blends.

use std::f32::consts::{FRAC_PI_2, FRAC_PI_4, LN_2, LOG2_E, PI};

/// x rounded to an integer (ties to even) for |x| < 2²²: adding and taking away 1.5·2²³ leaves no
/// fraction bits. `f32::round` is a call into libm on x86-64 without SSE4.1 (the default target), which
/// keeps the loops that use it from vectorising.
#[inline(always)]
pub fn round(x: f32) -> f32 {
    const MAGIC: f32 = 12_582_912.0;
    (x + MAGIC) - MAGIC
}

/// exp(x); 0 below −87, about 1.7e38 above 88, NaN stays NaN.
#[inline(always)]
pub fn exp(x: f32) -> f32 {
    let x = x.clamp(-87.0, 88.0);
    let n = round(x * LOG2_E);
    // Cody–Waite: ln 2 = LN2_HI + LN2_LO, LN2_HI exact in f32 with trailing zeros.
    let r = x - n * 0.693_359_4 + n * 2.121_944_4e-4;
    let p = 1.987_569_1e-4;
    let p = p * r + 1.398_199_9e-3;
    let p = p * r + 8.333_452e-3;
    let p = p * r + 4.166_579_6e-2;
    let p = p * r + 0.166_666_66;
    let p = p * r + 0.5;
    let e = p * r * r + r + 1.0;
    // 2^n from the exponent bits; n is in [−126, 127] after the clamp.
    e * f32::from_bits(((n as i32 + 127) as u32) << 23)
}

/// ln(x) for normal positive x (what the arbiter gives it: intensities offset by 1/255, activities
/// ≥ 1); −87.3 at 0 and below, like ln of the smallest normal.
#[inline(always)]
pub fn ln(x: f32) -> f32 {
    let x = x.max(f32::MIN_POSITIVE);
    let bits = x.to_bits();
    // x = 2^e · m with m in [√½, √2).
    let mut e = ((bits >> 23) & 0xff) as i32 - 127;
    let mut m = f32::from_bits((bits & 0x007f_ffff) | 0x3f80_0000);
    let big = m > std::f32::consts::SQRT_2;
    m = if big { m * 0.5 } else { m };
    e += big as i32;
    let f = m - 1.0;
    let z = f * f;
    // Cephes logf's minimax polynomial for ln(1 + f) − f + f²/2.
    let p = 7.037_683_6e-2;
    let p = p * f - 1.151_461e-1;
    let p = p * f + 1.167_699_9e-1;
    let p = p * f - 1.242_014_1e-1;
    let p = p * f + 1.424_932_3e-1;
    let p = p * f - 1.666_805_8e-1;
    let p = p * f + 2.000_071_5e-1;
    let p = p * f - 2.499_999_4e-1;
    let p = p * f + 3.333_333e-1;
    let y = p * f * z - 0.5 * z;
    e as f32 * LN_2 + (f + y)
}

/// (sin x, cos x) for |x| ≤ 4π (the arbiter's x = 2·AoLP lies in [−π, π]).
#[inline(always)]
pub fn sin_cos(x: f32) -> (f32, f32) {
    let j = round(x * (2.0 / PI));
    // x − j·π/2 in three parts (Cephes' DP1..DP3 for π/2).
    let r = x - j * 1.570_312_5 - j * 4.837_513e-4 - j * 7.549_79e-8;
    let z = r * r;
    let s = ((-1.951_529_6e-4 * z + 8.332_161e-3) * z - 1.666_665_5e-1) * z * r + r;
    let c = ((2.443_315_7e-5 * z - 1.388_731_6e-3) * z + 4.166_664_6e-2) * z * z - 0.5 * z + 1.0;
    // Quadrant j mod 4: 0 (s, c), 1 (c, −s), 2 (−s, −c), 3 (−c, s).
    let q = (j as i32) & 3;
    let (a, b) = if q & 1 == 1 { (c, s) } else { (s, c) };
    let sn = if q & 2 != 0 { -a } else { a };
    let cs = if q == 1 || q == 2 { -b } else { b };
    (sn, cs)
}

/// atan2(y, x) in (−π, π]; 0 at the origin.
#[inline(always)]
pub fn atan2(y: f32, x: f32) -> f32 {
    let (ax, ay) = (x.abs(), y.abs());
    let (lo, hi) = (ax.min(ay), ax.max(ay));
    let t = if hi > 0.0 { lo / hi } else { 0.0 };
    // atan on [0, 1]: reduce to [0, tan(π/8)] with atan t = π/4 + atan((t − 1)/(t + 1)).
    let big = t > 0.414_213_57;
    let u = if big { (t - 1.0) / (t + 1.0) } else { t };
    let z = u * u;
    // Cephes atanf's polynomial on [−tan(π/8), tan(π/8)].
    let p = ((8.053_744_5e-2 * z - 1.387_768_6e-1) * z + 1.997_771_1e-1) * z - 3.333_295e-1;
    let a = p * z * u + u + if big { FRAC_PI_4 } else { 0.0 };
    let a = if ay > ax { FRAC_PI_2 - a } else { a };
    let a = if x < 0.0 { PI - a } else { a };
    if y < 0.0 {
        -a
    } else {
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ulps(a: f32, b: f32) -> f32 {
        ((a - b).abs() / b.abs().max(f32::MIN_POSITIVE)) / f32::EPSILON
    }

    #[test]
    fn round_gives_the_nearest_integer() {
        for (x, want) in [
            (0.4f32, 0.0f32),
            (0.6, 1.0),
            (-0.6, -1.0),
            (2.5, 2.0),
            (3.5, 4.0),
            (-1e5 - 0.7, -100_001.0),
            (4e6 + 0.3, 4e6),
        ] {
            assert_eq!(round(x), want, "{x}");
        }
    }

    #[test]
    fn exp_and_ln_match_the_standard_library() {
        let mut worst = (0.0f32, 0.0f32);
        for i in 0..200_001 {
            let x = -87.0 + 175.0 * i as f32 / 200_000.0;
            worst.0 = worst.0.max(ulps(exp(x), x.exp()));
            let y = 1e-6 * (1.0 + i as f32 * 0.37).powf(1.7);
            if y.is_finite() && y > 0.0 {
                let want = y.ln();
                let err = (ln(y) - want).abs() / want.abs().max(1.0);
                worst.1 = worst.1.max(err / f32::EPSILON);
            }
        }
        assert!(
            worst.0 < 4.0 && worst.1 < 4.0,
            "exp {} ulps, ln {} ulps",
            worst.0,
            worst.1
        );
        assert_eq!(exp(-200.0), exp(-87.0));
        assert!(exp(f32::NAN).is_nan());
        assert!((ln(0.0) - f32::MIN_POSITIVE.ln()).abs() < 1e-3);
    }

    #[test]
    fn sin_cos_and_atan2_match_the_standard_library() {
        let (mut es, mut ea) = (0.0f32, 0.0f32);
        for i in 0..200_001 {
            let x = -4.0 * PI + 8.0 * PI * i as f32 / 200_000.0;
            let (s, c) = sin_cos(x);
            es = es.max((s - x.sin()).abs()).max((c - x.cos()).abs());
            let (y, z) = (x.sin() * (1.0 + i as f32 % 7.0), x.cos() * 0.3);
            ea = ea.max((atan2(y, z) - y.atan2(z)).abs());
        }
        assert!(es < 4e-7 && ea < 5e-7, "sin/cos {es}, atan2 {ea}");
        assert_eq!(atan2(0.0, 0.0), 0.0);
        assert_eq!(atan2(0.0, -1.0), PI);
        assert_eq!(atan2(1.0, 0.0), FRAC_PI_2);
    }
}
