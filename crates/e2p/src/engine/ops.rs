//! Max pooling, bilinear resizing (align_corners = true), space to depth, concatenation.

use super::{Tensor, View};
use rayon::prelude::*;

/// Channel concatenation of views of one spatial size.
pub fn cat(parts: &[View]) -> Tensor {
    let mut out = Tensor::default();
    cat_into(parts, &mut out);
    out
}

/// [`cat`] into `out`, reusing its buffer.
pub fn cat_into(parts: &[View], out: &mut Tensor) {
    let (h, w) = (parts[0].t.h, parts[0].t.w);
    let plane = h * w;
    out.data.clear();
    for v in parts {
        assert_eq!((v.t.h, v.t.w), (h, w), "cat of different sizes");
        out.data
            .extend_from_slice(&v.t.data[v.c0 * plane..(v.c0 + v.c) * plane]);
    }
    (out.c, out.h, out.w) = (parts.iter().map(|v| v.c).sum(), h, w);
}

/// Max pooling with kernel = stride = `k`, floor mode, into `out` (reshaped when needed).
pub fn max_pool_into(x: &Tensor, k: usize, out: &mut Tensor) {
    let (oh, ow) = (x.h / k, x.w / k);
    out.ensure(x.c, oh, ow);
    for c in 0..x.c {
        for oy in 0..oh {
            for ox in 0..ow {
                let mut m = f32::NEG_INFINITY;
                for dy in 0..k {
                    for dx in 0..k {
                        m = m.max(x.data[(c * x.h + oy * k + dy) * x.w + ox * k + dx]);
                    }
                }
                out.data[(c * oh + oy) * ow + ox] = m;
            }
        }
    }
}

/// Bilinear resize to `oh`×`ow` with align_corners = true: source = dst·(in − 1)/(out − 1), 0 when out = 1.
pub fn upsample_bilinear_into(x: &Tensor, oh: usize, ow: usize, out: &mut Tensor) {
    let coords = |n_in: usize, n_out: usize| -> Vec<(usize, usize, f32)> {
        let scale = if n_out > 1 {
            (n_in - 1) as f32 / (n_out - 1) as f32
        } else {
            0.0
        };
        (0..n_out)
            .map(|d| {
                let s = scale * d as f32;
                let i0 = (s.floor() as usize).min(n_in - 1);
                let i1 = (i0 + 1).min(n_in - 1);
                (i0, i1, s - i0 as f32)
            })
            .collect()
    };
    let (ys, xs) = (coords(x.h, oh), coords(x.w, ow));
    out.ensure(x.c, oh, ow);
    for c in 0..x.c {
        let src = &x.data[c * x.h * x.w..(c + 1) * x.h * x.w];
        for (oy, &(y0, y1, ly)) in ys.iter().enumerate() {
            for (ox, &(x0, x1, lx)) in xs.iter().enumerate() {
                let top = src[y0 * x.w + x0] * (1.0 - lx) + src[y0 * x.w + x1] * lx;
                let bot = src[y1 * x.w + x0] * (1.0 - lx) + src[y1 * x.w + x1] * lx;
                out.data[(c * oh + oy) * ow + ox] = top * (1.0 - ly) + bot * ly;
            }
        }
    }
}

/// Space to depth by 2: out[4c + 2·py + px, y, x] = x[c, 2y + py, 2x + px], ⌈H/2⌉×⌈W/2⌉ with zeros past
/// an odd edge; into `out`, reshaped when needed.
pub fn space_to_depth(x: &Tensor, out: &mut Tensor) {
    let (oh, ow) = (x.h.div_ceil(2), x.w.div_ceil(2));
    out.ensure(4 * x.c, oh, ow);
    out.data.par_chunks_mut(oh * ow).enumerate().for_each(|(ch, plane)| {
        let (c, py, px) = (ch / 4, ch % 4 / 2, ch % 2);
        let src = &x.data[c * x.h * x.w..(c + 1) * x.h * x.w];
        for (y, row) in plane.chunks_exact_mut(ow).enumerate() {
            let sy = 2 * y + py;
            if sy >= x.h {
                row.fill(0.0);
                continue;
            }
            let line = &src[sy * x.w..(sy + 1) * x.w];
            for (xo, v) in row.iter_mut().enumerate() {
                *v = line.get(2 * xo + px).copied().unwrap_or(0.0);
            }
        }
    });
}
