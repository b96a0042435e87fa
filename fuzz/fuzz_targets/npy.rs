//! Fuzz target: `.npy` stacks (read back by the viewer, `export` and resumed jobs) read whole and frame
//! by frame must never panic, and a stack that reads holds what its header states (see
//! `polfuse_io::fuzzing::npy_stack`).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = polfuse_io::fuzzing::npy_stack(data);
});
