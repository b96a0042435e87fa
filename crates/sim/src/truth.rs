//! Exact ground truth on the macro-pixel grid: the Stokes vectors at the four pixel centres of each 2x2
//! cell are added (never AoLP or DoLP) and converted in the E2P conventions; intensity S0/2 is in units
//! of the APS full scale (it exceeds 1 where the scene is brighter than the frames can show).

use crate::scene::Scene;
use polfuse_io::{PolarizationImage, SensorGeometry, Stokes};

/// Ground truth of `scene` at `t_us`.
pub fn ground_truth(scene: &dyn Scene, geometry: SensorGeometry, t_us: i64) -> PolarizationImage {
    let (mw, mh) = geometry.macro_size();
    let t = t_us as f64 * 1e-6;
    let mut img = PolarizationImage::zeros(mw, mh);
    for v in 0..mh {
        for u in 0..mw {
            let mut s = Stokes::default();
            for (dx, dy) in [(0.5, 0.5), (1.5, 0.5), (0.5, 1.5), (1.5, 1.5)] {
                s = s + scene.stokes(2.0 * u as f64 + dx, 2.0 * v as f64 + dy, t);
            }
            let avg = Stokes {
                s0: s.s0 / 4.0,
                s1: s.s1 / 4.0,
                s2: s.s2 / 4.0,
            };
            img.set(u, v, &avg);
        }
    }
    img
}
