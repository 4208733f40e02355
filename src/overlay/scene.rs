//! What one overlay frame shows, as plain data: the rig's outlines from the
//! configuration, its pose in the local world frame, the prediction, the
//! trail, the parking slot, the readouts, the warning and the status
//! messages. The daemon and the replay fill a [`Scene`] from decoded CAN
//! signals; `render` and the golden tests build one from a given state with
//! [`super::StillState`]. Nothing here knows about CAN or pixels.
//!
//! Every input is an `Option`: what is not valid is `None`, and the overlay
//! draws nothing for it rather than a stale or made-up value.

use crate::core::advisor::{AdviceKind, SteeringAdviceOut};
use crate::core::model::{Geometry, HitchType, JackknifeLimit, RigState};
use crate::core::predict::{Prediction, SteerAdvice};
use crate::core::steering::SteeringTable;
use crate::core::warning::WarningLevel;
use nalgebra::Point2;
use std::f64::consts::FRAC_PI_2;

/// The rig's dimensions for drawing, from the configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct RigOutline {
    pub geometry: Geometry,
    pub hitch_type: HitchType,
    /// Front axle to front bumper.
    pub front_overhang_m: f64,
    /// Rear axle to rear bumper.
    pub rear_overhang_m: f64,
    pub vehicle_width_m: f64,
    pub vehicle_track_m: f64,
    /// Hitch to the trailer body's front face, along the trailer axis
    /// (negative: the body reaches ahead of the kingpin).
    pub trailer_body_front_m: f64,
    pub trailer_body_rear_m: f64,
    pub trailer_width_m: f64,
    pub trailer_track_m: f64,
    /// Length of the predicted paths (`prediction.path_length_m`), so the
    /// top view's scale does not change when the prediction comes and goes.
    pub predicted_path_m: f64,
}

impl RigOutline {
    /// The longest straight extent of the rig, front bumper to trailer rear,
    /// plus the predicted path: what the top view's scale must fit.
    pub fn drawn_length_m(&self) -> f64 {
        let g = &self.geometry;
        let vehicle = self.front_overhang_m + g.wheelbase_m + self.rear_overhang_m;
        // Front bumper to the trailer's rear face, straight.
        let rig = self.front_overhang_m
            + g.wheelbase_m
            + g.hitch_offset_m
            + self.trailer_body_rear_m.max(g.trailer_length_m);
        vehicle.max(rig) + self.predicted_path_m
    }
}

/// Where the rig is in the local world frame (origin where the drive
/// started, x/y in metres, yaw counter-clockwise from +x).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigPose {
    pub rear_axle: Point2<f64>,
    pub vehicle_yaw_rad: f64,
    /// `None` while the hitch angle is unknown: the trailer is not drawn.
    pub trailer_yaw_rad: Option<f64>,
}

impl RigPose {
    /// The pose `render` uses: rear axle at the origin, vehicle pointing up
    /// the screen.
    pub fn upright(hitch_angle_rad: Option<f64>) -> Self {
        Self {
            rear_axle: Point2::origin(),
            vehicle_yaw_rad: FRAC_PI_2,
            trailer_yaw_rad: hitch_angle_rad.map(|phi| FRAC_PI_2 - phi),
        }
    }

    pub fn rig_state(&self) -> Option<RigState> {
        self.trailer_yaw_rad
            .map(|t| RigState::new(self.rear_axle, self.vehicle_yaw_rad, t))
    }
}

pub use crate::core::advisor::Direction;

/// The numbers shown in the hitch view; `None` = not valid, shown as "--".
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Readouts {
    /// Left positive (vehicle yaw minus trailer yaw).
    pub hitch_angle_deg: Option<f64>,
    /// Steering-wheel angle, left positive.
    pub steering_wheel_deg: Option<f64>,
    /// Front road-wheel angle, left positive.
    pub road_wheel_deg: Option<f64>,
    /// Speed magnitude; the direction says which way.
    pub speed_mps: Option<f64>,
    pub direction: Option<Direction>,
}

/// The steering hint in steering-wheel degrees (what the driver turns).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SteeringHint {
    /// Steering-wheel angle now, left positive.
    pub current_wheel_deg: f64,
    /// Steering-wheel angle that backs the trailer straight (virtual steer
    /// angle zero); `None` with the hitch on the axle, where steering cannot
    /// set it.
    pub straight_back_wheel_deg: Option<f64>,
    /// The exact answer lies beyond the lock: full lock is shown.
    pub straight_back_at_lock: bool,
    /// Steering-wheel angle that holds the current hitch angle.
    pub hold_wheel_deg: Option<f64>,
    pub hold_at_lock: bool,
    /// The hitch angle is at or beyond the jackknife angle: only pulling
    /// forward straightens the rig.
    pub pull_forward: bool,
}

impl SteeringHint {
    /// The prediction's road-wheel advice, converted with the steering table;
    /// "pull forward" when the cycle's advice (the advisory's, which the
    /// review records and the bus carries) says so.
    pub fn from_prediction(
        prediction: &Prediction,
        table: &SteeringTable,
        road_wheel_rad: f64,
        advice: Option<&SteeringAdviceOut>,
    ) -> Self {
        let wheel = |a: &SteerAdvice| {
            a.road_wheel_angle_rad()
                .map(|r| table.steering_wheel_from_road_wheel(r).to_degrees())
        };
        Self {
            current_wheel_deg: table
                .steering_wheel_from_road_wheel(road_wheel_rad)
                .to_degrees(),
            straight_back_wheel_deg: wheel(&prediction.straight_back_steer),
            straight_back_at_lock: prediction.straight_back_steer.clamped() == Some(true),
            hold_wheel_deg: wheel(&prediction.hold_steer),
            hold_at_lock: prediction.hold_steer.clamped() == Some(true),
            pull_forward: advice.is_some_and(|a| a.kind == AdviceKind::PullForward),
        }
    }
}

/// The hitch-angle zones: green inside `jackknife - caution`, yellow to
/// `jackknife - imminent`, red beyond (the same thresholds as
/// [`crate::core::warning::warning_level`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JackknifeZones {
    pub jackknife: JackknifeLimit,
    pub caution_margin_deg: f64,
    pub imminent_margin_deg: f64,
    /// Cab/trailer contact: the zones end here.
    pub mechanical_limit_deg: f64,
}

impl JackknifeZones {
    pub fn jackknife_deg(&self) -> f64 {
        self.jackknife.angle_rad.to_degrees()
    }

    /// Where yellow begins, degrees either side.
    pub fn caution_from_deg(&self) -> f64 {
        (self.jackknife_deg() - self.caution_margin_deg).max(0.0)
    }

    /// Where red begins.
    pub fn imminent_from_deg(&self) -> f64 {
        (self.jackknife_deg() - self.imminent_margin_deg).max(0.0)
    }
}

/// How far the predicted trailer path can be trusted: the trailer-axle
/// paths predicted with the shortest and the longest trailer length the
/// estimator does not rule out (2σ either side, see
/// [`super::scene_builder`]), in the rig frame of the prediction instant,
/// as the prediction's own paths. The band between them is drawn around
/// the nominal path.
#[derive(Debug, Clone, PartialEq)]
pub struct UncertaintyBand {
    /// The trailer length of each edge, metres.
    pub short_length_m: f64,
    pub long_length_m: f64,
    pub short_path: Vec<Point2<f64>>,
    pub long_path: Vec<Point2<f64>>,
}

/// Where learning the trailer stands, shown beside the trailer's name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LearnMark {
    /// Nothing learned yet: the profile's geometry.
    Prior,
    /// Learning: the share (0..=99) of the information the learned state
    /// needs that the drive has given so far.
    Learning { percent: u8 },
    /// Learned, and close to the profile.
    Learned,
    /// Learned, and off the profile: the driver should check the trailer
    /// (or its profile).
    CheckTrailer,
    /// Learning is turned off (`[learning] enabled = false`): the
    /// configured geometry, as given.
    Off,
}

impl LearnMark {
    /// The text drawn.
    pub fn text(self) -> String {
        match self {
            Self::Prior => "PRIOR".to_owned(),
            Self::Learning { percent } => format!("LEARNING {percent}%"),
            Self::Learned => "LEARNED".to_owned(),
            Self::CheckTrailer => "CHECK TRAILER".to_owned(),
            Self::Off => "LEARNING OFF".to_owned(),
        }
    }
}

/// Everything one frame shows.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// Shown in the status line when there is nothing to report: the
    /// trailer's name, so a wrong trailer configuration is noticed.
    pub rig_name: String,
    pub rig: RigOutline,
    pub zones: JackknifeZones,
    /// `None` without dead reckoning: the rig is drawn upright and world
    /// items (trail, slot) are left out.
    pub pose: Option<RigPose>,
    /// `None` without a valid hitch angle: no prediction is drawn.
    pub prediction: Option<Prediction>,
    /// Recent trailer-axle positions in the world frame, oldest first; drawn
    /// fading with age.
    pub trail: Vec<Point2<f64>>,
    /// Parking slot corners in the world frame, in order round the slot.
    pub parking_slot: Option<[Point2<f64>; 4]>,
    pub readouts: Readouts,
    pub warning: WarningLevel,
    pub steering_hint: Option<SteeringHint>,
    /// Short upper-case messages naming what is missing or invalid, e.g.
    /// "HITCH SENSOR LOST", most important first.
    pub status: Vec<String>,
    /// `None` without a tracker status or a prediction.
    pub band: Option<UncertaintyBand>,
    /// `None` without a tracker status (an advisor alone).
    pub learn_mark: Option<LearnMark>,
}

impl Scene {
    /// A scene with nothing valid: outlines and zones only, warning
    /// unavailable. The daemon fills in what its inputs give.
    pub fn new(rig_name: &str, rig: RigOutline, zones: JackknifeZones) -> Self {
        Self {
            rig_name: rig_name.to_owned(),
            rig,
            zones,
            pose: None,
            prediction: None,
            trail: Vec::new(),
            parking_slot: None,
            readouts: Readouts::default(),
            warning: WarningLevel::Unavailable,
            steering_hint: None,
            status: Vec::new(),
            band: None,
            learn_mark: None,
        }
    }
}
