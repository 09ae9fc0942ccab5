//! `cargo fuzz run -s none recording`: see `ctwin_tests::fuzz_targets::recording`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| ctwin_tests::fuzz_targets::recording(data));
