//! The simulated rig and its driver: forward moves, stops and reverse
//! moves, with the steering a driver who keeps the trailer in range would
//! use, integrated with RK4; and the truth each sender puts on the bus.

use crate::config::Config;
use crate::core::model::{Controls, Geometry, RigState};
use crate::core::steering::SteeringTable;
use crate::sim::rng::Rng;
use crate::sim::scenario::TruthSample;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    Forward,
    Reverse,
    /// Rolling to a stop, then a pause; then reverse or forward.
    Stop {
        next_reverse: bool,
    },
}

/// The simulated rig and its driver.
#[derive(Debug, Clone)]
pub(super) struct Driver {
    geometry: Geometry,
    state: RigState,
    speed_mps: f64,
    road_wheel_rad: f64,
    phase: Phase,
    phase_end_ns: i64,
    target_speed_mps: f64,
    /// Forward: road-wheel angle; reverse: virtual trailer steer angle.
    target_angle_rad: f64,
    retarget_ns: i64,
    pub(super) last_moving_speed_mps: f64,
    rng: Rng,
    pub(super) stats: DriveStats,
}

/// What was driven.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct DriveStats {
    pub forward_s: f64,
    pub reverse_s: f64,
    pub stopped_s: f64,
    pub forward_m: f64,
    pub reverse_m: f64,
    pub reverse_moves: u64,
    pub max_abs_hitch_deg: f64,
}

/// Longitudinal acceleration limit (wheel-speed plausibility is 150 m/s^2).
const ACCEL_MPS2: f64 = 1.5;
/// Road-wheel angle rate, as a scenario's default `steer_rate_deg_s`.
const STEER_RATE_DEG_S: f64 = 40.0;
/// Reversing stops here and the driver pulls forward to straighten.
const REVERSE_ABORT_HITCH_DEG: f64 = 40.0;
const PHYSICS_SUBSTEPS: usize = 5;

impl Driver {
    pub(super) fn new(config: &Config, seed: u64) -> Self {
        let mut driver = Self {
            geometry: config.geometry(),
            state: RigState::at_origin(0.0),
            speed_mps: 0.0,
            road_wheel_rad: 0.0,
            phase: Phase::Forward,
            phase_end_ns: 0,
            target_speed_mps: 0.0,
            target_angle_rad: 0.0,
            retarget_ns: 0,
            last_moving_speed_mps: 0.0,
            rng: Rng::new(seed, 1),
            stats: DriveStats::default(),
        };
        driver.enter(Phase::Forward, 0);
        driver
    }

    fn enter(&mut self, phase: Phase, now_ns: i64) {
        self.phase = phase;
        let secs = |s: f64| (s * 1e9) as i64;
        match phase {
            Phase::Forward => {
                self.phase_end_ns = now_ns + secs(self.rng.range(5.0, 30.0));
                self.target_speed_mps = self.rng.range(1.0, 6.0);
            }
            Phase::Reverse => {
                self.stats.reverse_moves += 1;
                self.phase_end_ns = now_ns + secs(self.rng.range(10.0, 40.0));
                self.target_speed_mps = -self.rng.range(0.3, 1.5);
            }
            Phase::Stop { .. } => {
                self.phase_end_ns = i64::MAX;
                self.target_speed_mps = 0.0;
            }
        }
        self.retarget_ns = now_ns;
    }

    fn hitch_deg(&self) -> f64 {
        self.state.hitch_angle_rad().to_degrees()
    }

    /// The truth at `t_ns` and the controls held from then; advances the rig
    /// to the next sample.
    pub(super) fn sample(&mut self, t_ns: i64, dt_s: f64) -> TruthSample {
        let phi = self.state.hitch_angle_rad();
        match self.phase {
            Phase::Forward if t_ns >= self.phase_end_ns => {
                self.enter(Phase::Stop { next_reverse: true }, t_ns);
            }
            Phase::Reverse
                if t_ns >= self.phase_end_ns
                    || self.hitch_deg().abs() > REVERSE_ABORT_HITCH_DEG =>
            {
                self.enter(
                    Phase::Stop {
                        next_reverse: false,
                    },
                    t_ns,
                );
            }
            Phase::Stop { next_reverse } => {
                if self.speed_mps == 0.0 && self.phase_end_ns == i64::MAX {
                    self.phase_end_ns = t_ns + (self.rng.range(0.5, 3.0) * 1e9) as i64;
                }
                if t_ns >= self.phase_end_ns {
                    self.enter(
                        if next_reverse {
                            Phase::Reverse
                        } else {
                            Phase::Forward
                        },
                        t_ns,
                    );
                }
            }
            _ => {}
        }
        if t_ns >= self.retarget_ns {
            self.retarget_ns = t_ns + (self.rng.range(2.0, 8.0) * 1e9) as i64;
            self.target_angle_rad = match self.phase {
                Phase::Forward => self.rng.sign() * self.rng.range(0.0, 12.0).to_radians(),
                Phase::Reverse => self.rng.sign() * self.rng.range(0.0, 35.0).to_radians(),
                Phase::Stop { .. } => self.target_angle_rad,
            };
        }
        let lock = self.geometry.max_road_wheel_angle_rad;
        let wanted = match self.phase {
            Phase::Forward if self.hitch_deg().abs() > 25.0 => 0.0,
            Phase::Forward => self.target_angle_rad,
            // Eq. 10 [IV]: the steering that gives this virtual trailer
            // steer angle. Reversing with the ball behind the axle, holding
            // it is stable while that steering is within the lock; beyond
            // it the hitch angle runs towards the jackknife angle (the
            // caution and imminent warnings) until the driver stops.
            Phase::Reverse => self
                .geometry
                .road_wheel_for_virtual_steer(phi, self.target_angle_rad)
                .unwrap_or(0.0),
            Phase::Stop { .. } => self.road_wheel_rad,
        }
        .clamp(-lock, lock);
        let max_turn = STEER_RATE_DEG_S.to_radians() * dt_s;
        self.road_wheel_rad += (wanted - self.road_wheel_rad).clamp(-max_turn, max_turn);
        let max_dv = ACCEL_MPS2 * dt_s;
        self.speed_mps += (self.target_speed_mps - self.speed_mps).clamp(-max_dv, max_dv);
        if self.speed_mps != 0.0 {
            self.last_moving_speed_mps = self.speed_mps;
        }
        let controls = Controls {
            speed_mps: self.speed_mps,
            road_wheel_angle_rad: self.road_wheel_rad,
        };
        let sample = TruthSample {
            time_s: t_ns as f64 * 1e-9,
            state: self.state,
            controls,
            commanded_road_wheel_rad: self.road_wheel_rad,
            geometry: self.geometry,
            collided: false,
        };
        let st = &mut self.stats;
        let v = self.speed_mps;
        if v > 0.0 {
            st.forward_s += dt_s;
            st.forward_m += v * dt_s;
        } else if v < 0.0 {
            st.reverse_s += dt_s;
            st.reverse_m -= v * dt_s;
        } else {
            st.stopped_s += dt_s;
        }
        st.max_abs_hitch_deg = st.max_abs_hitch_deg.max(phi.to_degrees().abs());
        let h = dt_s / PHYSICS_SUBSTEPS as f64;
        for _ in 0..PHYSICS_SUBSTEPS {
            self.state = self.geometry.rk4_step(&self.state, controls, h);
        }
        sample
    }
}

/// What the sender of a message put on the bus, from the truth sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SentTruth {
    pub sample_ns: i64,
    pub hitch_deg: f64,
    pub steering_wheel_deg: f64,
    /// Signed rear-axle speed.
    pub speed_mps: f64,
}

impl SentTruth {
    pub(super) fn of(sample: &TruthSample, table: &SteeringTable) -> Self {
        Self {
            sample_ns: (sample.time_s * 1e9).round() as i64,
            hitch_deg: sample.state.hitch_angle_rad().to_degrees(),
            steering_wheel_deg: table
                .steering_wheel_from_road_wheel(sample.controls.road_wheel_angle_rad)
                .to_degrees(),
            speed_mps: sample.controls.speed_mps,
        }
    }
}

/// The truth behind each input: what the last intact frame of its message
/// carried (`None` before the first).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TruthView {
    pub hitch: Option<SentTruth>,
    pub steering: Option<SentTruth>,
    pub wheels: Option<SentTruth>,
    /// The message carrying the direction (gear), which may have its own
    /// period: the direction follows the speed its sender last saw.
    pub gear: Option<SentTruth>,
}
