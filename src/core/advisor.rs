//! The advisor: from the latest valid inputs to one advisory per cycle.
//!
//! Pure and clocked from outside: the daemon calls [`Advisor::cycle`] with
//! the monotonic clock, the replay with the recorded clock, the simulator
//! with its own; all three produce the same advisory for the same inputs.
//! Inputs arrive already judged (value or `None` when invalid or stale), so
//! nothing here can use a stale value.

use crate::can::{Gear, InputSnapshot};
use crate::core::model::{Controls, RigState};
use crate::core::monitor::SensorFault;
use crate::core::predict::{Prediction, PredictionInput, Predictor, SteerAdvice};
use crate::core::steering::SteeringTable;
use crate::core::trailer::TrailerStatus;
use crate::core::warning::{
    WarningLevel, WarningThresholds, jackknife_margin_rad, margin_warning, warning_level,
};
use nalgebra::Point2;

/// Driving direction as the gear or direction signal reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    Forward,
    Reverse,
    Stopped,
}

impl Direction {
    /// From the gear and the rear-axle speed magnitude. Park or neutral
    /// tell no direction: stopped while the speed is at most
    /// `standstill_mps`, unknown (`None`) when rolling or when the speed is
    /// unknown.
    pub fn from_gear(gear: Gear, speed_abs_mps: Option<f64>, standstill_mps: f64) -> Option<Self> {
        match gear {
            Gear::Forward => Some(Self::Forward),
            Gear::Reverse => Some(Self::Reverse),
            Gear::Neutral | Gear::Park => speed_abs_mps
                .filter(|v| *v <= standstill_mps)
                .map(|_| Self::Stopped),
        }
    }

    /// From a signed speed, with `standstill_mps` as the dead band.
    pub fn from_speed(speed_mps: f64, standstill_mps: f64) -> Self {
        if speed_mps.abs() < standstill_mps {
            Self::Stopped
        } else if speed_mps > 0.0 {
            Self::Forward
        } else {
            Self::Reverse
        }
    }
}

/// Why the advisor does not use an input the decoder read as valid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SetAside {
    /// Faster than `prediction.max_speed_mps`: outside the kinematic model.
    AboveMaxSpeed,
    /// NaN or infinite.
    NotFinite,
    /// Park while the wheels roll faster than the standstill speed.
    RollingInPark,
    /// Neutral while rolling: it tells no direction.
    RollingInNeutral,
    /// Park or neutral and no valid speed to tell whether the rig stands.
    NoSpeedForGear,
    /// The hitch sensor does not fit the model ([`crate::core::monitor`]):
    /// the fault is in [`Advisory::trailer`].
    Implausible,
}

impl SetAside {
    /// Short name for the review's `invalid` column and logs.
    pub fn name(self) -> &'static str {
        match self {
            SetAside::AboveMaxSpeed => "above_max_speed",
            SetAside::NotFinite => "not_finite",
            SetAside::RollingInPark => "rolling_in_park",
            SetAside::RollingInNeutral => "rolling_in_neutral",
            SetAside::NoSpeedForGear => "no_speed_for_gear",
            SetAside::Implausible => "implausible",
        }
    }
}

/// One cycle's inputs, each `None` when missing or invalid. (The
/// `TRAILER_ADVISORY.InputsValid` field carries the decoder's per-role
/// mask, [`InputSnapshot::valid_mask`], not these.)
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CycleInputs {
    /// Steering-wheel angle, left positive.
    pub steering_wheel_rad: Option<f64>,
    /// Speed magnitude of the rear axle (mean of the rear wheels, or the
    /// vehicle-speed signal).
    pub speed_abs_mps: Option<f64>,
    pub direction: Option<Direction>,
    /// Hitch angle `phi = psi1 - psi2`, left positive.
    pub hitch_angle_rad: Option<f64>,
}

impl CycleInputs {
    /// What the advisor reads of the decoder's snapshot: each value when
    /// valid, the direction from the gear ([`Direction::from_gear`]), with
    /// `standstill_mps` the speed below which park or neutral is stopped.
    pub fn from_snapshot(snapshot: &InputSnapshot, standstill_mps: f64) -> Self {
        let speed_abs_mps = snapshot.speed_magnitude_mps();
        Self {
            steering_wheel_rad: snapshot.steering_wheel_angle_deg().map(f64::to_radians),
            speed_abs_mps,
            direction: snapshot
                .gear
                .and_then(|gear| Direction::from_gear(gear, speed_abs_mps, standstill_mps)),
            hitch_angle_rad: snapshot.hitch_angle_deg().map(f64::to_radians),
        }
    }

    /// The inputs with every non-finite number taken as missing.
    pub fn finite(self) -> Self {
        let finite = |x: Option<f64>| x.filter(|v| v.is_finite());
        Self {
            steering_wheel_rad: finite(self.steering_wheel_rad),
            speed_abs_mps: finite(self.speed_abs_mps),
            direction: self.direction,
            hitch_angle_rad: finite(self.hitch_angle_rad),
        }
    }

    /// Signed rear-axle speed for the model (negative = reversing), when
    /// both magnitude and direction are known. Stopped counts as zero
    /// whatever the wheels say.
    pub fn signed_speed_mps(&self) -> Option<f64> {
        match (self.speed_abs_mps, self.direction) {
            (Some(_), Some(Direction::Stopped)) => Some(0.0),
            (Some(v), Some(Direction::Forward)) => Some(v),
            (Some(v), Some(Direction::Reverse)) => Some(-v),
            _ => None,
        }
    }
}

/// One advisory: what the CAN output, the overlay and the replay report.
#[derive(Debug, Clone, PartialEq)]
pub struct Advisory {
    pub time_ns: i64,
    pub inputs: CycleInputs,
    /// Road-wheel angle from the steering table.
    pub road_wheel_rad: Option<f64>,
    /// Signed speed used (`None` when speed or direction is missing).
    pub speed_mps: Option<f64>,
    /// `None` without a valid hitch angle or steering angle.
    pub prediction: Option<Prediction>,
    pub warning: WarningLevel,
    pub jackknife_margin_rad: Option<f64>,
    /// The steering advice, as a road-wheel angle and a steering-wheel angle.
    pub advice: Option<SteeringAdviceOut>,
    /// Rig pose in the local world frame (origin where the drive started),
    /// dead-reckoned.
    pub pose: RigState,
    /// What the pipeline's tracker learned and checked this cycle (`None`
    /// from an advisor alone: `render`, `predict`).
    pub trailer: Option<TrailerStatus>,
}

impl Advisory {
    /// The inputs `snapshot` (this cycle's) holds as valid that the advisory
    /// does not use, with why: a speed above `prediction.max_speed_mps` or
    /// not finite, park or neutral while rolling (or with no speed to tell).
    /// Named `speed`, `direction`, `steering_wheel_angle`, `hitch_angle`.
    pub fn set_aside(&self, snapshot: &InputSnapshot) -> Vec<(&'static str, SetAside)> {
        let i = &self.inputs;
        let finite = |v: f64| {
            if v.is_finite() {
                SetAside::AboveMaxSpeed
            } else {
                SetAside::NotFinite
            }
        };
        let mut set_aside = Vec::new();
        if let (Some(v), None) = (snapshot.speed_magnitude_mps(), i.speed_abs_mps) {
            set_aside.push(("speed", finite(v)));
        }
        if let (Some(gear), None) = (snapshot.gear, i.direction) {
            // The direction was judged on the decoder's speed, before the
            // advisor's own speed limit.
            let why = match (gear, snapshot.speed_magnitude_mps()) {
                (_, None) => SetAside::NoSpeedForGear,
                (Gear::Park, Some(_)) => SetAside::RollingInPark,
                _ => SetAside::RollingInNeutral,
            };
            set_aside.push(("direction", why));
        }
        if snapshot.steering_wheel_angle_deg().is_some() && i.steering_wheel_rad.is_none() {
            set_aside.push(("steering_wheel_angle", SetAside::NotFinite));
        }
        if snapshot.hitch_angle_deg().is_some() && i.hitch_angle_rad.is_none() {
            set_aside.push(("hitch_angle", SetAside::NotFinite));
        }
        if self.sensor_fault().is_some() {
            set_aside.push(("hitch_angle", SetAside::Implausible));
        }
        set_aside
    }

    /// The hitch sensor's fault, when the monitor found one.
    pub fn sensor_fault(&self) -> Option<SensorFault> {
        self.trailer.and_then(|t| t.fault)
    }

    /// Takes back what rests on the hitch angle: the prediction, the
    /// margin, the warning and the advice (a sensor fault; the reading is
    /// kept, so the record shows what the sensor said).
    pub fn withdraw(&mut self) {
        self.prediction = None;
        self.jackknife_margin_rad = None;
        self.advice = None;
        self.warning = WarningLevel::Unavailable;
    }

    /// What this advisory's prediction is made from ([`prediction_input`]),
    /// e.g. to predict it again with paths.
    pub fn prediction_input(&self) -> Option<PredictionInput> {
        prediction_input(
            self.inputs.hitch_angle_rad,
            self.road_wheel_rad,
            self.speed_mps,
        )
    }

    /// The jackknife angle, whenever the hitch angle is valid (it needs no
    /// steering: it is a property of the rig).
    pub fn jackknife_angle_rad(&self) -> Option<f64> {
        self.jackknife_margin_rad
            .zip(self.inputs.hitch_angle_rad)
            .map(|(margin, hitch)| margin + hitch.abs())
    }
}

/// The prediction's input, when the hitch angle and the road-wheel angle
/// are known. An unknown speed previews at the nominal speed, as standing
/// still does.
pub fn prediction_input(
    hitch_angle_rad: Option<f64>,
    road_wheel_rad: Option<f64>,
    speed_mps: Option<f64>,
) -> Option<PredictionInput> {
    Some(PredictionInput {
        hitch_angle_rad: hitch_angle_rad?,
        road_wheel_angle_rad: road_wheel_rad?,
        speed_mps: speed_mps.unwrap_or(0.0),
        requested_virtual_steer_rad: None,
    })
}

/// The advice published on the bus and drawn as the steering hint.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct SteeringAdviceOut {
    /// What the advice aims at.
    pub kind: AdviceKind,
    pub road_wheel_rad: f64,
    pub steering_wheel_rad: f64,
    /// Beyond the lock: the best the steering can do.
    pub clamped: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum AdviceKind {
    /// Virtual steer angle 0: the trailer keeps its heading.
    StraightBack,
    /// Equilibrium: the hitch angle stays as it is (used where
    /// straight-back is undefined, a hitch on the axle).
    Hold,
    /// The hitch angle is at or past the jackknife angle: no steering backs
    /// out of it, only pulling forward straightens the rig. The angles are
    /// those of the advice the rig would get inside the limit.
    PullForward,
}

/// What an advisor is built from (the config module builds it from a
/// vehicle configuration).
#[derive(Debug, Clone)]
pub struct AdvisorParams {
    /// Geometry, preview horizon and outline.
    pub predictor: Predictor,
    pub steering: SteeringTable,
    pub warning: WarningThresholds,
    /// Faster is outside the kinematic model and counts as no speed.
    pub max_speed_mps: f64,
}

/// The advisor's state between cycles: its parameters and dead reckoning.
#[derive(Debug, Clone)]
pub struct Advisor {
    pub predictor: Predictor,
    pub steering: SteeringTable,
    pub warning: WarningThresholds,
    pose: RigState,
    last_time_ns: Option<i64>,
    /// Largest dead-reckoning step; longer gaps (a paused replay, a lost
    /// bus) are not integrated.
    max_step_ns: i64,
    /// The configured path length, kept while paths are switched off.
    path_length_m: f64,
    max_speed_mps: f64,
}

impl Advisor {
    pub fn new(params: AdvisorParams) -> Self {
        Self {
            path_length_m: params.predictor.horizon.path_length_m,
            predictor: params.predictor,
            steering: params.steering,
            warning: params.warning,
            pose: RigState::at_origin(0.0),
            last_time_ns: None,
            max_step_ns: 500_000_000,
            max_speed_mps: params.max_speed_mps,
        }
    }

    /// Predicted paths on or off. Only the overlay draws them; a replay
    /// that renders no frame skips them (three quarters of a prediction's
    /// cost).
    pub fn set_paths(&mut self, on: bool) {
        self.predictor.horizon.path_length_m = if on { self.path_length_m } else { 0.0 };
    }

    pub fn pose(&self) -> RigState {
        self.pose
    }

    /// The inputs as the model takes them: non-finite values and a speed
    /// above `prediction.max_speed_mps` dropped, then the road-wheel angle
    /// (from the steering table, clamped to the lock) and the signed
    /// speed. What [`Self::cycle`] predicts with, and what the trailer
    /// tracker learns from between cycles.
    pub fn model_inputs(&self, inputs: CycleInputs) -> (CycleInputs, Option<f64>, Option<f64>) {
        let mut inputs = inputs.finite();
        inputs.speed_abs_mps = inputs
            .speed_abs_mps
            .filter(|v| v.abs() <= self.max_speed_mps);
        let lock = self.predictor.geometry.max_road_wheel_angle_rad;
        let road_wheel = inputs.steering_wheel_rad.map(|swa| {
            self.steering
                .road_wheel_from_steering_wheel(swa)
                .clamp(-lock, lock)
        });
        let speed = inputs.signed_speed_mps();
        (inputs, road_wheel, speed)
    }

    /// One cycle at `time_ns` with the inputs valid at that time. Never
    /// panics: a non-finite input, and a speed above
    /// `prediction.max_speed_mps`, count as missing (the decoder already
    /// range-checks its values; this keeps NaN and runaway integration out
    /// of the prediction and the dead-reckoned pose whatever the source),
    /// and the result is `WarningLevel::Unavailable` or finite.
    pub fn cycle(&mut self, time_ns: i64, inputs: CycleInputs) -> Advisory {
        let (inputs, road_wheel, speed) = self.model_inputs(inputs);
        self.dead_reckon(time_ns, road_wheel, speed, inputs.hitch_angle_rad);

        let prediction = prediction_input(inputs.hitch_angle_rad, road_wheel, speed)
            .map(|input| self.predictor.predict(&input));
        let (warning, margin, advice) = match (&prediction, inputs.hitch_angle_rad) {
            (Some(p), Some(hitch)) => (
                warning_level(p, hitch, speed.unwrap_or(0.0), &self.warning),
                Some(jackknife_margin_rad(&p.jackknife, hitch)),
                self.advice(p, hitch),
            ),
            // Hitch angle without steering: no prediction, but the margin to
            // the jackknife angle (a property of the rig) still warns.
            (None, Some(hitch)) => {
                let jackknife = self.predictor.geometry.jackknife_limit();
                let margin = jackknife_margin_rad(&jackknife, hitch);
                (margin_warning(margin, &self.warning), Some(margin), None)
            }
            _ => (WarningLevel::Unavailable, None, None),
        };
        Advisory {
            time_ns,
            inputs,
            road_wheel_rad: road_wheel,
            speed_mps: speed,
            prediction,
            warning,
            jackknife_margin_rad: margin,
            advice,
            pose: self.pose,
            trailer: None,
        }
    }

    /// The one steering advice of a cycle: what `TRAILER_ADVISORY` sends,
    /// the review records and the overlay's steering hint says.
    fn advice(&self, prediction: &Prediction, hitch_rad: f64) -> Option<SteeringAdviceOut> {
        let (kind, advice) = match prediction.straight_back_steer {
            SteerAdvice::Defined { .. } => {
                (AdviceKind::StraightBack, prediction.straight_back_steer)
            }
            SteerAdvice::Undefined => (AdviceKind::Hold, prediction.hold_steer),
        };
        let kind = if hitch_rad.abs() >= prediction.jackknife.angle_rad {
            AdviceKind::PullForward
        } else {
            kind
        };
        match advice {
            SteerAdvice::Defined {
                road_wheel_angle_rad,
                clamped,
            } => Some(SteeringAdviceOut {
                kind,
                road_wheel_rad: road_wheel_angle_rad,
                steering_wheel_rad: self
                    .steering
                    .steering_wheel_from_road_wheel(road_wheel_angle_rad),
                clamped,
            }),
            SteerAdvice::Undefined => None,
        }
    }

    /// Advances the pose with the measured speed and steering; the trailer
    /// yaw follows the measured hitch angle when there is one, the model
    /// otherwise.
    fn dead_reckon(
        &mut self,
        time_ns: i64,
        road_wheel: Option<f64>,
        speed: Option<f64>,
        hitch: Option<f64>,
    ) {
        // Saturating: the caller's clock may jump anywhere.
        let dt_ns = self
            .last_time_ns
            .map_or(0, |last| time_ns.saturating_sub(last));
        self.last_time_ns = Some(time_ns);
        if let (Some(delta), Some(v)) = (road_wheel, speed)
            && dt_ns > 0
            && dt_ns <= self.max_step_ns
        {
            let controls = Controls {
                speed_mps: v,
                road_wheel_angle_rad: delta,
            };
            self.pose = self
                .predictor
                .geometry
                .rk4_step(&self.pose, controls, dt_ns as f64 * 1e-9);
        }
        if let Some(phi) = hitch {
            let psi1 = self.pose.vehicle_yaw_rad();
            self.pose = RigState::new(self.pose.rear_axle(), psi1, psi1 - phi);
        }
    }

    /// Places the rig (e.g. at a scenario's start pose).
    pub fn set_pose(&mut self, rear_axle: Point2<f64>, vehicle_yaw_rad: f64, trailer_yaw_rad: f64) {
        self.pose = RigState::new(rear_axle, vehicle_yaw_rad, trailer_yaw_rad);
    }
}
