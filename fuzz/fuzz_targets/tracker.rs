//! `cargo fuzz run -s none tracker`: see `ctwin_tests::fuzz_targets::tracker`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| ctwin_tests::fuzz_targets::tracker(data));
