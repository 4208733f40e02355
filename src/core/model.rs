//! The kinematic vehicle-trailer model of Cao et al., "Development of an
//! Advisory System for Parking of a Car and Trailer" (eqs. 1-13).
//!
//! Pure functions on plain values: no I/O, no clock. Angles are radians,
//! lengths metres, speeds metres per second.
//!
//! Sign conventions (see the README figure):
//! - `speed_mps` is the signed speed of the vehicle's rear axle, negative when
//!   reversing;
//! - road-wheel angle `delta_f` and all yaw angles are positive to the left
//!   (counter-clockwise seen from above);
//! - hitch angle `phi = psi1 - psi2` (vehicle yaw minus trailer yaw);
//! - `hitch_offset_m` (`L_H`) is positive when the hitch is behind the rear
//!   axle (ball hitch), negative when it is in front (fifth wheel), zero when
//!   it sits on the axle.
//!
//! The virtual trailer steer angle `delta_T` has one definition here: the
//! angle between the trailer's axis and the line along which the hitch point
//! moves (eq. 12, eq. 13). Eq. 10 \[IV\] is then the exact algebraic inverse of
//! eq. 12 for every sign of speed and hitch offset; the sign flips the paper
//! lists as eq. 11 appear in the *sensitivity* `d delta_T / d delta_f`, whose
//! sign is that of `-L_H`, and in the direction the hitch travels, which is
//! that of the speed. The tests check this against integration.

use nalgebra::{Point2, Vector2, Vector4};
use std::f64::consts::{FRAC_PI_2, PI};

/// How the trailer couples to the vehicle. The model is the same for all
/// (a pivot at the hitch point); the overlay draws each differently.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum HitchType {
    Ball,
    FifthWheel,
    Gooseneck,
    Pintle,
}

/// Below this magnitude the hitch offset is treated as zero: the hitch then
/// moves with the rear axle and the steering cannot change `delta_T`.
pub const HITCH_ON_AXLE_EPS_M: f64 = 1e-6;

/// The rig's dimensions that the kinematics need.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geometry {
    /// `L`: front axle to rear axle.
    pub wheelbase_m: f64,
    /// `L_H`: rear axle to hitch, positive behind the axle.
    pub hitch_offset_m: f64,
    /// `L_T`: hitch to trailer axle.
    pub trailer_length_m: f64,
    /// Largest road-wheel angle either way (lock).
    pub max_road_wheel_angle_rad: f64,
    /// Largest hitch angle before cab and trailer touch.
    pub mechanical_hitch_limit_rad: f64,
}

/// What drives the model: the rear axle's signed speed and the road-wheel
/// angle, held constant over an integration step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Controls {
    pub speed_mps: f64,
    pub road_wheel_angle_rad: f64,
}

/// State of the rig: rear-axle position and both yaw angles.
///
/// Stored as a nalgebra vector `[x_R, y_R, psi1, psi2]` so that RK4 works on
/// it directly.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigState(pub Vector4<f64>);

impl RigState {
    pub fn new(rear_axle: Point2<f64>, vehicle_yaw_rad: f64, trailer_yaw_rad: f64) -> Self {
        Self(Vector4::new(
            rear_axle.x,
            rear_axle.y,
            vehicle_yaw_rad,
            trailer_yaw_rad,
        ))
    }

    /// A rig with its rear axle at the origin, the vehicle facing +x, and the
    /// given hitch angle.
    pub fn at_origin(hitch_angle_rad: f64) -> Self {
        Self::new(Point2::origin(), 0.0, -hitch_angle_rad)
    }

    pub fn rear_axle(&self) -> Point2<f64> {
        Point2::new(self.0[0], self.0[1])
    }
    pub fn vehicle_yaw_rad(&self) -> f64 {
        self.0[2]
    }
    pub fn trailer_yaw_rad(&self) -> f64 {
        self.0[3]
    }
    /// `phi = psi1 - psi2`, not wrapped (the model never needs more than a
    /// half turn, and wrapping would break continuity).
    pub fn hitch_angle_rad(&self) -> f64 {
        self.0[2] - self.0[3]
    }
}

/// Positions of the rig's key points (eq. 1), with the unit headings they
/// are laid out along (for the outlines drawn around them).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeyPoints {
    pub rear_axle: Point2<f64>,
    pub front_axle: Point2<f64>,
    pub hitch: Point2<f64>,
    pub trailer_axle: Point2<f64>,
    /// [`heading_unit`] of the vehicle yaw.
    pub vehicle_heading: Vector2<f64>,
    /// [`heading_unit`] of the trailer yaw.
    pub trailer_heading: Vector2<f64>,
}

/// Unit vector along a heading.
pub fn heading_unit(yaw_rad: f64) -> Vector2<f64> {
    let (s, c) = yaw_rad.sin_cos();
    Vector2::new(c, s)
}

impl Geometry {
    /// `true` when the hitch sits on the rear axle (`L_H = 0`).
    pub fn hitch_on_axle(&self) -> bool {
        self.hitch_offset_m.abs() < HITCH_ON_AXLE_EPS_M
    }

    /// Eq. 1: positions of rear axle, front axle, hitch and trailer axle.
    /// The hitch depends on the vehicle alone, whatever the trailer yaw.
    pub fn key_points(&self, state: &RigState) -> KeyPoints {
        let rear_axle = state.rear_axle();
        let e1 = heading_unit(state.vehicle_yaw_rad());
        let e2 = heading_unit(state.trailer_yaw_rad());
        let hitch = rear_axle - e1 * self.hitch_offset_m;
        KeyPoints {
            rear_axle,
            front_axle: rear_axle + e1 * self.wheelbase_m,
            hitch,
            trailer_axle: hitch - e2 * self.trailer_length_m,
            vehicle_heading: e1,
            trailer_heading: e2,
        }
    }

    /// Eq. 5 \[I\]: vehicle yaw rate.
    pub fn vehicle_yaw_rate(&self, controls: Controls) -> f64 {
        controls.speed_mps / self.wheelbase_m * controls.road_wheel_angle_rad.tan()
    }

    /// Eq. 5 \[II\]: trailer yaw rate at hitch angle `phi`.
    pub fn trailer_yaw_rate(&self, hitch_angle_rad: f64, controls: Controls) -> f64 {
        let (s, c) = hitch_angle_rad.sin_cos();
        let tan_delta = controls.road_wheel_angle_rad.tan();
        controls.speed_mps / self.trailer_length_m
            * (s - self.hitch_offset_m / self.wheelbase_m * c * tan_delta)
    }

    /// Eq. 5 \[III\]: signed speed of the trailer axle along the trailer axis.
    pub fn trailer_axle_speed(&self, hitch_angle_rad: f64, controls: Controls) -> f64 {
        let (s, c) = hitch_angle_rad.sin_cos();
        let tan_delta = controls.road_wheel_angle_rad.tan();
        controls.speed_mps * (c + self.hitch_offset_m / self.wheelbase_m * s * tan_delta)
    }

    /// Rate of change of the hitch angle, `psi1' - psi2'`.
    pub fn hitch_angle_rate(&self, hitch_angle_rad: f64, controls: Controls) -> f64 {
        self.vehicle_yaw_rate(controls) - self.trailer_yaw_rate(hitch_angle_rad, controls)
    }

    /// Eqs. 2 and 5: time derivative of the state.
    pub fn state_derivative(&self, state: &RigState, controls: Controls) -> Vector4<f64> {
        let (s1, c1) = state.vehicle_yaw_rad().sin_cos();
        let (sp, cp) = state.hitch_angle_rad().sin_cos();
        let tan_delta = controls.road_wheel_angle_rad.tan();
        let v = controls.speed_mps;
        let psi1_dot = v / self.wheelbase_m * tan_delta;
        let psi2_dot = v / self.trailer_length_m
            * (sp - self.hitch_offset_m / self.wheelbase_m * cp * tan_delta);
        Vector4::new(v * c1, v * s1, psi1_dot, psi2_dot)
    }

    /// One classical Runge-Kutta step of `dt_s` with the controls held.
    pub fn rk4_step(&self, state: &RigState, controls: Controls, dt_s: f64) -> RigState {
        let y = state.0;
        let f = |y: Vector4<f64>| self.state_derivative(&RigState(y), controls);
        let k1 = f(y);
        let k2 = f(y + k1 * (dt_s / 2.0));
        let k3 = f(y + k2 * (dt_s / 2.0));
        let k4 = f(y + k3 * dt_s);
        RigState(y + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt_s / 6.0))
    }

    /// Integrates `duration_s` with steps of at most `max_step_s`, calling
    /// `visit` after every step with the elapsed time and the state.
    pub fn integrate(
        &self,
        start: RigState,
        controls: Controls,
        duration_s: f64,
        max_step_s: f64,
        mut visit: impl FnMut(f64, &RigState),
    ) -> RigState {
        let steps = step_count(duration_s, max_step_s);
        let dt = duration_s / steps as f64;
        let mut state = start;
        for i in 1..=steps {
            state = self.rk4_step(&state, controls, dt);
            visit(dt * i as f64, &state);
        }
        state
    }

    /// The hitch angle after `duration_s` with the controls held: RK4 on
    /// `phi' = psi1' - psi2'` (eq. 5 \[I\] - \[II\]) alone, in `steps` steps.
    /// With constant controls `phi` is autonomous, so this is the full model's
    /// hitch angle at a quarter of the cost (one `sin_cos` per evaluation);
    /// the vehicle yaw is then `psi1' t` in closed form.
    pub fn hitch_angle_after(
        &self,
        hitch_angle_rad: f64,
        controls: Controls,
        duration_s: f64,
        steps: usize,
    ) -> f64 {
        let tan_delta = controls.road_wheel_angle_rad.tan();
        let v = controls.speed_mps;
        let psi1_dot = v / self.wheelbase_m * tan_delta;
        let k = self.hitch_offset_m / self.wheelbase_m * tan_delta;
        let f = |phi: f64| {
            let (s, c) = phi.sin_cos();
            psi1_dot - v / self.trailer_length_m * (s - k * c)
        };
        let h = duration_s / steps.max(1) as f64;
        let mut phi = hitch_angle_rad;
        for _ in 0..steps.max(1) {
            let k1 = f(phi);
            let k2 = f(phi + k1 * h / 2.0);
            let k3 = f(phi + k2 * h / 2.0);
            let k4 = f(phi + k3 * h);
            phi += (k1 + 2.0 * k2 + 2.0 * k3 + k4) * h / 6.0;
        }
        phi
    }

    /// Eq. 2: velocity of the hitch point.
    pub fn hitch_velocity(&self, state: &RigState, controls: Controls) -> Vector2<f64> {
        let d = self.state_derivative(state, controls);
        let psi1 = state.vehicle_yaw_rad();
        Vector2::new(
            d[0] + self.hitch_offset_m * d[2] * psi1.sin(),
            d[1] - self.hitch_offset_m * d[2] * psi1.cos(),
        )
    }

    /// Eq. 12: virtual trailer steer angle for hitch angle `phi` and road-wheel
    /// angle `delta_f`. Independent of speed.
    pub fn virtual_steer_angle(&self, hitch_angle_rad: f64, road_wheel_angle_rad: f64) -> f64 {
        let (s, c) = hitch_angle_rad.sin_cos();
        let t = road_wheel_angle_rad.tan();
        let l = self.wheelbase_m;
        let lh = self.hitch_offset_m;
        line_angle(l * s - lh * c * t, l * c + lh * s * t)
    }

    /// Eq. 10 \[IV\]: the road-wheel angle that gives virtual steer angle
    /// `delta_T` at hitch angle `phi`. `None` where the geometry leaves it
    /// undefined: with the hitch on the axle, `delta_T = phi` whatever the
    /// steering.
    pub fn road_wheel_for_virtual_steer(
        &self,
        hitch_angle_rad: f64,
        virtual_steer_rad: f64,
    ) -> Option<f64> {
        if self.hitch_on_axle() {
            return None;
        }
        let (s, c) = hitch_angle_rad.sin_cos();
        let t = virtual_steer_rad.tan();
        Some(line_angle(
            self.wheelbase_m * (s - c * t),
            self.hitch_offset_m * (c + s * t),
        ))
    }

    /// Equilibrium hitch angle for a road-wheel angle: the one at which vehicle
    /// and trailer yaw alike, `tan(delta) (L_T + L_H cos phi) = L sin phi`.
    /// `None` where no equilibrium exists (a long trailer at a large angle).
    pub fn equilibrium_hitch_angle(&self, road_wheel_angle_rad: f64) -> Option<f64> {
        let t = road_wheel_angle_rad.tan();
        let lh_t = self.hitch_offset_m * t;
        let r = self.wheelbase_m.hypot(lh_t);
        let ratio = self.trailer_length_m * t / r;
        if ratio.abs() > 1.0 {
            return None;
        }
        Some(lh_t.atan2(self.wheelbase_m) + ratio.asin())
    }

    /// The road-wheel angle that holds hitch angle `phi` (inverse of the
    /// equilibrium). Not clamped.
    ///
    /// `tan(delta) = L sin(phi) / (L_T + L_H cos(phi))`. The denominator is
    /// negative for a hitch farther ahead of the axle than the trailer is
    /// long (`L_H < -L_T`, near `phi = 0`), or farther behind it at more than
    /// a right angle: the hold angle then steers the other way, which is
    /// still the equilibrium. `None` only where it vanishes: there no
    /// steering holds `phi`.
    pub fn hold_road_wheel_angle(&self, hitch_angle_rad: f64) -> Option<f64> {
        let (s, c) = hitch_angle_rad.sin_cos();
        let den = self.trailer_length_m + self.hitch_offset_m * c;
        let scale = self.trailer_length_m + self.hitch_offset_m.abs();
        if den.abs() <= 1e-12 * scale {
            return None;
        }
        Some((self.wheelbase_m * s / den).atan())
    }

    /// The kinematic jackknife angle: the equilibrium at full lock, capped by
    /// the mechanical limit; the mechanical limit alone where no equilibrium
    /// exists at full lock.
    pub fn jackknife_limit(&self) -> JackknifeLimit {
        match self.equilibrium_hitch_angle(self.max_road_wheel_angle_rad) {
            Some(phi) if phi.abs() < self.mechanical_hitch_limit_rad => JackknifeLimit {
                angle_rad: phi.abs(),
                source: JackknifeSource::Kinematic,
            },
            _ => JackknifeLimit {
                angle_rad: self.mechanical_hitch_limit_rad,
                source: JackknifeSource::Mechanical,
            },
        }
    }

    /// Distance the rig can reverse with road-wheel angle `delta_f` held before
    /// `|phi|` reaches `limit_rad`, or `None` when it never does (it tends to an
    /// equilibrium instead) or not within `max_distance_m`. `Some(0.0)` when the
    /// hitch angle is already at or beyond the limit.
    ///
    /// Reversing, `dphi/ds = a + b sin(phi) + c cos(phi)` with `s` the distance
    /// reversed, a one-dimensional autonomous equation, so the distance is the
    /// integral of `1/f` over the hitch angle and has a closed form (tangent
    /// half-angle substitution). The tests compare it with integration of the
    /// full model.
    pub fn distance_to_hitch_angle(
        &self,
        hitch_angle_rad: f64,
        road_wheel_angle_rad: f64,
        limit_rad: f64,
        max_distance_m: f64,
    ) -> Option<f64> {
        if hitch_angle_rad.abs() >= limit_rad {
            return Some(0.0);
        }
        let rate = HitchRatePerMetreReversed::new(self, road_wheel_angle_rad);
        let f0 = rate.at(hitch_angle_rad);
        if f0 == 0.0 {
            return None;
        }
        let target = limit_rad.copysign(f0);
        if rate.has_zero_between(hitch_angle_rad, target) {
            return None;
        }
        let s = rate.distance(hitch_angle_rad, target)?;
        (s <= max_distance_m).then_some(s)
    }
}

/// Where the jackknife angle comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum JackknifeSource {
    /// Equilibrium at full lock: beyond it, steering cannot bring the hitch
    /// angle back while reversing.
    Kinematic,
    /// The configured cab/trailer contact angle.
    Mechanical,
}

/// The hitch angle beyond which reversing cannot be recovered.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JackknifeLimit {
    /// Positive; the limit applies to either side.
    pub angle_rad: f64,
    pub source: JackknifeSource,
}

/// `dphi/ds` while reversing, written as `a + R sin(phi + gamma)`.
#[derive(Debug, Clone, Copy)]
struct HitchRatePerMetreReversed {
    a: f64,
    r: f64,
    gamma: f64,
}

impl HitchRatePerMetreReversed {
    fn new(geometry: &Geometry, road_wheel_angle_rad: f64) -> Self {
        // From eq. 5 with V = -1 m/s: dphi/ds = -tan(d)/L + sin(phi)/L_T
        // - L_H tan(d) cos(phi) / (L L_T).
        let t = road_wheel_angle_rad.tan();
        let l = geometry.wheelbase_m;
        let lt = geometry.trailer_length_m;
        let b = 1.0 / lt;
        let c = -geometry.hitch_offset_m * t / (l * lt);
        Self {
            a: -t / l,
            r: b.hypot(c),
            gamma: c.atan2(b),
        }
    }

    fn at(&self, phi: f64) -> f64 {
        self.a + self.r * (phi + self.gamma).sin()
    }

    /// Whether `f` vanishes strictly between `from` and `to` (or at `to`).
    fn has_zero_between(&self, from: f64, to: f64) -> bool {
        let ratio = -self.a / self.r;
        if ratio.abs() > 1.0 {
            return false;
        }
        let theta1 = ratio.asin();
        let (lo, hi) = if from < to { (from, to) } else { (to, from) };
        [theta1, PI - theta1, -PI - theta1]
            .iter()
            .map(|theta| theta - self.gamma)
            .any(|phi| phi > lo && phi < hi || phi == to)
    }

    /// `integral of dphi / f(phi)` from `from` to `to`, which must not enclose a
    /// zero of `f`. With `theta = phi + gamma`, `u = tan(theta/2)`:
    /// `ds = 2 du / (a u^2 + 2 R u + a)`.
    fn distance(&self, from: f64, to: f64) -> Option<f64> {
        let u0 = ((from + self.gamma) / 2.0).tan();
        let u1 = ((to + self.gamma) / 2.0).tan();
        let (a, r) = (self.a, self.r);
        let disc = r * r - a * a;
        let tiny = 1e-12 * r * r;
        let s = if disc > tiny {
            // Two real roots of the quadratic in u; written so that a -> 0
            // (straight steering) stays finite.
            let sq = disc.sqrt();
            let root_near = -a / (r + sq);
            let g = |u: f64| (u - root_near).abs().ln() - (a * u + r + sq).abs().ln();
            (g(u1) - g(u0)) / sq
        } else if disc < -tiny {
            let e = (-disc).sqrt();
            let g = |u: f64| 2.0 / e * ((a * u + r) / e).atan();
            g(u1) - g(u0)
        } else {
            let g = |u: f64| -2.0 / (a * u + r);
            g(u1) - g(u0)
        };
        (s.is_finite()).then_some(s.abs())
    }
}

/// Eq. 13: the "actual" virtual steer angle, from the hitch velocity of the
/// simulated motion and the trailer yaw, as a line angle in `(-pi/2, pi/2]`.
pub fn actual_virtual_steer_angle(hitch_velocity: Vector2<f64>, trailer_yaw_rad: f64) -> f64 {
    let e2 = heading_unit(trailer_yaw_rad);
    let n2 = Vector2::new(-e2.y, e2.x);
    line_angle(hitch_velocity.dot(&n2), hitch_velocity.dot(&e2))
}

/// `atan(num/den)` as the paper writes it, i.e. the angle of a line (defined
/// modulo pi), in `(-pi/2, pi/2]`; finite also when `den` is zero.
fn line_angle(num: f64, den: f64) -> f64 {
    if den == 0.0 {
        return if num == 0.0 { 0.0 } else { FRAC_PI_2 };
    }
    (num / den).atan()
}

/// Number of equal steps of at most `max_step` that cover `duration`.
pub fn step_count(duration: f64, max_step: f64) -> usize {
    if duration <= 0.0 || max_step <= 0.0 || !duration.is_finite() {
        return 0;
    }
    // Bounded by the configuration validation (duration / step <= 1e6).
    let n = (duration / max_step - 1e-9).ceil();
    if n < 1.0 { 1 } else { n as usize }
}

/// Wraps an angle into `(-pi, pi]`.
pub fn wrap_angle(angle_rad: f64) -> f64 {
    let wrapped = (angle_rad + PI).rem_euclid(2.0 * PI) - PI;
    if wrapped == -PI { PI } else { wrapped }
}
