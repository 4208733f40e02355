//! libFuzzer entry point; the property lives in `harness::predict`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| harness::predict::check(data));
