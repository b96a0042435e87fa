//! Fuzz target: the checkpoint loaders (torch zip, legacy pickle, safetensors) and the networks built
//! from what they load must never panic, whatever the bytes (see `polfuse_e2p::fuzzing`).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = polfuse_e2p::fuzzing::load_all(data);
});
