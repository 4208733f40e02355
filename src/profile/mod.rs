//! Trailer profiles: each trailer's learned geometry and hitch-sensor
//! offset, kept between runs in a state directory.
//!
//! A [`Profile`] is one trailer's values as the estimator last had them
//! ([`crate::core::learn`]): its length `L_T`, the effective hitch offset
//! `L_H`, the hitch sensor's zero offset, their standard deviations, how
//! the learning stood and over what travel, and when it was written (the
//! caller passes the time in: nothing here reads a clock). It is the
//! estimator's prior the next time that trailer is hitched
//! ([`Profile::apply_to`]).
//!
//! On disk ([`ProfileStore`]), one TOML file per trailer,
//! `<state-dir>/trailers/<name>.toml`, and `<state-dir>/active` naming the
//! trailer used last:
//!
//! ```toml
//! # trailer-advisor trailer profile: written by the daemon or a replay, read back as the prior.
//! format_version = 1
//! name = "boat"
//! trailer_length_m = 4.25
//! trailer_length_sigma_m = 0.0625
//! hitch_offset_m = 1.05
//! hitch_offset_sigma_m = 0.03
//! sensor_offset_deg = 0.8
//! sensor_offset_sigma_deg = 0.05
//! state = "learned"
//! distance_m = 52.5
//! rows = 105
//! updated_unix_s = 1797500000
//! ```
//!
//! A file is written whole or not at all, and durably (a temporary file
//! synced, renamed over the old one, the directory synced): a kill or a
//! power loss mid-write leaves the old profile or the new one. One read
//! back is checked as hard as a config: TOML, every key known and present,
//! every value finite and physical, the version known, the name the file's
//! own. A file that fails is refused with its path and the reason
//! ([`ProfileError`]), and the caller uses the config's geometry.
//!
//! Which trailer a run uses is [`select_trailer`]: the `--trailer` option,
//! else a mapped CAN signal, else the config's `trailer.profile`, else the
//! last active; [`TrailerSelector`] follows it through a run (the CAN
//! signal must hold a change for [`SELECT_SETTLE_NS`]), [`DEFAULT_TRAILER`]
//! when nothing names one. When the daemon writes a learned profile is the
//! write policy, [`Writes`]. The daemon (`run --state-dir`) and `replay`
//! (`--state FILE`, the review's `trailers/NAME.toml`) use all of it.
//!
//! The TOML here is the state file's own format, not configuration: the
//! vehicle config is still read by [`crate::config`] alone. The name rule
//! ([`TrailerName`]) lives in [`crate::core::trailer_name`], so that the
//! config can refuse a bad name at its line.

mod policy;
mod select;
mod store;

pub use policy::{WritePolicy, WriteReason, Writes};
pub use select::{
    DEFAULT_TRAILER, SELECT_SETTLE_NS, SelectionInputs, TrailerSelection, TrailerSelector,
    TrailerSource, select_trailer, trailer_for_signal,
};
pub use store::{MAX_PROFILE_BYTES, ProfileError, ProfileStore, load_file, read_profile_file};

pub use crate::core::trailer_name::{NameError, TrailerName};

use crate::core::learn::{LearnParams, LearnState, TrailerEstimate};
use crate::core::trailer::{MAX_HITCH_OFFSET_MOVE_M, TrailerParams, TrailerTracker};
use serde::{Deserialize, Serialize};

/// The file format's version, `format_version` in every profile. A file
/// of another version is refused (named), not guessed at.
pub const FORMAT_VERSION: u32 = 1;

/// Physical bounds a profile's values must lie in. Wider than any rig the
/// config accepts, so a real trailer is never refused, narrow enough that
/// a corrupted number (a sign flipped, an exponent lost) is.
pub const LENGTH_RANGE_M: std::ops::RangeInclusive<f64> = 0.3..=30.0;
pub const MAX_ABS_HITCH_OFFSET_M: f64 = 10.0;
pub const MAX_ABS_SENSOR_OFFSET_DEG: f64 = 20.0;

/// Smallest prior standard deviations [`Profile::apply_to`] hands the
/// estimator, whatever the profile stored. The estimator forgets the
/// rows' information with travel but never the prior's, so a prior with a
/// near-zero σ would pin the values for good: a moved drawbar, a
/// re-mounted sensor or a profile learned wrong could never be learned
/// again. And a profile's σ is the posterior of every drive before it:
/// fed back as the prior unfloored, each restart would count the same
/// drives again and shrink it further. At these floors a few tens of
/// metres of excited driving outweigh the profile. Each sits above the
/// estimator's own "learned" thresholds (`LearnParams::for_rig`: 1.5 % of
/// the length, 0.1°), so the profile alone never pins a value the drive
/// has not confirmed.
pub const MIN_LENGTH_SIGMA_SHARE: f64 = 0.02;
pub const MIN_HITCH_OFFSET_SIGMA_M: f64 = 0.05;
pub const MIN_SENSOR_OFFSET_SIGMA_DEG: f64 = 0.2;

/// The estimator's states, each once (for reading a state back by name).
const STATES: [LearnState; 4] = [
    LearnState::Prior,
    LearnState::Learning,
    LearnState::Learned,
    LearnState::DiffersFromProfile,
];

/// Fails to compile when `LearnState` gains a variant [`STATES`] lacks.
const _: fn(LearnState) = |state| match state {
    LearnState::Prior
    | LearnState::Learning
    | LearnState::Learned
    | LearnState::DiffersFromProfile => {}
};

/// One trailer's learned values (see the module docs for the file).
#[derive(Debug, Clone, PartialEq)]
pub struct Profile {
    pub name: TrailerName,
    /// `L_T`, hitch to trailer axle.
    pub trailer_length_m: f64,
    pub trailer_length_sigma_m: f64,
    /// The effective `L_H` (+ behind the rear axle).
    pub hitch_offset_m: f64,
    pub hitch_offset_sigma_m: f64,
    /// What the hitch sensor reads with the trailer straight behind.
    pub sensor_offset_deg: f64,
    pub sensor_offset_sigma_deg: f64,
    pub state: LearnState,
    /// Travel the estimate was learned over, and its regression rows.
    pub distance_m: f64,
    pub rows: u64,
    /// Wall-clock time of the estimate, seconds since 1970 (UTC).
    pub updated_unix_s: i64,
}

/// The prior a profile gives the estimator: its values, and standard
/// deviations floored at the `MIN_*` constants.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProfilePrior {
    pub trailer_length_m: f64,
    pub hitch_offset_m: f64,
    pub sensor_offset_rad: f64,
    pub length_sigma_m: f64,
    pub hitch_offset_sigma_m: f64,
    pub sensor_offset_sigma_rad: f64,
}

/// The file as TOML has it. Field order is the file's line order.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ProfileFile {
    format_version: u32,
    name: String,
    trailer_length_m: f64,
    trailer_length_sigma_m: f64,
    hitch_offset_m: f64,
    hitch_offset_sigma_m: f64,
    sensor_offset_deg: f64,
    sensor_offset_sigma_deg: f64,
    state: String,
    distance_m: f64,
    rows: u64,
    updated_unix_s: i64,
}

/// Only the version, read first: a file of another version is named as
/// such, not as a file with unknown keys.
#[derive(Debug, Deserialize)]
struct VersionOnly {
    format_version: Option<toml::Value>,
}

const HEADER: &str = "# trailer-advisor trailer profile: written by the daemon or a replay, read back as the prior.\n";

impl Profile {
    /// The estimator's values as a profile of `name`, at wall-clock time
    /// `updated_unix_s`.
    pub fn from_estimate(
        name: TrailerName,
        estimate: &TrailerEstimate,
        updated_unix_s: i64,
    ) -> Self {
        Self {
            name,
            trailer_length_m: estimate.trailer_length_m,
            trailer_length_sigma_m: estimate.length_sigma_m(),
            hitch_offset_m: estimate.hitch_offset_m,
            hitch_offset_sigma_m: estimate.hitch_offset_sigma_m(),
            sensor_offset_deg: estimate.sensor_offset_rad.to_degrees(),
            sensor_offset_sigma_deg: estimate.sensor_offset_sigma_rad().to_degrees(),
            state: estimate.state,
            distance_m: estimate.distance_m,
            rows: estimate.rows,
            updated_unix_s,
        }
    }

    /// The prior for the estimator: the stored values, the stored σ
    /// floored (see [`MIN_LENGTH_SIGMA_SHARE`] for why).
    pub fn prior(&self) -> ProfilePrior {
        ProfilePrior {
            trailer_length_m: self.trailer_length_m,
            hitch_offset_m: self.hitch_offset_m,
            sensor_offset_rad: self.sensor_offset_deg.to_radians(),
            length_sigma_m: self
                .trailer_length_sigma_m
                .max(MIN_LENGTH_SIGMA_SHARE * self.trailer_length_m),
            hitch_offset_sigma_m: self.hitch_offset_sigma_m.max(MIN_HITCH_OFFSET_SIGMA_M),
            sensor_offset_sigma_rad: self
                .sensor_offset_sigma_deg
                .max(MIN_SENSOR_OFFSET_SIGMA_DEG)
                .to_radians(),
        }
    }

    /// Seeds `params` with [`Profile::prior`]: the prior's values and its
    /// standard deviations. The wheelbase, the gates and the thresholds
    /// stay the config's.
    pub fn apply_to(&self, params: &mut LearnParams) {
        let prior = self.prior();
        params.trailer_length_m = prior.trailer_length_m;
        params.hitch_offset_m = prior.hitch_offset_m;
        params.sensor_offset_rad = prior.sensor_offset_rad;
        params.length_sigma_share = prior.length_sigma_m / prior.trailer_length_m;
        params.hitch_offset_sigma_m = prior.hitch_offset_sigma_m;
        params.sensor_offset_sigma_rad = prior.sensor_offset_sigma_rad;
    }

    /// Seeds a tracker's parameters with this profile: the estimator's
    /// prior ([`Profile::apply_to`]), and the monitor's geometry, sensor
    /// offset and length σ, which follow the prior as they follow the
    /// config's values without a profile.
    pub fn apply_to_trailer(&self, params: &mut TrailerParams) {
        self.apply_to(&mut params.learn);
        let learn = &params.learn;
        let monitor = &mut params.monitor;
        monitor.geometry.trailer_length_m = learn.trailer_length_m;
        monitor.geometry.hitch_offset_m = learn.hitch_offset_m;
        monitor.sensor_offset_rad = learn.sensor_offset_rad;
        monitor.trailer_length_sigma_m = learn.length_sigma_share * learn.trailer_length_m;
    }

    /// Whether the profile fits the vehicle `params` were built for (the
    /// config's, before [`Profile::apply_to_trailer`]): a learned hitch
    /// offset more than [`MAX_HITCH_OFFSET_MOVE_M`] from the vehicle's is
    /// what the tracker takes for a scale error and never learns, so a
    /// profile holding one is of another vehicle (or was edited by hand).
    /// The reason, as `key = value: expected ...`.
    pub fn check_for(&self, params: &TrailerParams) -> Result<(), String> {
        let vehicle = params.learn.hitch_offset_m;
        if (self.hitch_offset_m - vehicle).abs() > MAX_HITCH_OFFSET_MOVE_M {
            return Err(format!(
                "hitch_offset_m = {}: expected within {MAX_HITCH_OFFSET_MOVE_M} m of the \
                 vehicle's hitch offset {vehicle} m (a profile of another vehicle?)",
                self.hitch_offset_m
            ));
        }
        let geometry = crate::core::model::Geometry {
            trailer_length_m: self.trailer_length_m,
            hitch_offset_m: self.hitch_offset_m,
            ..params.monitor.geometry
        };
        let jackknife_deg = geometry.jackknife_limit().angle_rad.to_degrees();
        if !(jackknife_deg.is_finite() && jackknife_deg >= 1.0) {
            return Err(format!(
                "trailer_length_m = {}: expected a rig that can turn (its jackknife angle is \
                 {jackknife_deg:.2} deg with this vehicle)",
                self.trailer_length_m
            ));
        }
        Ok(())
    }

    /// What a tracker has to keep as trailer `name`'s profile: its
    /// estimate, only while that estimate is learned and in use and the
    /// hitch sensor has no fault (a fault resets the estimate; a learned
    /// value the tracker refused, a scale error, is never in use). `None`
    /// otherwise: nothing worth writing over the profile on disk.
    /// `updated_unix_s` is 0: the writer stamps the wall-clock time.
    pub fn learned_by(tracker: &TrailerTracker, name: &TrailerName) -> Option<Self> {
        let estimate = tracker.estimate();
        let learned = matches!(
            estimate.state,
            LearnState::Learned | LearnState::DiffersFromProfile
        );
        (learned && tracker.in_use().learned && tracker.fault().is_none())
            .then(|| Self::from_estimate(name.clone(), &estimate, 0))
    }

    /// Every value finite and physical; the first that is not, as
    /// `key = value: expected ...`.
    pub fn check(&self) -> Result<(), String> {
        let finite = |key: &str, value: f64| {
            if value.is_finite() {
                Ok(())
            } else {
                Err(format!("{key} = {value}: expected a finite number"))
            }
        };
        let within = |key: &str, value: f64, ok: bool, expected: &str| {
            finite(key, value)?;
            if ok {
                Ok(())
            } else {
                Err(format!("{key} = {value}: expected {expected}"))
            }
        };
        let sigma = |key: &str, value: f64| within(key, value, value >= 0.0, "at least 0");
        let length = self.trailer_length_m;
        within(
            "trailer_length_m",
            length,
            LENGTH_RANGE_M.contains(&length),
            "0.3..=30 m",
        )?;
        sigma("trailer_length_sigma_m", self.trailer_length_sigma_m)?;
        let hitch = self.hitch_offset_m;
        within(
            "hitch_offset_m",
            hitch,
            hitch.abs() <= MAX_ABS_HITCH_OFFSET_M,
            "-10..=10 m",
        )?;
        sigma("hitch_offset_sigma_m", self.hitch_offset_sigma_m)?;
        let offset = self.sensor_offset_deg;
        within(
            "sensor_offset_deg",
            offset,
            offset.abs() <= MAX_ABS_SENSOR_OFFSET_DEG,
            "-20..=20 deg",
        )?;
        sigma("sensor_offset_sigma_deg", self.sensor_offset_sigma_deg)?;
        within(
            "distance_m",
            self.distance_m,
            self.distance_m >= 0.0,
            "at least 0",
        )?;
        if self.updated_unix_s < 0 {
            return Err(format!(
                "updated_unix_s = {}: expected seconds since 1970, at least 0",
                self.updated_unix_s
            ));
        }
        Ok(())
    }

    /// The file's text. Refuses a profile [`Profile::check`] refuses: what
    /// is written must read back.
    pub fn to_toml(&self) -> Result<String, String> {
        self.check()?;
        let file = ProfileFile {
            format_version: FORMAT_VERSION,
            name: self.name.to_string(),
            trailer_length_m: self.trailer_length_m,
            trailer_length_sigma_m: self.trailer_length_sigma_m,
            hitch_offset_m: self.hitch_offset_m,
            hitch_offset_sigma_m: self.hitch_offset_sigma_m,
            sensor_offset_deg: self.sensor_offset_deg,
            sensor_offset_sigma_deg: self.sensor_offset_sigma_deg,
            state: self.state.name().to_owned(),
            distance_m: self.distance_m,
            rows: self.rows,
            updated_unix_s: self.updated_unix_s,
        };
        let body = toml::to_string(&file).map_err(|e| format!("cannot write TOML: {e}"))?;
        Ok(format!("{HEADER}{body}"))
    }

    /// Reads a profile's text, which must be of trailer `expected` (the
    /// file's name). The reason of a refusal, without the path: the store
    /// puts the path in front.
    pub fn from_toml(text: &str, expected: &TrailerName) -> Result<Self, String> {
        let version: VersionOnly = toml::from_str(text).map_err(|e| parse_reason(&e, text))?;
        match version.format_version {
            None => {
                return Err(
                    "format_version missing: not a trailer profile (empty or cut short?)".into(),
                );
            }
            Some(toml::Value::Integer(v)) if v == i64::from(FORMAT_VERSION) => {}
            Some(other) => {
                return Err(format!(
                    "format_version = {other}: expected {FORMAT_VERSION} \
                     (written by another version of trailer-advisor?)"
                ));
            }
        }
        let file: ProfileFile = toml::from_str(text).map_err(|e| parse_reason(&e, text))?;
        if file.name != expected.as_str() {
            return Err(format!(
                "name = {:?}: the file is {expected}.toml, expected name = {:?}",
                file.name,
                expected.as_str()
            ));
        }
        let state = STATES
            .into_iter()
            .find(|s| s.name() == file.state)
            .ok_or_else(|| {
                let names: Vec<_> = STATES.iter().map(|s| s.name()).collect();
                format!(
                    "state = {:?}: expected one of {}",
                    file.state,
                    names.join(", ")
                )
            })?;
        let profile = Self {
            name: expected.clone(),
            trailer_length_m: file.trailer_length_m,
            trailer_length_sigma_m: file.trailer_length_sigma_m,
            hitch_offset_m: file.hitch_offset_m,
            hitch_offset_sigma_m: file.hitch_offset_sigma_m,
            sensor_offset_deg: file.sensor_offset_deg,
            sensor_offset_sigma_deg: file.sensor_offset_sigma_deg,
            state,
            distance_m: file.distance_m,
            rows: file.rows,
            updated_unix_s: file.updated_unix_s,
        };
        profile.check()?;
        Ok(profile)
    }
}

/// A TOML error on one line: `line L: reason` (a log line, not a report
/// with the source quoted: a corrupt file may hold anything).
fn parse_reason(error: &toml::de::Error, text: &str) -> String {
    let reason = error.message().trim().replace('\n', "; ");
    match error.span() {
        // A missing key has no line of its own (its span is the document's
        // start): name none rather than line 1.
        Some(span) if !reason.starts_with("missing field") => {
            let before = &text.as_bytes()[..span.start.min(text.len())];
            let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
            format!("line {line}: {reason}")
        }
        _ => reason,
    }
}
