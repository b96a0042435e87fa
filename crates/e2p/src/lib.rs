#![deny(missing_docs)]
#![deny(clippy::undocumented_unsafe_blocks, clippy::missing_safety_doc)]
/*!
`polfuse-e2p`: E2P (Mei et al., "Deep Polarization Reconstruction with PDAVIS Events", CVPR 2023) and the
Polarization FireNet baseline on polfuse's own CPU engine.

Inputs and weights: [`voxel::events_to_voxel`] (bit-exact with the upstream voxel grid),
[`voxel::legacy_norm`], and [`checkpoint::load`] for upstream torch checkpoints (zip and legacy formats)
and safetensors, giving a [`checkpoint::StateDict`] whose lookups name the key and shapes on error.

The engine ([`engine`]): NCHW f32 tensors, a direct AVX-512 or AVX2 stride-1 convolution and Winograd
F(2x2, 3x3) for the 3x3 padding-1 layers (im2col + `gemm` elsewhere and on other CPUs) with fused
residual and activation, computed on all of a map or on a set of tiles, vector sigmoid/tanh, pooling,
bilinear resizing.

The networks ([`nets`]): E2P V16 and E2PSC with their recurrent state and optional sparse execution
([`nets::e2p::Sparsity`]: only tiles whose input or state changed are computed), FireNet and
Polarization FireNet. See `e2p.md`.
*/

pub mod checkpoint;
pub mod engine;
pub mod error;
#[doc(hidden)]
pub mod fuzzing;
pub mod nets;
pub mod voxel;

pub use checkpoint::{StateDict, WeightTensor};
pub use error::{Error, Result};
