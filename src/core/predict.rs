//! The advisory computed from the model: the paper's expected trailer heading,
//! predicted paths, jackknife limits and steering advice.
//!
//! Input is one instant (hitch angle, road-wheel angle, speed); output is a
//! [`Prediction`] in the rig's own frame at that instant (rear axle at the
//! origin, vehicle facing +x). Pure: the daemon, the replay and the `predict`
//! command all call [`Predictor::predict`].

use crate::core::model::{Controls, Geometry, JackknifeLimit, RigState, step_count};
use nalgebra::{Point2, Vector2};

/// Most RK4 steps of the heading preview: `Config` validation keeps
/// `horizon_s * max_speed_mps / step` at 100 000 at most.
pub const MAX_HEADING_STEPS: usize = 100_000;

/// How far ahead the prediction looks, and how finely.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Horizon {
    /// Duration of the advisory preview (the paper: 1 s).
    pub duration_s: f64,
    /// Speed used for the preview when the rig stands still (the paper:
    /// reversing at 1 m/s, so -1.0).
    pub nominal_speed_mps: f64,
    /// Below this speed magnitude the rig counts as standing still.
    pub standstill_speed_mps: f64,
    /// Distance travelled per RK4 step. Stepping in distance rather than time
    /// keeps the accuracy independent of the speed; the step is further
    /// limited to 1/20 of the shorter of wheelbase and trailer length, the
    /// lengths that set how fast the hitch angle changes.
    pub step_m: f64,
    /// Length of the predicted paths.
    pub path_length_m: f64,
    /// Search limit for the distance to jackknife.
    pub max_jackknife_search_m: f64,
}

impl Default for Horizon {
    fn default() -> Self {
        Self {
            duration_s: 1.0,
            nominal_speed_mps: -1.0,
            standstill_speed_mps: 0.05,
            step_m: 0.05,
            path_length_m: 4.0,
            max_jackknife_search_m: 50.0,
        }
    }
}

/// Body dimensions used for wheel tracks and the swept envelope.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outline {
    /// Vehicle rear track width (wheel centre to wheel centre).
    pub vehicle_track_m: f64,
    /// Trailer box: distance from the hitch to its front face, along the
    /// trailer axis towards the trailer axle.
    pub trailer_body_front_m: f64,
    /// Trailer box: distance from the hitch to its rear face.
    pub trailer_body_rear_m: f64,
    pub trailer_width_m: f64,
}

/// One instant to predict from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PredictionInput {
    pub hitch_angle_rad: f64,
    pub road_wheel_angle_rad: f64,
    /// Signed rear-axle speed now.
    pub speed_mps: f64,
    /// Optional requested virtual steer angle (eq. 10 \[IV\]).
    pub requested_virtual_steer_rad: Option<f64>,
}

/// A road-wheel angle to advise, limited to the vehicle's lock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SteerAdvice {
    /// The angle, clamped to the lock; `clamped` tells whether the exact
    /// answer lay beyond it.
    Defined {
        road_wheel_angle_rad: f64,
        clamped: bool,
    },
    /// The geometry leaves the answer undefined (hitch on the rear axle).
    Undefined,
}

impl SteerAdvice {
    fn clamp(exact: Option<f64>, max_rad: f64) -> Self {
        match exact {
            Some(angle) if angle.is_finite() => Self::Defined {
                road_wheel_angle_rad: angle.clamp(-max_rad, max_rad),
                clamped: angle.abs() > max_rad,
            },
            _ => Self::Undefined,
        }
    }

    pub fn road_wheel_angle_rad(&self) -> Option<f64> {
        match self {
            Self::Defined {
                road_wheel_angle_rad,
                ..
            } => Some(*road_wheel_angle_rad),
            Self::Undefined => None,
        }
    }

    pub fn clamped(&self) -> Option<bool> {
        match self {
            Self::Defined { clamped, .. } => Some(*clamped),
            Self::Undefined => None,
        }
    }
}

/// Predicted paths over `Horizon::path_length_m`, in the rig frame at the
/// prediction instant. Each path starts at the current position.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Paths {
    pub rear_axle: Vec<Point2<f64>>,
    pub left_rear_wheel: Vec<Point2<f64>>,
    pub right_rear_wheel: Vec<Point2<f64>>,
    pub trailer_axle: Vec<Point2<f64>>,
    /// Trailer box corners: front-left, front-right, rear-left, rear-right.
    pub trailer_corners: [Vec<Point2<f64>>; 4],
}

/// Everything the advisory shows, for one instant.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    /// The speed the preview was integrated at (nominal when standing still).
    pub preview_speed_mps: f64,
    /// Eq. 12 at the current state.
    pub virtual_steer_rad: f64,
    /// Eq. 5 \[II\] at the current state and speed.
    pub trailer_yaw_rate_rad_s: f64,
    /// The paper's advisory quantity: trailer yaw change over the horizon.
    pub trailer_heading_change_rad: f64,
    /// Hitch angle at the end of the horizon, capped at the mechanical
    /// hitch limit (see [`Self::hitch_limit_reached`]).
    pub hitch_after_rad: f64,
    /// The preview reached the mechanical hitch limit (cab or drawbar
    /// contact), where the kinematic model no longer holds: `hitch_after_rad`
    /// is the limit, and `trailer_heading_change_rad` that of a trailer
    /// stopped there against the vehicle (turning with it).
    pub hitch_limit_reached: bool,
    /// `phi_e` for the current steering; `None` where there is none, or
    /// where it lies beyond the mechanical limit (see
    /// [`Self::equilibrium_beyond_limit`]).
    pub equilibrium_hitch_rad: Option<f64>,
    /// The kinematic equilibrium lies beyond the mechanical hitch limit: the
    /// rig cannot reach it, and `equilibrium_hitch_rad` is `None`.
    pub equilibrium_beyond_limit: bool,
    pub jackknife: JackknifeLimit,
    /// Reverse distance with the current steering before `|phi|` reaches the
    /// jackknife angle; `None` if not within the search limit.
    pub distance_to_jackknife_m: Option<f64>,
    /// Road-wheel angle that holds the current hitch angle.
    pub hold_steer: SteerAdvice,
    /// Road-wheel angle that backs the trailer straight along its heading
    /// (virtual steer angle 0).
    pub straight_back_steer: SteerAdvice,
    /// Road-wheel angle for the requested virtual steer angle, if any.
    pub required_steer: Option<SteerAdvice>,
    pub paths: Paths,
}

/// The model with its configuration, ready to predict.
#[derive(Debug, Clone, PartialEq)]
pub struct Predictor {
    pub geometry: Geometry,
    pub horizon: Horizon,
    pub outline: Outline,
}

impl Predictor {
    pub fn new(geometry: Geometry, horizon: Horizon, outline: Outline) -> Self {
        Self {
            geometry,
            horizon,
            outline,
        }
    }

    /// The speed the preview uses: the current one, or the nominal one when
    /// standing still (the paper's preview is shown while stationary too).
    pub fn preview_speed(&self, speed_mps: f64) -> f64 {
        if speed_mps.abs() < self.horizon.standstill_speed_mps {
            self.horizon.nominal_speed_mps
        } else {
            speed_mps
        }
    }

    /// The RK4 step in metres travelled, see [`Horizon::step_m`].
    pub fn step_m(&self) -> f64 {
        let g = &self.geometry;
        self.horizon
            .step_m
            .min(g.wheelbase_m.min(g.trailer_length_m) / 20.0)
    }

    pub fn predict(&self, input: &PredictionInput) -> Prediction {
        let g = &self.geometry;
        let h = &self.horizon;
        let phi = input.hitch_angle_rad;
        let delta = input.road_wheel_angle_rad;
        let preview_speed = self.preview_speed(input.speed_mps);
        let controls = Controls {
            speed_mps: preview_speed,
            road_wheel_angle_rad: delta,
        };
        let start = RigState::at_origin(phi);

        // The heading preview: duration_s at the preview speed. Capped:
        // a speed far beyond the model's range (validation keeps real ones
        // under MAX_HEADING_STEPS) must not loop for ever.
        let heading_steps = step_count(h.duration_s * preview_speed.abs(), self.step_m())
            .clamp(1, MAX_HEADING_STEPS);
        let limit = g.mechanical_hitch_limit_rad;
        let kinematic_after = g.hitch_angle_after(phi, controls, h.duration_s, heading_steps);
        // Past the limit the trailer rests against the vehicle and turns
        // with it: the hitch angle stays at the limit.
        let hitch_limit_reached = kinematic_after.abs() > limit;
        let hitch_after = kinematic_after.clamp(-limit, limit);
        let equilibrium = g.equilibrium_hitch_angle(delta);
        let equilibrium_beyond_limit = equilibrium.is_some_and(|e| e.abs() > limit);
        // psi2 = psi1 - phi, and psi1 turns at a constant rate.
        let vehicle_yaw_change = g.vehicle_yaw_rate(controls) * h.duration_s;

        let paths = self.paths(start, preview_speed, delta);

        let jackknife = g.jackknife_limit();
        let max = g.max_road_wheel_angle_rad;
        Prediction {
            preview_speed_mps: preview_speed,
            virtual_steer_rad: g.virtual_steer_angle(phi, delta),
            trailer_yaw_rate_rad_s: g.trailer_yaw_rate(
                phi,
                Controls {
                    speed_mps: input.speed_mps,
                    road_wheel_angle_rad: delta,
                },
            ),
            trailer_heading_change_rad: vehicle_yaw_change - (hitch_after - phi),
            hitch_after_rad: hitch_after,
            hitch_limit_reached,
            equilibrium_hitch_rad: equilibrium.filter(|_| !equilibrium_beyond_limit),
            equilibrium_beyond_limit,
            jackknife,
            distance_to_jackknife_m: g.distance_to_hitch_angle(
                phi,
                delta,
                jackknife.angle_rad,
                h.max_jackknife_search_m,
            ),
            hold_steer: SteerAdvice::clamp(g.hold_road_wheel_angle(phi), max),
            straight_back_steer: SteerAdvice::clamp(g.road_wheel_for_virtual_steer(phi, 0.0), max),
            required_steer: input
                .requested_virtual_steer_rad
                .map(|dt| SteerAdvice::clamp(g.road_wheel_for_virtual_steer(phi, dt), max)),
            paths,
        }
    }

    /// The predicted paths alone, as [`Self::predict`] computes them for
    /// the same input: what the overlay's uncertainty band needs from a
    /// geometry copy, without the jackknife search and the advice.
    pub fn predict_paths(&self, input: &PredictionInput) -> Paths {
        self.paths(
            RigState::at_origin(input.hitch_angle_rad),
            self.preview_speed(input.speed_mps),
            input.road_wheel_angle_rad,
        )
    }

    fn paths(&self, start: RigState, speed_mps: f64, delta: f64) -> Paths {
        let g = &self.geometry;
        let o = &self.outline;
        let steps = step_count(self.horizon.path_length_m, self.step_m());
        let mut paths = Paths::default();
        let capacity = steps + 1;
        paths.rear_axle.reserve(capacity);
        paths.left_rear_wheel.reserve(capacity);
        paths.right_rear_wheel.reserve(capacity);
        paths.trailer_axle.reserve(capacity);
        for corner in &mut paths.trailer_corners {
            corner.reserve(capacity);
        }
        let half_track = o.vehicle_track_m / 2.0;
        let half_width = o.trailer_width_m / 2.0;
        let mut record = |state: &RigState| {
            let k = g.key_points(state);
            let (rear, hitch) = (k.rear_axle, k.hitch);
            let (e1, e2) = (k.vehicle_heading, k.trailer_heading);
            let n1 = Vector2::new(-e1.y, e1.x);
            let n2 = Vector2::new(-e2.y, e2.x);
            paths.rear_axle.push(rear);
            paths.left_rear_wheel.push(rear + n1 * half_track);
            paths.right_rear_wheel.push(rear - n1 * half_track);
            paths.trailer_axle.push(k.trailer_axle);
            let front = hitch - e2 * o.trailer_body_front_m;
            let back = hitch - e2 * o.trailer_body_rear_m;
            paths.trailer_corners[0].push(front + n2 * half_width);
            paths.trailer_corners[1].push(front - n2 * half_width);
            paths.trailer_corners[2].push(back + n2 * half_width);
            paths.trailer_corners[3].push(back - n2 * half_width);
        };
        record(&start);
        if steps > 0 && speed_mps != 0.0 {
            let duration = self.horizon.path_length_m / speed_mps.abs();
            let controls = Controls {
                speed_mps,
                road_wheel_angle_rad: delta,
            };
            g.integrate(
                start,
                controls,
                duration,
                duration / steps as f64,
                |_, s| record(s),
            );
        }
        paths
    }
}
