//! The plant for the estimator and monitor tests: the constraint-based rig
//! of [`super::reference`] integrated at 1 ms with the steering moving
//! continuously, read at 50 Hz by a hitch sensor with its own errors.

use super::reference::{Rig, State, step};
use trailer_advisor::core::learn::LearnSample;

/// xorshift64* and Box-Muller: noise independent of the crate's RNG.
pub struct Noise(pub u64);

impl Noise {
    pub fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn gaussian(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// A hitch sensor: offset, scale (a sign flip is scale −1), Gaussian
/// noise and quantisation; it may stick or step its offset from a given
/// travelled distance on.
pub struct Sensor {
    pub offset_deg: f64,
    pub scale: f64,
    pub noise_deg: f64,
    pub quantum_deg: f64,
    pub noise: Noise,
    pub stuck_from_m: Option<f64>,
    pub step_at_m: Option<(f64, f64)>,
    stuck_at: Option<f64>,
}

impl Sensor {
    pub fn new(offset_deg: f64, seed: u64) -> Self {
        Self {
            offset_deg,
            scale: 1.0,
            noise_deg: 0.3,
            quantum_deg: 0.1,
            noise: Noise(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1),
            stuck_from_m: None,
            step_at_m: None,
            stuck_at: None,
        }
    }

    pub fn read(&mut self, hitch_rad: f64, travelled_m: f64) -> f64 {
        if let Some(at) = self.stuck_at {
            return at;
        }
        let step = match self.step_at_m {
            Some((at, deg)) if travelled_m >= at => deg,
            _ => 0.0,
        };
        let deg = self.scale * hitch_rad.to_degrees()
            + self.offset_deg
            + step
            + self.noise_deg * self.noise.gaussian();
        let read = ((deg / self.quantum_deg).round() * self.quantum_deg).to_radians();
        if self.stuck_from_m.is_some_and(|at| travelled_m >= at) {
            self.stuck_at = Some(read);
        }
        read
    }
}

/// Drives `distance_m` at `speed` (negative: reversing) from a straight
/// rig with the steering `steer(s)` (s the distance so far), and hands
/// each 50 Hz sample to `sink` with the distance travelled.
pub fn drive(
    rig: &Rig,
    sensor: &mut Sensor,
    speed: f64,
    distance_m: f64,
    steer: impl Fn(f64) -> f64,
    mut sink: impl FnMut(LearnSample, f64),
) {
    let mut state = State::start(rig, 0.0);
    let steps_per_sample = 20;
    let dt = 0.02 / steps_per_sample as f64;
    let samples = (distance_m / speed.abs() / 0.02).ceil() as i64;
    for k in 0..=samples {
        let s = k as f64 * 0.02 * speed.abs();
        let sample = LearnSample {
            time_ns: k * 20_000_000,
            speed_mps: speed,
            road_wheel_angle_rad: steer(s),
            hitch_measured_rad: sensor.read(state.hitch_angle(rig), s),
        };
        sink(sample, s);
        for j in 0..steps_per_sample {
            let sj = s + (j as f64 + 0.5) * dt * speed.abs();
            state = step(rig, &state, speed, steer(sj), dt);
        }
    }
}

/// A sine weave of `amplitude_deg` with `period_m` of travel.
pub fn weave(amplitude_deg: f64, period_m: f64) -> impl Fn(f64) -> f64 {
    move |s| amplitude_deg.to_radians() * (std::f64::consts::TAU * s / period_m).sin()
}
