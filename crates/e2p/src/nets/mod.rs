//! The networks, one file each, built from the engine's operations with weights found by name.

mod blocks;
pub mod e2p;
pub mod firenet;
