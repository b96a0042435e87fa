//! Evaluation protocols that score methods against data. See `metrics.md` and `cf.md`.

pub mod calibration;
pub mod holdout;
pub mod metrics;
pub mod truth;
