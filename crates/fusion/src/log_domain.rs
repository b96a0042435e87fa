//! The log domain of the filter: how frame samples become log irradiance and back.
//!
//! L = ln(DN₈ + offset) − ln(exposure_ms), with DN₈ the sample rescaled to 8-bit units (so `offset` means
//! the same for 8- and 10-bit frames) and the exposure term only when the exposure is known (> 0) and
//! normalisation is on. Contrast thresholds are stated in this domain (natural-log units). The default
//! offset 10 is the ln(DN + 10) domain of `cf.md`; see there for why the domain must be named with c.

use polfuse_io::Frame;
use serde::{Deserialize, Serialize};

/// Frame-to-log mapping.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LogDomain {
    /// Added to the 8-bit-scaled sample before the log (keeps dark pixels finite and less noisy).
    pub offset: f64,
    /// Divide by the exposure in ms, so that frames of different exposure agree.
    pub normalize_exposure: bool,
}

impl Default for LogDomain {
    fn default() -> Self {
        Self {
            offset: 10.0,
            normalize_exposure: true,
        }
    }
}

impl LogDomain {
    /// ln(exposure_ms) when normalising, else 0.
    pub fn exposure_term(&self, frame: &Frame) -> f64 {
        let ms = frame.exposure_us() as f64 / 1000.0;
        if self.normalize_exposure && ms > 0.0 {
            ms.ln()
        } else {
            0.0
        }
    }

    /// Scale from the frame's samples to 8-bit units.
    pub fn dn8_scale(frame: &Frame) -> f64 {
        255.0 / frame.max_value() as f64
    }

    /// Log of every sample, into `out` (resized).
    pub fn log_frame(&self, frame: &Frame, out: &mut Vec<f32>) {
        let mut lut = Vec::new();
        self.log_lut(frame, &mut lut);
        out.clear();
        out.extend(frame.pixels.iter().map(|&v| lut[(v as usize).min(lut.len() - 1)]));
    }

    /// The log of each possible sample value of `frame`'s format (0 ..= max), into `lut` (resized): a
    /// frame then costs one ln per distinct value. Samples above the format's maximum, which a valid
    /// frame does not hold, are read as the maximum.
    pub fn log_lut(&self, frame: &Frame, lut: &mut Vec<f32>) {
        let (s, e) = (Self::dn8_scale(frame), self.exposure_term(frame));
        lut.clear();
        lut.extend((0..=frame.max_value() as u32).map(|v| ((v as f64 * s + self.offset).ln() - e) as f32));
    }

    /// Log of one 8-bit-scaled value at a given exposure term.
    #[inline]
    pub fn log_dn8(&self, dn8: f64, exposure_term: f64) -> f64 {
        (dn8.max(0.0) + self.offset).ln() - exposure_term
    }

    /// Inverse: 8-bit-scaled DN (may exceed 255 for HDR estimates; never negative or NaN).
    #[inline]
    pub fn dn8_of(&self, l: f64, exposure_term: f64) -> f64 {
        let v = (l + exposure_term).exp() - self.offset;
        if v.is_finite() {
            v.max(0.0)
        } else if v > 0.0 {
            f64::MAX
        } else {
            0.0
        }
    }

    /// Log range [Lmin, Lmax] of a frame format (0 and full scale), for the adaptive gain.
    pub fn range(&self, exposure_term: f64) -> (f64, f64) {
        (self.log_dn8(0.0, exposure_term), self.log_dn8(255.0, exposure_term))
    }
}
