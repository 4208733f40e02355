//! The properties the fuzz targets check, one module per target, each a
//! `check(&[u8])` that panics when a property fails.
//!
//! Shared by the libFuzzer binaries (`fuzz/fuzz_targets/*.rs`, through this
//! crate's lib) and by `tests/fuzz_regressions.rs` (which includes this file
//! with `#[path]`), so a saved crash input replays through exactly the same
//! code with plain `cargo test`. No dependency beyond the library itself, so
//! the main crate needs nothing new to compile it.
//!
//! Shipped inputs (the reference config and DBC) are embedded with
//! `include_str!`: the targets are hermetic, whatever the working directory.

#![allow(dead_code)]

pub mod candump_line;
pub mod dbc_config;
pub mod decoder;
pub mod input;
pub mod predict;

/// The shipped reference configuration, as `firmware-config/default.toml`.
pub const DEFAULT_TOML: &str = include_str!("../../firmware-config/default.toml");
/// The reference vehicle's DBC, as `dbc/reference.dbc`.
pub const REFERENCE_DBC: &str = include_str!("../../dbc/reference.dbc");
/// Every shipped configuration, for geometries that pass validation.
pub const SHIPPED_CONFIGS: [(&str, &str); 5] = [
    ("firmware-config/default.toml", DEFAULT_TOML),
    (
        "firmware-config/car-short-trailer.toml",
        include_str!("../../firmware-config/car-short-trailer.toml"),
    ),
    (
        "firmware-config/semi-tractor.toml",
        include_str!("../../firmware-config/semi-tractor.toml"),
    ),
    (
        "firmware-config/hyundai-genesis.toml",
        include_str!("../../firmware-config/hyundai-genesis.toml"),
    ),
    (
        "firmware-config/ford-trailer-aid.toml",
        include_str!("../../firmware-config/ford-trailer-aid.toml"),
    ),
];
