//! One module per subcommand.
pub mod check;
pub mod outputs;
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

/// `--hitch-deg`, `--steer-deg` and `--speed` checked against the rig's
/// limits (mechanical hitch limit, steering lock, top speed), as `predict`
/// and `render` take them.
pub struct StateArgs {
    hitch_limit_deg: f64,
    lock_deg: f64,
    max_speed_mps: f64,
}

impl StateArgs {
    pub fn of(config: &trailer_advisor::config::Config) -> Self {
        Self {
            hitch_limit_deg: config.trailer.mechanical_hitch_limit_deg,
            lock_deg: config.vehicle.max_road_wheel_angle_deg,
            max_speed_mps: config.prediction.max_speed_mps,
        }
    }

    pub fn hitch_deg(&self, value: f64) -> Result<f64> {
        let limit = self.hitch_limit_deg;
        check_arg(
            "--hitch-deg",
            value,
            -limit,
            limit,
            "deg (trailer.mechanical_hitch_limit_deg)",
        )
    }

    pub fn steer_deg(&self, value: f64) -> Result<f64> {
        let lock = self.lock_deg;
        check_arg(
            "--steer-deg",
            value,
            -lock,
            lock,
            "deg (vehicle.max_road_wheel_angle_deg)",
        )
    }

    pub fn speed(&self, value: f64) -> Result<f64> {
        let vmax = self.max_speed_mps;
        check_arg(
            "--speed",
            value,
            -vmax,
            vmax,
            "m/s (prediction.max_speed_mps)",
        )
    }
}
