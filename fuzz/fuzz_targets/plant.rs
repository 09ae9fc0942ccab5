//! `cargo fuzz run -s none plant`: see `ctwin_tests::fuzz_targets::plant`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| ctwin_tests::fuzz_targets::plant(data));
