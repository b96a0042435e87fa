#![deny(missing_docs)]
#![deny(clippy::undocumented_unsafe_blocks, clippy::missing_safety_doc)]
/*!
`polfuse-fusion`: the per-pixel complementary filter of Scheerlinck et al. (2018) on the raw PDAVIS
mosaic, the frame-only baseline, contrast-threshold calibration, and the arbiter that blends an
event-driven estimate (E2P) with a frame-anchored one.

Main types:
- [`ComplementaryFilter`] with [`CfConfig`] and [`AdaptiveGain`]: exact asynchronous per-event update,
  frames entered at mid-exposure, full and incremental readouts, and the polarization readout's
  deadband on the events' part of each macro-pixel's polarization.
- [`LogDomain`]: frame samples to log irradiance (ln(DN₈ + offset) − ln(exposure_ms)) and back.
- [`Thresholds`]: ON/OFF contrast thresholds per polarizer channel or per pixel, and their JSON file.
- [`calibration::Calibrator`]: threshold estimation per channel from frame pairs and events, and
  optionally per pixel (each pixel's samples shrunk toward its channel, [`calibration::pixel`]).
- [`Arbiter`] with [`ArbiterConfig`]: blends the candidates (frames, filter, E2P, FireNet) per
  macro-pixel with weights from their measured errors against each new frame, per region and motion
  regime ([`arbiter::reliability`]), with the frames' own noise measured from the frames
  ([`arbiter::noise`]); the log intensity and normalized Stokes vector are blended convexly.
- [`background_activity::BackgroundActivityFilter`]: drops events without a neighbour's support in a
  time window (sensor noise), O(1) per event.
- [`polarization_readout`]: polarization (intensity, AoLP, DoLP) from the filter or straight from a frame.
*/

pub mod arbiter;
pub mod background_activity;
pub mod calibration;
pub mod complementary_filter;
pub mod error;
pub mod hot_pixels;
pub mod log_domain;
pub mod polarization_readout;
pub mod thresholds;

pub use arbiter::{Arbiter, ArbiterConfig, Candidate};
pub use complementary_filter::{AdaptiveGain, CfConfig, ComplementaryFilter, KalmanGain, KALMAN_PARAMETERS};
pub use error::{Error, Result};
pub use log_domain::LogDomain;
pub use thresholds::{OnOff, Thresholds};
