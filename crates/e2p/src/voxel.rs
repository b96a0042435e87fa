//! Event voxel grids exactly as upstream `events_to_voxel_torch` (temporal bilinear, `e2p.md` §5), and
//! the LegacyNorm that FireNet (not E2P) expects.
//!
//! With t₀ the window's first event: ts = f32(t − t₀) (the subtraction in integers, so absolute µs never
//! meet an f32), dt = ts_last − ts_first, t* = (ts − ts_first)/dt·(B − 1) in f32 in that order, p = ±1,
//! and every bin b gets p·max(0, 1 − |t* − b|) at (y, x). Fewer than 3 events, or dt = 0, give zeros.

use crate::error::{Error, Result};
use polfuse_io::EventBatch;

/// A B×H×W grid, row-major per bin.
#[derive(Debug, Clone, PartialEq)]
pub struct VoxelGrid {
    /// Temporal bins.
    pub bins: usize,
    /// Rows.
    pub height: usize,
    /// Columns.
    pub width: usize,
    /// The values, bin-major then row-major.
    pub data: Vec<f32>,
}

impl VoxelGrid {
    /// A grid of zeros.
    pub fn zeros(bins: usize, height: usize, width: usize) -> Self {
        Self {
            bins,
            height,
            width,
            data: vec![0.0; bins * height * width],
        }
    }
}

/// The voxel grid of `events` (coordinates already in the grid's frame).
pub fn events_to_voxel(events: &EventBatch, bins: usize, height: usize, width: usize) -> Result<VoxelGrid> {
    let mut data = Vec::new();
    voxel_into(events, bins, height, width, &mut data)?;
    Ok(VoxelGrid {
        bins,
        height,
        width,
        data,
    })
}

/// [`events_to_voxel`] into a kept buffer: `out` becomes the bins×height×width grid, reusing its
/// allocation.
pub fn voxel_into(events: &EventBatch, bins: usize, height: usize, width: usize, out: &mut Vec<f32>) -> Result<()> {
    if let Some(i) = (0..events.len()).find(|&i| events.x[i] as usize >= width || events.y[i] as usize >= height) {
        return Err(Error::Input(format!(
            "event at ({}, {}) outside the {width}x{height} voxel grid",
            events.x[i], events.y[i]
        )));
    }
    out.clear();
    out.resize(bins * height * width, 0.0);
    let n = events.len();
    if n < 3 || bins == 0 {
        return Ok(());
    }
    let t0 = events.t[0];
    let ts = |i: usize| (events.t[i] - t0) as f32;
    let (first, dt) = (ts(0), ts(n - 1) - ts(0));
    if dt == 0.0 {
        return Ok(());
    }
    let scale = (bins - 1) as f32;
    let plane = height * width;
    for i in 0..n {
        let tstar = (ts(i) - first) / dt * scale;
        let p = if events.polarity[i] { 1.0f32 } else { -1.0 };
        let at = events.y[i] as usize * width + events.x[i] as usize;
        for b in 0..bins {
            let w = (1.0 - (tstar - b as f32).abs()).max(0.0);
            out[b * plane + at] += p * w;
        }
    }
    Ok(())
}

/// LegacyNorm (FireNet): over the non-zero entries, v ← (v − mean)/(std + 1e-6) with the population
/// std; zeros stay zero.
pub fn legacy_norm(data: &mut [f32]) {
    let (mut n, mut s, mut s2) = (0usize, 0f32, 0f32);
    for &v in data.iter() {
        if v != 0.0 {
            n += 1;
            s += v;
            s2 += v * v;
        }
    }
    if n == 0 {
        return;
    }
    let mean = s / n as f32;
    let std = (s2 / n as f32 - mean * mean).max(0.0).sqrt();
    for v in data.iter_mut().filter(|v| **v != 0.0) {
        *v = (*v - mean) / (std + 1e-6);
    }
}
