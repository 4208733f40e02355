//! The plant: what the simulated rig and its sensors really are, which need
//! not be what the advisor's config says. A scenario's `[plant]` table gives
//! the true trailer (its length and hitch offset), the hitch sensor's errors
//! (zero offset, scale, quantization, latency, a stuck value, a bias step),
//! a steering lag, a wheel-speed scale error and low-speed tyre side-slip;
//! `[[trailer_swap]]` swaps
//! the trailer mid-drive. Without them the plant is the config's model with
//! perfect sensors, as before.

use crate::core::model::{Controls, Geometry, RigState};
use nalgebra::Vector4;
use serde::Deserialize;
use std::collections::VecDeque;

/// The `[plant]` table: every key optional; the defaults are the config's
/// geometry and perfect sensors.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Plant {
    /// The true `L_T` (hitch to trailer axle); the config's when absent.
    pub trailer_length_m: Option<f64>,
    /// The true `L_H` (rear axle to hitch, + behind); the config's when absent.
    pub hitch_offset_m: Option<f64>,
    /// The hitch sensor's zero offset: it reads `true + offset`.
    pub hitch_offset_deg: f64,
    /// The hitch sensor's gain: it reads `scale * true` (-1: wrong sign).
    pub hitch_scale: f64,
    /// The hitch sensor's output step (0: none beyond the DBC's).
    pub hitch_quantization_deg: f64,
    /// The hitch sensor reports the true angle of this long ago.
    pub hitch_latency_ms: f64,
    /// From this time on the hitch reading freezes at its value then.
    pub hitch_stuck_at_s: Option<f64>,
    /// The hitch sensor's offset jumps by this much ...
    pub hitch_bias_step_deg: f64,
    /// ... at this time.
    pub hitch_bias_step_at_s: Option<f64>,
    /// First-order lag (time constant) of the road-wheel angle behind the
    /// commanded one, on top of the scenario's steering rate limit. The
    /// steering-wheel sensor reports the commanded angle.
    pub steering_lag_ms: f64,
    /// Tyre radius error: the wheel speeds reported are `scale * true`.
    pub wheel_speed_scale: f64,
    /// Low-speed tyre side-slip: every axle (front, rear, trailer) moves at
    /// this many degrees per m/s² of lateral acceleration off the direction
    /// it rolls in, outward of the turn (0: none, the model's no-slip rig).
    pub side_slip_deg_per_mps2: f64,
}

impl Default for Plant {
    fn default() -> Self {
        Self {
            trailer_length_m: None,
            hitch_offset_m: None,
            hitch_offset_deg: 0.0,
            hitch_scale: 1.0,
            hitch_quantization_deg: 0.0,
            hitch_latency_ms: 0.0,
            hitch_stuck_at_s: None,
            hitch_bias_step_deg: 0.0,
            hitch_bias_step_at_s: None,
            steering_lag_ms: 0.0,
            wheel_speed_scale: 1.0,
            side_slip_deg_per_mps2: 0.0,
        }
    }
}

/// A `[[trailer_swap]]`: at `at_s` the trailer is another one, hitched at
/// `hitch_deg`. The hitch sensor is unplugged meanwhile: its frames stop
/// for `disconnect_s` from `at_s`, so the advisor sees a new connection.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrailerSwap {
    pub at_s: f64,
    pub trailer_length_m: f64,
    pub hitch_offset_m: f64,
    #[serde(default)]
    pub hitch_deg: f64,
    #[serde(default = "default_disconnect_s")]
    pub disconnect_s: f64,
}

fn default_disconnect_s() -> f64 {
    3.0
}

impl TrailerSwap {
    /// The hitch sensor is disconnected at `time_s`.
    pub fn disconnected(&self, time_s: f64) -> bool {
        time_s >= self.at_s && time_s < self.at_s + self.disconnect_s
    }
}

/// Ranges of the plant's keys (also quoted in the README).
pub const TRAILER_LENGTH_M: (f64, f64) = (0.5, 20.0);
pub const HITCH_OFFSET_M: (f64, f64) = (-3.0, 6.0);
pub const HITCH_OFFSET_DEG: (f64, f64) = (-20.0, 20.0);
pub const HITCH_SCALE: (f64, f64) = (-3.0, 3.0);
/// `|hitch_scale|` at least this: a gain of zero is no sensor.
pub const MIN_ABS_HITCH_SCALE: f64 = 0.1;
pub const HITCH_QUANTIZATION_DEG: (f64, f64) = (0.0, 10.0);
pub const HITCH_LATENCY_MS: (f64, f64) = (0.0, 1000.0);
pub const HITCH_BIAS_STEP_DEG: (f64, f64) = (-20.0, 20.0);
pub const STEERING_LAG_MS: (f64, f64) = (0.0, 2000.0);
pub const WHEEL_SPEED_SCALE: (f64, f64) = (0.5, 1.5);
pub const DISCONNECT_S: (f64, f64) = (0.0, 60.0);
pub const SIDE_SLIP_DEG_PER_MPS2: (f64, f64) = (0.0, 5.0);

impl Plant {
    /// `true` when every key is at its default: the plant is the config's
    /// model with perfect sensors.
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }

    /// The true geometry at the start: the config's with the plant's
    /// trailer.
    pub fn geometry(&self, config: &Geometry) -> Geometry {
        Geometry {
            trailer_length_m: self.trailer_length_m.unwrap_or(config.trailer_length_m),
            hitch_offset_m: self.hitch_offset_m.unwrap_or(config.hitch_offset_m),
            ..*config
        }
    }
}

/// The hitch sensor's state over a drive: the true angles of the last
/// `latency` (sampled as the simulator samples the truth) and the frozen
/// value once stuck.
#[derive(Debug, Clone, Default)]
pub struct HitchSensor {
    /// `(time_s, true hitch deg)`, oldest first.
    history: VecDeque<(f64, f64)>,
    frozen_deg: Option<f64>,
}

impl HitchSensor {
    /// Records the true hitch angle at `time_s` (every truth sample, in
    /// time order) and returns the sensor's noise-free reading then:
    /// `scale * true(t - latency) + offset + step`.
    pub fn clean_reading(&mut self, plant: &Plant, time_s: f64, true_deg: f64) -> f64 {
        let latency_s = plant.hitch_latency_ms * 1e-3;
        let delayed = if latency_s > 0.0 {
            self.history.push_back((time_s, true_deg));
            let at = time_s - latency_s;
            // Keep one sample at or before `at` for the interpolation.
            while self.history.len() > 2 && self.history[1].0 <= at {
                self.history.pop_front();
            }
            delayed_value(&self.history, at)
        } else {
            true_deg
        };
        let step = match plant.hitch_bias_step_at_s {
            Some(at) if time_s >= at => plant.hitch_bias_step_deg,
            _ => 0.0,
        };
        plant.hitch_scale * delayed + plant.hitch_offset_deg + step
    }

    /// The value the sensor sends, from its clean reading plus noise:
    /// quantized, then frozen once stuck (the first reading at or after
    /// `hitch_stuck_at_s` is the value it keeps).
    pub fn output(&mut self, plant: &Plant, time_s: f64, noisy_deg: f64) -> f64 {
        if let Some(frozen) = self.frozen_deg {
            return frozen;
        }
        let q = plant.hitch_quantization_deg;
        let value = if q > 0.0 {
            (noisy_deg / q).round() * q
        } else {
            noisy_deg
        };
        if plant.hitch_stuck_at_s.is_some_and(|at| time_s >= at) {
            self.frozen_deg = Some(value);
        }
        value
    }

    /// Whether the reading is frozen.
    pub fn stuck(&self) -> bool {
        self.frozen_deg.is_some()
    }
}

/// The history's value at `at`, linearly interpolated; before the first
/// sample, the first (the sensor starts with the start pose's angle).
fn delayed_value(history: &VecDeque<(f64, f64)>, at: f64) -> f64 {
    let Some(&(t0, v0)) = history.front() else {
        return 0.0;
    };
    if at <= t0 {
        return v0;
    }
    for pair in history.iter().zip(history.iter().skip(1)) {
        let (&(ta, va), &(tb, vb)) = pair;
        if at <= tb {
            if tb <= ta {
                return vb;
            }
            return va + (vb - va) * (at - ta) / (tb - ta);
        }
    }
    history.back().map_or(v0, |&(_, v)| v)
}

/// The road-wheel angle behind the commanded one: a first-order lag of
/// time constant `lag_s`, exact for a command held over each step.
pub fn lag_step(actual: f64, commanded: f64, lag_s: f64, dt_s: f64) -> f64 {
    if lag_s <= 0.0 {
        return commanded;
    }
    actual + (commanded - actual) * (1.0 - (-dt_s / lag_s).exp())
}

/// Fixed-point iterations of the slip angles, which depend on the yaw
/// rates they change: at low speed `k v^2` is small and a few suffice.
const SLIP_ITERATIONS: usize = 6;

/// The rig's state derivative with side-slip `k` (rad per m/s²): each axle's
/// velocity leaves the direction its wheels roll in by `k` times the
/// lateral acceleration (the axle's speed times its body's yaw rate),
/// outward. In the vehicle frame the rear axle moves at `(v, w_R)` with
/// `w_R = v tan(-sgn(v) s)`, the front axle along `delta - sgn(v) s`,
/// `s = k v psi1'`, so `psi1' = v (tan(delta - sgn(v) s) + tan(sgn(v) s)) / L`;
/// the trailer axle's lateral velocity is `-|u| tan(k u psi2')`, `u` its
/// speed along the trailer. With `k = 0` this is eq. 5.
pub fn slip_derivative(g: &Geometry, k: f64, state: &RigState, c: Controls) -> Vector4<f64> {
    let v = c.speed_mps;
    let delta = c.road_wheel_angle_rad;
    let sigma = if v < 0.0 { -1.0 } else { 1.0 };
    let mut yaw_rate = v * delta.tan() / g.wheelbase_m;
    let mut slip = 0.0;
    for _ in 0..SLIP_ITERATIONS {
        slip = sigma * k * v * yaw_rate;
        yaw_rate = v * ((delta - slip).tan() + slip.tan()) / g.wheelbase_m;
    }
    let w_rear = v * (-slip).tan();
    let (s1, c1) = state.vehicle_yaw_rad().sin_cos();
    let (s2, c2) = state.trailer_yaw_rad().sin_cos();
    // Rear axle and hitch velocities in the world frame.
    let rear = (v * c1 - w_rear * s1, v * s1 + w_rear * c1);
    let lh = g.hitch_offset_m;
    let hitch = (rear.0 + lh * yaw_rate * s1, rear.1 - lh * yaw_rate * c1);
    let u = hitch.0 * c2 + hitch.1 * s2;
    let w = -hitch.0 * s2 + hitch.1 * c2;
    let mut trailer_rate = w / g.trailer_length_m;
    for _ in 0..SLIP_ITERATIONS {
        trailer_rate = (w + u.abs() * (k * u * trailer_rate).tan()) / g.trailer_length_m;
    }
    Vector4::new(rear.0, rear.1, yaw_rate, trailer_rate)
}

/// One RK4 step of [`slip_derivative`] with the controls held.
pub fn slip_rk4_step(g: &Geometry, k: f64, state: &RigState, c: Controls, dt_s: f64) -> RigState {
    let y = state.0;
    let f = |y: Vector4<f64>| slip_derivative(g, k, &RigState(y), c);
    let k1 = f(y);
    let k2 = f(y + k1 * (dt_s / 2.0));
    let k3 = f(y + k2 * (dt_s / 2.0));
    let k4 = f(y + k3 * dt_s);
    RigState(y + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt_s / 6.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_sensor_reads_the_truth_bit_for_bit() {
        let plant = Plant::default();
        let mut s = HitchSensor::default();
        for (i, v) in [0.1234_f64, -7.5, 33.3333].iter().enumerate() {
            let clean = s.clean_reading(&plant, i as f64 * 0.01, *v);
            assert_eq!(clean.to_bits(), (v + 0.0).to_bits());
            assert_eq!(s.output(&plant, i as f64 * 0.01, clean + 0.05), v + 0.05);
        }
    }

    #[test]
    fn latency_reads_the_past_and_stuck_freezes() {
        let plant = Plant {
            hitch_latency_ms: 25.0,
            hitch_stuck_at_s: Some(0.1),
            ..Plant::default()
        };
        let mut s = HitchSensor::default();
        let mut out = Vec::new();
        for i in 0..20 {
            let t = i as f64 * 0.01;
            let clean = s.clean_reading(&plant, t, 100.0 * t);
            out.push(s.output(&plant, t, clean));
        }
        // 100 deg/s ramp, 25 ms late: 2.5 deg behind once past the start.
        assert!((out[5] - 2.5).abs() < 1e-9, "{out:?}");
        assert!((out[10] - 7.5).abs() < 1e-9, "{out:?}");
        assert!(out[10..].iter().all(|v| *v == out[10]));
    }

    #[test]
    fn without_slip_the_derivative_is_eq_5() {
        let g = Geometry {
            wheelbase_m: 2.8,
            hitch_offset_m: 1.05,
            trailer_length_m: 2.5,
            max_road_wheel_angle_rad: 0.6,
            mechanical_hitch_limit_rad: 1.3,
        };
        let state = RigState::new(nalgebra::Point2::new(1.0, 2.0), 0.4, 0.1);
        for v in [-1.3, 0.0, 2.0] {
            let c = Controls {
                speed_mps: v,
                road_wheel_angle_rad: 0.2,
            };
            let d = slip_derivative(&g, 0.0, &state, c) - g.state_derivative(&state, c);
            assert!(d.norm() < 1e-12, "{d}");
        }
    }

    #[test]
    fn the_lag_is_exact_for_a_held_command() {
        let mut a = 0.0;
        for _ in 0..100 {
            a = lag_step(a, 1.0, 0.2, 0.002);
        }
        assert!((a - (1.0 - (-1.0_f64).exp())).abs() < 1e-12);
        assert_eq!(lag_step(0.3, 0.7, 0.0, 0.001), 0.7);
    }
}
