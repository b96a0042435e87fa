//! Fuzz target: the e2pd reader must never panic, whatever the bytes (see `polfuse_io::fuzzing`).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    polfuse_io::fuzzing::decode_all("x.h5", data);
});
