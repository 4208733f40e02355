//! One module per subcommand, and what they share: the range check of
//! numeric flags, the default configuration, and stdout.
pub mod check;
pub mod outputs;
pub mod predict;
pub mod render;
pub mod replay;
pub mod run;
pub mod sim;

use anyhow::{Result, bail};
use std::io::Write as _;
use std::path::{Path, PathBuf};
use trailer_advisor::config::short_number;

/// Refuses NaN, infinity and values outside `lo..=hi`, naming the flag.
pub fn check_arg(flag: &str, value: f64, lo: f64, hi: f64, unit: &str) -> Result<f64> {
    if !value.is_finite() || value < lo || value > hi {
        bail!(
            "{flag} {}: expected a number in {}..={} {unit}",
            short_number(&value.to_string()),
            short_number(&lo.to_string()),
            short_number(&hi.to_string())
        );
    }
    Ok(value)
}

/// The default configuration in a clone (relative to the current folder).
pub const CLONE_CONFIG: &str = "firmware-config/default.toml";
/// Where `deploy/install` puts the configuration (the unit's `--config`).
pub const INSTALLED_CONFIG: &str = "/etc/trailer-advisor/config.toml";

/// The configuration used when no `--config` is given: the clone's
/// [`CLONE_CONFIG`] when the current folder holds one, else the installed
/// [`INSTALLED_CONFIG`] when it exists, else [`CLONE_CONFIG`] (whose read
/// then fails, and [`missing_default_hint`] says what was tried).
pub fn default_config() -> PathBuf {
    [CLONE_CONFIG, INSTALLED_CONFIG]
        .into_iter()
        .map(PathBuf::from)
        .find(|p| p.is_file())
        .unwrap_or_else(|| PathBuf::from(CLONE_CONFIG))
}

/// For an error reading the default configuration: where it was looked
/// for and how to give another.
pub fn missing_default_hint(message: &str) -> Option<String> {
    let missing = message.starts_with(&format!("{CLONE_CONFIG}: cannot read:"))
        && !Path::new(CLONE_CONFIG).exists();
    missing.then(|| {
        if Path::new(INSTALLED_CONFIG).is_file() {
            format!(
                "the default configuration is {CLONE_CONFIG} in the current folder (a clone); \
                 the installed one is {INSTALLED_CONFIG} (deploy/install): pass --config {INSTALLED_CONFIG} \
                 or another FILE"
            )
        } else {
            format!(
                "the default configuration is {CLONE_CONFIG} in the current folder (a clone), \
                 and there is no installed {INSTALLED_CONFIG} (deploy/install) either: pass --config FILE"
            )
        }
    })
}

/// The command's error is already on stderr, in full (a replay of one
/// log prints its own `error:` line before the results): exit 2 with
/// nothing more printed.
#[derive(Debug, thiserror::Error)]
#[error("already reported")]
pub struct Reported;

/// Stdout was closed by its reader (`| head -1`): the command stops
/// quietly, with exit status 0, as a filter is expected to.
#[derive(Debug, thiserror::Error)]
#[error("stdout closed by its reader")]
pub struct StdoutClosed;

/// Writes `text` to stdout and flushes it, so that a failure is seen here,
/// not lost at exit: a closed pipe is [`StdoutClosed`], anything else (a
/// full disk) an error naming stdout.
pub fn print_stdout(text: &str) -> Result<()> {
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Err(StdoutClosed.into()),
        Err(e) => bail!("stdout: cannot write: {e}"),
    }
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
