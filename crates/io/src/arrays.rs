//! ndarray views of the data model (feature `ndarray`): polarization images, frames and event batches
//! as the n-dimensional arrays the Rust ecosystem computes on, borrowed without a copy where the
//! layout allows (everything here is row-major already).
//!
//! ```
//! use polfuse_io::{EventBatch, Event, Frame, PolarizationImage};
//! let mut img = PolarizationImage::zeros(4, 3);
//! img.dolp[4 + 1] = 0.5;
//! assert_eq!(img.dolp_view()[[1, 1]], 0.5); // [row, column]
//! let f = Frame::new(4, 2, 10, 0, 1000, (0..8).collect())?;
//! assert_eq!(f.view()[[1, 0]], 4);
//! let mut b = EventBatch::new();
//! b.push(Event { t: 7, x: 2, y: 1, polarity: true });
//! assert_eq!(b.to_array().row(0).to_vec(), vec![7, 2, 1, 1]);
//! # Ok::<(), polfuse_io::Error>(())
//! ```

use crate::{EventBatch, Frame, PolarizationImage};
use ndarray::{Array2, ArrayView1, ArrayView2, ArrayViewMut2};

fn view2(data: &[f32], height: usize, width: usize) -> ArrayView2<'_, f32> {
    ArrayView2::from_shape((height, width), data).expect("a polarization image holds height x width values")
}

fn view2_mut(data: &mut [f32], height: usize, width: usize) -> ArrayViewMut2<'_, f32> {
    ArrayViewMut2::from_shape((height, width), data).expect("a polarization image holds height x width values")
}

impl PolarizationImage {
    /// The intensity, height × width (rows, columns of macro-pixels), borrowed.
    pub fn intensity_view(&self) -> ArrayView2<'_, f32> {
        view2(&self.intensity, self.height, self.width)
    }

    /// The AoLP in radians, height × width, borrowed.
    pub fn aolp_view(&self) -> ArrayView2<'_, f32> {
        view2(&self.aolp, self.height, self.width)
    }

    /// The DoLP, height × width, borrowed.
    pub fn dolp_view(&self) -> ArrayView2<'_, f32> {
        view2(&self.dolp, self.height, self.width)
    }

    /// Intensity, AoLP and DoLP, height × width each, mutably borrowed.
    pub fn views_mut(&mut self) -> [ArrayViewMut2<'_, f32>; 3] {
        let (h, w) = (self.height, self.width);
        [
            view2_mut(&mut self.intensity, h, w),
            view2_mut(&mut self.aolp, h, w),
            view2_mut(&mut self.dolp, h, w),
        ]
    }
}

impl Frame {
    /// The pixels, height × width (rows from the top), borrowed.
    pub fn view(&self) -> ArrayView2<'_, u16> {
        ArrayView2::from_shape((self.height as usize, self.width as usize), &self.pixels)
            .expect("a valid frame holds height x width pixels")
    }
}

impl EventBatch {
    /// The columns t (µs), x, y and polarity, borrowed.
    pub fn columns(
        &self,
    ) -> (
        ArrayView1<'_, i64>,
        ArrayView1<'_, u16>,
        ArrayView1<'_, u16>,
        ArrayView1<'_, bool>,
    ) {
        (
            ArrayView1::from(&self.t[..]),
            ArrayView1::from(&self.x[..]),
            ArrayView1::from(&self.y[..]),
            ArrayView1::from(&self.polarity[..]),
        )
    }

    /// The events as an N × 4 array of rows (t, x, y, polarity 0/1), the layout of event_cnn_minimal's
    /// and most Python tools' event arrays (a copy: the batch is stored by columns).
    pub fn to_array(&self) -> Array2<i64> {
        let n = self.len();
        let mut a = Array2::zeros((n, 4));
        for (k, mut row) in a.rows_mut().into_iter().enumerate() {
            row[0] = self.t[k];
            row[1] = self.x[k] as i64;
            row[2] = self.y[k] as i64;
            row[3] = self.polarity[k] as i64;
        }
        a
    }
}

#[cfg(test)]
mod tests {
    use crate::{Event, EventBatch, Frame, PolarizationImage};

    #[test]
    fn views_borrow_the_data_in_row_major_order() {
        let mut img = PolarizationImage::zeros(3, 2);
        img.intensity = (0..6).map(|v| v as f32).collect();
        let v = img.intensity_view();
        assert_eq!(v.shape(), [2, 3]);
        assert_eq!(v[[1, 2]], 5.0);
        assert_eq!(v.as_ptr(), img.intensity.as_ptr(), "no copy");
        let [_, mut aolp, _] = img.views_mut();
        aolp[[0, 1]] = 0.25;
        assert_eq!(img.aolp[1], 0.25);
        assert_eq!(img.aolp_view()[[0, 1]], 0.25);
        assert_eq!(img.dolp_view().sum(), 0.0);
        let f = Frame::new(3, 2, 8, 0, 10, vec![1, 2, 3, 4, 5, 6]).unwrap();
        assert_eq!(f.view()[[1, 0]], 4);
        assert_eq!(f.view().as_ptr(), f.pixels.as_ptr());
    }

    #[test]
    fn event_batches_as_columns_and_rows() {
        let mut b = EventBatch::new();
        for k in 0..3u16 {
            b.push(Event {
                t: 10 * k as i64,
                x: k,
                y: 2 * k,
                polarity: k != 1,
            });
        }
        let (t, x, y, p) = b.columns();
        assert_eq!((t[2], x[2], y[2], p[1]), (20, 2, 4, false));
        let a = b.to_array();
        assert_eq!(a.shape(), [3, 4]);
        assert_eq!(a.row(1).to_vec(), vec![10, 1, 2, 0]);
        assert_eq!(EventBatch::new().to_array().shape(), [0, 4]);
    }
}
