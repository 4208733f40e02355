//! libFuzzer entry point; the property lives in `harness::dbc_config`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| harness::dbc_config::check(data));
