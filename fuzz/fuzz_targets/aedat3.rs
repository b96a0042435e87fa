//! Fuzz target: the aedat3 reader must never panic, whatever the bytes (see `polfuse_io::fuzzing`).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    polfuse_io::fuzzing::decode_all("x.aedat3", data);
});
