//! libFuzzer entry point; the property lives in `harness::candump_line`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| harness::candump_line::check(data));
