//! The body of the checkpoint fuzz target (`fuzz/fuzz_targets/checkpoint.rs`), also replayed by the
//! tests over the committed corpus and its mutations: load the bytes as a checkpoint (torch zip,
//! legacy pickle or safetensors, by their content) and, when that succeeds, build E2P and Polarization
//! FireNet from the state dict. It must never panic and never allocate beyond what the input
//! justifies; every refusal is an error naming the position and what was expected.

use crate::checkpoint::load_bytes;
use std::path::Path;

/// Loads `data`; the tensors' total element count, or the error's message.
pub fn load_all(data: &[u8]) -> Result<usize, String> {
    let sd = load_bytes(Path::new("fuzz.pth"), data).map_err(|e| e.to_string())?;
    let elements = sd.tensors.iter().map(|(_, t)| t.data.len()).sum();
    // Building the networks checks names and shapes: wrong ones must be errors too.
    let _ = crate::nets::e2p::E2p::new(&sd).map_err(|e| e.to_string());
    let _ = crate::nets::firenet::PolarizationFireNet::new(
        &sd,
        polfuse_io::MosaicLayout::E2P,
        polfuse_io::SensorGeometry::DAVIS346,
    )
    .map_err(|e| e.to_string());
    Ok(elements)
}
