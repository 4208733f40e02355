//! The paper's inverse-kinematics study (Fig. 5, results in Figs. 6 and 7):
//! a desired virtual trailer steer angle is mapped through eq. 10 \[IV\] to a
//! road-wheel angle (clamped to the lock), which drives the model; eq. 13 on
//! the simulated hitch motion gives the actual virtual steer angle back.

use crate::core::model::{Controls, Geometry, RigState, actual_virtual_steer_angle};
use nalgebra::Vector2;

/// One sample of the study.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct StudySample {
    pub time_s: f64,
    pub desired_virtual_steer_deg: f64,
    pub actual_virtual_steer_deg: f64,
    pub road_wheel_deg: f64,
    pub hitch_deg: f64,
    /// The road-wheel angle eq. 10 \[IV\] asked for lay beyond the lock.
    pub clamped: bool,
}

/// The desired profile used for the figures: steps and a sine, in degrees,
/// like the paper's smooth +-10 deg profile.
pub fn desired_profile_deg(time_s: f64) -> f64 {
    if time_s < 2.0 {
        0.0
    } else if time_s < 12.0 {
        10.0 * (std::f64::consts::TAU * (time_s - 2.0) / 10.0).sin()
    } else if time_s < 16.0 {
        5.0
    } else {
        -5.0
    }
}

/// Runs the closed loop for `duration_s` at `speed_mps` with steps of `dt_s`.
/// The steering is computed at the start of each step from the measured
/// hitch angle and held over the step (zero-order hold, as on an ECU).
pub fn run(
    geometry: &Geometry,
    speed_mps: f64,
    duration_s: f64,
    dt_s: f64,
    desired_deg: impl Fn(f64) -> f64,
) -> Vec<StudySample> {
    let mut state = RigState::at_origin(0.0);
    let steps = crate::core::model::step_count(duration_s, dt_s);
    let mut samples = Vec::with_capacity(steps);
    for i in 0..steps {
        let t = i as f64 * dt_s;
        let desired = desired_deg(t).to_radians();
        let phi = state.hitch_angle_rad();
        let exact = geometry.road_wheel_for_virtual_steer(phi, desired);
        let max = geometry.max_road_wheel_angle_rad;
        let steer = exact.unwrap_or(0.0).clamp(-max, max);
        let controls = Controls {
            speed_mps,
            road_wheel_angle_rad: steer,
        };
        let hitch_before = geometry.key_points(&state).hitch;
        let next = geometry.rk4_step(&state, controls, dt_s);
        let hitch_after = geometry.key_points(&next).hitch;
        // Eq. 13 on the hitch's mean velocity over the step, against the
        // trailer yaw at mid-step.
        let velocity: Vector2<f64> = (hitch_after - hitch_before) / dt_s;
        let mid_yaw = (state.trailer_yaw_rad() + next.trailer_yaw_rad()) / 2.0;
        samples.push(StudySample {
            time_s: t,
            desired_virtual_steer_deg: desired.to_degrees(),
            actual_virtual_steer_deg: actual_virtual_steer_angle(velocity, mid_yaw).to_degrees(),
            road_wheel_deg: steer.to_degrees(),
            hitch_deg: phi.to_degrees(),
            clamped: exact.is_none_or(|e| e.abs() > max),
        });
        state = next;
    }
    samples
}

#[cfg(test)]
mod tests {
    use super::*;

    fn car(lh: f64) -> Geometry {
        Geometry {
            wheelbase_m: 2.8,
            hitch_offset_m: lh,
            trailer_length_m: 2.5,
            max_road_wheel_angle_rad: 33f64.to_radians(),
            mechanical_hitch_limit_rad: 75f64.to_radians(),
        }
    }

    /// Holding delta_T leaves the hitch angle free with `phi' ~ (V_T/L_H) phi`
    /// for small angles (eq. 10 \[II\] minus \[I\]): stable when reversing with
    /// the hitch behind the axle or driving forward with it in front. There
    /// the desired angle is followed except where the lock clamps; in the
    /// other two cases the hitch angle runs away and the steering saturates.
    #[test]
    fn follows_the_desired_angle_exactly_when_the_zero_dynamics_are_stable() {
        for (lh, speed, stable) in [
            (1.05, -1.0, true),
            (-0.5, 1.0, true),
            (1.05, 1.0, false),
            (-0.5, -1.0, false),
        ] {
            let samples = run(&car(lh), speed, 20.0, 0.01, desired_profile_deg);
            let free: Vec<_> = samples.iter().filter(|s| !s.clamped).collect();
            if stable {
                assert!(
                    free.len() > samples.len() * 9 / 10,
                    "lh {lh} v {speed}: clamped too often"
                );
                for s in free {
                    assert!(
                        (s.actual_virtual_steer_deg - s.desired_virtual_steer_deg).abs() < 0.2,
                        "lh {lh} v {speed} t {}: {} vs {}",
                        s.time_s,
                        s.actual_virtual_steer_deg,
                        s.desired_virtual_steer_deg
                    );
                }
            } else {
                let last = samples.last().map_or(0.0, |s| s.hitch_deg);
                assert!(
                    last.abs() > 40.0,
                    "lh {lh} v {speed}: hitch stayed at {last}"
                );
                assert!(
                    free.len() < samples.len() / 2,
                    "lh {lh} v {speed}: not saturated"
                );
            }
        }
    }
}
