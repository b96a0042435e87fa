//! Fuzz target: thresholds files (`--thresholds`, what `polfuse calibrate` writes) parsed, validated
//! and run in the complementary filter must never panic (see `polfuse_pipeline::fuzzing`).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = polfuse_pipeline::fuzzing::thresholds(data);
});
