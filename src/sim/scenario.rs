//! Scenario files (`drives/*.toml`): a vehicle config, a start pose, an
//! optional parking slot, piecewise-constant (duration, speed, steering)
//! segments as the paper's user inputs, sensor noise and faults. And the
//! drive they produce: the true motion, sampled for the ground-truth CSV and
//! for the bus frames.

use crate::config::{Config, ConfigError, short_number};
use crate::core::model::{Controls, RigState};
use nalgebra::Point2;
use serde::Deserialize;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StartPose {
    #[serde(default)]
    pub x_m: f64,
    #[serde(default)]
    pub y_m: f64,
    #[serde(default)]
    pub heading_deg: f64,
    #[serde(default)]
    pub hitch_deg: f64,
}

/// A rectangular parking slot in the world frame.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Slot {
    pub x_m: f64,
    pub y_m: f64,
    pub heading_deg: f64,
    pub length_m: f64,
    pub width_m: f64,
}

impl Slot {
    /// Corners, counter-clockwise.
    pub fn corners(&self) -> [Point2<f64>; 4] {
        let (s, c) = self.heading_deg.to_radians().sin_cos();
        let (hl, hw) = (self.length_m / 2.0, self.width_m / 2.0);
        let at = |a: f64, b: f64| Point2::new(self.x_m + a * c - b * s, self.y_m + a * s + b * c);
        [at(hl, hw), at(-hl, hw), at(-hl, -hw), at(hl, -hw)]
    }
}

/// One piecewise-constant input segment.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Segment {
    pub duration_s: f64,
    /// Signed rear-axle speed (negative = reversing).
    pub speed_mps: f64,
    /// Front road-wheel angle.
    pub steer_deg: f64,
}

/// What can go wrong on the bus, for a time window.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    /// The hitch-angle sensor's frames stop.
    HitchDropout,
    /// The hitch-angle sensor reports "fault" status.
    HitchFaultStatus,
    /// The steering frames carry a wrong CRC.
    SteeringCrcError,
    /// The wheel-speed frames carry a wrong CRC.
    WheelSpeedCrcError,
    /// The steering frames' alive counter jumps.
    SteeringCounterJump,
    /// The wheel-speed frames stop.
    WheelSpeedLoss,
}

#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Fault {
    pub kind: FaultKind,
    pub start_s: f64,
    pub duration_s: f64,
}

impl Fault {
    pub fn active(&self, time_s: f64) -> bool {
        time_s >= self.start_s && time_s < self.start_s + self.duration_s
    }
}

/// Gaussian sensor noise (standard deviations), deterministic by seed.
#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Noise {
    pub steering_wheel_deg: f64,
    pub hitch_deg: f64,
    pub wheel_speed_mps: f64,
    pub seed: u64,
}

/// A whole scenario file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Vehicle config, relative to the scenario file.
    pub config: PathBuf,
    #[serde(default)]
    pub description: String,
    pub start: StartPose,
    pub slot: Option<Slot>,
    #[serde(rename = "segment")]
    pub segments: Vec<Segment>,
    #[serde(default, rename = "fault")]
    pub faults: Vec<Fault>,
    #[serde(default)]
    pub noise: Noise,
    /// How fast the road wheels follow a new steering input (a driver turns
    /// the wheel, the rack does not jump): degrees of road-wheel angle per s.
    #[serde(default = "default_steer_rate")]
    pub steer_rate_deg_s: f64,
    #[serde(skip)]
    pub source: PathBuf,
}

fn default_steer_rate() -> f64 {
    40.0
}

/// How far from the origin a start pose or a slot may lie, m.
pub const MAX_WORLD_M: f64 = 10_000.0;
/// The longest segment, s.
pub const MAX_SEGMENT_S: f64 = 3600.0;
/// The longest drive (the sum of its segments), s: an hour of driving is
/// 1.08 million frames, a 51 MB log and a 26 MB ground-truth CSV, written as
/// they are simulated.
pub const MAX_DRIVE_S: f64 = 3600.0;

/// `key = value: expected a number in lo..=hi unit` unless `value` is a
/// finite number in the range.
fn in_range(key: &str, value: f64, lo: f64, hi: f64, unit: &str) -> Result<(), String> {
    if value.is_finite() && (lo..=hi).contains(&value) {
        return Ok(());
    }
    Err(format!(
        "{key} = {}: expected a number in {}..={} {unit}",
        short_number(&value.to_string()),
        short_number(&lo.to_string()),
        short_number(&hi.to_string())
    ))
}

/// A scenario problem, naming the file.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("{path}: cannot read: {cause}")]
    Read {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("{path}: {message}")]
    Invalid { path: PathBuf, message: String },
    #[error(transparent)]
    Config(#[from] ConfigError),
}

impl Scenario {
    pub fn load(path: &Path) -> Result<(Self, Config), ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|cause| ScenarioError::Read {
            path: path.to_owned(),
            cause,
        })?;
        let invalid = |message: String| ScenarioError::Invalid {
            path: path.to_owned(),
            message,
        };
        let mut scenario: Scenario = toml::from_str(&text)
            .map_err(|e| invalid(crate::config::toml_error_text(&e, &text)))?;
        scenario.source = path.to_owned();
        let config_path = path
            .parent()
            .unwrap_or(Path::new("."))
            .join(&scenario.config);
        let config = Config::load(&config_path)?;
        scenario.validate(&config).map_err(invalid)?;
        Ok((scenario, config))
    }

    fn validate(&self, config: &Config) -> Result<(), String> {
        self.validate_start(config)?;
        self.validate_segments(config)?;
        for (i, f) in self.faults.iter().enumerate() {
            if !(f.start_s >= 0.0
                && f.duration_s > 0.0
                && f.start_s.is_finite()
                && f.duration_s.is_finite())
            {
                return Err(format!(
                    "fault[{i}]: expected start_s >= 0 and duration_s > 0"
                ));
            }
        }
        in_range(
            "steer_rate_deg_s",
            self.steer_rate_deg_s,
            1.0,
            1000.0,
            "deg/s",
        )?;
        let n = &self.noise;
        in_range(
            "noise.steering_wheel_deg",
            n.steering_wheel_deg,
            0.0,
            10.0,
            "deg",
        )?;
        in_range("noise.hitch_deg", n.hitch_deg, 0.0, 10.0, "deg")?;
        in_range("noise.wheel_speed_mps", n.wheel_speed_mps, 0.0, 10.0, "m/s")?;
        Ok(())
    }

    /// The start pose and the slot lie within [`MAX_WORLD_M`] of the origin:
    /// the world frame of a manoeuvre, where a metre still has its
    /// millimetres in an f64.
    fn validate_start(&self, config: &Config) -> Result<(), String> {
        let w = MAX_WORLD_M;
        in_range("start.x_m", self.start.x_m, -w, w, "m")?;
        in_range("start.y_m", self.start.y_m, -w, w, "m")?;
        in_range(
            "start.heading_deg",
            self.start.heading_deg,
            -360.0,
            360.0,
            "deg",
        )?;
        let limit = config.trailer.mechanical_hitch_limit_deg;
        in_range(
            "start.hitch_deg",
            self.start.hitch_deg,
            -limit,
            limit,
            "deg (trailer.mechanical_hitch_limit_deg)",
        )?;
        if let Some(slot) = &self.slot {
            in_range("slot.x_m", slot.x_m, -w, w, "m")?;
            in_range("slot.y_m", slot.y_m, -w, w, "m")?;
            in_range("slot.heading_deg", slot.heading_deg, -360.0, 360.0, "deg")?;
            in_range("slot.length_m", slot.length_m, 0.1, 100.0, "m")?;
            in_range("slot.width_m", slot.width_m, 0.1, 100.0, "m")?;
        }
        Ok(())
    }

    fn validate_segments(&self, config: &Config) -> Result<(), String> {
        if self.segments.is_empty() {
            return Err("expected at least one [[segment]]".into());
        }
        let lock = config.vehicle.max_road_wheel_angle_deg;
        let vmax = config.prediction.max_speed_mps;
        for (i, s) in self.segments.iter().enumerate() {
            if !(s.duration_s > 0.0 && s.duration_s <= MAX_SEGMENT_S) {
                return Err(format!(
                    "segment[{i}].duration_s = {}: expected more than 0 and at most {MAX_SEGMENT_S} s",
                    short_number(&s.duration_s.to_string())
                ));
            }
            in_range(
                &format!("segment[{i}].speed_mps"),
                s.speed_mps,
                -vmax,
                vmax,
                "m/s (prediction.max_speed_mps)",
            )?;
            in_range(
                &format!("segment[{i}].steer_deg"),
                s.steer_deg,
                -lock,
                lock,
                "deg (vehicle.max_road_wheel_angle_deg)",
            )?;
        }
        // A microsecond of slack for sums such as 36000 x 0.1 s.
        let total = self.duration_s();
        if total > MAX_DRIVE_S + 1e-6 {
            return Err(format!(
                "segment total duration_s = {}: expected at most {MAX_DRIVE_S} s in all (the sum of every [[segment]]'s duration_s)",
                short_number(&total.to_string())
            ));
        }
        Ok(())
    }

    pub fn duration_s(&self) -> f64 {
        self.segments.iter().map(|s| s.duration_s).sum()
    }

    /// The controls in force at `time_s` (the last segment's after the end).
    pub fn controls_at(&self, time_s: f64) -> Controls {
        let mut t = 0.0;
        let mut last = Controls {
            speed_mps: 0.0,
            road_wheel_angle_rad: 0.0,
        };
        for s in &self.segments {
            last = Controls {
                speed_mps: s.speed_mps,
                road_wheel_angle_rad: s.steer_deg.to_radians(),
            };
            t += s.duration_s;
            if time_s < t {
                break;
            }
        }
        last
    }

    pub fn start_state(&self) -> RigState {
        let heading = self.start.heading_deg.to_radians();
        RigState::new(
            Point2::new(self.start.x_m, self.start.y_m),
            heading,
            heading - self.start.hitch_deg.to_radians(),
        )
    }
}

/// One sample of the true motion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthSample {
    pub time_s: f64,
    pub state: RigState,
    /// The controls actually in force (speed 0 once collided).
    pub controls: Controls,
    /// The hitch angle reached the mechanical limit: cab and trailer touch,
    /// and the rig stops there.
    pub collided: bool,
}

/// Integrates the scenario with RK4 at `physics_dt_s`, calling `visit` every
/// `sample_dt_s` (which must be a multiple of the physics step), from t = 0.
/// The first error `visit` returns ends the drive there and is returned.
pub fn drive<E>(
    scenario: &Scenario,
    config: &Config,
    physics_dt_s: f64,
    sample_dt_s: f64,
    mut visit: impl FnMut(&TruthSample) -> Result<(), E>,
) -> Result<(), E> {
    let geometry = config.geometry();
    let per_sample = (sample_dt_s / physics_dt_s).round().max(1.0) as usize;
    let dt = sample_dt_s / per_sample as f64;
    let samples = (scenario.duration_s() / sample_dt_s).round() as usize;
    let mut state = scenario.start_state();
    let mut collided = false;
    let max_step = scenario.steer_rate_deg_s.to_radians() * dt;
    // The road-wheel angle actually reached, ramping towards the input.
    let mut delta = scenario.controls_at(0.0).road_wheel_angle_rad;
    for i in 0..=samples {
        let t = i as f64 * sample_dt_s;
        let controls = Controls {
            speed_mps: if collided {
                0.0
            } else {
                scenario.controls_at(t).speed_mps
            },
            road_wheel_angle_rad: delta,
        };
        visit(&TruthSample {
            time_s: t,
            state,
            controls,
            collided,
        })?;
        for k in 0..per_sample {
            let target = scenario.controls_at(t + k as f64 * dt);
            delta += (target.road_wheel_angle_rad - delta).clamp(-max_step, max_step);
            if collided {
                continue;
            }
            let controls = Controls {
                speed_mps: target.speed_mps,
                road_wheel_angle_rad: delta,
            };
            let next = geometry.rk4_step(&state, controls, dt);
            if next.hitch_angle_rad().abs() >= geometry.mechanical_hitch_limit_rad {
                collided = true;
            } else {
                state = next;
            }
        }
    }
    Ok(())
}
