//! `cargo fuzz run -s none catalog`: see `ctwin_tests::fuzz_targets::catalog`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| ctwin_tests::fuzz_targets::catalog(data));
