//! Deterministic random numbers for the sensor models: one xorshift stream per purpose, derived from the
//! seed, with uniform, normal (Box–Muller) and Poisson (Knuth below a mean of 30, normal above) draws.

use polfuse_io::testing::XorShift;

/// A seeded stream.
#[derive(Debug, Clone)]
pub struct Rng {
    x: XorShift,
    spare: Option<f64>,
}

impl Rng {
    /// Stream `purpose` of `seed`.
    pub fn new(seed: u64, purpose: u64) -> Self {
        let mut x = XorShift::new(seed ^ purpose.wrapping_mul(0xD1B5_4A32_D192_ED03));
        for _ in 0..4 {
            x.next_u64();
        }
        Self { x, spare: None }
    }

    /// Uniform in [0, 1).
    #[inline]
    pub fn uniform(&mut self) -> f64 {
        (self.x.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform integer in 0..n.
    #[inline]
    pub fn below(&mut self, n: u64) -> u64 {
        self.x.below(n)
    }

    /// Standard normal.
    pub fn normal(&mut self) -> f64 {
        if let Some(s) = self.spare.take() {
            return s;
        }
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (2.0 * std::f64::consts::PI * u2).sin_cos();
        self.spare = Some(r * s);
        r * c
    }

    /// Poisson with mean `m` (≥ 0).
    pub fn poisson(&mut self, m: f64) -> u64 {
        // Also catches NaN.
        if m.is_nan() || m <= 0.0 {
            return 0;
        }
        if m < 30.0 {
            let l = (-m).exp();
            let (mut k, mut p) = (0u64, 1.0);
            loop {
                p *= self.uniform();
                if p <= l {
                    return k;
                }
                k += 1;
            }
        }
        (m + m.sqrt() * self.normal()).round().max(0.0) as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moments() {
        let mut r = Rng::new(1, 2);
        let n = 200_000;
        let (mut s, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let v = r.normal();
            s += v;
            s2 += v * v;
        }
        assert!((s / n as f64).abs() < 0.01 && (s2 / n as f64 - 1.0).abs() < 0.02);
        for m in [0.5, 4.0, 100.0] {
            let mean = (0..50_000).map(|_| r.poisson(m) as f64).sum::<f64>() / 50_000.0;
            assert!((mean / m - 1.0).abs() < 0.03, "{m}: {mean}");
        }
    }
}
