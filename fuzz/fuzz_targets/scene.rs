//! `cargo fuzz run -s none scene`: see `ctwin_tests::fuzz_targets::scene`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| ctwin_tests::fuzz_targets::scene(data));
