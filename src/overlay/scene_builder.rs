//! Scenes from advisories: what `run`, `replay`, `sim --interactive`, the
//! soak and `render` draw. Keeps the one piece of state a single advisory
//! lacks, the fading trail of where the trailer has been. A still state
//! (`render`, the golden images) goes through the same [`Advisor`] call as
//! the daemon's cycles, so the goldens show what the daemon draws.
//!
//! With the tracker's status (the pipeline's; a still state may be given
//! one), the scene also carries the learning mark and the uncertainty band
//! of the predicted trailer path: the trailer-axle path predicted again,
//! on a copy of the geometry in use, with the shortest and the longest
//! trailer length the estimate allows, `[min(L_use, L̂ − 2σ),
//! max(L_use, L̂ + 2σ)]` (`L_use` the length the advice is predicted with,
//! `L̂` and `σ` the estimate's length and its standard deviation). Once
//! learned, `L_use = L̂` and that is `L̂ ± 2σ`; while the profile's length
//! is still in use, the band also covers it. Two path predictions per
//! frame, no more.

use super::scene::{
    JackknifeZones, LearnMark, Readouts, RigOutline, RigPose, Scene, SteeringHint, UncertaintyBand,
};
use crate::core::advisor::{Advisor, AdvisorParams, Advisory, CycleInputs, Direction};
use crate::core::learn::{LearnParams, LearnState, TrailerEstimate};
use crate::core::model::Geometry;
use crate::core::monitor::SensorFault;
use crate::core::predict::{PredictionInput, Predictor};
use crate::core::steering::SteeringTable;
use crate::core::trailer::{InUse, TrailerStatus};
use nalgebra::{Matrix3, Point2};
use std::collections::VecDeque;

/// Trail points kept (at 0.2 m apart: the last 80 m).
const TRAIL_POINTS: usize = 400;
/// Distance between trail points.
const TRAIL_SPACING_M: f64 = 0.2;

/// What the scenes of one rig are built from (the config module builds it).
#[derive(Debug, Clone)]
pub struct SceneParams {
    /// The trailer's name, shown when there is nothing to report.
    pub rig_name: String,
    pub rig: RigOutline,
    pub zones: JackknifeZones,
    pub steering: SteeringTable,
    /// Below this speed a still state counts as stopped.
    pub standstill_speed_mps: f64,
    /// The advisor's predictor (horizon, outline, the profile's geometry):
    /// the uncertainty band is predicted with copies of it.
    pub predictor: Predictor,
    /// The estimator's prior and thresholds: the learning mark's progress.
    pub learn: LearnParams,
}

/// Builds scenes from advisories.
#[derive(Debug, Clone)]
pub struct SceneBuilder {
    base: Scene,
    table: SteeringTable,
    geometry: Geometry,
    trail: VecDeque<Point2<f64>>,
    slot: Option<[Point2<f64>; 4]>,
    predictor: Predictor,
    learn: LearnParams,
}

impl SceneBuilder {
    pub fn new(params: SceneParams) -> Self {
        Self {
            geometry: params.rig.geometry,
            base: Scene::new(&params.rig_name, params.rig, params.zones),
            table: params.steering,
            trail: VecDeque::with_capacity(TRAIL_POINTS),
            slot: None,
            predictor: params.predictor,
            learn: params.learn,
        }
    }

    /// A parking slot to draw (the simulator's scenarios define one).
    pub fn with_slot(mut self, slot: Option<[Point2<f64>; 4]>) -> Self {
        self.slot = slot;
        self
    }

    /// Adds the trailer axle's position to the trail when it has moved
    /// 0.2 m since the last point.
    pub fn observe(&mut self, advisory: &Advisory) {
        if advisory.inputs.hitch_angle_rad.is_none() {
            return;
        }
        // The axle where the trailer in use has it (learned or not).
        let geometry = match &advisory.trailer {
            Some(t) => Geometry {
                trailer_length_m: t.in_use.trailer_length_m,
                hitch_offset_m: t.in_use.hitch_offset_m,
                ..self.geometry
            },
            None => self.geometry,
        };
        let axle = geometry.key_points(&advisory.pose).trailer_axle;
        let far_enough = self
            .trail
            .back()
            .is_none_or(|last| (axle - last).norm() >= TRAIL_SPACING_M);
        if far_enough {
            if self.trail.len() == TRAIL_POINTS {
                self.trail.pop_front();
            }
            self.trail.push_back(axle);
        }
    }

    /// The scene for one advisory and its status messages.
    pub fn scene(&self, advisory: &Advisory, status: &[String]) -> Scene {
        let mut scene = self.base.clone();
        let hitch = advisory.inputs.hitch_angle_rad;
        scene.pose = Some(RigPose {
            rear_axle: advisory.pose.rear_axle(),
            vehicle_yaw_rad: advisory.pose.vehicle_yaw_rad(),
            // No valid hitch angle: no trailer drawn, rather than a guess.
            trailer_yaw_rad: hitch.map(|_| advisory.pose.trailer_yaw_rad()),
        });
        scene.readouts = Readouts {
            hitch_angle_deg: hitch.map(f64::to_degrees),
            steering_wheel_deg: advisory.inputs.steering_wheel_rad.map(f64::to_degrees),
            road_wheel_deg: advisory.road_wheel_rad.map(f64::to_degrees),
            speed_mps: advisory.inputs.speed_abs_mps,
            direction: advisory.inputs.direction,
        };
        scene.warning = advisory.warning;
        scene.steering_hint = match (&advisory.prediction, advisory.road_wheel_rad, hitch) {
            (Some(p), Some(delta), Some(_)) => Some(SteeringHint::from_prediction(
                p,
                &self.table,
                delta,
                advisory.advice.as_ref(),
            )),
            _ => None,
        };
        scene.prediction = advisory.prediction.clone();
        scene.trail = self.trail.iter().copied().collect();
        scene.parking_slot = self.slot;
        scene.status = status.to_vec();
        if let Some(trailer) = &advisory.trailer {
            // The trailer drawn as the advice is predicted: with the
            // geometry in use (the learned one, once learned), so the
            // paths start at the drawn axle and the zones end at the
            // jackknife angle the warning uses.
            let g = &mut scene.rig.geometry;
            g.trailer_length_m = trailer.in_use.trailer_length_m;
            g.hitch_offset_m = trailer.in_use.hitch_offset_m;
            scene.zones.jackknife = g.jackknife_limit();
            scene.learn_mark = Some(learn_mark(trailer, &self.learn));
            if advisory.prediction.is_some()
                && let Some(input) = advisory.prediction_input()
            {
                scene.band = uncertainty_band(&self.predictor, trailer, &input);
            }
        }
        scene
    }
}

/// The band's shortest trailer, as a share of the length in use: a prior
/// 30 % uncertain puts `L̂ − 2σ` at 40 % of it, this only keeps a wilder
/// estimate's edge a trailer.
const MIN_BAND_LENGTH_SHARE: f64 = 0.2;

/// The trailer lengths of the band's two edges, see the module's text.
pub fn band_lengths(trailer: &TrailerStatus) -> Option<(f64, f64)> {
    let used = trailer.in_use.trailer_length_m;
    let estimate = trailer.estimate.trailer_length_m;
    let two_sigma = 2.0 * trailer.estimate.length_sigma_m();
    if !(used.is_finite() && estimate.is_finite() && two_sigma.is_finite()) || used <= 0.0 {
        return None;
    }
    let short = used
        .min(estimate - two_sigma)
        .max(MIN_BAND_LENGTH_SHARE * used);
    let long = used.max(estimate + two_sigma);
    Some((short, long))
}

/// The uncertainty band of the prediction made from `input`: the trailer
/// axle's path at the two [`band_lengths`], each on a copy of `predictor`
/// with the tracker's geometry in use (its hitch offset too).
pub fn uncertainty_band(
    predictor: &Predictor,
    trailer: &TrailerStatus,
    input: &PredictionInput,
) -> Option<UncertaintyBand> {
    let (short, long) = band_lengths(trailer)?;
    let path = |length_m: f64| {
        let mut copy = predictor.clone();
        copy.geometry = Geometry {
            trailer_length_m: length_m,
            hitch_offset_m: trailer.in_use.hitch_offset_m,
            ..copy.geometry
        };
        copy.predict_paths(input).trailer_axle
    };
    Some(UncertaintyBand {
        short_length_m: short,
        long_length_m: long,
        short_path: path(short),
        long_path: path(long),
    })
}

/// The learning mark of a tracker status. The progress while learning is
/// the share of the information still missing at the prior that the drive
/// has given: `(1/σ² − 1/σ₀²) / (1/σ_learned² − 1/σ₀²)`, for the length
/// and for the sensor offset (both must be pinned to be learned), the
/// smaller of the two. Information grows with excited travel, so the
/// figure moves about evenly with the driving that teaches the estimator;
/// it stops at 99 % until the estimator itself says learned.
pub fn learn_mark(trailer: &TrailerStatus, learn: &LearnParams) -> LearnMark {
    if !trailer.learning {
        return LearnMark::Off;
    }
    let e = &trailer.estimate;
    match e.state {
        LearnState::Prior => LearnMark::Prior,
        LearnState::Learned => LearnMark::Learned,
        LearnState::DiffersFromProfile => LearnMark::CheckTrailer,
        LearnState::Learning => {
            let length = information_share(
                e.length_sigma_m(),
                learn.length_sigma_share * learn.trailer_length_m,
                learn.length_learned_share * e.trailer_length_m,
            );
            let offset = information_share(
                e.sensor_offset_sigma_rad(),
                learn.sensor_offset_sigma_rad,
                learn.offset_learned_rad,
            );
            let percent = (length.min(offset) * 100.0).floor().clamp(0.0, 99.0);
            LearnMark::Learning {
                percent: percent as u8,
            }
        }
    }
}

/// How far `sigma` has come from `prior` towards `target`, in information
/// (`1/σ²`), 0..=1.
fn information_share(sigma: f64, prior: f64, target: f64) -> f64 {
    let info = |s: f64| 1.0 / (s * s);
    let (now, start, goal) = (info(sigma), info(prior), info(target));
    let share = (now - start) / (goal - start);
    if goal > start && share.is_finite() {
        share.clamp(0.0, 1.0)
    } else {
        1.0
    }
}

/// One instant as `render` draws it: the hitch angle (`None`: no valid
/// sensor), the road-wheel angle and the signed speed, through the
/// advisor's cycle with the rig upright at the origin and every other
/// input valid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StillState {
    pub hitch_deg: Option<f64>,
    pub road_wheel_deg: f64,
    pub speed_mps: f64,
    /// What the pipeline's tracker would report (`None`: an advisor alone,
    /// no band, no learning mark).
    pub trailer: Option<StillTrailer>,
}

/// A tracker's status for a still state: where learning stands, the
/// estimate's length and its uncertainties, and a sensor fault. The rest
/// is the profile's (the config's prior).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StillTrailer {
    pub state: LearnState,
    /// The estimate's length (`None`: the profile's).
    pub trailer_length_m: Option<f64>,
    pub length_sigma_m: f64,
    pub sensor_offset_sigma_rad: f64,
    /// `[learning] enabled`.
    pub learning: bool,
    pub fault: Option<SensorFault>,
}

impl StillTrailer {
    /// The status the tracker reports in this state: the estimate's values
    /// in use once learned (learning on), the profile's before, as
    /// [`crate::core::trailer::TrailerTracker`] adopts them.
    pub fn status(&self, learn: &LearnParams) -> TrailerStatus {
        let estimate = TrailerEstimate {
            trailer_length_m: self.trailer_length_m.unwrap_or(learn.trailer_length_m),
            hitch_offset_m: learn.hitch_offset_m,
            sensor_offset_rad: learn.sensor_offset_rad,
            covariance: Matrix3::from_diagonal(&nalgebra::Vector3::new(
                self.length_sigma_m.powi(2),
                learn.hitch_offset_sigma_m.powi(2),
                self.sensor_offset_sigma_rad.powi(2),
            )),
            state: self.state,
            rows: 0,
            distance_m: 0.0,
        };
        let learned = self.learning
            && matches!(
                self.state,
                LearnState::Learned | LearnState::DiffersFromProfile
            );
        let in_use = if learned {
            InUse {
                trailer_length_m: estimate.trailer_length_m,
                hitch_offset_m: estimate.hitch_offset_m,
                sensor_offset_rad: estimate.sensor_offset_rad,
                learned: true,
            }
        } else {
            InUse {
                trailer_length_m: learn.trailer_length_m,
                hitch_offset_m: learn.hitch_offset_m,
                sensor_offset_rad: learn.sensor_offset_rad,
                learned: false,
            }
        };
        TrailerStatus {
            estimate,
            in_use,
            learning: self.learning,
            fault: self.fault,
            score: None,
        }
    }
}

impl StillState {
    pub fn new(hitch_deg: Option<f64>, road_wheel_deg: f64, speed_mps: f64) -> Self {
        Self {
            hitch_deg,
            road_wheel_deg,
            speed_mps,
            trailer: None,
        }
    }

    /// The state with a tracker's status, as the pipeline attaches it.
    pub fn with_trailer(mut self, trailer: StillTrailer) -> Self {
        self.trailer = Some(trailer);
        self
    }

    /// The scene of this state, drawn by a fresh builder for `params`.
    /// With a tracker's status, as the pipeline has it: the advisor
    /// predicts with the geometry in use, a sensor fault withdraws the
    /// advice and the status line names it.
    pub fn scene(&self, params: SceneParams, advisor: AdvisorParams) -> Scene {
        let standstill = params.standstill_speed_mps;
        let trailer = self.trailer.map(|t| t.status(&params.learn));
        let builder = SceneBuilder::new(params);
        let mut advisor = Advisor::new(advisor);
        if let Some(t) = &trailer {
            let g = &mut advisor.predictor.geometry;
            g.trailer_length_m = t.in_use.trailer_length_m;
            g.hitch_offset_m = t.in_use.hitch_offset_m;
        }
        let up = std::f64::consts::FRAC_PI_2;
        advisor.set_pose(nalgebra::Point2::origin(), up, up);
        let steering_wheel_rad = builder
            .table
            .steering_wheel_from_road_wheel(self.road_wheel_deg.to_radians());
        let mut advisory = advisor.cycle(
            0,
            CycleInputs {
                steering_wheel_rad: Some(steering_wheel_rad),
                speed_abs_mps: Some(self.speed_mps.abs()),
                direction: Some(Direction::from_speed(self.speed_mps, standstill)),
                hitch_angle_rad: self.hitch_deg.map(f64::to_radians),
            },
        );
        advisory.trailer = trailer;
        if advisory.sensor_fault().is_some() {
            advisory.withdraw();
        }
        let status: Vec<String> = super::status::sensor_fault_message(&advisory)
            .into_iter()
            .collect();
        builder.scene(&advisory, &status)
    }
}
