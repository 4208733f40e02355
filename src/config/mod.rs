//! Vehicle configuration files (`firmware-config/*.toml`): the rig's geometry,
//! outlines for drawing, the steering ratio table, prediction settings and
//! warning thresholds. Later sections (`[can]`, `[display]`) sit beside them.
//!
//! Loading is two steps: serde parses the TOML (unknown keys are refused, so a
//! typo never silently falls back to a default), then [`Config::validate`]
//! checks every value against its allowed range. Every error names the file
//! and the key.

mod build;
pub mod can;
pub mod display;
pub mod plan;

pub use build::{HEALTH_MESSAGE, OwnMessage, PipelineError, TRAILER_MESSAGE};

use crate::core::model::Geometry;
pub use crate::core::model::HitchType;
use crate::core::predict::{Horizon, Outline, Predictor};
use crate::core::steering::{SteeringTable, SteeringTableError};
use serde::Deserialize;
use std::ops::RangeInclusive;
use std::path::{Path, PathBuf};

/// A number as a person reads it in a message: `1e300`, not three hundred
/// digits; `480`, not `479.99999999999994`. Anything that is not a plain
/// number is returned as it is.
pub fn short_number(text: &str) -> String {
    let Ok(x) = text.parse::<f64>() else {
        return text.to_owned();
    };
    if !x.is_finite() || text.contains(['[', '"']) {
        return text.to_owned();
    }
    let x = round_noise(x);
    let magnitude = x.abs();
    if magnitude != 0.0 && !(1e-4..1e15).contains(&magnitude) {
        return format!("{x:e}");
    }
    if x == 0.0 {
        "0".to_owned()
    } else {
        x.to_string()
    }
}

/// `x` to twelve significant digits: the last-bit noise of a computed value
/// goes (`30°` through radians and back is `29.999999999999996`), every
/// digit a measurement or a configuration holds stays.
pub fn round_noise(x: f64) -> f64 {
    if !x.is_finite() {
        return x;
    }
    let rounded = format!("{x:.11e}").parse().unwrap_or(x);
    if rounded == 0.0 { 0.0 } else { rounded }
}

/// A TOML error as one line with the whole reason,
/// `TOML parse error at line L, column C: reason`, then the line it is on
/// (at most 120 characters) with a caret under the column.
pub fn toml_error_text(error: &toml::de::Error, text: &str) -> String {
    let reason = error.message().trim().replace('\n', "; ");
    let Some(start) = error.span().map(|s| s.start.min(text.len())) else {
        return reason;
    };
    let before = text.get(..start).unwrap_or(text);
    let line_no = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let column = before[line_start..].chars().count() + 1;
    let line: String = text[line_start..]
        .lines()
        .next()
        .unwrap_or("")
        .chars()
        .take(120)
        .map(|c| if c.is_control() { ' ' } else { c })
        .collect();
    let gutter = " ".repeat(line_no.to_string().len());
    let caret = if column <= 120 {
        format!("\n{gutter} | {}^", " ".repeat(column - 1))
    } else {
        String::new()
    };
    format!(
        "TOML parse error at line {line_no}, column {column}: {reason}\n{line_no} | {line}{caret}"
    )
}

/// A configuration problem, naming the file and what was expected.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    // `error`, not `source`: the message already holds it, and a `source`
    // would print it twice in an error chain (`{:#}`).
    #[error("{path}: cannot read: {error}")]
    Read {
        path: PathBuf,
        error: std::io::Error,
    },
    /// Larger than [`crate::files::MAX_CONFIG_BYTES`], refused unread.
    #[error(transparent)]
    TooLarge(crate::files::ReadError),
    #[error("{path}: {message}")]
    Parse { path: PathBuf, message: String },
    /// `path:line:` when the key is in the file ([`Config::from_toml`]
    /// finds it), `path:` for a default or a value set after loading.
    #[error("{}{}: {key} = {value}: expected {expected}", path.display(), line.map_or(String::new(), |l| format!(":{l}")))]
    Invalid {
        path: PathBuf,
        /// 1-based line of `key` in the file.
        line: Option<usize>,
        key: String,
        value: String,
        expected: String,
    },
}

impl ConfigError {
    /// An [`ConfigError::Invalid`] with the line of its key in `text` (the
    /// file it was read from); any other error as it is.
    fn located(self, text: &str) -> Self {
        match self {
            Self::Invalid {
                path,
                line: None,
                key,
                value,
                expected,
            } => Self::Invalid {
                path,
                line: key_line(text, &key),
                key,
                value,
                expected,
            },
            other => other,
        }
    }
}

/// `a . "b" .c` as `a.b.c`.
fn dotted(key: &str) -> String {
    key.split('.')
        .map(|part| part.trim().trim_matches(['"', '\'']))
        .collect::<Vec<_>>()
        .join(".")
}

/// A line without its comment and the contents of its strings (so the
/// brackets and `=` left are TOML's own).
fn code_of(line: &str) -> String {
    let mut out = String::with_capacity(line.len());
    let mut quote = None;
    let mut escaped = false;
    for c in line.chars() {
        match quote {
            Some(q) => {
                if escaped {
                    escaped = false;
                } else if c == '\\' && q == '"' {
                    escaped = true;
                } else if c == q {
                    quote = None;
                    out.push(c);
                }
            }
            None if c == '#' => break,
            None => {
                if c == '"' || c == '\'' {
                    quote = Some(c);
                }
                out.push(c);
            }
        }
    }
    out
}

/// The 1-based line where the dotted `key` (`vehicle.width_m`,
/// `can.wheel_speeds.front_left.scale`) is set in the TOML `text`: the
/// `name =` line in its own `[table]`, else the line of the nearest
/// enclosing key or table (an inline table, a `[table]` header). `None`
/// when the file does not set it (a default).
pub fn key_line(text: &str, key: &str) -> Option<usize> {
    let mut table = String::new();
    // Open brackets and braces of a value spanning lines.
    let mut depth = 0i32;
    let mut best: Option<(usize, usize)> = None;
    for (i, line) in text.lines().enumerate() {
        let code = code_of(line);
        let opens = |code: &str| {
            code.chars()
                .map(|c| match c {
                    '[' | '{' => 1,
                    ']' | '}' => -1,
                    _ => 0,
                })
                .sum::<i32>()
        };
        if depth > 0 {
            depth += opens(&code);
            continue;
        }
        // Structure from the code, names from the line (quoted keys).
        let full = if code.trim_start().starts_with('[') {
            let header = line.trim_start().trim_start_matches('[');
            table = dotted(header.split(']').next().unwrap_or(""));
            table.clone()
        } else if let (Some((_, rhs)), Some((lhs, _))) =
            (code.split_once('='), line.split_once('='))
        {
            depth = opens(rhs).max(0);
            let lhs = dotted(lhs);
            if table.is_empty() {
                lhs
            } else {
                format!("{table}.{lhs}")
            }
        } else {
            continue;
        };
        if full == key {
            return Some(i + 1);
        }
        let encloses = key
            .strip_prefix(full.as_str())
            .is_some_and(|rest| rest.starts_with('.'));
        if encloses && best.is_none_or(|(len, _)| full.len() > len) {
            best = Some((full.len(), i + 1));
        }
    }
    best.map(|(_, line)| line)
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleConfig {
    pub name: String,
    /// `L`, front axle to rear axle.
    pub wheelbase_m: f64,
    /// `L_H`, rear axle to hitch; positive behind the axle, negative in front.
    pub hitch_offset_m: f64,
    /// Road-wheel lock angle, either way.
    pub max_road_wheel_angle_deg: f64,
    /// `[steering_wheel_deg, road_wheel_deg]` pairs for left turns from `[0, 0]`.
    pub steering_table_deg: Vec<[f64; 2]>,
    /// Front axle to front bumper (drawing).
    pub front_overhang_m: f64,
    /// Rear axle to rear bumper (drawing).
    pub rear_overhang_m: f64,
    pub width_m: f64,
    /// Rear wheel centre to wheel centre (wheel tracks).
    pub track_m: f64,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrailerConfig {
    pub name: String,
    /// The name this trailer's learned profile is kept under in the state
    /// directory (`trailers/<profile>.toml`); none: the last active
    /// trailer's, else `default`. A mapped CAN signal
    /// (`can.trailer_select`) or `--trailer` overrides it.
    #[serde(skip)]
    pub profile: Option<crate::core::trailer_name::TrailerName>,
    /// `profile` as written, checked by [`Config::validate`] (so that a
    /// bad name is refused naming the key, as every other value is).
    #[serde(default, rename = "profile")]
    profile_text: Option<String>,
    /// Informative: ball, fifth_wheel, gooseneck, pintle.
    pub hitch_type: HitchType,
    /// `L_T`, hitch to trailer axle (for tandem axles, to the axle group's
    /// effective centre).
    pub length_m: f64,
    /// Hitch angle at which cab and trailer (or drawbar and bumper) touch.
    pub mechanical_hitch_limit_deg: f64,
    /// Hitch to the front face of the trailer body, along the trailer axis.
    pub body_front_m: f64,
    /// Hitch to the rear face of the trailer body.
    pub body_rear_m: f64,
    pub width_m: f64,
    pub track_m: f64,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PredictionConfig {
    /// Advisory preview duration (paper: 1 s).
    pub horizon_s: f64,
    /// Preview speed while standing still (paper: -1 m/s).
    pub nominal_speed_mps: f64,
    pub standstill_speed_mps: f64,
    /// RK4 step, as distance travelled.
    pub step_m: f64,
    /// Length of the predicted paths.
    pub path_length_m: f64,
    pub max_jackknife_search_m: f64,
    /// Largest speed magnitude accepted as input: the kinematic model holds
    /// at parking speeds only.
    pub max_speed_mps: f64,
}

impl Default for PredictionConfig {
    fn default() -> Self {
        let h = Horizon::default();
        Self {
            horizon_s: h.duration_s,
            nominal_speed_mps: h.nominal_speed_mps,
            standstill_speed_mps: h.standstill_speed_mps,
            step_m: h.step_m,
            path_length_m: h.path_length_m,
            max_jackknife_search_m: h.max_jackknife_search_m,
            max_speed_mps: 10.0,
        }
    }
}

/// Thresholds for `WarningLevel`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WarningConfig {
    /// Margin to the jackknife angle below which the warning is "caution".
    pub caution_margin_deg: f64,
    /// Margin below which it is "jackknife imminent".
    pub imminent_margin_deg: f64,
    /// Reverse distance to jackknife below which it is "imminent" as well.
    pub imminent_distance_m: f64,
}

impl Default for WarningConfig {
    fn default() -> Self {
        Self {
            caution_margin_deg: 15.0,
            imminent_margin_deg: 5.0,
            imminent_distance_m: 1.0,
        }
    }
}

/// Learning the trailer, checking the hitch sensor (`[learning]`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LearningConfig {
    /// Learn the trailer's length, hitch offset and sensor offset while
    /// driving, and use them once learned. Off: the configured values, as
    /// given (what `predict` always uses).
    pub enabled: bool,
    /// Check the hitch sensor against the model (stuck, bias step, wrong
    /// sign, off equilibrium); a fault withdraws the advice.
    pub monitor: bool,
    /// The hitch sensor's zero offset as known before driving (reading =
    /// angle + offset), deg: the prior, with `trailer.length_m` and
    /// `vehicle.hitch_offset_m`.
    pub sensor_offset_deg: f64,
    /// How well the prior is known (one standard deviation).
    pub length_sigma_percent: f64,
    pub hitch_offset_sigma_m: f64,
    pub sensor_offset_sigma_deg: f64,
    /// The hitch sensor's noise (one sample's standard deviation), deg.
    pub sensor_noise_deg: f64,
    /// The hitch reading absent this long, then back: a new connection,
    /// and learning starts again from the prior.
    pub reconnect_s: f64,
    /// How much older the hitch reading is than the steering and speed
    /// that arrive with it (the sensor's latency, a gateway's delay, the
    /// steering actuator's lag), ms: the estimator and the monitor pair
    /// each reading with the steering and speed of that much earlier.
    pub hitch_lag_ms: f64,
}

impl Default for LearningConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            monitor: true,
            sensor_offset_deg: 0.0,
            length_sigma_percent: 30.0,
            hitch_offset_sigma_m: 0.3,
            sensor_offset_sigma_deg: 3.0,
            sensor_noise_deg: 0.3,
            reconnect_s: 1.0,
            hitch_lag_ms: 0.0,
        }
    }
}

/// The daemon's own rates.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DaemonConfig {
    /// Advisory cycle rate: one prediction and one `TRAILER_ADVISORY` per
    /// cycle.
    pub cycle_hz: f64,
    /// Period of the health summary log line (rates, errors, latency,
    /// CPU and memory), and of the health CAN message when enabled.
    pub summary_interval_s: f64,
    /// Run the cycle on the arrival of this mapped message (e.g.
    /// "HITCH_ANGLE") rather than on a free-running timer: the advisory then
    /// leaves within the processing time of its newest input. A cycle needs
    /// 3/4 of a period since the last one; when the message stops, the
    /// timer takes over 1.5 periods after the last cycle.
    pub sync_message: Option<String>,
    /// Send this DBC message (e.g. "ADVISOR_HEALTH") with the health figures
    /// at every summary.
    pub health_message: Option<String>,
    /// Send this DBC message (e.g. "ADVISOR_TRAILER") with the trailer
    /// tracker's state every `GenMsgCycleTime` of it: the learning state,
    /// the sensor fault, the geometry in use and the prediction errors.
    pub trailer_message: Option<String>,
}

impl Default for DaemonConfig {
    fn default() -> Self {
        Self {
            cycle_hz: 50.0,
            summary_interval_s: 60.0,
            sync_message: None,
            health_message: None,
            trailer_message: None,
        }
    }
}

/// A whole configuration file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    pub vehicle: VehicleConfig,
    pub trailer: TrailerConfig,
    #[serde(default)]
    pub prediction: PredictionConfig,
    #[serde(default)]
    pub warning: WarningConfig,
    #[serde(default)]
    pub daemon: DaemonConfig,
    #[serde(default)]
    pub learning: LearningConfig,
    /// CAN input and output (`[can]`): absent for model-only use.
    #[serde(default)]
    pub can: Option<can::CanConfig>,
    /// The overlay's panel, pixel format, frame rate and PNG dumps.
    #[serde(default)]
    pub display: display::DisplayConfig,
    /// Where the file came from, for error messages.
    #[serde(skip)]
    pub source: PathBuf,
}

impl Config {
    /// Reads, parses and validates a file of at most
    /// [`crate::files::MAX_CONFIG_BYTES`].
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        use crate::files::{MAX_CONFIG_BYTES, ReadError, read_capped_to_string};
        let text = read_capped_to_string(path, MAX_CONFIG_BYTES, "a configuration").map_err(
            |e| match e {
                ReadError::Io { path, error } => ConfigError::Read { path, error },
                too_large @ ReadError::TooLarge { .. } => ConfigError::TooLarge(too_large),
            },
        )?;
        Self::from_toml(&text, path)
    }

    /// Parses and validates TOML text; `path` is only used in messages.
    pub fn from_toml(text: &str, path: &Path) -> Result<Self, ConfigError> {
        let mut config: Config = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: path.to_owned(),
            message: toml_error_text(&e, text),
        })?;
        config.source = path.to_owned();
        config.validate().map_err(|e| e.located(text))?;
        config.trailer.profile = config
            .trailer
            .profile_text
            .as_deref()
            .and_then(|name| crate::core::trailer_name::TrailerName::new(name).ok());
        Ok(config)
    }

    fn invalid(
        &self,
        key: &str,
        value: impl std::fmt::Display,
        expected: impl Into<String>,
    ) -> ConfigError {
        ConfigError::Invalid {
            path: self.source.clone(),
            line: None,
            key: key.to_owned(),
            value: short_number(&value.to_string()),
            expected: expected.into(),
        }
    }

    fn check(
        &self,
        key: &str,
        value: f64,
        range: RangeInclusive<f64>,
        unit: &str,
    ) -> Result<(), ConfigError> {
        if value.is_finite() && range.contains(&value) {
            Ok(())
        } else {
            Err(self.invalid(
                key,
                value,
                format!(
                    "a number in {}..={} {unit}",
                    short_number(&range.start().to_string()),
                    short_number(&range.end().to_string())
                ),
            ))
        }
    }

    /// Checks every value; the first problem found is returned.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let v = &self.vehicle;
        let t = &self.trailer;
        let p = &self.prediction;
        let w = &self.warning;
        self.check("vehicle.wheelbase_m", v.wheelbase_m, 0.5..=12.0, "m")?;
        self.check("vehicle.hitch_offset_m", v.hitch_offset_m, -3.0..=6.0, "m")?;
        self.check(
            "vehicle.max_road_wheel_angle_deg",
            v.max_road_wheel_angle_deg,
            5.0..=60.0,
            "deg",
        )?;
        self.check(
            "vehicle.front_overhang_m",
            v.front_overhang_m,
            0.0..=5.0,
            "m",
        )?;
        self.check("vehicle.rear_overhang_m", v.rear_overhang_m, 0.0..=8.0, "m")?;
        self.check("vehicle.width_m", v.width_m, 0.5..=3.5, "m")?;
        self.check(
            "vehicle.track_m",
            v.track_m,
            0.3..=v.width_m.max(0.3),
            "m (at most vehicle.width_m)",
        )?;
        let table = SteeringTable::from_degrees(&v.steering_table_deg)
            .map_err(|e: SteeringTableError| self.table_error(&e))?;
        if table.max_road_wheel_rad() < v.max_road_wheel_angle_deg.to_radians() - 1e-9 {
            return Err(self.invalid(
                "vehicle.steering_table_deg",
                format!(
                    "[.., [{}, {}]]",
                    short_number(&table.max_steering_wheel_rad().to_degrees().to_string()),
                    short_number(&table.max_road_wheel_rad().to_degrees().to_string())
                ),
                format!(
                    "a last road-wheel angle of at least vehicle.max_road_wheel_angle_deg = {}",
                    v.max_road_wheel_angle_deg
                ),
            ));
        }
        if let Some(name) = &t.profile_text
            && let Err(e) = crate::core::trailer_name::TrailerName::new(name)
        {
            return Err(self.invalid(
                "trailer.profile",
                format!("{:?}", e.name),
                "1 to 64 of A-Z a-z 0-9 _ -",
            ));
        }
        self.check("trailer.length_m", t.length_m, 0.5..=20.0, "m")?;
        // A fifth wheel sits between the axles: a hitch at or ahead of the
        // front axle is no vehicle. Any hitch behind it is a real rig, also
        // one farther behind the axle than the trailer is long (a motorhome
        // with a long overhang towing a short trailer).
        if -v.hitch_offset_m >= v.wheelbase_m {
            return Err(self.invalid(
                "vehicle.hitch_offset_m",
                v.hitch_offset_m,
                format!(
                    "a hitch behind the front axle: more than -vehicle.wheelbase_m = {}",
                    short_number(&(-v.wheelbase_m).to_string())
                ),
            ));
        }
        self.check(
            "trailer.mechanical_hitch_limit_deg",
            t.mechanical_hitch_limit_deg,
            5.0..=90.0,
            "deg",
        )?;
        self.check("trailer.body_front_m", t.body_front_m, -3.0..=20.0, "m")?;
        self.check(
            "trailer.body_rear_m",
            t.body_rear_m,
            (t.body_front_m + 0.1)..=25.0,
            "m (behind trailer.body_front_m)",
        )?;
        self.check("trailer.width_m", t.width_m, 0.3..=3.5, "m")?;
        self.check(
            "trailer.track_m",
            t.track_m,
            0.3..=t.width_m.max(0.3),
            "m (at most trailer.width_m)",
        )?;
        self.check("prediction.horizon_s", p.horizon_s, 0.01..=60.0, "s")?;
        // The range is of the magnitude; the value quoted is the file's.
        let nominal = p.nominal_speed_mps;
        if !(nominal.is_finite() && (0.1..=5.0).contains(&nominal.abs())) {
            return Err(self.invalid(
                "prediction.nominal_speed_mps",
                nominal,
                "a number in 0.1..=5 m/s in magnitude",
            ));
        }
        self.check(
            "prediction.standstill_speed_mps",
            p.standstill_speed_mps,
            0.0..=1.0,
            "m/s",
        )?;
        self.check("prediction.step_m", p.step_m, 0.001..=1.0, "m")?;
        self.check(
            "prediction.path_length_m",
            p.path_length_m,
            0.0..=100.0,
            "m",
        )?;
        self.check(
            "prediction.max_jackknife_search_m",
            p.max_jackknife_search_m,
            1.0..=1000.0,
            "m",
        )?;
        self.check(
            "prediction.max_speed_mps",
            p.max_speed_mps,
            0.1..=30.0,
            "m/s",
        )?;
        if p.standstill_speed_mps >= p.max_speed_mps {
            return Err(self.invalid(
                "prediction.standstill_speed_mps",
                p.standstill_speed_mps,
                format!(
                    "less than prediction.max_speed_mps = {} (no speed would ever be valid)",
                    p.max_speed_mps
                ),
            ));
        }
        if p.path_length_m / p.step_m > 10_000.0
            || p.horizon_s * p.max_speed_mps / p.step_m > 100_000.0
        {
            return Err(self.invalid(
                "prediction.step_m",
                p.step_m,
                "a step giving at most 10000 path steps and 100000 horizon steps",
            ));
        }
        self.check(
            "warning.caution_margin_deg",
            w.caution_margin_deg,
            0.0..=90.0,
            "deg",
        )?;
        self.check(
            "warning.imminent_margin_deg",
            w.imminent_margin_deg,
            0.0..=w.caution_margin_deg,
            "deg (at most warning.caution_margin_deg)",
        )?;
        self.check(
            "warning.imminent_distance_m",
            w.imminent_distance_m,
            0.0..=100.0,
            "m",
        )?;
        self.check("daemon.cycle_hz", self.daemon.cycle_hz, 1.0..=1000.0, "Hz")?;
        self.check(
            "daemon.summary_interval_s",
            self.daemon.summary_interval_s,
            1.0..=86400.0,
            "s",
        )?;
        self.validate_jackknife_angle()?;
        self.validate_learning()?;
        if let Some(can) = &self.can {
            can.validate(&self.source)?;
        }
        self.display.validate(&self.source)?;
        Ok(())
    }

    /// A rig whose jackknife angle is a fraction of a degree cannot be
    /// reversed at all: its numbers are wrong, not the rig.
    fn validate_jackknife_angle(&self) -> Result<(), ConfigError> {
        const MIN_JACKKNIFE_DEG: f64 = 1.0;
        let jackknife_deg = self.geometry().jackknife_limit().angle_rad.to_degrees();
        if jackknife_deg.is_finite() && jackknife_deg >= MIN_JACKKNIFE_DEG {
            return Ok(());
        }
        let v = &self.vehicle;
        Err(self.invalid(
            "trailer.length_m",
            self.trailer.length_m,
            format!(
                "a rig that can turn: with vehicle.wheelbase_m = {}, vehicle.hitch_offset_m = {} and \
                 vehicle.max_road_wheel_angle_deg = {} the jackknife angle is {:.2}°, expected at least {MIN_JACKKNIFE_DEG}°",
                v.wheelbase_m,
                v.hitch_offset_m,
                v.max_road_wheel_angle_deg,
                jackknife_deg
            ),
        ))
    }

    fn validate_learning(&self) -> Result<(), ConfigError> {
        let l = &self.learning;
        self.check(
            "learning.sensor_offset_deg",
            l.sensor_offset_deg,
            -20.0..=20.0,
            "deg",
        )?;
        self.check(
            "learning.length_sigma_percent",
            l.length_sigma_percent,
            0.1..=100.0,
            "%",
        )?;
        self.check(
            "learning.hitch_offset_sigma_m",
            l.hitch_offset_sigma_m,
            0.001..=5.0,
            "m",
        )?;
        self.check(
            "learning.sensor_offset_sigma_deg",
            l.sensor_offset_sigma_deg,
            0.01..=20.0,
            "deg",
        )?;
        self.check(
            "learning.sensor_noise_deg",
            l.sensor_noise_deg,
            0.01..=10.0,
            "deg",
        )?;
        self.check("learning.reconnect_s", l.reconnect_s, 0.1..=600.0, "s")?;
        self.check("learning.hitch_lag_ms", l.hitch_lag_ms, 0.0..=500.0, "ms")
    }

    pub fn geometry(&self) -> Geometry {
        Geometry {
            wheelbase_m: self.vehicle.wheelbase_m,
            hitch_offset_m: self.vehicle.hitch_offset_m,
            trailer_length_m: self.trailer.length_m,
            max_road_wheel_angle_rad: self.vehicle.max_road_wheel_angle_deg.to_radians(),
            mechanical_hitch_limit_rad: self.trailer.mechanical_hitch_limit_deg.to_radians(),
        }
    }

    pub fn horizon(&self) -> Horizon {
        let p = &self.prediction;
        Horizon {
            duration_s: p.horizon_s,
            nominal_speed_mps: p.nominal_speed_mps,
            standstill_speed_mps: p.standstill_speed_mps,
            step_m: p.step_m,
            path_length_m: p.path_length_m,
            max_jackknife_search_m: p.max_jackknife_search_m,
        }
    }

    pub fn outline(&self) -> Outline {
        Outline {
            vehicle_track_m: self.vehicle.track_m,
            trailer_body_front_m: self.trailer.body_front_m,
            trailer_body_rear_m: self.trailer.body_rear_m,
            trailer_width_m: self.trailer.width_m,
        }
    }

    pub fn predictor(&self) -> Predictor {
        Predictor::new(self.geometry(), self.horizon(), self.outline())
    }

    /// The steering table; validation has already accepted it.
    pub fn steering_table(&self) -> Result<SteeringTable, ConfigError> {
        SteeringTable::from_degrees(&self.vehicle.steering_table_deg)
            .map_err(|e| self.table_error(&e))
    }

    fn table_error(&self, e: &SteeringTableError) -> ConfigError {
        self.invalid(
            "vehicle.steering_table_deg",
            "[...]",
            format!("[steering_wheel_deg, road_wheel_deg] pairs from [0, 0], increasing in both columns ({e})"),
        )
    }
}
