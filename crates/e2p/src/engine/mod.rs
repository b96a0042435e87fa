//! The CPU inference engine: NCHW f32 tensors (batch 1) and the operations E2P and FireNet use:
//! convolution (direct AVX-512 or AVX2 for stride 1, Winograd F(2x2, 3x3) for its 3x3 padding-1
//! layers, im2col + `gemm` otherwise; `conv/{direct,winograd}/{avx512,avx2}.rs`), on a whole map or
//! on tiles, activations, pooling, bilinear upsampling with align_corners, space to depth,
//! concatenation and channel views. Which kernels run is a setting of each layer ([`Kernels`]). It
//! names no model.

pub mod act;
pub mod conv;
mod isa;
pub mod ops;
pub mod tiles;

pub use act::Act;
pub use conv::{Conv2d, Rect};
pub use isa::{Isa, Kernels};

/// A C×H×W tensor (batch 1), row-major.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Tensor {
    /// Channels.
    pub c: usize,
    /// Rows.
    pub h: usize,
    /// Columns.
    pub w: usize,
    /// The values, channel-major then row-major.
    pub data: Vec<f32>,
}

impl Tensor {
    /// A tensor of zeros.
    pub fn zeros(c: usize, h: usize, w: usize) -> Self {
        Self {
            c,
            h,
            w,
            data: vec![0.0; c * h * w],
        }
    }

    /// A tensor of `data`; panics unless it holds c·h·w values.
    pub fn from_vec(c: usize, h: usize, w: usize, data: Vec<f32>) -> Self {
        assert_eq!(data.len(), c * h * w, "tensor data size");
        Self { c, h, w, data }
    }

    /// Channels `range`, without copying.
    pub fn view(&self, range: std::ops::Range<usize>) -> View<'_> {
        assert!(range.end <= self.c, "channel range");
        View {
            t: self,
            c0: range.start,
            c: range.len(),
        }
    }

    /// Reshapes to c×h×w, all zeros, unless the tensor has that shape already (then it is left as it
    /// is: buffers kept between steps are reused). The allocation is kept either way, so a scratch
    /// tensor that serves several shapes stops allocating once it has held the largest.
    pub fn ensure(&mut self, c: usize, h: usize, w: usize) {
        if (self.c, self.h, self.w) != (c, h, w) {
            self.data.clear();
            self.data.resize(c * h * w, 0.0);
            (self.c, self.h, self.w) = (c, h, w);
        }
    }
}

impl Tensor {
    /// Writes shape and values for a checkpoint.
    pub fn save(&self, w: &mut polfuse_io::output::snapshot::SnapshotWriter) {
        for d in [self.c, self.h, self.w] {
            w.u64(d as u64);
        }
        w.f32s(&self.data);
    }

    /// Reads what [`Tensor::save`] wrote.
    pub fn load(r: &mut polfuse_io::output::snapshot::SnapshotReader) -> polfuse_io::Result<Tensor> {
        let (c, h, w) = (r.u64()? as usize, r.u64()? as usize, r.u64()? as usize);
        let data = r.f32s()?;
        let n = c.checked_mul(h).and_then(|v| v.checked_mul(w)).unwrap_or(usize::MAX);
        r.expect_len("tensor values", data.len(), n)?;
        Ok(Tensor { c, h, w, data })
    }
}

/// Channels c0..c0 + c of a tensor, as a convolution input.
#[derive(Debug, Clone, Copy)]
pub struct View<'a> {
    /// The tensor.
    pub t: &'a Tensor,
    /// The first channel.
    pub c0: usize,
    /// How many channels.
    pub c: usize,
}

impl<'a> From<&'a Tensor> for View<'a> {
    fn from(t: &'a Tensor) -> Self {
        View { t, c0: 0, c: t.c }
    }
}
