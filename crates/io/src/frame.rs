//! APS frames: the raw mosaic as unsigned samples with their bit depth and exposure times.
//!
//! `timestamp_us` is the exposure midpoint, the time the filters use (see `conventions.md`). Pixels are
//! row-major from the top-left, `pixels[y * width + x]`.

use crate::error::{Error, Result};

/// One APS frame.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Frame {
    /// Columns.
    pub width: u16,
    /// Rows.
    pub height: u16,
    /// Significant bits per sample (8 for DV recordings, 10 for the DAVIS ADC, 16 for scaled AEDAT 3.1).
    pub bit_depth: u8,
    /// Start of exposure, µs.
    pub exposure_start_us: i64,
    /// End of exposure, µs.
    pub exposure_end_us: i64,
    /// Exposure midpoint, µs: the frame's timestamp.
    pub timestamp_us: i64,
    /// Samples, `width * height`, row-major from the top-left, each `< 2^bit_depth`.
    pub pixels: Vec<u16>,
}

impl Frame {
    /// A frame whose timestamp is the midpoint of `[exposure_start_us, exposure_end_us]`.
    pub fn new(
        width: u16,
        height: u16,
        bit_depth: u8,
        exposure_start_us: i64,
        exposure_end_us: i64,
        pixels: Vec<u16>,
    ) -> Result<Self> {
        let frame = Frame {
            width,
            height,
            bit_depth,
            exposure_start_us,
            exposure_end_us,
            timestamp_us: midpoint(exposure_start_us, exposure_end_us),
            pixels,
        };
        frame.validate()?;
        Ok(frame)
    }

    /// Checks sizes, bit depth, sample range and exposure order.
    pub fn validate(&self) -> Result<()> {
        let n = self.width as usize * self.height as usize;
        if self.pixels.len() != n {
            return Err(Error::InvalidData(format!(
                "frame of {}x{} needs {} samples, has {}",
                self.width,
                self.height,
                n,
                self.pixels.len()
            )));
        }
        if !(1..=16).contains(&self.bit_depth) {
            return Err(Error::InvalidData(format!(
                "frame bit depth {} not in 1..=16",
                self.bit_depth
            )));
        }
        let max = self.max_value();
        if let Some(i) = self.pixels.iter().position(|&p| p > max) {
            return Err(Error::InvalidData(format!(
                "frame sample {} at index {} exceeds {}-bit range",
                self.pixels[i], i, self.bit_depth
            )));
        }
        if self.exposure_end_us < self.exposure_start_us {
            return Err(Error::InvalidData(format!(
                "frame exposure ends ({}) before it starts ({})",
                self.exposure_end_us, self.exposure_start_us
            )));
        }
        Ok(())
    }

    /// Largest representable sample value, `2^bit_depth - 1`.
    #[inline]
    pub fn max_value(&self) -> u16 {
        ((1u32 << self.bit_depth) - 1) as u16
    }

    /// Exposure duration, µs.
    #[inline]
    pub fn exposure_us(&self) -> i64 {
        self.exposure_end_us - self.exposure_start_us
    }

    /// Sample at column `x`, row `y`.
    #[inline]
    pub fn at(&self, x: usize, y: usize) -> u16 {
        self.pixels[y * self.width as usize + x]
    }

    /// Samples rescaled to 8 bits (`v >> (bit_depth - 8)`, or `v << (8 - bit_depth)` for fewer bits).
    pub fn to_u8(&self) -> Vec<u8> {
        if self.bit_depth >= 8 {
            let s = self.bit_depth - 8;
            self.pixels.iter().map(|&v| (v >> s) as u8).collect()
        } else {
            let s = 8 - self.bit_depth;
            self.pixels.iter().map(|&v| (v << s) as u8).collect()
        }
    }

    /// Samples normalised to [0, 1].
    pub fn to_unit_f32(&self) -> Vec<f32> {
        let m = self.max_value() as f32;
        self.pixels.iter().map(|&v| v as f32 / m).collect()
    }
}

/// Midpoint of two timestamps without overflow, rounding toward negative infinity.
#[inline]
pub fn midpoint(a: i64, b: i64) -> i64 {
    a.div_euclid(2) + b.div_euclid(2) + (a.rem_euclid(2) + b.rem_euclid(2)) / 2
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn midpoint_is_exact_and_safe() {
        assert_eq!(midpoint(10, 20), 15);
        assert_eq!(midpoint(11, 20), 15);
        assert_eq!(midpoint(i64::MAX - 1, i64::MAX - 1), i64::MAX - 1);
        assert_eq!(midpoint(-3, 0), -2);
        assert_eq!(midpoint(1589163147364965, 1589163147365465), 1589163147365215);
    }

    #[test]
    fn validate_rejects_out_of_range() {
        assert!(Frame::new(2, 1, 8, 0, 10, vec![0, 255]).is_ok());
        assert!(Frame::new(2, 1, 8, 0, 10, vec![0, 256]).is_err());
        assert!(Frame::new(2, 2, 8, 0, 10, vec![0, 1]).is_err());
        assert!(Frame::new(2, 1, 8, 10, 0, vec![0, 1]).is_err());
    }

    #[test]
    fn to_u8_scales_by_depth() {
        let f = Frame::new(2, 1, 10, 0, 0, vec![1023, 4]).unwrap();
        assert_eq!(f.to_u8(), vec![255, 1]);
    }
}
