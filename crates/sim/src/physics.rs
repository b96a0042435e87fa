//! Polarization physics for procedural scenes: Fresnel reflection and transmission off dielectrics,
//! the specular and diffuse degrees of polarization, and the Rayleigh sky. See `simulation.md` §1.
//!
//! Angles are radians. θ is the incidence (or emission) angle against the surface normal, n the relative
//! refractive index. AoLP of specular reflection is perpendicular to the plane of incidence (φ = α_n + π/2,
//! α_n the image azimuth of the projected normal), of diffuse reflection parallel to it (φ = α_n).

/// Fresnel amplitude coefficients (r_s, r_p) for incidence angle `theta` and index `n`.
pub fn fresnel_r(theta: f64, n: f64) -> (f64, f64) {
    let (s, c) = theta.sin_cos();
    let ct = (1.0 - (s / n).powi(2)).max(0.0).sqrt();
    let rs = (c - n * ct) / (c + n * ct);
    let rp = (n * c - ct) / (n * c + ct);
    (rs, rp)
}

/// Degree of polarization of specular reflection, (R_s − R_p)/(R_s + R_p).
pub fn specular_dolp(theta: f64, n: f64) -> f64 {
    let (rs, rp) = fresnel_r(theta, n);
    let (a, b) = (rs * rs, rp * rp);
    if a + b <= 0.0 {
        return 0.0;
    }
    ((a - b) / (a + b)).clamp(0.0, 1.0)
}

/// Mean specular reflectance (R_s + R_p)/2.
pub fn specular_reflectance(theta: f64, n: f64) -> f64 {
    let (rs, rp) = fresnel_r(theta, n);
    0.5 * (rs * rs + rp * rp)
}

/// Closed form of the specular DoLP: 2 sin²θ cos θ √(n² − sin²θ) / (n² − sin²θ − n² sin²θ + 2 sin⁴θ).
pub fn specular_dolp_closed(theta: f64, n: f64) -> f64 {
    let s2 = theta.sin().powi(2);
    let num = 2.0 * s2 * theta.cos() * (n * n - s2).sqrt();
    let den = n * n - s2 - n * n * s2 + 2.0 * s2 * s2;
    if den <= 0.0 {
        1.0
    } else {
        (num / den).clamp(0.0, 1.0)
    }
}

/// Degree of polarization of diffuse reflection (Atkinson & Hancock 2006), (T_p − T_s)/(T_p + T_s).
pub fn diffuse_dolp(theta: f64, n: f64) -> f64 {
    let s2 = theta.sin().powi(2);
    let num = (n - 1.0 / n).powi(2) * s2;
    let den = 2.0 + 2.0 * n * n - (n + 1.0 / n).powi(2) * s2 + 4.0 * theta.cos() * (n * n - s2).sqrt();
    (num / den).clamp(0.0, 1.0)
}

/// Brewster's angle, atan(n).
pub fn brewster(n: f64) -> f64 {
    n.atan()
}

/// Rayleigh sky DoLP at scattering angle γ (view ray to sun): p_max·sin²γ / (1 + cos²γ).
pub fn rayleigh_dolp(gamma: f64, p_max: f64) -> f64 {
    let (s, c) = gamma.sin_cos();
    (p_max * s * s / (1.0 + c * c)).clamp(0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_the_verified_table_for_n_1_5() {
        // simulation.md §1 (verified): θ → p_spec, p_diff.
        let rows = [
            (10.0, 0.041, 0.002),
            (30.0, 0.392, 0.017),
            (45.0, 0.831, 0.044),
            (56.31, 1.000, 0.080),
            (70.0, 0.752, 0.155),
            (85.0, 0.195, 0.309),
        ];
        for (deg, ps, pd) in rows {
            let t = f64::to_radians(deg);
            assert!(
                (specular_dolp(t, 1.5) - ps).abs() < 1e-3,
                "{deg}: {}",
                specular_dolp(t, 1.5)
            );
            assert!(
                (specular_dolp_closed(t, 1.5) - specular_dolp(t, 1.5)).abs() < 1e-9,
                "{deg}"
            );
            assert!(
                (diffuse_dolp(t, 1.5) - pd).abs() < 1e-3,
                "{deg}: {}",
                diffuse_dolp(t, 1.5)
            );
        }
        assert!((brewster(1.5).to_degrees() - 56.31).abs() < 0.01);
    }

    #[test]
    fn rayleigh_check_values() {
        for (deg, p) in [(0.0, 0.0), (30.0, 0.14), (60.0, 0.60), (90.0, 1.0)] {
            assert!((rayleigh_dolp(f64::to_radians(deg), 1.0) - p).abs() < 0.005, "{deg}");
        }
    }
}
