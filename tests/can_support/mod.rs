//! Shared helpers of the CAN tests: loading the shipped configs, the opendbc
//! DBCs that scripts/fetch-test-deps unpacks, an independent CRC-8, and
//! frame builders.
// Helpers outside #[test] functions unwrap too: a failure is a test failure.
#![allow(clippy::unwrap_used)]
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use trailer_advisor::can::{CanFrame, DecodePlan, Decoder, TimedFrame};
use trailer_advisor::config::Config;

pub fn manifest(relative: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(relative)
}

/// `OPENDBC_DIR`, else `target/test-deps/opendbc`; fails (never skips) when
/// the DBCs are missing.
pub fn opendbc_dir() -> PathBuf {
    let dir = std::env::var_os("OPENDBC_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| manifest("target/test-deps/opendbc"));
    for f in ["hyundai_kia_generic.dbc", "ford_lincoln_base_pt.dbc"] {
        assert!(
            dir.join(f).is_file(),
            "{} is missing: run scripts/fetch-test-deps (it unpacks opendbc 0.3.1's DBCs \
             there) or set OPENDBC_DIR",
            dir.join(f).display()
        );
    }
    dir
}

pub fn env_lookup(var: &str) -> Option<String> {
    (var == "OPENDBC_DIR").then(|| opendbc_dir().display().to_string())
}

pub fn config(name: &str) -> Config {
    let path = manifest("firmware-config").join(name);
    Config::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

pub fn plan(name: &str) -> DecodePlan {
    config(name)
        .decode_plan_with_env(None, &env_lookup)
        .unwrap_or_else(|e| panic!("{e}"))
}

pub fn decoder(name: &str) -> Decoder {
    Decoder::new(plan(name))
}

/// CRC-8 bit by bit (no table, no crate): poly, init 0xFF, xorout 0xFF.
pub fn crc8_bitwise(poly: u8, bytes: &[u8]) -> u8 {
    let mut crc = 0xFFu8;
    for &b in bytes {
        crc ^= b;
        for _ in 0..8 {
            crc = if crc & 0x80 != 0 {
                (crc << 1) ^ poly
            } else {
                crc << 1
            };
        }
    }
    crc ^ 0xFF
}

/// Profile-1 style: data id low, high, then payload bytes 1.. (CRC in byte 0).
pub fn e2e_byte0(poly: u8, data_id: u16, payload: &[u8]) -> u8 {
    let mut bytes = vec![(data_id & 0xFF) as u8, (data_id >> 8) as u8];
    bytes.extend_from_slice(&payload[1..]);
    crc8_bitwise(poly, &bytes)
}

pub const J1850: u8 = 0x1D;
pub const H2F: u8 = 0x2F;

pub fn at(ms: f64, frame: CanFrame) -> TimedFrame {
    TimedFrame {
        timestamp_ns: (ms * 1e6) as i64,
        frame,
    }
}

pub fn ms(ms: f64) -> i64 {
    (ms * 1e6) as i64
}

pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02X}")).collect()
}
