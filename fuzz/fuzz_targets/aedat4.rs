//! Fuzz target: the aedat4 reader must never panic, whatever the bytes (see `polfuse_io::fuzzing`).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    polfuse_io::fuzzing::decode_all("x.aedat4", data);
});
