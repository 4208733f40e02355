//! Learning the trailer while driving: its length `L_T`, the hitch sensor's
//! zero offset `c`, and the effective hitch offset `L_H`.
//!
//! In the distance domain (eq. 5, with `s` the signed distance the rear
//! axle travels and `κ = tan δ / L`):
//!
//! ```text
//! dφ/ds − κ = a·(−sin φ) + b·(cos φ·κ),      a = 1/L_T,  b = L_H/L_T
//! ```
//!
//! With the sensor reading `φ_m = φ + c` and `c` small,
//! `sin φ ≈ sin φ_m − c·cos φ_m`, so the equation stays linear in
//! `θ = (a, a·c, b)`. Integrated over a segment of travel it needs no
//! derivative of the noisy angle:
//!
//! ```text
//! Δφ_m − ∫κ ds = a·∫−sin φ_m ds + (a·c)·∫cos φ_m ds + b·∫cos φ_m·κ ds
//! ```
//!
//! The rows come every half metre of travel (by default), each at its
//! exact distance from the stretch's start, the integrals and the reading
//! interpolated between the two samples around it, so where a row falls
//! does not hang on a sample's timing. Within a
//! stretch of uninterrupted travel (at most 20 m) the readings themselves
//! are regressed, `φ_m = α + ∫κ ds + X·θ + n` with `X` the integrals from
//! the stretch's start and `α` its unknown starting angle, so each row's
//! noise is its own sample's (regressing differences of readings would
//! share a sample between neighbours). `α` is marginalised out when the
//! stretch ends. The estimator is Bayesian least squares in information
//! form: the configured geometry is the prior, with a stated uncertainty.
//! Forgetting discounts the rows' information (never the prior's), so a
//! long drive can follow a drawbar moved but the information cannot wind
//! down to nothing on a straight road: what the rows do not excite stays
//! at the prior. That is also the excitation gate: the posterior
//! covariance says what the drive has pinned (a straight drive pins the
//! offset, not the length), and a value counts as learned only once its
//! own standard deviation is small.
//!
//! Why not the alternatives: an EKF on the same equation needs the same
//! linearisation and a process model for constant parameters; total least
//! squares or instrumental variables remove an errors-in-variables bias
//! that is small here: the regressors integrate many samples, so their
//! noise averages down, while the reading's own noise is in `y` only.

use nalgebra::{Matrix3, Matrix4, Vector3, Vector4};

/// What the estimator starts from and how it gates.
#[derive(Debug, Clone, PartialEq)]
pub struct LearnParams {
    /// `L`, known (the vehicle's own).
    pub wheelbase_m: f64,
    /// The profile's (or the config's) values: the prior.
    pub trailer_length_m: f64,
    pub hitch_offset_m: f64,
    pub sensor_offset_rad: f64,
    /// The prior's standard deviations: the length as a share of itself,
    /// the hitch offset in metres, the sensor offset in radians.
    pub length_sigma_share: f64,
    pub hitch_offset_sigma_m: f64,
    pub sensor_offset_sigma_rad: f64,
    /// The hitch sensor's noise (one sample's standard deviation).
    pub sensor_noise_rad: f64,
    /// Travel per regression row.
    pub segment_m: f64,
    /// Speeds outside this band (absolute) end a segment unused.
    pub min_speed_mps: f64,
    pub max_speed_mps: f64,
    /// Hitch angles beyond this (absolute) end a segment unused.
    pub max_hitch_rad: f64,
    /// The rows' information is multiplied by this per metre travelled.
    pub forgetting_per_m: f64,
    /// Learned once the length's σ is at most this share of it and the
    /// sensor offset's σ at most `offset_learned_rad`.
    pub length_learned_share: f64,
    pub offset_learned_rad: f64,
    /// A learned length off the prior's by more than this share, or an
    /// offset by more than `offset_differs_rad`, differs from the profile.
    pub length_differs_share: f64,
    pub offset_differs_rad: f64,
}

impl LearnParams {
    /// The defaults for a rig: the prior's length known to ±30 %, the
    /// hitch offset to ±0.3 m, the sensor's zero to ±3°; 0.3° of sensor
    /// noise; half-metre rows between 0.2 and 5 m/s; a memory of about
    /// 700 m of travel.
    pub fn for_rig(wheelbase_m: f64, hitch_offset_m: f64, trailer_length_m: f64) -> Self {
        Self {
            wheelbase_m,
            trailer_length_m,
            hitch_offset_m,
            sensor_offset_rad: 0.0,
            length_sigma_share: 0.3,
            hitch_offset_sigma_m: 0.3,
            sensor_offset_sigma_rad: 3f64.to_radians(),
            sensor_noise_rad: 0.3f64.to_radians(),
            segment_m: 0.5,
            min_speed_mps: 0.2,
            max_speed_mps: 5.0,
            max_hitch_rad: 70f64.to_radians(),
            forgetting_per_m: 0.9986,
            length_learned_share: 0.015,
            offset_learned_rad: 0.1f64.to_radians(),
            length_differs_share: 0.05,
            offset_differs_rad: 0.5f64.to_radians(),
        }
    }
}

/// Where the learning stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LearnState {
    /// No usable travel yet: the profile's values.
    Prior,
    /// Rows are coming in; not everything is pinned yet.
    Learning,
    /// Length and offset pinned, and close to the profile's.
    Learned,
    /// Length and offset pinned, and one of them is off the profile's.
    DiffersFromProfile,
}

impl LearnState {
    pub fn name(self) -> &'static str {
        match self {
            Self::Prior => "prior",
            Self::Learning => "learning",
            Self::Learned => "learned",
            Self::DiffersFromProfile => "differs_from_profile",
        }
    }
}

/// The estimate and its uncertainty.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrailerEstimate {
    pub trailer_length_m: f64,
    pub hitch_offset_m: f64,
    pub sensor_offset_rad: f64,
    /// Covariance of (`L_T`, `L_H`, `c`).
    pub covariance: Matrix3<f64>,
    pub state: LearnState,
    /// Regression rows taken, and the travel they cover.
    pub rows: u64,
    pub distance_m: f64,
}

impl TrailerEstimate {
    pub fn length_sigma_m(&self) -> f64 {
        self.covariance[(0, 0)].max(0.0).sqrt()
    }
    pub fn hitch_offset_sigma_m(&self) -> f64 {
        self.covariance[(1, 1)].max(0.0).sqrt()
    }
    pub fn sensor_offset_sigma_rad(&self) -> f64 {
        self.covariance[(2, 2)].max(0.0).sqrt()
    }
}

/// One input sample, as the cycle has it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LearnSample {
    /// Receive time of the sample (the cycle's), nanoseconds.
    pub time_ns: i64,
    /// Signed rear-axle speed, m/s.
    pub speed_mps: f64,
    pub road_wheel_angle_rad: f64,
    /// The hitch angle as the sensor reads it (`φ + c`).
    pub hitch_measured_rad: f64,
}

/// A stretch of uninterrupted travel. Within it the sensor's reading at
/// each row is `φ_m = α + C + X·θ + n`, with `C = ∫κ ds` and `X` the three
/// regressors integrated from the stretch's start, `α` the (unknown)
/// angle at the start and `n` the sample's own noise. Regressing the
/// readings themselves, rather than their differences, keeps the noise
/// independent between rows (the differences of consecutive readings
/// share a sample, so their noise telescopes); `α` is removed when the
/// stretch ends.
#[derive(Debug, Clone, Copy)]
struct Stretch {
    travel_m: f64,
    /// The travel at which the next row is due (a multiple of the
    /// segment from the stretch's start).
    next_row_m: f64,
    curvature: f64,
    x: Vector3<f64>,
    /// Information of (θ, α) and its vector.
    information: Matrix4<f64>,
    vector: Vector4<f64>,
    rows: u64,
}

/// One step of travel between two samples: what the trapezoid adds to the
/// stretch's integrals, and the readings at its ends.
#[derive(Debug, Clone, Copy)]
struct Step {
    travel_m: f64,
    curvature: f64,
    x: Vector3<f64>,
    hitch_from_rad: f64,
    hitch_to_rad: f64,
}

impl Stretch {
    /// A stretch starting at a reading of `hitch_measured_rad`: its first
    /// row (the one that anchors `α`).
    fn starting_at(hitch_measured_rad: f64, variance: f64, segment_m: f64) -> Self {
        let mut stretch = Self {
            travel_m: 0.0,
            next_row_m: segment_m,
            curvature: 0.0,
            x: Vector3::zeros(),
            information: Matrix4::zeros(),
            vector: Vector4::zeros(),
            rows: 0,
        };
        stretch.add_row(hitch_measured_rad, variance);
        stretch
    }

    /// Moves on by `share` of `step`.
    fn advance(&mut self, step: &Step, share: f64) {
        self.travel_m += share * step.travel_m;
        self.curvature += share * step.curvature;
        self.x += share * step.x;
    }

    fn add_row(&mut self, hitch_measured_rad: f64, variance: f64) {
        let z = Vector4::new(self.x[0], self.x[1], self.x[2], 1.0);
        let y = hitch_measured_rad - self.curvature;
        self.information += z * z.transpose() / variance;
        self.vector += z * (y / variance);
        self.rows += 1;
    }

    /// The information on θ alone: `α` marginalised out (a Schur
    /// complement). Nothing until a second row gives `α` a partner.
    fn about_theta(&self) -> (Matrix3<f64>, Vector3<f64>) {
        let i_tt: Matrix3<f64> = self.information.fixed_view::<3, 3>(0, 0).into();
        let i_ta: Vector3<f64> = self.information.fixed_view::<3, 1>(0, 3).into();
        let i_aa = self.information[(3, 3)];
        let v_t: Vector3<f64> = self.vector.fixed_view::<3, 1>(0, 0).into();
        if self.rows < 2 || i_aa <= 0.0 {
            return (Matrix3::zeros(), Vector3::zeros());
        }
        (
            i_tt - i_ta * i_ta.transpose() / i_aa,
            v_t - i_ta * (self.vector[3] / i_aa),
        )
    }
}

/// The per-sample terms the trapezoid integrates: `κ`, `−sin φ_m`,
/// `cos φ_m`, `cos φ_m·κ`.
fn integrands(wheelbase_m: f64, sample: &LearnSample) -> (f64, Vector3<f64>) {
    let kappa = sample.road_wheel_angle_rad.tan() / wheelbase_m;
    let (s, c) = sample.hitch_measured_rad.sin_cos();
    (kappa, Vector3::new(-s, c, c * kappa))
}

/// Longest stretch before `α` is removed and a new one starts: bounds how
/// far an unmodelled drift (slip, a lag) can accumulate in one.
const MAX_STRETCH_M: f64 = 20.0;
/// Largest gap between samples within a stretch.
const MAX_GAP_NS: i64 = 200_000_000;

#[derive(Debug, Clone)]
pub struct TrailerEstimator {
    params: LearnParams,
    prior_information: Matrix3<f64>,
    prior_theta: Vector3<f64>,
    /// The closed stretches' information and information vector,
    /// forgotten with travel.
    data_information: Matrix3<f64>,
    data_vector: Vector3<f64>,
    stretch: Option<Stretch>,
    last: Option<LearnSample>,
    rows: u64,
    distance_m: f64,
}

impl TrailerEstimator {
    pub fn new(params: LearnParams) -> Self {
        let a = 1.0 / params.trailer_length_m;
        let theta = Vector3::new(a, a * params.sensor_offset_rad, params.hitch_offset_m * a);
        // Standard deviations of θ from those of (L_T, c, L_H), to first
        // order; a diagonal prior.
        let sigma_length = params.length_sigma_share * params.trailer_length_m;
        let sigma_a = sigma_length * a * a;
        let sigma_ac =
            (params.sensor_offset_rad * sigma_a).hypot(a * params.sensor_offset_sigma_rad);
        let sigma_b = (params.hitch_offset_sigma_m * a).hypot(params.hitch_offset_m * sigma_a);
        let prior_information = Matrix3::from_diagonal(&Vector3::new(
            sigma_a.powi(-2),
            sigma_ac.powi(-2),
            sigma_b.powi(-2),
        ));
        Self {
            params,
            prior_information,
            prior_theta: theta,
            data_information: Matrix3::zeros(),
            data_vector: Vector3::zeros(),
            stretch: None,
            last: None,
            rows: 0,
            distance_m: 0.0,
        }
    }

    pub fn params(&self) -> &LearnParams {
        &self.params
    }

    /// Forgets every row: a new hitch connection, or another trailer.
    pub fn reset(&mut self) {
        *self = Self::new(self.params.clone());
    }

    /// Ends the stretch being travelled (inputs invalid, or a gap): what
    /// it learned is kept.
    pub fn interrupt(&mut self) {
        self.close_stretch();
        self.last = None;
    }

    fn close_stretch(&mut self) {
        if let Some(stretch) = self.stretch.take() {
            let (information, vector) = stretch.about_theta();
            let keep = self.params.forgetting_per_m.powf(stretch.travel_m);
            self.data_information = self.data_information * keep + information;
            self.data_vector = self.data_vector * keep + vector;
            self.rows += stretch.rows;
            self.distance_m += stretch.travel_m;
        }
    }

    fn variance(&self) -> f64 {
        self.params.sensor_noise_rad.powi(2)
    }

    fn in_gates(&self, sample: &LearnSample) -> bool {
        let p = &self.params;
        (p.min_speed_mps..=p.max_speed_mps).contains(&sample.speed_mps.abs())
            && sample.hitch_measured_rad.abs() <= p.max_hitch_rad
            && sample.road_wheel_angle_rad.is_finite()
    }

    /// Takes one hitch reading with the steering and speed at its time. A
    /// sample outside the gates ends the
    /// stretch; one that does not follow the last closely in time starts a
    /// new one.
    pub fn observe(&mut self, sample: LearnSample) {
        if !self.in_gates(&sample) {
            self.interrupt();
            return;
        }
        let follows = self
            .last
            .filter(|l| sample.time_ns > l.time_ns && sample.time_ns - l.time_ns <= MAX_GAP_NS);
        let variance = self.variance();
        let Some(last) = follows else {
            self.interrupt();
            self.stretch = Some(Stretch::starting_at(
                sample.hitch_measured_rad,
                variance,
                self.params.segment_m,
            ));
            self.last = Some(sample);
            return;
        };
        let wheelbase_m = self.params.wheelbase_m;
        let dt = (sample.time_ns - last.time_ns) as f64 * 1e-9;
        let ds = 0.5 * (sample.speed_mps + last.speed_mps) * dt;
        let (k0, x0) = integrands(wheelbase_m, &last);
        let (k1, x1) = integrands(wheelbase_m, &sample);
        let step = Step {
            travel_m: ds.abs(),
            curvature: 0.5 * (k0 + k1) * ds,
            x: 0.5 * (x0 + x1) * ds,
            hitch_from_rad: last.hitch_measured_rad,
            hitch_to_rad: sample.hitch_measured_rad,
        };
        self.last = Some(sample);
        self.travel(&step, variance);
    }

    /// Takes a step's rows where they fall due, each at its exact travel
    /// (the integrals and the reading interpolated along the step), and
    /// ends the stretch at the first row past [`MAX_STRETCH_M`]. Where the
    /// rows fall does not depend on which samples the step is cut into,
    /// so readings a few microseconds earlier or later move the rows by as
    /// little: the same drive learns the same trailer live and replayed.
    fn travel(&mut self, step: &Step, variance: f64) {
        let segment_m = self.params.segment_m;
        // The share of the step taken so far.
        let mut done = 0.0;
        loop {
            let stretch = self.stretch.get_or_insert_with(|| {
                Stretch::starting_at(step.hitch_from_rad, variance, segment_m)
            });
            let left_m = (1.0 - done) * step.travel_m;
            let to_row_m = stretch.next_row_m - stretch.travel_m;
            if step.travel_m <= 0.0 || to_row_m > left_m {
                stretch.advance(step, 1.0 - done);
                return;
            }
            let share = (to_row_m / step.travel_m).max(0.0);
            stretch.advance(step, share);
            done += share;
            // Exactly at the row (no rounding drift along the stretch).
            let at_m = stretch.next_row_m;
            stretch.travel_m = at_m;
            let hitch = step.hitch_from_rad + done * (step.hitch_to_rad - step.hitch_from_rad);
            stretch.add_row(hitch, variance);
            stretch.next_row_m += segment_m;
            if at_m >= MAX_STRETCH_M - 1e-9 {
                // A new stretch from this row on.
                self.close_stretch();
                self.stretch = Some(Stretch::starting_at(hitch, variance, segment_m));
            }
        }
    }

    /// The estimate now. Falls back to the prior if the information
    /// matrix cannot be inverted (it always can: the prior is in it).
    pub fn estimate(&self) -> TrailerEstimate {
        let (open_information, open_vector) = self
            .stretch
            .as_ref()
            .map(Stretch::about_theta)
            .unwrap_or_default();
        let information = self.prior_information + self.data_information + open_information;
        let vector = self.prior_information * self.prior_theta + self.data_vector + open_vector;
        let open = self.stretch.as_ref();
        let rows = self.rows + open.map_or(0, |s| s.rows);
        let distance_m = self.distance_m + open.map_or(0.0, |s| s.travel_m);
        let cov_theta = information
            .try_inverse()
            .unwrap_or_else(|| self.prior_information.try_inverse().unwrap_or_default());
        let mut theta = cov_theta * vector;
        // A length must stay positive and finite: an `a` at or below a
        // hundredth of the prior's is no estimate.
        let plausible =
            theta[0] > 0.01 * self.prior_theta[0] && theta.iter().all(|v| v.is_finite());
        if !plausible {
            theta = self.prior_theta;
        }
        let a = theta[0];
        let length = 1.0 / a;
        let offset = theta[1] / a;
        let hitch_offset = theta[2] / a;
        // d(L_T, L_H, c)/dθ.
        let jacobian = Matrix3::new(
            -1.0 / (a * a),
            0.0,
            0.0,
            -theta[2] / (a * a),
            0.0,
            1.0 / a,
            -theta[1] / (a * a),
            1.0 / a,
            0.0,
        );
        let covariance = jacobian * cov_theta * jacobian.transpose();
        let mut estimate = TrailerEstimate {
            trailer_length_m: length,
            hitch_offset_m: hitch_offset,
            sensor_offset_rad: offset,
            covariance,
            state: LearnState::Prior,
            rows,
            distance_m,
        };
        estimate.state = self.state_of(&estimate);
        estimate
    }

    fn state_of(&self, e: &TrailerEstimate) -> LearnState {
        let p = &self.params;
        if e.distance_m < self.params.segment_m {
            return LearnState::Prior;
        }
        let pinned = e.length_sigma_m() <= p.length_learned_share * e.trailer_length_m
            && e.sensor_offset_sigma_rad() <= p.offset_learned_rad;
        if !pinned {
            return LearnState::Learning;
        }
        let length_off = (e.trailer_length_m - p.trailer_length_m).abs()
            > p.length_differs_share * p.trailer_length_m;
        let offset_off = (e.sensor_offset_rad - p.sensor_offset_rad).abs() > p.offset_differs_rad;
        if length_off || offset_off {
            LearnState::DiffersFromProfile
        } else {
            LearnState::Learned
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::model::{Controls, Geometry, RigState};

    fn geometry(l: f64, lh: f64, lt: f64) -> Geometry {
        Geometry {
            wheelbase_m: l,
            hitch_offset_m: lh,
            trailer_length_m: lt,
            max_road_wheel_angle_rad: 35f64.to_radians(),
            mechanical_hitch_limit_rad: 90f64.to_radians(),
        }
    }

    /// With no noise and the model's own plant, a weave pins the length
    /// and the hitch offset to well under a percent.
    #[test]
    fn noiseless_weave_recovers_the_geometry() {
        let truth = geometry(3.0, 1.0, 4.0);
        let mut params = LearnParams::for_rig(3.0, 0.6, 5.6);
        params.sensor_noise_rad = 0.05f64.to_radians();
        let mut estimator = TrailerEstimator::new(params);
        let mut state = RigState::at_origin(0.0);
        let dt = 0.02;
        for k in 0..5000 {
            let t = k as f64 * dt;
            let controls = Controls {
                speed_mps: 1.0,
                road_wheel_angle_rad: 10f64.to_radians() * (t * 0.4).sin(),
            };
            estimator.observe(LearnSample {
                time_ns: (t * 1e9) as i64,
                speed_mps: controls.speed_mps,
                road_wheel_angle_rad: controls.road_wheel_angle_rad,
                hitch_measured_rad: state.hitch_angle_rad(),
            });
            // The plant steers continuously: 20 steps between samples.
            for j in 0..20 {
                let tj = t + (j as f64 + 0.5) * dt / 20.0;
                let held = Controls {
                    road_wheel_angle_rad: 10f64.to_radians() * (tj * 0.4).sin(),
                    ..controls
                };
                state = truth.rk4_step(&state, held, dt / 20.0);
            }
        }
        let e = estimator.estimate();
        assert!((e.trailer_length_m - 4.0).abs() < 0.004, "{e:?}");
        assert!((e.hitch_offset_m - 1.0).abs() < 0.004, "{e:?}");
        assert!(e.sensor_offset_rad.abs() < 0.01f64.to_radians(), "{e:?}");
        assert_eq!(e.state, LearnState::DiffersFromProfile);
    }

    /// A weave's readings, each with its noise, every 10 ms; `jitter_ns`
    /// moves each reading's time by up to that much either way (a
    /// deterministic sequence), the readings themselves unchanged: the
    /// same frames at a live receive time or a log's.
    fn weave_estimate(jitter_ns: i64) -> TrailerEstimate {
        let truth = geometry(3.0, 1.0, 4.0);
        let mut estimator = TrailerEstimator::new(LearnParams::for_rig(3.0, 0.6, 5.6));
        let mut state = RigState::at_origin(0.0);
        let dt = 0.01;
        let mut seed: u64 = 0x9E37_79B9_7F4A_7C15;
        let mut uniform = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for k in 0..8000 {
            let t = k as f64 * dt;
            let steer = |t: f64| 10f64.to_radians() * (t * 0.4).sin();
            let noise = 0.3f64.to_radians() * uniform();
            let jitter = (jitter_ns as f64 * uniform()) as i64;
            estimator.observe(LearnSample {
                time_ns: (t * 1e9) as i64 + jitter,
                speed_mps: 1.0,
                road_wheel_angle_rad: steer(t),
                hitch_measured_rad: state.hitch_angle_rad() + noise,
            });
            let controls = Controls {
                speed_mps: 1.0,
                road_wheel_angle_rad: steer(t + dt / 2.0),
            };
            state = truth.rk4_step(&state, controls, dt);
        }
        estimator.estimate()
    }

    /// Where the rows fall follows the travel, not the samples: the same
    /// readings at times some microseconds off (a live receive time
    /// against a log's) learn the same trailer to a tenth of the 1 mm the
    /// trailer frame carries (rows counted from the sample that closed the
    /// last one moved L_T by tens of millimetres on such jitter). A
    /// millisecond off (a player's timing) places each reading up to 1 mm
    /// from where it was taken, information lost whatever the estimator:
    /// a few millimetres against σ(L_T) 28 mm here.
    #[test]
    fn the_readings_timing_jitter_does_not_move_the_estimate() {
        let exact = weave_estimate(0);
        assert!((exact.trailer_length_m - 4.0).abs() < 0.1, "{exact:?}");
        for (jitter_ns, within_m) in [(20_000, 1e-4), (1_000_000, 2.5e-3)] {
            let jittered = weave_estimate(jitter_ns);
            let moved = (jittered.trailer_length_m - exact.trailer_length_m).abs();
            println!(
                "±{jitter_ns} ns: L_T moved {moved:.2e} m, L_H {:.2e} m, offset {:.2e} rad",
                jittered.hitch_offset_m - exact.hitch_offset_m,
                jittered.sensor_offset_rad - exact.sensor_offset_rad
            );
            assert!(moved < within_m, "±{jitter_ns} ns moved L_T {moved} m");
            assert!((jittered.hitch_offset_m - exact.hitch_offset_m).abs() < within_m);
            assert!(
                (jittered.sensor_offset_rad - exact.sensor_offset_rad).abs() < within_m / 4.0,
                "{jittered:?}"
            );
        }
    }

    #[test]
    fn standing_still_stays_at_the_prior() {
        let params = LearnParams::for_rig(3.0, 1.0, 4.0);
        let mut estimator = TrailerEstimator::new(params);
        for k in 0..100 {
            estimator.observe(LearnSample {
                time_ns: k * 20_000_000,
                speed_mps: 0.0,
                road_wheel_angle_rad: 0.1,
                hitch_measured_rad: 0.2,
            });
        }
        let e = estimator.estimate();
        assert_eq!(e.state, LearnState::Prior);
        assert!((e.trailer_length_m - 4.0).abs() < 1e-12);
        assert!((e.length_sigma_m() - 1.2).abs() < 1e-9, "{e:?}");
    }
}
