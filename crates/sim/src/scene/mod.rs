//! Scenes: polarized radiance as an analytic function of image position and continuous time.
//!
//! A scene returns the linear Stokes vector arriving at image point (x, y) (pixel units, pixel centres
//! at +0.5, top-left origin) at time t (seconds), in units where intensity S0/2 = 1 is the APS full scale
//! at the preset's exposure. AoLP follows `conventions.md`: from image +x toward the top row. Scenes also
//! say where their radiance can change, so the simulator re-evaluates only those pixels.

pub mod image;
pub mod procedural;

use polfuse_io::Stokes;

/// An axis-aligned image region, [x0, x1) × [y0, y1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rect {
    /// Left edge.
    pub x0: f64,
    /// Top edge.
    pub y0: f64,
    /// Right edge (exclusive).
    pub x1: f64,
    /// Bottom edge (exclusive).
    pub y1: f64,
}

impl Rect {
    /// True when (x, y) lies inside, grown by `margin` on every side.
    #[inline]
    pub fn contains(&self, x: f64, y: f64, margin: f64) -> bool {
        x >= self.x0 - margin && x < self.x1 + margin && y >= self.y0 - margin && y < self.y1 + margin
    }

    /// The smallest rectangle holding both.
    pub fn union(&self, o: &Rect) -> Rect {
        Rect {
            x0: self.x0.min(o.x0),
            y0: self.y0.min(o.y0),
            x1: self.x1.max(o.x1),
            y1: self.y1.max(o.y1),
        }
    }
}

/// A polarized scene seen by the camera.
pub trait Scene: Send + Sync {
    /// Stokes radiance at image point (x, y) at time `t` seconds.
    fn stokes(&self, x: f64, y: f64, t: f64) -> Stokes;

    /// Regions whose radiance may change during [t0, t1]; `None` means anywhere (camera motion).
    fn changing(&self, t0: f64, t1: f64) -> Option<Vec<Rect>>;

    /// An upper bound of image motion in px/s around `t` (adaptive sampling, exposure sub-samples).
    fn max_speed(&self, t: f64) -> f64;
}

/// Camera motion: where image point p looks in the scene at time t, and the camera roll.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Camera {
    /// Pan velocity in scene px/s.
    pub pan_px_s: (f64, f64),
    /// Roll rate, rad/s (counter-clockwise as displayed).
    pub roll_rad_s: f64,
    /// Shake amplitude (px), along x and y in quadrature.
    pub shake_px: f64,
    /// Shake frequency, Hz.
    pub shake_hz: f64,
    /// Centre of rotation in the image.
    pub center: (f64, f64),
    /// The camera is still until this time (s), then moves as above (pan, roll and shake from then on).
    pub start_s: f64,
}

/// sin and cos of the shake's phase 2π·hz·t. Every pixel of a simulation step asks at the same t, so
/// each thread keeps the last answer (the same bits as computing it again).
fn shake_phase(hz: f64, t: f64) -> (f64, f64) {
    thread_local! {
        static LAST: std::cell::Cell<(u64, u64, f64, f64)> = const { std::cell::Cell::new((u64::MAX, u64::MAX, 0.0, 0.0)) };
    }
    LAST.with(|last| {
        let (h, k, s, c) = last.get();
        if (h, k) == (hz.to_bits(), t.to_bits()) {
            return (s, c);
        }
        let (s, c) = (2.0 * std::f64::consts::PI * hz * t).sin_cos();
        last.set((hz.to_bits(), t.to_bits(), s, c));
        (s, c)
    })
}

impl Camera {
    /// True when the camera never moves.
    pub fn is_still(&self) -> bool {
        self.pan_px_s == (0.0, 0.0) && self.roll_rad_s == 0.0 && self.shake_px == 0.0
    }

    /// True when the camera does not move during [t0, t1] (s).
    pub fn is_still_during(&self, _t0: f64, t1: f64) -> bool {
        self.is_still() || t1 <= self.start_s
    }

    /// Time since the motion started, s (0 before).
    fn motion_time(&self, t: f64) -> f64 {
        (t - self.start_s).max(0.0)
    }

    /// Roll angle at `t`.
    pub fn roll(&self, t: f64) -> f64 {
        self.roll_rad_s * self.motion_time(t)
    }

    /// Scene point seen at image point (x, y).
    pub fn to_scene(&self, x: f64, y: f64, t: f64) -> (f64, f64) {
        let t = self.motion_time(t);
        let (mut sx, mut sy) = (x + self.pan_px_s.0 * t, y + self.pan_px_s.1 * t);
        if self.roll_rad_s == 0.0 {
            if self.shake_px != 0.0 {
                let (s, c) = shake_phase(self.shake_hz, t);
                sx += self.shake_px * s;
                sy += self.shake_px * c;
            }
            return (sx, sy);
        }
        let (cx, cy) = self.center;
        let a = self.roll(t);
        // Image y grows downward, angles count toward the top row: rotate in the (x, −y) frame.
        let (dx, dy) = (x - cx, -(y - cy));
        let (s, c) = a.sin_cos();
        let (rx, ry) = (c * dx - s * dy, s * dx + c * dy);
        let w = 2.0 * std::f64::consts::PI * self.shake_hz * t;
        (
            cx + rx + self.pan_px_s.0 * t + self.shake_px * w.sin(),
            cy - ry + self.pan_px_s.1 * t + self.shake_px * w.cos(),
        )
    }

    /// Image speed bound, px/s, over an image of half-diagonal `radius`.
    pub fn max_speed(&self, radius: f64) -> f64 {
        self.pan_px_s.0.hypot(self.pan_px_s.1)
            + self.roll_rad_s.abs() * radius
            + 2.0 * std::f64::consts::PI * self.shake_hz * self.shake_px
    }

    /// Image speed bound around time `t`, px/s: 0 while the camera stays still for the next 50 ms
    /// (longer than any simulation step or exposure), so that no step spans the start of the motion.
    pub fn speed_at(&self, t: f64, radius: f64) -> f64 {
        if t + 0.05 < self.start_s {
            0.0
        } else {
            self.max_speed(radius)
        }
    }

    /// A scene-frame Stokes vector as seen through the rolled camera (AoLP shifts by −roll).
    pub fn to_image_stokes(&self, s: Stokes, t: f64) -> Stokes {
        if self.roll_rad_s == 0.0 || t <= self.start_s {
            return s;
        }
        let (sn, cs) = (-2.0 * self.roll(t)).sin_cos();
        Stokes {
            s0: s.s0,
            s1: cs * s.s1 - sn * s.s2,
            s2: sn * s.s1 + cs * s.s2,
        }
    }
}
