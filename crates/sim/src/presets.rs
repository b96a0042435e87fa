//! Named, deterministic (per seed) scenes with their sensor settings, for tests, benchmarks and training.

use crate::aps::ApsConfig;
use crate::dvs::DvsConfig;
use crate::error::{Error, Result};
use crate::rng::Rng;
use crate::scene::image::ImageScene;
use crate::scene::procedural::{Material, Object, ProceduralScene, Road, Shape, Sky, Texture};
use crate::scene::{Camera, Rect, Scene};
use polfuse_io::{MosaicLayout, SensorGeometry};
use std::f64::consts::{FRAC_PI_2, PI};
use std::path::Path;

/// A scene with the sensor settings it is meant to be seen with.
pub struct Preset {
    /// The preset's name (`slow-pan`, ...).
    pub name: String,
    /// One line on what it shows.
    pub description: &'static str,
    /// The scene.
    pub scene: Box<dyn Scene>,
    /// Its DVS settings.
    pub dvs: DvsConfig,
    /// Its APS settings.
    pub aps: ApsConfig,
}

impl Preset {
    /// The simulator settings this preset is meant to be seen with, for sensor `seed` (the rest default).
    pub fn sim_config(&self, seed: u64) -> crate::SimConfig {
        crate::SimConfig {
            dvs: self.dvs,
            aps: self.aps,
            seed,
            ..crate::SimConfig::default()
        }
    }
}

/// Names and one-line descriptions of the procedural presets.
pub const PRESETS: &[(&str, &str)] = &[
    ("static", "camera and scene still: only sensor noise changes"),
    (
        "slow-pan",
        "textured scene with polarized objects, camera panning at 20 px/s",
    ),
    (
        "fast-motion",
        "camera panning at 400 px/s with shake over a polarized scene",
    ),
    (
        "hdr",
        "dark (0.003) and bright (30) regions spanning 10^4, polarized objects crossing both",
    ),
    (
        "polarized-objects",
        "highly polarized windows, spheres and a rotating polarizer on a low-DoLP background",
    ),
    (
        "mixed",
        "still camera over a static street-like background with passing cars (like the real fixture)",
    ),
    ("low-light", "the mixed scene at 2 % light with strong shot noise"),
    (
        "static-then-move",
        "the static scene, still for 1.5 s (sensor noise only, 0.5 Hz per pixel), then a fast pan with roll",
    ),
    (
        "glossy",
        "slow, smooth scene of glossy polarized spheres and windows, on thresholds 0.25 ± 0.04 and a 200 Hz photoreceptor",
    ),
];

/// Image-based families (not in [`PRESETS`]: each needs a polarization mosaic, such as the fixtures'
/// `carps_IMX250MZR.png` and `fruits_IMX250MZR.png`).
pub const IMAGE_FAMILIES: &[(&str, &str)] = &[
    (
        "image:PATH",
        "real polarization mosaic (fixtures/polarization/*.png) under a slow pan and roll",
    ),
    (
        "dark-pan:PATH",
        "the mosaic at a median of 15 DN under a fast hand-held pan (pan, shake and roll), on thresholds 0.25 ± 0.04 and a 200 Hz photoreceptor",
    ),
];

/// The sensor of the independent recordings that the filter and the arbiter were first tried on: ON
/// and OFF thresholds 0.25 ± 0.04 per pixel and a 200 Hz photoreceptor, not polfuse's 0.2 ± 0.03 and
/// 300 Hz.
fn other_sensor(dvs: &mut DvsConfig) {
    dvs.threshold = 0.25;
    dvs.threshold_sigma = 0.04;
    dvs.cutoff_hz = 200.0;
}

/// Randomised families (not in [`PRESETS`]: each seed is a different scene and sensor, for training).
pub const RANDOM_FAMILIES: &[(&str, &str)] = &[
    (
        "random",
        "procedural scene, camera, light and sensor all drawn from the seed",
    ),
    (
        "random-image:PATH",
        "a real polarization mosaic under a camera, light and sensor drawn from the seed",
    ),
];

fn background(seed: u64, base: f64) -> Texture {
    Texture::new(base, 0.6, 24.0, seed)
}

fn car(x: f64, y: f64, vx: f64, body: f64, rng: &mut Rng) -> Vec<Object> {
    let n = 1.4 + 0.2 * rng.uniform();
    let incidence = (50.0 + 15.0 * rng.uniform()).to_radians();
    vec![
        Object {
            shape: Shape::Rect {
                half_w: 34.0,
                half_h: 13.0,
            },
            material: Material::Sphere {
                intensity: body,
                n,
                specular: 0.0,
            },
            pos0: (x, y),
            velocity: (vx, 0.0),
            growth: 0.0,
        },
        Object {
            shape: Shape::Rect {
                half_w: 18.0,
                half_h: 6.0,
            },
            material: Material::Window {
                interior: 0.05,
                sky: 1.6,
                n: 1.5,
                incidence,
                normal_azimuth: FRAC_PI_2,
            },
            pos0: (x, y - 9.0),
            velocity: (vx, 0.0),
            growth: 0.0,
        },
        Object {
            shape: Shape::Disk { radius: 5.0 },
            material: Material::Matte { intensity: 0.03 },
            pos0: (x - 20.0, y + 13.0),
            velocity: (vx, 0.0),
            growth: 0.0,
        },
        Object {
            shape: Shape::Disk { radius: 5.0 },
            material: Material::Matte { intensity: 0.03 },
            pos0: (x + 20.0, y + 13.0),
            velocity: (vx, 0.0),
            growth: 0.0,
        },
    ]
}

fn sphere(x: f64, y: f64, r: f64, v: (f64, f64)) -> Object {
    Object {
        shape: Shape::Disk { radius: r },
        material: Material::Sphere {
            intensity: 0.5,
            n: 1.5,
            specular: 0.9,
        },
        pos0: (x, y),
        velocity: v,
        growth: 0.0,
    }
}

fn polarizer(x: f64, y: f64, r: f64, omega: f64) -> Object {
    Object {
        shape: Shape::Disk { radius: r },
        material: Material::Polarizer {
            intensity: 0.3,
            dolp: 0.95,
            aolp0: 0.0,
            omega,
        },
        pos0: (x, y),
        velocity: (0.0, 0.0),
        growth: 0.0,
    }
}

/// The textured scene with a sphere and a polarizer (and a parked car) that the static, slow-pan and
/// fast-motion presets share; they differ in camera motion.
fn still_life(g: SensorGeometry, seed: u64, with_car: bool, rng: &mut Rng) -> ProceduralScene {
    let (w, h) = (g.width as f64, g.height as f64);
    let mut s = procedural(g, seed, 0.35);
    s.objects = vec![
        sphere(0.3 * w, 0.5 * h, 40.0, (0.0, 0.0)),
        polarizer(0.75 * w, 0.4 * h, 30.0, 0.0),
    ];
    if with_car {
        s.objects.extend(car(0.6 * w, 0.75 * h, 0.0, 0.4, rng));
    }
    s
}

fn sky(g: SensorGeometry, brightness: f64) -> Sky {
    Sky {
        horizon_y: g.height as f64 * 0.28,
        brightness,
        p_max: 0.75,
        gamma_left: 40f64.to_radians(),
        gamma_right: 100f64.to_radians(),
        width: g.width as f64,
        sun_azimuth: 0.3,
    }
}

fn procedural(g: SensorGeometry, seed: u64, base: f64) -> ProceduralScene {
    ProceduralScene {
        background: background(seed, base),
        background_dolp: 0.03,
        glare: None,
        sky: None,
        road: None,
        objects: Vec::new(),
        camera: Camera {
            center: (g.width as f64 / 2.0, g.height as f64 / 2.0),
            ..Camera::default()
        },
        size: (g.width as f64, g.height as f64),
    }
}

/// Builds a preset by name: one of [`PRESETS`], or `image:PATH` for an image-based scene over a raw
/// IMX250MZR-layout mosaic (slow pan and roll).
pub fn preset(name: &str, seed: u64, g: SensorGeometry) -> Result<Preset> {
    let mut rng = Rng::new(seed, 10);
    let (w, h) = (g.width as f64, g.height as f64);
    let mut dvs = DvsConfig::default();
    let mut aps = ApsConfig::default();
    // The randomised families: everything, the sensor included, comes from the seed.
    let drawn = |scene: Box<dyn Scene>, (dvs, aps): (DvsConfig, ApsConfig), description| Preset {
        name: name.into(),
        description,
        scene,
        dvs,
        aps,
    };
    if name == "random" {
        let (scene, dvs, aps) = crate::random::procedural(g, seed);
        return Ok(drawn(Box::new(scene), (dvs, aps), RANDOM_FAMILIES[0].1));
    }
    if let Some(path) = name.strip_prefix("random-image:") {
        let (scene, dvs, aps) = crate::random::image(Path::new(path), g, seed)?;
        return Ok(drawn(Box::new(scene), (dvs, aps), RANDOM_FAMILIES[1].1));
    }
    if let Some(path) = name.strip_prefix("dark-pan:") {
        let mut s = ImageScene::from_mosaic_png(Path::new(path), MosaicLayout::E2P, 2)?;
        let (tw, th) = s.texture_size();
        s.size = (w, h);
        // Wide enough that the pan (150 px/s, 1 s) and the shake stay on the texture.
        s.scale = (w / tw as f64).max(h / th as f64) * 1.8;
        s.origin = (-(tw as f64 * s.scale - w) / 2.0, -(th as f64 * s.scale - h) / 2.0);
        // Dark: the median pixel (half the texels' S0) at 15 DN of 255.
        s.gain = (15.0 / 255.0) / (0.5 * s.median_s0()).max(1e-6);
        s.camera = Camera {
            pan_px_s: (150.0, 40.0),
            roll_rad_s: 0.25,
            shake_px: 4.0,
            shake_hz: 5.0,
            center: (w / 2.0, h / 2.0),
            ..Camera::default()
        };
        other_sensor(&mut dvs);
        aps.fps = 20.0;
        aps.exposure_us = 8_000;
        return Ok(Preset {
            name: name.into(),
            description: IMAGE_FAMILIES[1].1,
            scene: Box::new(s),
            dvs,
            aps,
        });
    }
    if let Some(path) = name.strip_prefix("image:") {
        let mut s = ImageScene::from_mosaic_png(Path::new(path), MosaicLayout::E2P, 2)?;
        let (tw, th) = s.texture_size();
        s.size = (w, h);
        s.scale = (w / tw as f64).max(h / th as f64) * 1.3;
        s.origin = (-(tw as f64 * s.scale - w) / 2.0, -(th as f64 * s.scale - h) / 2.0);
        s.camera = Camera {
            pan_px_s: (12.0, 4.0),
            roll_rad_s: 0.05,
            center: (w / 2.0, h / 2.0),
            ..Camera::default()
        };
        return Ok(Preset {
            name: name.into(),
            description: "image-based: real polarization mosaic under a slow pan and roll",
            scene: Box::new(s),
            dvs,
            aps,
        });
    }
    let scene: ProceduralScene = match name {
        "static" => still_life(g, seed, true, &mut rng),
        "slow-pan" => {
            let mut s = still_life(g, seed, false, &mut rng);
            s.camera.pan_px_s = (20.0, 0.0);
            s
        }
        "fast-motion" => {
            let mut s = still_life(g, seed, true, &mut rng);
            s.camera.pan_px_s = (400.0, 0.0);
            s.camera.shake_px = 3.0;
            s.camera.shake_hz = 8.0;
            aps.exposure_us = 10_000;
            s
        }
        "static-then-move" => {
            let mut s = still_life(g, seed, true, &mut rng);
            s.camera.start_s = 1.5;
            s.camera.pan_px_s = (300.0, 60.0);
            s.camera.roll_rad_s = 0.6;
            dvs.shot_noise_hz = 0.5;
            s
        }
        "hdr" => {
            let mut s = procedural(g, seed, 0.003);
            s.glare = Some((
                Rect {
                    x0: 0.5 * w,
                    y0: 0.0,
                    x1: w,
                    y1: h,
                },
                30.0,
            ));
            s.objects = vec![
                Object {
                    shape: Shape::Disk { radius: 28.0 },
                    material: Material::Polarizer {
                        intensity: 0.02,
                        dolp: 0.9,
                        aolp0: 0.3,
                        omega: 2.0,
                    },
                    pos0: (0.2 * w, 0.3 * h),
                    velocity: (60.0, 0.0),
                    growth: 0.0,
                },
                Object {
                    shape: Shape::Disk { radius: 28.0 },
                    material: Material::Polarizer {
                        intensity: 20.0,
                        dolp: 0.6,
                        aolp0: -0.4,
                        omega: -1.5,
                    },
                    pos0: (0.8 * w, 0.7 * h),
                    velocity: (-60.0, 0.0),
                    growth: 0.0,
                },
            ];
            s
        }
        "glossy" => {
            // Smooth: large, low-contrast features; glossy: spheres with strong specular Fresnel
            // reflections and two windows; slow: a 6 px/s pan and objects drifting at 3 to 8 px/s.
            let mut s = procedural(g, seed, 0.3);
            s.background = Texture::new(0.3, 0.25, 70.0, seed);
            s.background_dolp = 0.05;
            s.camera.pan_px_s = (6.0, 2.0);
            let glossy = |x: f64, y: f64, r: f64, specular: f64, v: (f64, f64)| {
                Object::new(
                    Shape::Disk { radius: r },
                    Material::Sphere {
                        intensity: 0.35,
                        n: 1.5,
                        specular,
                    },
                    (x, y),
                    v,
                )
            };
            let window = |x: f64, y: f64, incidence: f64, azimuth: f64| {
                Object::new(
                    Shape::Rect {
                        half_w: 30.0,
                        half_h: 20.0,
                    },
                    Material::Window {
                        interior: 0.08,
                        sky: 1.2,
                        n: 1.5,
                        incidence,
                        normal_azimuth: azimuth,
                    },
                    (x, y),
                    (3.0, 0.0),
                )
            };
            let jitter = 0.05 * (rng.uniform() - 0.5);
            s.objects = vec![
                glossy(0.2 * w, 0.35 * h, 42.0, 0.9, (5.0, 2.0)),
                glossy(0.5 * w, 0.7 * h, 30.0, 0.6, (-4.0, -1.0)),
                glossy(0.82 * w, 0.3 * h, 26.0, 1.0, (-8.0, 3.0)),
                window(0.55 * w, 0.25 * h, (55.0f64 + 10.0 * jitter).to_radians(), FRAC_PI_2),
                window(0.85 * w, 0.72 * h, 65f64.to_radians(), 0.3),
            ];
            other_sensor(&mut dvs);
            s
        }
        "polarized-objects" => {
            let mut s = procedural(g, seed, 0.3);
            s.background.contrast = 0.3;
            s.sky = Some(sky(g, 0.8));
            s.objects = vec![
                sphere(0.22 * w, 0.62 * h, 38.0, (25.0, -5.0)),
                polarizer(0.55 * w, 0.55 * h, 32.0, PI),
            ];
            s.objects.extend(car(0.8 * w, 0.8 * h, -40.0, 0.35, &mut rng));
            s
        }
        "mixed" | "low-light" => {
            let base = if name == "low-light" { 0.35 * 0.02 } else { 0.35 };
            let mut s = procedural(g, seed, base);
            s.sky = Some(sky(g, if name == "low-light" { 0.016 } else { 0.8 }));
            let k = if name == "low-light" { 0.02 } else { 1.0 };
            s.road = Some(Road {
                top_y: 0.5 * h,
                bottom_y: h,
                asphalt: 0.18 * k,
                sky: 0.8 * k,
                wetness: 0.8,
                n: 1.33,
                grazing: 85f64.to_radians(),
                near: 60f64.to_radians(),
            });
            s.objects.push(sphere(0.15 * w, 0.45 * h, 22.0, (0.0, 0.0)));
            let lanes = [(0.62 * h, 90.0), (0.85 * h, -130.0)];
            for (lane, v) in lanes {
                for j in 0..2 {
                    // The first car of each lane is in view from the start; the second enters later.
                    let x = if v > 0.0 {
                        0.25 * w - 300.0 * j as f64 - 40.0 * rng.uniform()
                    } else {
                        0.7 * w + 300.0 * j as f64 + 40.0 * rng.uniform()
                    };
                    let mut c = car(x, lane, v, 0.3 + 0.3 * rng.uniform(), &mut rng);
                    for o in &mut c {
                        scale(&mut o.material, k);
                    }
                    s.objects.extend(c);
                }
            }
            if name == "low-light" {
                dvs.shot_noise_hz = 5.0;
                dvs.leak_hz = 0.1;
                aps.exposure_us = 20_000;
            }
            s
        }
        other => return Err(Error::UnknownScene(other.into())),
    };
    let description = PRESETS.iter().find(|p| p.0 == name).map_or("", |p| p.1);
    Ok(Preset {
        name: name.into(),
        description,
        scene: Box::new(scene),
        dvs,
        aps,
    })
}

fn scale(m: &mut Material, k: f64) {
    match m {
        Material::Matte { intensity } | Material::Sphere { intensity, .. } | Material::Polarizer { intensity, .. } => {
            *intensity *= k
        }
        Material::Window { interior, sky, .. } => {
            *interior *= k;
            *sky *= k;
        }
    }
}
