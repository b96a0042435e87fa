#![deny(missing_docs)]
#![forbid(unsafe_code)]
/*!
`polfuse-pipeline`: PDAVIS polarization as a library, between the crates that read, filter, reconstruct
and simulate ([`polfuse_io`], [`polfuse_fusion`], [`polfuse_e2p`], [`polfuse_sim`]) and the programs
that parse arguments and print (the `polfuse` CLI, the viewer, the Python bindings).

- [`fuse`]: the streaming [`Fuser`](fuse::Fuser): feed events and frames in time order, read out the
  polarization of any method (frames, complementary filter, E2P, arbiter, FireNet) at any time, with
  the arbiter's weights; whole recordings on a readout grid, at frames or at given times, resumable from
  checkpoints.
- [`reconstruct`]: E2P and Polarization FireNet with their recurrent state, one window at a time.
- [`eval`]: scoring against exact truth ([`eval::truth`]) and the hold-out protocol on real data
  ([`eval::holdout`]).
- [`settings`]: the `settings.json` record of what produced an output.
- [`sample`]: the embedded default recording.

Errors are this crate's [`Error`]; callbacks of the recording runners may return any error that a
pipeline [`Error`] converts into (an `anyhow::Error`, for example).
*/

mod error;
pub mod eval;
pub mod fuse;
#[doc(hidden)]
pub mod fuzzing;
pub mod reconstruct;
pub mod sample;
pub mod settings;

pub(crate) use error::{bail, ensure};
pub use error::{Error, Result};
