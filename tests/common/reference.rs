//! An independent simulation of the car and trailer, written from the
//! no-slip constraints (eqs. 1-3) rather than from the model's eq. 5: the
//! vehicle's rear axle moves along its heading, the hitch is a rigid offset
//! from it, and the trailer axle moves only along the line from itself to the
//! hitch (a tractrix). The trailer axle is a free point, so the trailer length
//! is not built in either: it is kept by the constraint. Integrated with RK4 at
//! a step far finer than the code under test uses.

#[derive(Debug, Clone, Copy)]
pub struct Rig {
    pub wheelbase: f64,
    pub hitch_offset: f64,
    pub trailer_length: f64,
}

/// `[x_R, y_R, psi1, x_T, y_T]`.
#[derive(Debug, Clone, Copy)]
pub struct State(pub [f64; 5]);

impl State {
    pub fn start(rig: &Rig, hitch_angle: f64) -> Self {
        let psi1: f64 = 0.0;
        let psi2 = psi1 - hitch_angle;
        let hx = -rig.hitch_offset;
        let hy = 0.0;
        Self([
            0.0,
            0.0,
            psi1,
            hx - rig.trailer_length * psi2.cos(),
            hy - rig.trailer_length * psi2.sin(),
        ])
    }
    pub fn hitch(&self, rig: &Rig) -> (f64, f64) {
        let [x, y, psi1, _, _] = self.0;
        (
            x - rig.hitch_offset * psi1.cos(),
            y - rig.hitch_offset * psi1.sin(),
        )
    }
    pub fn trailer_yaw(&self, rig: &Rig) -> f64 {
        let (hx, hy) = self.hitch(rig);
        (hy - self.0[4]).atan2(hx - self.0[3])
    }
    pub fn vehicle_yaw(&self) -> f64 {
        self.0[2]
    }
    /// Hitch angle, unwrapped relative to the vehicle yaw.
    pub fn hitch_angle(&self, rig: &Rig) -> f64 {
        let raw = self.vehicle_yaw() - self.trailer_yaw(rig);
        (raw + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI
    }
}

/// Velocity of the hitch point: derivative of `R - L_H e1`.
pub fn hitch_velocity(rig: &Rig, s: &State, speed: f64, steer: f64) -> (f64, f64) {
    let psi1 = s.0[2];
    let yaw_rate = speed * steer.tan() / rig.wheelbase;
    (
        speed * psi1.cos() + rig.hitch_offset * yaw_rate * psi1.sin(),
        speed * psi1.sin() - rig.hitch_offset * yaw_rate * psi1.cos(),
    )
}

fn derivative(rig: &Rig, s: &State, speed: f64, steer: f64) -> [f64; 5] {
    let psi1 = s.0[2];
    let (hx, hy) = s.hitch(rig);
    let (vhx, vhy) = hitch_velocity(rig, s, speed, steer);
    let (dx, dy) = (hx - s.0[3], hy - s.0[4]);
    let len = dx.hypot(dy);
    let (ux, uy) = (dx / len, dy / len);
    let along = vhx * ux + vhy * uy;
    [
        speed * psi1.cos(),
        speed * psi1.sin(),
        speed * steer.tan() / rig.wheelbase,
        along * ux,
        along * uy,
    ]
}

pub fn step(rig: &Rig, s: &State, speed: f64, steer: f64, dt: f64) -> State {
    let add = |a: &State, k: &[f64; 5], h: f64| {
        let mut out = a.0;
        for i in 0..5 {
            out[i] += k[i] * h;
        }
        State(out)
    };
    let k1 = derivative(rig, s, speed, steer);
    let k2 = derivative(rig, &add(s, &k1, dt / 2.0), speed, steer);
    let k3 = derivative(rig, &add(s, &k2, dt / 2.0), speed, steer);
    let k4 = derivative(rig, &add(s, &k3, dt), speed, steer);
    let mut out = s.0;
    for i in 0..5 {
        out[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    State(out)
}

/// Drives for `duration` with constant inputs; returns the end state.
pub fn drive(rig: &Rig, start: State, speed: f64, steer: f64, duration: f64, dt: f64) -> State {
    let n = (duration / dt).ceil().max(1.0) as usize;
    let h = duration / n as f64;
    let mut s = start;
    for _ in 0..n {
        s = step(rig, &s, speed, steer, h);
    }
    s
}

/// Reverses at 1 m/s with constant steering until `|hitch angle|` reaches
/// `limit`; the distance, linearly interpolated inside the step, or `None`
/// within `max_distance`.
pub fn distance_to_hitch_angle(
    rig: &Rig,
    hitch_angle: f64,
    steer: f64,
    limit: f64,
    max_distance: f64,
    ds: f64,
) -> Option<f64> {
    let mut s = State::start(rig, hitch_angle);
    let mut phi = s.hitch_angle(rig);
    if phi.abs() >= limit {
        return Some(0.0);
    }
    let mut travelled = 0.0;
    while travelled < max_distance + 1.0 {
        let next = step(rig, &s, -1.0, steer, ds);
        let next_phi = next.hitch_angle(rig);
        if next_phi.abs() >= limit {
            let target = limit.copysign(next_phi);
            let frac = (target - phi) / (next_phi - phi);
            let d = travelled + frac * ds;
            return (d <= max_distance).then_some(d);
        }
        s = next;
        phi = next_phi;
        travelled += ds;
    }
    None
}
