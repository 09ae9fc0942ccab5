//! `cargo fuzz run -s none rig`: see `ctwin_tests::fuzz_targets::rig`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| ctwin_tests::fuzz_targets::rig(data));
