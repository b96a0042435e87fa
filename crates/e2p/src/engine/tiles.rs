//! Square tiles of a feature map, the unit of sparse execution, and a parallel loop over the row
//! segments of a set of tiles in every channel.

use super::Rect;
use rayon::prelude::*;

/// Tile side in pixels of the map the network's recurrent layers run on (one AVX-512 vector wide).
pub const TILE: usize = 16;

/// Tiles per column and per row of an `h`×`w` map.
pub fn grid(h: usize, w: usize) -> (usize, usize) {
    (h.div_ceil(TILE), w.div_ceil(TILE))
}

/// The pixels of tile `t` (row-major index in the grid), clipped to the map.
pub fn rect(h: usize, w: usize, t: usize) -> Rect {
    let (_, gx) = grid(h, w);
    let (ty, tx) = (t / gx, t % gx);
    Rect {
        y0: ty * TILE,
        y1: ((ty + 1) * TILE).min(h),
        x0: tx * TILE,
        x1: ((tx + 1) * TILE).min(w),
    }
}

/// Every tile of the map, as (index, rect).
pub fn all(h: usize, w: usize) -> Vec<(usize, Rect)> {
    let (gy, gx) = grid(h, w);
    (0..gy * gx).map(|t| (t, rect(h, w, t))).collect()
}

/// The tiles (in row-major order) as rects, runs of horizontally adjacent tiles joined into one: fewer,
/// longer rows for the convolutions' copies and vector lists.
pub fn spans(tiles: &[(usize, Rect)]) -> Vec<Rect> {
    let mut out: Vec<Rect> = Vec::new();
    for &(_, r) in tiles {
        match out.last_mut() {
            Some(l) if l.y0 == r.y0 && l.x1 == r.x0 => l.x1 = r.x1,
            _ => out.push(r),
        }
    }
    out
}

#[derive(Clone, Copy)]
struct SendPtr(*mut f32);
// SAFETY: tiles are disjoint, so the tasks write disjoint elements.
unsafe impl Send for SendPtr {}
// SAFETY: as for Send.
unsafe impl Sync for SendPtr {}

/// For every tile, in parallel, and every channel row segment of it in `out` (c × h × w), calls
/// `f(flat start, segment)` and returns, per tile in the order given, the mean over the tile's
/// elements of the sums `f` returned for its segments (so `f` returning a segment's Σ|Δ| gives the
/// tile's mean |Δ|). The tiles must be distinct. Without `sums`, when the tiles cover the whole map,
/// `f` gets long runs of whole rows instead and the returned means are 0.
pub fn for_rows(
    tiles: &[(usize, Rect)],
    out: &mut [f32],
    (c, h, w): (usize, usize, usize),
    sums: bool,
    f: impl Fn(usize, &mut [f32]) -> f32 + Sync,
) -> Vec<f32> {
    assert_eq!(out.len(), c * h * w, "tile loop size");
    // Tiles on the 16-pixel grid, inside the map, in strictly increasing row-major order: disjoint.
    let on_grid = |r: &Rect| {
        r.y0.is_multiple_of(TILE)
            && r.x0.is_multiple_of(TILE)
            && r.y0 < r.y1
            && r.x0 < r.x1
            && r.y1 <= (r.y0 + TILE).min(h)
            && r.x1 <= (r.x0 + TILE).min(w)
    };
    assert!(
        tiles.iter().all(|(_, r)| on_grid(r))
            && tiles
                .windows(2)
                .all(|p| (p[0].1.y0, p[0].1.x0) < (p[1].1.y0, p[1].1.x0)),
        "tiles must be distinct grid tiles of the map, in order"
    );
    let (gy, gx) = grid(h, w);
    if !sums && tiles.len() == gy * gx {
        out.par_chunks_mut(1 << 14).enumerate().for_each(|(k, run)| {
            f(k << 14, run);
        });
        return vec![0.0; tiles.len()];
    }
    let ptr = SendPtr(out.as_mut_ptr());
    tiles
        .par_iter()
        .map(|&(_, r)| {
            let p = ptr;
            let mut m = 0.0f64;
            for ch in 0..c {
                for y in r.y0..r.y1 {
                    let start = (ch * h + y) * w + r.x0;
                    // SAFETY: the segment lies inside `out` (the rect is clipped to the map) and no other
                    // task touches it, as the tiles are disjoint.
                    let seg = unsafe { std::slice::from_raw_parts_mut(p.0.add(start), r.x1 - r.x0) };
                    m += f(start, seg) as f64;
                }
            }
            (m / (c * (r.y1 - r.y0) * (r.x1 - r.x0)) as f64) as f32
        })
        .collect()
}

/// Per tile (in the order given), the mean |a − b| over its pixels in all `c` channels of two c×h×w maps.
pub fn mean_abs_diff(tiles: &[(usize, Rect)], a: &[f32], b: &[f32], c: usize, h: usize, w: usize) -> Vec<f32> {
    assert!(a.len() == c * h * w && b.len() == a.len(), "tile difference size");
    tiles
        .par_iter()
        .map(|&(_, r)| {
            let mut sum = 0.0f64;
            for ch in 0..c {
                for y in r.y0..r.y1 {
                    let s = (ch * h + y) * w;
                    let row: f32 = a[s + r.x0..s + r.x1]
                        .iter()
                        .zip(&b[s + r.x0..s + r.x1])
                        .map(|(p, q)| (p - q).abs())
                        .sum();
                    sum += row as f64;
                }
            }
            (sum / (c * (r.y1 - r.y0) * (r.x1 - r.x0)) as f64) as f32
        })
        .collect()
}
