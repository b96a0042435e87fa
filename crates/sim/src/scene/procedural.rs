//! Procedural scenes: a textured, weakly polarized background, an optional Rayleigh sky, and objects
//! (matte, dielectric spheres with Fresnel specular and diffuse polarization, planar windows reflecting
//! the sky, rotating polarizers) moving in the image, seen by a camera that may pan, roll or shake.

use super::{Camera, Rect, Scene};
use crate::physics::{diffuse_dolp, rayleigh_dolp, specular_dolp, specular_reflectance};
use polfuse_io::Stokes;
use std::f64::consts::FRAC_PI_2;

/// A deterministic value-noise texture: two octaves of smoothly interpolated lattice noise (integer
/// hashing, no trigonometry), `base·(1 + contrast·n)` with n in [−1, 1].
#[derive(Debug, Clone, PartialEq)]
pub struct Texture {
    /// Mean radiance (1.0: APS full scale).
    pub base: f64,
    /// Relative amplitude of the noise.
    pub contrast: f64,
    /// Lattice spacing of the coarse octave, px.
    pub scale_px: f64,
    /// Seed of the lattice.
    pub seed: u64,
}

#[inline]
fn lattice(seed: u64, i: i64, j: i64) -> f64 {
    let mut h = seed ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (j as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    h ^= h >> 33;
    h = h.wrapping_mul(0xFF51_AFD7_ED55_8CCD);
    h ^= h >> 33;
    (h >> 11) as f64 * (2.0 / (1u64 << 53) as f64) - 1.0
}

/// Smooth lattice noise in [−1, 1] at (x, y) in lattice units.
#[inline]
pub fn value_noise(seed: u64, x: f64, y: f64) -> f64 {
    // Integer floor by truncation (f64::floor is a libm call on baseline x86-64).
    let floor = |v: f64| {
        let t = v as i64;
        if (t as f64) > v {
            t - 1
        } else {
            t
        }
    };
    let (i, j) = (floor(x), floor(y));
    let (fx, fy) = (i as f64, j as f64);
    let (u, v) = (x - fx, y - fy);
    let (su, sv) = (u * u * (3.0 - 2.0 * u), v * v * (3.0 - 2.0 * v));
    let a = lattice(seed, i, j) + su * (lattice(seed, i + 1, j) - lattice(seed, i, j));
    let b = lattice(seed, i, j + 1) + su * (lattice(seed, i + 1, j + 1) - lattice(seed, i, j + 1));
    a + sv * (b - a)
}

impl Texture {
    /// A texture with features around `scale_px`.
    pub fn new(base: f64, contrast: f64, scale_px: f64, seed: u64) -> Self {
        Self {
            base,
            contrast,
            scale_px,
            seed,
        }
    }

    /// The texture's radiance at scene position (x, y).
    pub fn at(&self, x: f64, y: f64) -> f64 {
        let k = 1.0 / self.scale_px;
        let n = 0.65 * value_noise(self.seed, x * k, y * k)
            + 0.35 * value_noise(self.seed ^ 0x5555, x * k * 3.1, y * k * 3.1);
        self.base * (1.0 + self.contrast * n).max(0.0)
    }
}

/// Surface models.
#[derive(Debug, Clone, PartialEq)]
pub enum Material {
    /// Unpolarized Lambertian albedo.
    Matte {
        /// Radiance (1.0: APS full scale).
        intensity: f64,
    },
    /// A dielectric sphere of index `n`: diffuse polarization from the Lambertian part and Fresnel
    /// specular reflection of a uniform environment of brightness `specular`.
    Sphere {
        /// Diffuse radiance.
        intensity: f64,
        /// Refractive index.
        n: f64,
        /// Brightness of the environment it reflects.
        specular: f64,
    },
    /// A flat window at incidence `incidence` (rad) with the projected normal at azimuth `normal_azimuth`,
    /// reflecting a sky of brightness `sky` over a dim interior `interior`.
    Window {
        /// Radiance of the interior seen through it.
        interior: f64,
        /// Brightness of the sky it reflects.
        sky: f64,
        /// Refractive index of the glass.
        n: f64,
        /// Incidence, rad.
        incidence: f64,
        /// Azimuth of the projected normal, rad.
        normal_azimuth: f64,
    },
    /// A linear polarizer in front of a diffuse source: AoLP `aolp0 + omega·t`.
    Polarizer {
        /// Radiance.
        intensity: f64,
        /// DoLP.
        dolp: f64,
        /// AoLP at t = 0, rad.
        aolp0: f64,
        /// Rotation rate of the AoLP, rad/s.
        omega: f64,
    },
}

/// Object outlines.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// A disk.
    Disk {
        /// Radius, scene px.
        radius: f64,
    },
    /// A rectangle.
    Rect {
        /// Half its width, scene px.
        half_w: f64,
        /// Half its height, scene px.
        half_h: f64,
    },
}

impl Shape {
    fn half_extent(&self) -> (f64, f64) {
        match *self {
            Shape::Disk { radius } => (radius, radius),
            Shape::Rect { half_w, half_h } => (half_w, half_h),
        }
    }
}

/// A moving object: centre `pos0 + velocity·t` (scene px, px/s), scaled by `1 + growth·t` (motion in
/// depth: > 0 approaching, < 0 receding; never below 5 % of its size).
#[derive(Debug, Clone, PartialEq)]
pub struct Object {
    /// Its outline.
    pub shape: Shape,
    /// Its surface.
    pub material: Material,
    /// Centre at t = 0, scene px.
    pub pos0: (f64, f64),
    /// Velocity, scene px/s.
    pub velocity: (f64, f64),
    /// Relative growth per second (motion in depth).
    pub growth: f64,
}

impl Object {
    /// An object at rest in depth.
    pub fn new(shape: Shape, material: Material, pos0: (f64, f64), velocity: (f64, f64)) -> Self {
        Self {
            shape,
            material,
            pos0,
            velocity,
            growth: 0.0,
        }
    }

    fn center(&self, t: f64) -> (f64, f64) {
        (self.pos0.0 + self.velocity.0 * t, self.pos0.1 + self.velocity.1 * t)
    }

    fn scale(&self, t: f64) -> f64 {
        (1.0 + self.growth * t).max(0.05)
    }

    /// Local offset from the centre if (x, y) lies on the object at `t`.
    fn hit(&self, x: f64, y: f64, t: f64) -> Option<(f64, f64)> {
        let (cx, cy) = self.center(t);
        // Local coordinates in the object's own size (so shading follows the object as it scales).
        let k = self.scale(t);
        let (dx, dy) = ((x - cx) / k, (y - cy) / k);
        let inside = match self.shape {
            Shape::Disk { radius } => dx * dx + dy * dy < radius * radius,
            Shape::Rect { half_w, half_h } => dx.abs() < half_w && dy.abs() < half_h,
        };
        inside.then_some((dx, dy))
    }

    fn bounds(&self, t0: f64, t1: f64) -> Rect {
        let k = self.scale(t0).max(self.scale(t1));
        let (hw, hh) = self.shape.half_extent();
        let (hw, hh) = (hw * k, hh * k);
        let (a, b) = (self.center(t0), self.center(t1));
        Rect {
            x0: a.0.min(b.0) - hw,
            y0: a.1.min(b.1) - hh,
            x1: a.0.max(b.0) + hw,
            y1: a.1.max(b.1) + hh,
        }
    }

    fn is_dynamic(&self) -> bool {
        self.velocity != (0.0, 0.0)
            || self.growth != 0.0
            || matches!(self.material, Material::Polarizer { omega, .. } if omega != 0.0)
    }

    fn stokes(&self, dx: f64, dy: f64, t: f64) -> Stokes {
        match self.material {
            Material::Matte { intensity } => Stokes::from_polarization(intensity, 0.0, 0.0),
            Material::Polarizer {
                intensity,
                dolp,
                aolp0,
                omega,
            } => Stokes::from_polarization(intensity, aolp0 + omega * t, dolp),
            Material::Sphere { intensity, n, specular } => {
                // A sphere on a disk; on a rectangle, a horizontal cylinder (a car body): the normal tilts
                // with the vertical offset and points up or down in the image.
                let (r, azimuth) = match self.shape {
                    Shape::Disk { radius } => (((dx * dx + dy * dy).sqrt() / radius).min(0.999), (-dy).atan2(dx)),
                    Shape::Rect { half_h, .. } => (
                        (dy.abs() / half_h).min(0.999),
                        if dy < 0.0 { FRAC_PI_2 } else { -FRAC_PI_2 },
                    ),
                };
                let theta = r.asin();
                let diffuse = Stokes::from_polarization(intensity * theta.cos(), azimuth, diffuse_dolp(theta, n));
                let spec = Stokes::from_polarization(
                    specular * specular_reflectance(theta, n),
                    azimuth + FRAC_PI_2,
                    specular_dolp(theta, n),
                );
                diffuse + spec
            }
            Material::Window {
                interior,
                sky,
                n,
                incidence,
                normal_azimuth,
            } => {
                let spec = Stokes::from_polarization(
                    sky * specular_reflectance(incidence, n),
                    normal_azimuth + FRAC_PI_2,
                    specular_dolp(incidence, n),
                );
                Stokes::from_polarization(interior, 0.0, 0.0) + spec
            }
        }
    }
}

/// A Rayleigh sky above `horizon_y` (scene rows): DoLP from the scattering angle, which runs from
/// `gamma_left` to `gamma_right` across the width, AoLP perpendicular to the sun's azimuth.
#[derive(Debug, Clone, PartialEq)]
pub struct Sky {
    /// Scene row of the horizon.
    pub horizon_y: f64,
    /// Radiance at the top, falling by 30 % toward the horizon.
    pub brightness: f64,
    /// The largest DoLP (at a 90° scattering angle).
    pub p_max: f64,
    /// Scattering angle at the left edge, rad.
    pub gamma_left: f64,
    /// Scattering angle at the right edge, rad.
    pub gamma_right: f64,
    /// Scene width the angle runs across.
    pub width: f64,
    /// Sun azimuth, rad (the AoLP is perpendicular to it).
    pub sun_azimuth: f64,
}

/// A wet road below `top_y` (scene rows): the asphalt texture plus the sky's Fresnel reflection off
/// water (index `n`), at an incidence that falls from `grazing` at the top edge to `near` at the bottom
/// row `bottom_y`. The road is horizontal, so the glare is polarized horizontally (AoLP 0).
#[derive(Debug, Clone, PartialEq)]
pub struct Road {
    /// Scene row where the road starts.
    pub top_y: f64,
    /// Scene row of its near edge.
    pub bottom_y: f64,
    /// Radiance of the asphalt (its texture scaled to it).
    pub asphalt: f64,
    /// Radiance of the sky the water reflects.
    pub sky: f64,
    /// Share of the reflection that the wet surface gives (0: dry).
    pub wetness: f64,
    /// Refractive index of the water.
    pub n: f64,
    /// Incidence at the top edge, rad.
    pub grazing: f64,
    /// Incidence at the near edge, rad.
    pub near: f64,
}

/// See the module documentation.
#[derive(Debug, Clone, PartialEq)]
pub struct ProceduralScene {
    /// The background texture (unpolarized but for `background_dolp`).
    pub background: Texture,
    /// Weak diffuse polarization of the background: DoLP and an AoLP that varies slowly with position.
    pub background_dolp: f64,
    /// A bright region (HDR presets): rectangle and brightness.
    pub glare: Option<(Rect, f64)>,
    /// A polarized sky, when there is one.
    pub sky: Option<Sky>,
    /// A wet road, when there is one.
    pub road: Option<Road>,
    /// Moving objects, back to front (a later one hides an earlier one).
    pub objects: Vec<Object>,
    /// The camera's motion.
    pub camera: Camera,
    /// Image size, for speed bounds.
    pub size: (f64, f64),
}

impl ProceduralScene {
    fn scene_stokes(&self, x: f64, y: f64, t: f64) -> Stokes {
        for o in self.objects.iter().rev() {
            if let Some((dx, dy)) = o.hit(x, y, t) {
                return o.stokes(dx, dy, t);
            }
        }
        if let Some(sky) = &self.sky {
            if y < sky.horizon_y {
                let f = (x / sky.width).clamp(0.0, 1.0);
                let gamma = sky.gamma_left + f * (sky.gamma_right - sky.gamma_left);
                return Stokes::from_polarization(
                    sky.brightness * (1.0 - 0.3 * y / sky.horizon_y.max(1.0)),
                    sky.sun_azimuth + FRAC_PI_2,
                    rayleigh_dolp(gamma, sky.p_max),
                );
            }
        }
        if let Some(road) = &self.road {
            if y >= road.top_y {
                let f = ((y - road.top_y) / (road.bottom_y - road.top_y).max(1.0)).clamp(0.0, 1.0);
                let theta = road.grazing + f * (road.near - road.grazing);
                let glare = Stokes::from_polarization(
                    road.wetness * road.sky * specular_reflectance(theta, road.n),
                    0.0,
                    specular_dolp(theta, road.n),
                );
                return Stokes::from_polarization(
                    road.asphalt * self.background.at(x, y) / self.background.base.max(1e-12),
                    0.0,
                    0.0,
                ) + glare;
            }
        }
        if let Some((r, b)) = &self.glare {
            if r.contains(x, y, 0.0) {
                return Stokes::from_polarization(*b, 0.0, 0.0);
            }
        }
        // Weak diffuse polarization with a slowly varying direction, built directly as Stokes.
        let i = self.background.at(x, y);
        let seed = self.background.seed ^ 0xA0A0;
        let (u, v) = (
            value_noise(seed, x / 90.0, y / 90.0),
            value_noise(seed ^ 1, x / 90.0, y / 90.0),
        );
        let norm = (u * u + v * v).sqrt().max(1e-9);
        let p = self.background_dolp * 2.0 * i;
        Stokes {
            s0: 2.0 * i,
            s1: p * u / norm,
            s2: p * v / norm,
        }
    }
}

impl Scene for ProceduralScene {
    fn stokes(&self, x: f64, y: f64, t: f64) -> Stokes {
        let (sx, sy) = self.camera.to_scene(x, y, t);
        self.camera.to_image_stokes(self.scene_stokes(sx, sy, t), t)
    }

    fn changing(&self, t0: f64, t1: f64) -> Option<Vec<Rect>> {
        if !self.camera.is_still_during(t0, t1) {
            return None;
        }
        Some(
            self.objects
                .iter()
                .filter(|o| o.is_dynamic())
                .map(|o| o.bounds(t0, t1))
                .collect(),
        )
    }

    fn max_speed(&self, t: f64) -> f64 {
        let objects = self
            .objects
            .iter()
            .map(|o| {
                let (hw, hh) = o.shape.half_extent();
                o.velocity.0.hypot(o.velocity.1) + o.growth.abs() * hw.max(hh) * 2.0
            })
            .fold(0.0, f64::max);
        let spin = self
            .objects
            .iter()
            .map(|o| match (o.material.clone(), o.shape) {
                (Material::Polarizer { omega, .. }, s) => omega.abs() * s.half_extent().0.max(s.half_extent().1),
                _ => 0.0,
            })
            .fold(0.0, f64::max);
        objects.max(spin) + self.camera.speed_at(t, 0.5 * self.size.0.hypot(self.size.1))
    }
}
