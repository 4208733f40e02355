//! Scenario files (`drives/*.toml`): a vehicle config, a start pose, an
//! optional parking slot, piecewise-constant (duration, speed, steering)
//! segments as the paper's user inputs, sensor noise and faults. And the
//! drive they produce: the true motion, sampled for the ground-truth CSV and
//! for the bus frames.

use crate::config::{Config, ConfigError, short_number};
use crate::core::model::{Controls, Geometry, RigState};
use crate::sim::plant::{self, Plant, TrailerSwap};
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
    /// What the rig and its sensors really are (default: the config's
    /// model, perfect sensors).
    #[serde(default)]
    pub plant: Plant,
    /// Trailers swapped mid-drive, in time order.
    #[serde(default, rename = "trailer_swap")]
    pub trailer_swaps: Vec<TrailerSwap>,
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
        self.validate_plant(config)?;
        self.validate_swaps(config)
    }

    /// `[plant]`: each key in its range ([`plant`]'s constants).
    fn validate_plant(&self, config: &Config) -> Result<(), String> {
        let p = &self.plant;
        let range = |key: &str, value: f64, (lo, hi): (f64, f64), unit: &str| {
            in_range(&format!("plant.{key}"), value, lo, hi, unit)
        };
        if let Some(v) = p.trailer_length_m {
            range("trailer_length_m", v, plant::TRAILER_LENGTH_M, "m")?;
        }
        if let Some(v) = p.hitch_offset_m {
            hitch_offset_in_range("plant.hitch_offset_m", v, config)?;
        }
        range(
            "hitch_offset_deg",
            p.hitch_offset_deg,
            plant::HITCH_OFFSET_DEG,
            "deg",
        )?;
        range("hitch_scale", p.hitch_scale, plant::HITCH_SCALE, "")?;
        if p.hitch_scale.abs() < plant::MIN_ABS_HITCH_SCALE {
            return Err(format!(
                "plant.hitch_scale = {}: expected at least {} in magnitude (a gain of zero is no sensor)",
                short_number(&p.hitch_scale.to_string()),
                plant::MIN_ABS_HITCH_SCALE
            ));
        }
        range(
            "hitch_quantization_deg",
            p.hitch_quantization_deg,
            plant::HITCH_QUANTIZATION_DEG,
            "deg",
        )?;
        range(
            "hitch_latency_ms",
            p.hitch_latency_ms,
            plant::HITCH_LATENCY_MS,
            "ms",
        )?;
        if let Some(at) = p.hitch_stuck_at_s {
            range("hitch_stuck_at_s", at, (0.0, MAX_DRIVE_S), "s")?;
        }
        range(
            "hitch_bias_step_deg",
            p.hitch_bias_step_deg,
            plant::HITCH_BIAS_STEP_DEG,
            "deg",
        )?;
        match p.hitch_bias_step_at_s {
            Some(at) => range("hitch_bias_step_at_s", at, (0.0, MAX_DRIVE_S), "s")?,
            None if p.hitch_bias_step_deg != 0.0 => {
                return Err(
                    "plant.hitch_bias_step_deg: expected plant.hitch_bias_step_at_s with it (when the step comes)"
                        .into(),
                );
            }
            None => {}
        }
        range(
            "steering_lag_ms",
            p.steering_lag_ms,
            plant::STEERING_LAG_MS,
            "ms",
        )?;
        range(
            "side_slip_deg_per_mps2",
            p.side_slip_deg_per_mps2,
            plant::SIDE_SLIP_DEG_PER_MPS2,
            "deg per m/s²",
        )?;
        range(
            "wheel_speed_scale",
            p.wheel_speed_scale,
            plant::WHEEL_SPEED_SCALE,
            "",
        )
    }

    /// `[[trailer_swap]]`: in time order within the drive, each new trailer
    /// a rig (its keys in the plant's ranges, its hitch angle within the
    /// mechanical limit).
    fn validate_swaps(&self, config: &Config) -> Result<(), String> {
        let mut last = 0.0;
        for (i, s) in self.trailer_swaps.iter().enumerate() {
            let key = |k: &str| format!("trailer_swap[{i}].{k}");
            in_range(
                &key("at_s"),
                s.at_s,
                last,
                self.duration_s(),
                "s (after the swap before, within the drive)",
            )?;
            last = s.at_s;
            let (lo, hi) = plant::TRAILER_LENGTH_M;
            in_range(&key("trailer_length_m"), s.trailer_length_m, lo, hi, "m")?;
            hitch_offset_in_range(&key("hitch_offset_m"), s.hitch_offset_m, config)?;
            let limit = config.trailer.mechanical_hitch_limit_deg;
            in_range(
                &key("hitch_deg"),
                s.hitch_deg,
                -limit,
                limit,
                "deg (trailer.mechanical_hitch_limit_deg)",
            )?;
            let (lo, hi) = plant::DISCONNECT_S;
            in_range(&key("disconnect_s"), s.disconnect_s, lo, hi, "s")?;
        }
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

    /// Whether a fault of `kind` is active at `time_s`: a `[[fault]]`, or
    /// for [`FaultKind::HitchDropout`] also a trailer swap's disconnect.
    pub fn fault_active(&self, kind: FaultKind, time_s: f64) -> bool {
        self.faults
            .iter()
            .any(|f| f.kind == kind && f.active(time_s))
            || (kind == FaultKind::HitchDropout
                && self.trailer_swaps.iter().any(|s| s.disconnected(time_s)))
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

/// `key = value` of a hitch offset: in the config's range and behind the
/// front axle, as `vehicle.hitch_offset_m` must be.
fn hitch_offset_in_range(key: &str, value: f64, config: &Config) -> Result<(), String> {
    let (lo, hi) = plant::HITCH_OFFSET_M;
    in_range(key, value, lo, hi, "m")?;
    if -value >= config.vehicle.wheelbase_m {
        return Err(format!(
            "{key} = {}: expected a hitch behind the front axle: more than -vehicle.wheelbase_m = {}",
            short_number(&value.to_string()),
            short_number(&(-config.vehicle.wheelbase_m).to_string())
        ));
    }
    Ok(())
}

/// One sample of the true motion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthSample {
    pub time_s: f64,
    pub state: RigState,
    /// The controls actually in force (speed 0 once collided): the true
    /// road-wheel angle, behind the commanded one by the plant's lag.
    pub controls: Controls,
    /// The road-wheel angle commanded (what the steering-wheel sensor
    /// reports); the true one without a steering lag.
    pub commanded_road_wheel_rad: f64,
    /// The true geometry in force (the plant's trailer, after any swap).
    pub geometry: Geometry,
    /// The hitch angle reached the mechanical limit: cab and trailer touch,
    /// and the rig stops there.
    pub collided: bool,
}

/// Integrates the scenario with RK4 at `physics_dt_s`, calling `visit` every
/// `sample_dt_s` (which must be a multiple of the physics step), from t = 0.
/// The plant is the scenario's: its trailer (swapped at each
/// `[[trailer_swap]]`), its steering lag and side-slip; the config gives
/// the rest.
/// The first error `visit` returns ends the drive there and is returned.
pub fn drive<E>(
    scenario: &Scenario,
    config: &Config,
    physics_dt_s: f64,
    sample_dt_s: f64,
    mut visit: impl FnMut(&TruthSample) -> Result<(), E>,
) -> Result<(), E> {
    let mut geometry = scenario.plant.geometry(&config.geometry());
    let per_sample = (sample_dt_s / physics_dt_s).round().max(1.0) as usize;
    let dt = sample_dt_s / per_sample as f64;
    let samples = (scenario.duration_s() / sample_dt_s).round() as usize;
    let mut state = scenario.start_state();
    let mut collided = false;
    let max_step = scenario.steer_rate_deg_s.to_radians() * dt;
    let lag_s = scenario.plant.steering_lag_ms * 1e-3;
    let slip = scenario.plant.side_slip_deg_per_mps2.to_radians();
    let mut swaps = scenario.trailer_swaps.iter().peekable();
    // The road-wheel angle commanded, ramping towards the input, and the
    // one actually reached, lagging behind it.
    let mut commanded = scenario.controls_at(0.0).road_wheel_angle_rad;
    let mut actual = commanded;
    let mut swap =
        |time: f64, state: &mut RigState, geometry: &mut Geometry, collided: &mut bool| {
            while let Some(s) = swaps.next_if(|s| s.at_s <= time) {
                geometry.trailer_length_m = s.trailer_length_m;
                geometry.hitch_offset_m = s.hitch_offset_m;
                let psi1 = state.vehicle_yaw_rad();
                *state = RigState::new(state.rear_axle(), psi1, psi1 - s.hitch_deg.to_radians());
                *collided = false;
            }
        };
    for i in 0..=samples {
        let t = i as f64 * sample_dt_s;
        swap(t, &mut state, &mut geometry, &mut collided);
        let controls = Controls {
            speed_mps: if collided {
                0.0
            } else {
                scenario.controls_at(t).speed_mps
            },
            road_wheel_angle_rad: actual,
        };
        visit(&TruthSample {
            time_s: t,
            state,
            controls,
            commanded_road_wheel_rad: commanded,
            geometry,
            collided,
        })?;
        for k in 0..per_sample {
            let tk = t + k as f64 * dt;
            if k > 0 {
                swap(tk, &mut state, &mut geometry, &mut collided);
            }
            let target = scenario.controls_at(tk);
            commanded += (target.road_wheel_angle_rad - commanded).clamp(-max_step, max_step);
            actual = plant::lag_step(actual, commanded, lag_s, dt);
            if collided {
                continue;
            }
            let controls = Controls {
                speed_mps: target.speed_mps,
                road_wheel_angle_rad: actual,
            };
            let next = if slip > 0.0 {
                plant::slip_rk4_step(&geometry, slip, &state, controls, dt)
            } else {
                geometry.rk4_step(&state, controls, dt)
            };
            if next.hitch_angle_rad().abs() >= geometry.mechanical_hitch_limit_rad {
                collided = true;
            } else {
                state = next;
            }
        }
    }
    Ok(())
}
