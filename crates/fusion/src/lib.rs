/*!
`polfuse-fusion`: the per-pixel complementary filter of Scheerlinck et al. (2018) on the raw PDAVIS
mosaic, the frame-only baseline, and contrast-threshold calibration.

Main types:
- [`ComplementaryFilter`] with [`CfConfig`] and [`AdaptiveGain`]: exact asynchronous per-event update,
  frames entered at mid-exposure, full and incremental readouts.
- [`LogDomain`]: frame samples to log irradiance (ln(DN₈ + offset) − ln(exposure_ms)) and back.
- [`Thresholds`]: ON/OFF contrast thresholds per polarizer channel or per pixel, and their JSON file.
- [`calibration::Calibrator`]: threshold estimation per channel from frame pairs and events.
- [`polarization_readout`]: polarization (intensity, AoLP, DoLP) from the filter or straight from a frame.
*/

pub mod calibration;
pub mod complementary_filter;
pub mod error;
pub mod log_domain;
pub mod polarization_readout;
pub mod thresholds;

pub use complementary_filter::{AdaptiveGain, CfConfig, ComplementaryFilter};
pub use error::{Error, Result};
pub use log_domain::LogDomain;
pub use thresholds::{OnOff, Thresholds};
