//! `cargo fuzz run -s none scenario`: see `ctwin_tests::fuzz_targets::scenario`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| ctwin_tests::fuzz_targets::scenario(data));
