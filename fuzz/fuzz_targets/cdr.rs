//! `cargo fuzz run -s none cdr`: see `ctwin_tests::fuzz_targets::cdr`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| ctwin_tests::fuzz_targets::cdr(data));
