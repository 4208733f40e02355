//! The `[can]` section of a vehicle configuration: which DBC to read, which
//! message and signal carries each input role, how to check each message
//! (counter, CRC), and where the advisory goes. Another vehicle is
//! supported by editing this section, not the code.
//!
//! Serde checks the shape (unknown keys refused); [`CanConfig::validate`]
//! checks the numbers, naming file and key. Whether the names exist in the
//! DBC is checked when the plan is compiled ([`super::plan`]),
//! which needs the DBC file.

use crate::can::e2e::E2eKind;
use crate::config::ConfigError;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use toml::Spanned;

/// `[can]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CanConfig {
    /// DBC file, relative to this config file's directory; `${VAR}` is
    /// replaced by the environment variable `VAR`.
    pub dbc: Spanned<String>,
    /// More DBC files (same path rules), searched after `dbc` for message
    /// names: e.g. a retrofit hitch-angle sensor described by
    /// `dbc/reference.dbc` on a car whose own DBC has none.
    #[serde(default)]
    pub extra_dbc: Vec<Spanned<String>>,
    /// Timeout as a multiple of the message's cycle time (openpilot: 10).
    #[serde(default = "default_timeout_cycles")]
    pub timeout_cycles: f64,
    /// Leaky count of counter jumps at which a message stays invalid until
    /// as many in-sequence frames have arrived (openpilot's MAX_BAD_COUNTER).
    #[serde(default = "default_max_bad_counters")]
    pub max_bad_counters: u8,
    pub steering_wheel_angle: Option<RoleSignal>,
    pub steering_wheel_rate: Option<RoleSignal>,
    /// Four per-wheel speeds, or use `vehicle_speed`.
    pub wheel_speeds: Option<WheelSpeeds>,
    pub vehicle_speed: Option<RoleSignal>,
    /// Gear or driving direction.
    pub direction: Option<DirectionSignal>,
    pub hitch_angle: Option<RoleSignal>,
    pub hitch_status: Option<StatusSignal>,
    /// A signal saying which trailer is hitched, and the trailer of each
    /// of its values: the run's trailer profile follows it.
    pub trailer_select: Option<TrailerSelectSignal>,
    /// Per-message checks, by DBC message name.
    #[serde(default)]
    pub messages: BTreeMap<Spanned<String>, MessageConfig>,
    /// The advisory message this daemon sends.
    pub output: Option<OutputConfig>,
}

fn default_timeout_cycles() -> f64 {
    10.0
}

fn default_max_bad_counters() -> u8 {
    5
}

fn one() -> f64 {
    1.0
}

/// A numeric input role. The value used is
/// `(invert ? -dbc_value : dbc_value) * scale + offset`, in the role's unit:
/// degrees (left positive) for angles, deg/s for rates, m/s for speeds.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoleSignal {
    pub message: Spanned<String>,
    pub signal: Spanned<String>,
    #[serde(default)]
    pub invert: bool,
    #[serde(default = "one")]
    pub scale: f64,
    #[serde(default)]
    pub offset: f64,
    /// Accepted range after the transform (defaults per role).
    pub min: Option<f64>,
    pub max: Option<f64>,
    /// Largest plausible rate of change, role unit per second (defaults per
    /// role; 0 disables the check).
    pub max_rate_per_s: Option<f64>,
    /// Raw values meaning "not available", besides those the DBC's `VAL_`
    /// names SNA / invalid / fault / no data / unknown.
    #[serde(default)]
    pub sna: Vec<i64>,
}

/// `[can.wheel_speeds]`: one signal per wheel (speed magnitudes in m/s
/// after the transform).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WheelSpeeds {
    pub front_left: RoleSignal,
    pub front_right: RoleSignal,
    pub rear_left: RoleSignal,
    pub rear_right: RoleSignal,
}

/// A gear or direction signal. Values are raw integers, as `VAL_` lines
/// write them. When `forward` is empty, every value that is not reverse,
/// neutral, park or SNA counts as forward; otherwise a value in no list is
/// out of range.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DirectionSignal {
    pub message: Spanned<String>,
    pub signal: Spanned<String>,
    pub reverse: Vec<i64>,
    #[serde(default)]
    pub forward: Vec<i64>,
    #[serde(default)]
    pub neutral: Vec<i64>,
    #[serde(default)]
    pub park: Vec<i64>,
    #[serde(default)]
    pub sna: Vec<i64>,
}

/// A sensor status signal: the hitch angle is used only while it reads one
/// of the `ok` raw values.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StatusSignal {
    pub message: Spanned<String>,
    pub signal: Spanned<String>,
    pub ok: Vec<i64>,
    #[serde(default)]
    pub sna: Vec<i64>,
}

/// `[can.trailer_select]`: the signal that tells which trailer is hitched
/// (a trailer id, trailer lights connected) and, in
/// `[can.trailer_select.trailers]`, the trailer each of its values means
/// (`1 = "boat"`): the value as the DBC scales it, a whole number. A value
/// the table does not list (no trailer, lights off) names none, and the
/// run falls back to the config's `trailer.profile`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrailerSelectSignal {
    pub message: Spanned<String>,
    pub signal: Spanned<String>,
    /// Raw values meaning "not available", besides the DBC's SNA `VAL_`s.
    #[serde(default)]
    pub sna: Vec<i64>,
    /// Signal value (the key, a whole number) to trailer name.
    pub trailers: BTreeMap<String, crate::core::trailer_name::TrailerName>,
}

impl TrailerSelectSignal {
    /// The table as (value, trailer), in value order; every key a whole
    /// number, no value and no trailer twice. The first problem names its
    /// key (`can.trailer_select.trailers.KEY`).
    pub fn table(
        &self,
        path: &Path,
    ) -> Result<Vec<(i64, crate::core::trailer_name::TrailerName)>, ConfigError> {
        const KEY: &str = "can.trailer_select.trailers";
        if self.trailers.is_empty() {
            return Err(invalid(
                path,
                KEY,
                "{}",
                "at least one `VALUE = \"trailer\"` line: the trailer each value of the signal means",
            ));
        }
        let mut table: Vec<(i64, crate::core::trailer_name::TrailerName, &str)> = Vec::new();
        for (key, name) in &self.trailers {
            let value: i64 = key.trim().parse().map_err(|_| {
                invalid(
                    path,
                    &format!("{KEY}.{key}"),
                    format!("{:?}", name.as_str()),
                    &format!("a whole number as the key (the signal's value), not {key:?}"),
                )
            })?;
            if let Some((_, _, other)) = table.iter().find(|(v, _, _)| *v == value) {
                return Err(invalid(
                    path,
                    &format!("{KEY}.{key}"),
                    format!("{:?}", name.as_str()),
                    &format!("a value of its own (key {other} is already value {value})"),
                ));
            }
            if let Some((_, _, other)) = table.iter().find(|(_, n, _)| n == name) {
                return Err(invalid(
                    path,
                    &format!("{KEY}.{key}"),
                    format!("{:?}", name.as_str()),
                    &format!("a trailer of its own (value {other} already selects it)"),
                ));
            }
            table.push((value, name.clone(), key));
        }
        table.sort_by_key(|(v, _, _)| *v);
        Ok(table.into_iter().map(|(v, n, _)| (v, n)).collect())
    }
}

/// `[can.messages.NAME]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MessageConfig {
    #[serde(default = "no_e2e")]
    pub e2e: E2eKind,
    /// Alive-counter signal (needed unless `e2e = "none"`).
    pub counter: Option<Spanned<String>>,
    /// CRC signal: 8 bits, byte aligned (needed for the CRC kinds).
    pub crc: Option<Spanned<String>>,
    /// E2E data id (needed for the CRC kinds).
    pub data_id: Option<u16>,
    /// Cycle time, overriding (or standing in for) `GenMsgCycleTime`.
    pub cycle_ms: Option<f64>,
    /// Overrides `can.timeout_cycles` for this message.
    pub timeout_cycles: Option<f64>,
}

fn no_e2e() -> E2eKind {
    E2eKind::None
}

/// `[can.output]`: the advisory message.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputConfig {
    /// DBC holding the message; defaults to `can.dbc`. Same path rules.
    pub dbc: Option<Spanned<String>>,
    pub message: Spanned<String>,
    #[serde(default = "no_e2e")]
    pub e2e: E2eKind,
    pub counter: Option<Spanned<String>>,
    pub crc: Option<Spanned<String>>,
    pub data_id: Option<u16>,
}

fn invalid(path: &Path, key: &str, value: impl std::fmt::Display, expected: &str) -> ConfigError {
    ConfigError::Invalid {
        path: path.to_owned(),
        line: None,
        key: key.to_owned(),
        value: super::short_number(&value.to_string()),
        expected: expected.to_owned(),
    }
}

impl DirectionSignal {
    /// A raw value in two lists would mean two gears; list order must not
    /// decide which.
    fn validate_disjoint(&self, path: &Path) -> Result<(), ConfigError> {
        let lists = [
            ("reverse", &self.reverse),
            ("forward", &self.forward),
            ("neutral", &self.neutral),
            ("park", &self.park),
        ];
        for (i, (name, list)) in lists.iter().enumerate() {
            for (other, other_list) in &lists[i + 1..] {
                if let Some(v) = list.iter().find(|v| other_list.contains(v)) {
                    return Err(invalid(
                        path,
                        &format!("can.direction.{other}"),
                        format!("[.., {v}, ..]"),
                        &format!(
                            "no raw value that is also in can.direction.{name} (each value means one gear)"
                        ),
                    ));
                }
            }
        }
        Ok(())
    }
}

fn check_range(
    path: &Path,
    key: &str,
    value: f64,
    lo: f64,
    hi: f64,
    unit: &str,
) -> Result<(), ConfigError> {
    if value.is_finite() && (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(invalid(
            path,
            key,
            value,
            &format!("a number in {lo}..={hi}{unit}"),
        ))
    }
}

impl RoleSignal {
    fn validate(&self, path: &Path, key: &str) -> Result<(), ConfigError> {
        if !self.scale.is_finite() || self.scale == 0.0 {
            return Err(invalid(
                path,
                &format!("{key}.scale"),
                self.scale,
                "a finite, non-zero number",
            ));
        }
        check_range(path, &format!("{key}.offset"), self.offset, -1e6, 1e6, "")?;
        for (name, v) in [("min", self.min), ("max", self.max)] {
            if let Some(v) = v {
                check_range(path, &format!("{key}.{name}"), v, -1e9, 1e9, "")?;
            }
        }
        if let (Some(lo), Some(hi)) = (self.min, self.max)
            && lo >= hi
        {
            return Err(invalid(
                path,
                &format!("{key}.max"),
                hi,
                &format!("more than {key}.min = {lo}"),
            ));
        }
        if let Some(rate) = self.max_rate_per_s {
            check_range(
                path,
                &format!("{key}.max_rate_per_s"),
                rate,
                0.0,
                1e9,
                " (0 = unchecked)",
            )?;
        }
        Ok(())
    }
}

fn e2e_fields(
    path: &Path,
    key: &str,
    e2e: E2eKind,
    counter: Option<&Spanned<String>>,
    crc: Option<&Spanned<String>>,
    data_id: Option<u16>,
) -> Result<(), ConfigError> {
    if e2e.has_counter() && counter.is_none() {
        return Err(invalid(
            path,
            &format!("{key}.counter"),
            "(missing)",
            &format!(
                "the alive-counter signal's name, as e2e = \"{}\"",
                e2e.name()
            ),
        ));
    }
    if e2e.has_crc() {
        if crc.is_none() {
            return Err(invalid(
                path,
                &format!("{key}.crc"),
                "(missing)",
                &format!("the CRC signal's name, as e2e = \"{}\"", e2e.name()),
            ));
        }
        if data_id.is_none() {
            return Err(invalid(
                path,
                &format!("{key}.data_id"),
                "(missing)",
                &format!("the E2E data id (0..=65535), as e2e = \"{}\"", e2e.name()),
            ));
        }
    }
    Ok(())
}

impl CanConfig {
    /// Checks the numbers; `path` names the file in errors.
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        if self.dbc.get_ref().trim().is_empty() {
            return Err(invalid(path, "can.dbc", "\"\"", "a DBC file path"));
        }
        check_range(
            path,
            "can.timeout_cycles",
            self.timeout_cycles,
            1.0,
            1000.0,
            " cycles",
        )?;
        if !(1..=100).contains(&self.max_bad_counters) {
            return Err(invalid(
                path,
                "can.max_bad_counters",
                self.max_bad_counters,
                "an integer in 1..=100",
            ));
        }
        let mut roles: Vec<(String, &RoleSignal)> = Vec::new();
        for (key, role) in [
            ("steering_wheel_angle", &self.steering_wheel_angle),
            ("steering_wheel_rate", &self.steering_wheel_rate),
            ("vehicle_speed", &self.vehicle_speed),
            ("hitch_angle", &self.hitch_angle),
        ] {
            if let Some(role) = role {
                roles.push((format!("can.{key}"), role));
            }
        }
        if let Some(w) = &self.wheel_speeds {
            for (key, role) in [
                ("front_left", &w.front_left),
                ("front_right", &w.front_right),
                ("rear_left", &w.rear_left),
                ("rear_right", &w.rear_right),
            ] {
                roles.push((format!("can.wheel_speeds.{key}"), role));
            }
        }
        for (key, role) in roles {
            role.validate(path, &key)?;
        }
        if let Some(d) = &self.direction {
            if d.reverse.is_empty() {
                return Err(invalid(
                    path,
                    "can.direction.reverse",
                    "[]",
                    "the raw value(s) that mean reverse",
                ));
            }
            d.validate_disjoint(path)?;
        }
        if let Some(s) = &self.hitch_status
            && s.ok.is_empty()
        {
            return Err(invalid(
                path,
                "can.hitch_status.ok",
                "[]",
                "the raw value(s) that mean the sensor is OK",
            ));
        }
        if let Some(select) = &self.trailer_select {
            select.table(path)?;
        }
        for (name, m) in &self.messages {
            let key = format!("can.messages.{}", name.get_ref());
            e2e_fields(
                path,
                &key,
                m.e2e,
                m.counter.as_ref(),
                m.crc.as_ref(),
                m.data_id,
            )?;
            if let Some(ms) = m.cycle_ms {
                check_range(path, &format!("{key}.cycle_ms"), ms, 0.1, 60_000.0, " ms")?;
            }
            if let Some(t) = m.timeout_cycles {
                check_range(
                    path,
                    &format!("{key}.timeout_cycles"),
                    t,
                    1.0,
                    1000.0,
                    " cycles",
                )?;
            }
        }
        if let Some(o) = &self.output {
            e2e_fields(
                path,
                "can.output",
                o.e2e,
                o.counter.as_ref(),
                o.crc.as_ref(),
                o.data_id,
            )?;
        }
        Ok(())
    }

    /// The DBC's path: `${VAR}` expanded from the environment, relative
    /// paths taken from the config file's directory.
    pub fn dbc_path(&self, config_path: &Path) -> Result<PathBuf, ConfigError> {
        resolve_path(self.dbc.get_ref(), "can.dbc", config_path, |var| {
            std::env::var(var).ok()
        })
    }

    /// As [`Self::dbc_path`] with the variables looked up by `env`.
    pub fn dbc_path_with(
        &self,
        config_path: &Path,
        env: impl Fn(&str) -> Option<String>,
    ) -> Result<PathBuf, ConfigError> {
        resolve_path(self.dbc.get_ref(), "can.dbc", config_path, env)
    }
}

/// Expands `${VAR}` and resolves `text` against the directory of
/// `config_path`. `key` names the setting in errors.
pub fn resolve_path(
    text: &str,
    key: &str,
    config_path: &Path,
    env: impl Fn(&str) -> Option<String>,
) -> Result<PathBuf, ConfigError> {
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(start) = rest.find("${") {
        out.push_str(&rest[..start]);
        let after = &rest[start + 2..];
        let Some(end) = after.find('}') else {
            return Err(invalid(
                config_path,
                key,
                format!("{text:?}"),
                "`${NAME}` with a closing brace",
            ));
        };
        let name = &after[..end];
        match env(name) {
            Some(value) if !value.is_empty() => out.push_str(&value),
            _ => {
                return Err(invalid(
                    config_path,
                    key,
                    format!("{text:?}"),
                    &format!(
                        "the environment variable {name} to be set (for OPENDBC_DIR: run scripts/fetch-test-deps)"
                    ),
                ));
            }
        }
        rest = &after[end + 1..];
    }
    out.push_str(rest);
    let path = PathBuf::from(out);
    Ok(tidy_path(&if path.is_absolute() {
        path
    } else {
        config_path
            .parent()
            .unwrap_or_else(|| Path::new(""))
            .join(path)
    }))
}

/// `dir/../x` as `x` and `./x` as `x`, so that a path in a message reads as
/// a person would write it. A `..` stays after a symlink (its parent is
/// elsewhere) and where there is nothing to step back over.
pub fn tidy_path(path: &Path) -> PathBuf {
    use std::path::Component;
    let mut out = PathBuf::new();
    for component in path.components() {
        match component {
            Component::CurDir => {}
            Component::ParentDir => {
                let real_folder =
                    matches!(out.components().next_back(), Some(Component::Normal(_)))
                        && std::fs::symlink_metadata(&out).is_ok_and(|m| m.is_dir());
                if real_folder {
                    out.pop();
                } else {
                    out.push("..");
                }
            }
            other => out.push(other),
        }
    }
    if out.as_os_str().is_empty() {
        PathBuf::from(".")
    } else {
        out
    }
}

/// Turns TOML byte offsets into line numbers, reading the config file once.
#[derive(Debug, Clone)]
pub struct ConfigLocator {
    pub path: PathBuf,
    line_starts: Vec<usize>,
}

impl ConfigLocator {
    /// Reads `path` (a missing file only loses the line numbers).
    pub fn new(path: &Path) -> Self {
        let text = std::fs::read_to_string(path).unwrap_or_default();
        Self::from_text(path, &text)
    }

    pub fn from_text(path: &Path, text: &str) -> Self {
        let mut line_starts = vec![0];
        line_starts.extend(text.match_indices('\n').map(|(i, _)| i + 1));
        if text.is_empty() {
            line_starts.clear();
        }
        Self {
            path: path.to_owned(),
            line_starts,
        }
    }

    /// 1-based line of a byte offset.
    pub fn line(&self, offset: usize) -> Option<usize> {
        if self.line_starts.is_empty() {
            return None;
        }
        Some(self.line_starts.partition_point(|&s| s <= offset))
    }

    /// `file:line` for a spanned value.
    pub fn at<T>(&self, spanned: &Spanned<T>) -> String {
        match self.line(spanned.span().start) {
            Some(line) => format!("{}:{line}", self.path.display()),
            None => self.path.display().to_string(),
        }
    }

    /// `file:line` of the line that starts with `header` (e.g. `[can]`).
    pub fn header(&self, text_header: &str) -> String {
        let text = std::fs::read_to_string(&self.path).unwrap_or_default();
        match text
            .lines()
            .position(|l| l.trim_start().starts_with(text_header))
        {
            Some(i) => format!("{}:{}", self.path.display(), i + 1),
            None => self.path.display().to_string(),
        }
    }
}
