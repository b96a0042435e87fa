#![deny(missing_docs)]
#![forbid(unsafe_code)]
/*!
`polfuse-sim`: PDAVIS data with exact ground truth.

A [`scene::Scene`] gives polarized radiance analytically at any image point and time (procedural scenes
with Fresnel physics in [`scene::procedural`], real polarization mosaics in [`scene::image`]); the
[`Simulator`] samples it adaptively, drives the per-pixel [`dvs`] model (interpolated event times, noise,
mismatch) and the [`aps`] frame model (exposure integration, noise, 10-bit, saturation), and streams
events, frames and [`truth`] in time order to a sink. [`presets`] names the deterministic scenes used by
tests and benchmarks, and [`random`] draws scenes and sensors from a seed for training. Physics in [`physics`]. See `simulation.md`.
*/

pub mod aps;
pub mod dvs;
pub mod error;
pub mod physics;
pub mod presets;
pub mod random;
pub mod rng;
pub mod scene;
pub mod simulator;
pub mod truth;

pub use error::{Error, Result};
pub use presets::{preset, Preset, PRESETS};
pub use simulator::{SimConfig, SimStats, Simulator};
