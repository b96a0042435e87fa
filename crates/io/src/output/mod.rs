//! What polfuse writes besides recordings: files written atomically (a temporary beside the target,
//! renamed when complete, and resumable partial files), `.npy` stacks of images (streamed, read back
//! frame by frame), and the snapshots that checkpoints are made of. The recording formats, read and
//! written, are in [`crate::format`].

pub mod atomic;
pub mod npy;
pub mod snapshot;
