//! libFuzzer entry point; the property lives in `harness::decoder`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| harness::decoder::check(data));
