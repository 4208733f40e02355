//! One module per subcommand.
pub mod check;
pub mod predict;
pub mod render;
pub mod replay;
pub mod run;
pub mod sim;

use anyhow::{Result, bail};

/// Refuses NaN, infinity and values outside `lo..=hi`, naming the flag.
pub fn check_arg(flag: &str, value: f64, lo: f64, hi: f64, unit: &str) -> Result<f64> {
    if !value.is_finite() || value < lo || value > hi {
        bail!("{flag} {value}: expected a number in {lo}..={hi} {unit}");
    }
    Ok(value)
}
