//! Scenes from advisories: what `run`, `replay`, `sim --interactive`, the
//! soak and `render` draw. Keeps the one piece of state a single advisory
//! lacks, the fading trail of where the trailer has been. A still state
//! (`render`, the golden images) goes through the same [`Advisor`] call as
//! the daemon's cycles, so the goldens show what the daemon draws.

use super::scene::{JackknifeZones, Readouts, RigOutline, RigPose, Scene, SteeringHint};
use crate::core::advisor::{Advisor, AdvisorParams, Advisory, CycleInputs, Direction};
use crate::core::model::Geometry;
use crate::core::steering::SteeringTable;
use nalgebra::Point2;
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
}

/// Builds scenes from advisories.
#[derive(Debug, Clone)]
pub struct SceneBuilder {
    base: Scene,
    table: SteeringTable,
    geometry: Geometry,
    trail: VecDeque<Point2<f64>>,
    slot: Option<[Point2<f64>; 4]>,
}

impl SceneBuilder {
    pub fn new(params: SceneParams) -> Self {
        Self {
            geometry: params.rig.geometry,
            base: Scene::new(&params.rig_name, params.rig, params.zones),
            table: params.steering,
            trail: VecDeque::with_capacity(TRAIL_POINTS),
            slot: None,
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
        let axle = self.geometry.key_points(&advisory.pose).trailer_axle;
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
        scene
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
}

impl StillState {
    pub fn new(hitch_deg: Option<f64>, road_wheel_deg: f64, speed_mps: f64) -> Self {
        Self {
            hitch_deg,
            road_wheel_deg,
            speed_mps,
        }
    }

    /// The scene of this state, drawn by a fresh builder for `params`.
    pub fn scene(&self, params: SceneParams, advisor: AdvisorParams) -> Scene {
        let standstill = params.standstill_speed_mps;
        let builder = SceneBuilder::new(params);
        let mut advisor = Advisor::new(advisor);
        let up = std::f64::consts::FRAC_PI_2;
        advisor.set_pose(nalgebra::Point2::origin(), up, up);
        let steering_wheel_rad = builder
            .table
            .steering_wheel_from_road_wheel(self.road_wheel_deg.to_radians());
        let advisory = advisor.cycle(
            0,
            CycleInputs {
                steering_wheel_rad: Some(steering_wheel_rad),
                speed_abs_mps: Some(self.speed_mps.abs()),
                direction: Some(Direction::from_speed(self.speed_mps, standstill)),
                hitch_angle_rad: self.hitch_deg.map(f64::to_radians),
            },
        );
        builder.scene(&advisory, &[])
    }
}
