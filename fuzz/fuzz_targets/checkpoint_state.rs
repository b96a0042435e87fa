//! Fuzz target: checkpoint snapshots (`--resume`) restored into a fuser, its grid state, an arbiter and
//! an E2P state, each then run on more input, must never panic (see `polfuse_pipeline::fuzzing`).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = polfuse_pipeline::fuzzing::restore_all(data);
});
