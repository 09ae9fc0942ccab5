//! `cargo fuzz run -s none rod_spec`: see `ctwin_tests::fuzz_targets::rod_spec`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| ctwin_tests::fuzz_targets::rod_spec(data));
