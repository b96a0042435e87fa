//! Randomised scenes and sensors for training data: every parameter of a procedural or image-based
//! scene, its camera motion and the sensor is drawn from the seed, so that a stream of seeds covers
//! what users record (still to fast, rolling, approaching objects, dark to HDR, weak to strong
//! polarization, clean to noisy pixels). The same seed always gives the same preset.
//!
//! Draws (uniform unless said otherwise):
//! - light: the background level log-uniform in [0.004, 0.8] of full scale (about 1 to 200 DN of 8
//!   bits), with a bright glare region of 10 to 40 times full scale in a quarter of the draws (HDR);
//! - texture: contrast [0.2, 0.9], feature size log-uniform [6, 60] px; background DoLP [0, 0.25] with
//!   a smoothly varying AoLP field;
//! - camera: still in a fifth of the draws, else a pan of log-uniform speed [5, 500] px/s in any
//!   direction, roll in [−1, 1] rad/s in half of them, shake up to 4 px at 2 to 10 Hz in a third;
//! - objects: 1 to 6 of spheres (Fresnel, n in [1.3, 1.8]), windows reflecting the sky, rotating
//!   polarizers and matte disks, each with a random velocity up to 150 px/s and motion in depth
//!   (growth in [−0.3, 0.5] /s) in a third of them; a Rayleigh sky in a third of the draws;
//! - sensor: DVS threshold [0.15, 0.4] with per-pixel mismatch σ [0, 0.06], photoreceptor cutoff
//!   log-uniform [50, 1000] Hz, shot noise log-uniform [0.001, 2] Hz, leak [0, 0.2] Hz, hot pixels in a
//!   tenth of the draws; APS exposure log-uniform [1, 20] ms, 20 to 30 frames per second.

use crate::aps::ApsConfig;
use crate::dvs::DvsConfig;
use crate::error::Result;
use crate::rng::Rng;
use crate::scene::image::ImageScene;
use crate::scene::procedural::{Material, Object, ProceduralScene, Shape, Sky, Texture};
use crate::scene::{Camera, Rect};
use polfuse_io::{MosaicLayout, SensorGeometry};
use std::f64::consts::PI;
use std::path::Path;

/// Purpose tag of the random stream (independent of the sensor's own noise streams).
const STREAM: u64 = 0x05EE_D0F5_CE7E;

fn range(rng: &mut Rng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.uniform()
}

fn log_range(rng: &mut Rng, lo: f64, hi: f64) -> f64 {
    (lo.ln() + (hi.ln() - lo.ln()) * rng.uniform()).exp()
}

fn chance(rng: &mut Rng, p: f64) -> bool {
    rng.uniform() < p
}

/// A random camera motion about the image centre.
fn camera(rng: &mut Rng, g: SensorGeometry) -> Camera {
    let mut c = Camera {
        center: (g.width as f64 / 2.0, g.height as f64 / 2.0),
        ..Camera::default()
    };
    if chance(rng, 0.2) {
        return c;
    }
    let (speed, dir) = (log_range(rng, 5.0, 500.0), range(rng, -PI, PI));
    c.pan_px_s = (speed * dir.cos(), speed * dir.sin());
    if chance(rng, 0.5) {
        c.roll_rad_s = range(rng, -1.0, 1.0);
    }
    if chance(rng, 1.0 / 3.0) {
        c.shake_px = range(rng, 0.5, 4.0);
        c.shake_hz = range(rng, 2.0, 10.0);
    }
    c
}

/// A random DVS and APS sensor.
fn sensor(rng: &mut Rng) -> (DvsConfig, ApsConfig) {
    let dvs = DvsConfig {
        threshold: range(rng, 0.15, 0.4),
        threshold_sigma: range(rng, 0.0, 0.06),
        cutoff_hz: log_range(rng, 50.0, 1000.0),
        leak_hz: range(rng, 0.0, 0.2),
        shot_noise_hz: log_range(rng, 0.001, 2.0),
        refractory_us: 500,
        hot_pixel_fraction: if chance(rng, 0.1) { 1e-4 } else { 0.0 },
        hot_pixel_hz: 100.0,
        // Not drawn: the shards of the training run in progress depend on this function's draws.
        log_offset_dn: 0.0,
    };
    let aps = ApsConfig {
        fps: range(rng, 20.0, 30.0),
        exposure_us: log_range(rng, 1_000.0, 20_000.0).round() as i64,
        ..ApsConfig::default()
    };
    (dvs, aps)
}

fn object(rng: &mut Rng, g: SensorGeometry, level: f64) -> Object {
    let (w, h) = (g.width as f64, g.height as f64);
    // Objects stay within a few times the background's brightness, so that most are exposed.
    let intensity = (level * log_range(rng, 0.3, 4.0)).min(1.5);
    let r = range(rng, 8.0, 50.0);
    let shape = if chance(rng, 0.5) {
        Shape::Disk { radius: r }
    } else {
        Shape::Rect {
            half_w: r,
            half_h: r * range(rng, 0.4, 1.0),
        }
    };
    let material = match rng.below(4) {
        0 => Material::Sphere {
            intensity,
            n: range(rng, 1.3, 1.8),
            specular: range(rng, 0.0, 1.0) * intensity,
        },
        1 => Material::Window {
            interior: 0.1 * intensity,
            sky: intensity * range(rng, 1.0, 3.0),
            n: range(rng, 1.4, 1.6),
            incidence: range(rng, 30.0, 80.0).to_radians(),
            normal_azimuth: range(rng, -PI, PI),
        },
        2 => Material::Polarizer {
            intensity,
            dolp: range(rng, 0.2, 0.95),
            aolp0: range(rng, -PI / 2.0, PI / 2.0),
            omega: if chance(rng, 0.5) { range(rng, -3.0, 3.0) } else { 0.0 },
        },
        _ => Material::Matte { intensity },
    };
    let speed = if chance(rng, 0.3) { 0.0 } else { range(rng, 0.0, 150.0) };
    let dir = range(rng, -PI, PI);
    Object {
        shape,
        material,
        pos0: (range(rng, 0.0, w), range(rng, 0.0, h)),
        velocity: (speed * dir.cos(), speed * dir.sin()),
        growth: if chance(rng, 1.0 / 3.0) {
            range(rng, -0.3, 0.5)
        } else {
            0.0
        },
    }
}

/// A procedural scene with everything drawn from `seed`, and its sensor.
pub fn procedural(g: SensorGeometry, seed: u64) -> (ProceduralScene, DvsConfig, ApsConfig) {
    let mut rng = Rng::new(seed, STREAM);
    let (w, h) = (g.width as f64, g.height as f64);
    let level = log_range(&mut rng, 0.004, 0.8);
    let background = Texture::new(
        level,
        range(&mut rng, 0.2, 0.9),
        log_range(&mut rng, 6.0, 60.0),
        seed ^ 0xBAC0,
    );
    let glare = chance(&mut rng, 0.25).then(|| {
        let (x0, y0) = (range(&mut rng, 0.0, 0.7 * w), range(&mut rng, 0.0, 0.7 * h));
        let rect = Rect {
            x0,
            y0,
            x1: x0 + range(&mut rng, 0.2, 0.6) * w,
            y1: y0 + range(&mut rng, 0.2, 0.6) * h,
        };
        (rect, log_range(&mut rng, 10.0, 40.0))
    });
    let sky = chance(&mut rng, 1.0 / 3.0).then(|| Sky {
        horizon_y: h * range(&mut rng, 0.15, 0.5),
        brightness: (level * log_range(&mut rng, 1.0, 5.0)).min(1.2),
        p_max: range(&mut rng, 0.4, 0.85),
        gamma_left: range(&mut rng, 20.0, 90.0).to_radians(),
        gamma_right: range(&mut rng, 60.0, 150.0).to_radians(),
        width: w,
        sun_azimuth: range(&mut rng, -PI, PI),
    });
    let n_objects = 1 + rng.below(6) as usize;
    let objects = (0..n_objects).map(|_| object(&mut rng, g, level)).collect();
    let scene = ProceduralScene {
        background,
        background_dolp: range(&mut rng, 0.0, 0.25),
        glare,
        sky,
        road: None,
        objects,
        camera: camera(&mut rng, g),
        size: (w, h),
    };
    let (dvs, aps) = sensor(&mut rng);
    (scene, dvs, aps)
}

/// A real polarization mosaic (IMX250MZR layout PNG) under a camera motion and sensor drawn from
/// `seed`, its brightness scaled log-uniformly in [0.05, 2] (dark to partly clipped).
pub fn image(path: &Path, g: SensorGeometry, seed: u64) -> Result<(ImageScene, DvsConfig, ApsConfig)> {
    let mut rng = Rng::new(seed, STREAM ^ 1);
    let mut s = ImageScene::from_mosaic_png(path, MosaicLayout::E2P, 2)?;
    let (w, h) = (g.width as f64, g.height as f64);
    let (tw, th) = s.texture_size();
    s.size = (w, h);
    // Zoomed in enough that a second of the fastest pan stays mostly on the texture.
    s.scale = (w / tw as f64).max(h / th as f64) * range(&mut rng, 1.2, 2.5);
    s.origin = (-(tw as f64 * s.scale - w) / 2.0, -(th as f64 * s.scale - h) / 2.0);
    s.gain = log_range(&mut rng, 0.05, 2.0);
    s.camera = camera(&mut rng, g);
    // A texture ends: pans over it stay below 120 px/s.
    let speed = s.camera.pan_px_s.0.hypot(s.camera.pan_px_s.1);
    if speed > 120.0 {
        s.camera.pan_px_s = (s.camera.pan_px_s.0 * 120.0 / speed, s.camera.pan_px_s.1 * 120.0 / speed);
    }
    let (dvs, aps) = sensor(&mut rng);
    Ok((s, dvs, aps))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_repeat_and_differ() {
        let g = SensorGeometry::DAVIS346;
        assert_eq!(procedural(g, 7).0, procedural(g, 7).0);
        let draws: Vec<_> = (0..50).map(|s| procedural(g, s)).collect();
        let still = draws.iter().filter(|d| d.0.camera.is_still()).count();
        assert!((3..25).contains(&still), "{still} still cameras in 50");
        let levels: Vec<f64> = draws.iter().map(|d| d.0.background.base).collect();
        assert!(levels.iter().any(|&l| l < 0.02) && levels.iter().any(|&l| l > 0.3));
        assert!(draws.iter().any(|d| d.0.glare.is_some()));
        assert!(draws.iter().all(|d| (0.15..=0.4).contains(&d.1.threshold)));
        assert!(draws.iter().all(|d| (1_000..=20_000).contains(&d.2.exposure_us)));
    }
}
