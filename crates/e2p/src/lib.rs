/*!
`polfuse-e2p`: E2P (Mei et al., "Deep Polarization Reconstruction with PDAVIS Events", CVPR 2023) and the
Polarization FireNet baseline on polfuse's own CPU engine.

This first part holds the network inputs and weights: [`voxel::events_to_voxel`] (bit-exact with the
upstream voxel grid) and [`voxel::legacy_norm`], and [`checkpoint::load`] for upstream torch checkpoints
(zip and legacy formats) and safetensors, giving a [`checkpoint::StateDict`] whose lookups name the key
and shapes on error. The engine and the networks are the next part (issue 5). See `e2p.md`.
*/

pub mod checkpoint;
pub mod engine;
pub mod error;
pub mod nets;
pub mod voxel;

pub use checkpoint::{StateDict, Tensor};
pub use error::{Error, Result};
