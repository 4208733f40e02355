//! Scenes from advisories: what `run`, `replay` and `sim --interactive`
//! draw. Keeps the one piece of state a single advisory lacks, the fading
//! trail of where the trailer has been.

use super::scene::{Direction, Readouts, RigPose, Scene, SteeringHint};
use crate::config::{Config, ConfigError};
use crate::core::advisor::{Advisory, Direction as DriveDirection};
use crate::core::model::Geometry;
use crate::core::steering::SteeringTable;
use nalgebra::Point2;
use std::collections::VecDeque;

/// Trail points kept (at 0.2 m apart: the last 80 m).
const TRAIL_POINTS: usize = 400;
/// Distance between trail points.
const TRAIL_SPACING_M: f64 = 0.2;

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
    pub fn new(config: &Config) -> Result<Self, ConfigError> {
        Ok(Self {
            base: Scene::new(config),
            table: config.steering_table()?,
            geometry: config.geometry(),
            trail: VecDeque::with_capacity(TRAIL_POINTS),
            slot: None,
        })
    }

    /// A parking slot to draw (the simulator's scenarios define one).
    pub fn with_slot(mut self, slot: Option<[Point2<f64>; 4]>) -> Self {
        self.slot = slot;
        self
    }

    /// Adds the trailer axle's position to the trail when it has moved
    /// [`TRAIL_SPACING_M`] since the last point.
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
            direction: advisory.inputs.direction.map(|d| match d {
                DriveDirection::Forward => Direction::Forward,
                DriveDirection::Reverse => Direction::Reverse,
                DriveDirection::Stopped => Direction::Stopped,
            }),
        };
        scene.warning = advisory.warning;
        scene.steering_hint = match (&advisory.prediction, advisory.road_wheel_rad, hitch) {
            (Some(p), Some(delta), Some(phi)) => {
                Some(SteeringHint::from_prediction(p, &self.table, delta, phi))
            }
            _ => None,
        };
        scene.prediction = advisory.prediction.clone();
        scene.trail = self.trail.iter().copied().collect();
        scene.parking_slot = self.slot;
        scene.status = status.to_vec();
        scene
    }
}
