//! Is the hitch sensor telling the truth? The kinematic model says how the
//! hitch angle must change over each bit of travel (eq. 5 in the distance
//! domain); the monitor compares the sensor's change with it, segment by
//! segment, and names what does not fit:
//!
//! - **stuck**: the reading does not move at all while the model says it
//!   must have moved by more than the sensor's resolution many times over;
//! - **bias step**: one segment's change is far off the model's (more
//!   than `jump_sigmas` standard deviations) and the next segments do not
//!   take it back (a glitch would), or the residuals' CUSUM drifts away;
//! - **wrong sign**: over the last metre the residuals fit the sensor read
//!   the other way round far better than as configured (it needs steering:
//!   with the wheels straight, eq. 5 is the same for `φ` and `−φ`);
//! - **off equilibrium**: after `3·L_T` of forward travel at a steady
//!   steering angle the trailer must sit at that angle's equilibrium; a
//!   reading far from it is a scale or offset error (or the wrong trailer).
//!   The trailer settles over its true length, which may be up to 2σ longer
//!   than the one in use, and from a large angle (driving off after a
//!   parking manoeuvre) takes longer than `3·L_T`: the reading is judged
//!   only once the start's deviation, decayed over that longer length,
//!   would be within half the tolerance.
//!
//! The first three latch until [`HitchMonitor::reset`] (a new connection);
//! the equilibrium check clears once the reading is back at equilibrium.

use super::learn::LearnSample;
use super::model::Geometry;

/// What the monitor checks against, and its thresholds.
#[derive(Debug, Clone, PartialEq)]
pub struct MonitorParams {
    pub geometry: Geometry,
    /// The sensor's zero offset (learned or configured): `φ = φ_m − c`.
    pub sensor_offset_rad: f64,
    /// How well the trailer length is known (the estimator's σ, or the
    /// prior's): the equilibrium check allows the equilibria of every
    /// length within 2σ.
    pub trailer_length_sigma_m: f64,
    /// One sample's noise, and the reading's resolution.
    pub sensor_noise_rad: f64,
    /// The model's own error, as a share of the change it predicts.
    pub model_error_share: f64,
    /// Travel per residual.
    pub segment_m: f64,
    /// Speeds outside this band end the segment unused.
    pub min_speed_mps: f64,
    pub max_speed_mps: f64,
    /// A segment residual this many σ off is a jump.
    pub jump_sigmas: f64,
    /// CUSUM slack and threshold, in σ.
    pub cusum_slack: f64,
    pub cusum_limit: f64,
    /// A stuck reading: the model's change since the reading last moved
    /// exceeds this.
    pub stuck_change_rad: f64,
    /// ... and the reading has not moved for this long.
    pub stuck_min_ns: i64,
    /// Steady steering: within this of the angle the steady stretch began at.
    pub steady_steer_rad: f64,
    /// Off equilibrium by more than this (and 4 σ).
    pub equilibrium_tolerance_rad: f64,
}

impl MonitorParams {
    pub fn new(geometry: Geometry, sensor_offset_rad: f64) -> Self {
        Self {
            trailer_length_sigma_m: 0.3 * geometry.trailer_length_m,
            geometry,
            sensor_offset_rad,
            sensor_noise_rad: 0.3f64.to_radians(),
            model_error_share: 0.15,
            segment_m: 0.2,
            min_speed_mps: 0.2,
            max_speed_mps: 5.0,
            jump_sigmas: 5.0,
            cusum_slack: 1.0,
            cusum_limit: 25.0,
            stuck_change_rad: 3f64.to_radians(),
            stuck_min_ns: 1_000_000_000,
            steady_steer_rad: 0.3f64.to_radians(),
            equilibrium_tolerance_rad: 2.5f64.to_radians(),
        }
    }
}

/// What is wrong with the sensor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SensorFault {
    /// The reading has not moved while the model moved it by `expected_rad`.
    Stuck { expected_rad: f64 },
    /// The reading jumped, or drifted, by about `step_rad` off the model.
    BiasStep { step_rad: f64 },
    /// The reading fits the model read the other way round.
    WrongSign,
    /// After steady forward travel the reading is not at the equilibrium.
    OffEquilibrium {
        expected_rad: f64,
        measured_rad: f64,
    },
    /// The learned hitch offset is far from the vehicle's: in the model a
    /// sensor reading `k·φ` is the same as a hitch offset moved (for small
    /// angles `1 + L_H'/L_T = k·(1 + L_H/L_T)`), so either the sensor's
    /// scale is about `scale` or the hitch is not where the config says.
    WrongScale { scale: f64 },
}

impl SensorFault {
    /// The driver-facing reason.
    pub fn reason(&self) -> String {
        match *self {
            Self::Stuck { expected_rad } => format!(
                "HITCH SENSOR STUCK (should have moved {:.0}°)",
                expected_rad.to_degrees().abs()
            ),
            Self::BiasStep { step_rad } => {
                format!("HITCH SENSOR JUMPED {:+.1}°", step_rad.to_degrees())
            }
            Self::WrongSign => "HITCH SENSOR SIGN WRONG".to_owned(),
            Self::OffEquilibrium {
                expected_rad,
                measured_rad,
            } => format!(
                "HITCH SENSOR READS {:.1}°, EXPECTED {:.1}°",
                measured_rad.to_degrees(),
                expected_rad.to_degrees()
            ),
            Self::WrongScale { scale } => {
                format!("HITCH SENSOR SCALE x{scale:.2}? CHECK HITCH")
            }
        }
    }

    /// The name used in records (CSV, JSON, logs).
    pub fn name(&self) -> &'static str {
        match self {
            Self::Stuck { .. } => "stuck",
            Self::BiasStep { .. } => "bias_step",
            Self::WrongSign => "wrong_sign",
            Self::OffEquilibrium { .. } => "off_equilibrium",
            Self::WrongScale { .. } => "wrong_scale",
        }
    }
}

/// One segment's changes: measured, and predicted as read and as read
/// the other way round.
#[derive(Debug, Clone, Copy, Default)]
struct Residual {
    measured: f64,
    predicted: f64,
    predicted_flipped: f64,
    sigma: f64,
}

#[derive(Debug, Clone, Copy)]
struct Open {
    travel_m: f64,
    start_reading: f64,
    predicted: f64,
    predicted_flipped: f64,
}

/// A stretch of forward travel at steady steering.
#[derive(Debug, Clone, Copy)]
struct Steady {
    steer_rad: f64,
    travel_m: f64,
    /// The reading's distance from the equilibrium when it began (offset
    /// removed; a right angle when the steering has no equilibrium).
    start_deviation_rad: f64,
}

/// Segments kept for the sign test: about a metre.
const SIGN_WINDOW: usize = 4;

#[derive(Debug, Clone)]
pub struct HitchMonitor {
    params: MonitorParams,
    last: Option<LearnSample>,
    open: Option<Open>,
    /// A jump seen, waiting for the next segments to say step or glitch.
    pending_jump: Option<(f64, u32)>,
    cusum: (f64, f64),
    recent: Vec<Residual>,
    /// The model's change since the reading last moved, and since when.
    unchanged_for: f64,
    unchanged_since_ns: Option<i64>,
    /// The steady-steering stretch being travelled.
    steady: Option<Steady>,
    latched: Option<SensorFault>,
    off_equilibrium: Option<SensorFault>,
}

impl HitchMonitor {
    pub fn new(params: MonitorParams) -> Self {
        Self {
            params,
            last: None,
            open: None,
            pending_jump: None,
            cusum: (0.0, 0.0),
            recent: Vec::with_capacity(SIGN_WINDOW + 1),
            unchanged_for: 0.0,
            unchanged_since_ns: None,
            steady: None,
            latched: None,
            off_equilibrium: None,
        }
    }

    /// Starts over (a new hitch connection), keeping the parameters.
    pub fn reset(&mut self) {
        *self = Self::new(self.params.clone());
    }

    /// New geometry or offset (learned), from the next segment on.
    pub fn set_params(&mut self, params: MonitorParams) {
        self.params = params;
    }

    /// The fault found, if any: a latched one first.
    pub fn fault(&self) -> Option<SensorFault> {
        self.latched.or(self.off_equilibrium)
    }

    /// Gaps, invalid inputs: the segment in progress is dropped.
    pub fn interrupt(&mut self) {
        self.unchanged_for = 0.0;
        self.unchanged_since_ns = None;
        self.last = None;
        self.open = None;
        self.steady = None;
    }

    /// `dφ/ds` by eq. 5 at the reading `reading` (offset removed, sign as
    /// given).
    fn rate(&self, hitch_rad: f64, road_wheel_rad: f64) -> f64 {
        let g = &self.params.geometry;
        let kappa = road_wheel_rad.tan() / g.wheelbase_m;
        let (s, c) = hitch_rad.sin_cos();
        kappa - s / g.trailer_length_m + g.hitch_offset_m / g.trailer_length_m * c * kappa
    }

    pub fn observe(&mut self, sample: LearnSample) -> Option<SensorFault> {
        let p = &self.params;
        let speed = sample.speed_mps.abs();
        let usable = (p.min_speed_mps..=p.max_speed_mps).contains(&speed)
            && sample.hitch_measured_rad.is_finite()
            && sample.road_wheel_angle_rad.is_finite();
        let follows = self.last.filter(|l| {
            usable && sample.time_ns > l.time_ns && sample.time_ns - l.time_ns <= 200_000_000
        });
        let Some(last) = follows else {
            self.interrupt();
            if usable {
                self.last = Some(sample);
            }
            return self.fault();
        };
        let dt = (sample.time_ns - last.time_ns) as f64 * 1e-9;
        let ds = 0.5 * (sample.speed_mps + last.speed_mps) * dt;
        let c = p.sensor_offset_rad;
        let (h0, h1) = (last.hitch_measured_rad - c, sample.hitch_measured_rad - c);
        let predicted = 0.5
            * ds
            * (self.rate(h0, last.road_wheel_angle_rad)
                + self.rate(h1, sample.road_wheel_angle_rad));
        let predicted_flipped = -0.5
            * ds
            * (self.rate(-h0, last.road_wheel_angle_rad)
                + self.rate(-h1, sample.road_wheel_angle_rad));
        self.watch_stuck(&last, &sample, predicted);
        self.watch_equilibrium(&sample, ds);
        let segment_m = self.params.segment_m;
        let open = self.open.get_or_insert(Open {
            travel_m: 0.0,
            start_reading: last.hitch_measured_rad,
            predicted: 0.0,
            predicted_flipped: 0.0,
        });
        open.travel_m += ds.abs();
        open.predicted += predicted;
        open.predicted_flipped += predicted_flipped;
        self.last = Some(sample);
        if open.travel_m >= segment_m {
            let done = *open;
            self.open = None;
            self.segment(done, sample.hitch_measured_rad);
        }
        self.fault()
    }

    fn watch_stuck(&mut self, last: &LearnSample, sample: &LearnSample, predicted: f64) {
        if sample.hitch_measured_rad == last.hitch_measured_rad {
            self.unchanged_for += predicted;
            let since = *self.unchanged_since_ns.get_or_insert(last.time_ns);
            // A reading held for less than a second is a late or lost
            // frame the decoder still counts as valid (its timeout is
            // shorter), not a stuck sensor.
            let held_long = sample.time_ns.saturating_sub(since) >= self.params.stuck_min_ns;
            if held_long
                && self.unchanged_for.abs() > self.params.stuck_change_rad
                && self.latched.is_none()
            {
                self.latched = Some(SensorFault::Stuck {
                    expected_rad: self.unchanged_for,
                });
            }
        } else {
            self.unchanged_for = 0.0;
            self.unchanged_since_ns = None;
        }
    }

    fn watch_equilibrium(&mut self, sample: &LearnSample, ds: f64) {
        let p = &self.params;
        let steer = sample.road_wheel_angle_rad;
        let measured = sample.hitch_measured_rad - p.sensor_offset_rad;
        // The equilibria of the lengths within 2σ bound the reading.
        let at_length = |length: f64| {
            Geometry {
                trailer_length_m: length.max(0.1),
                ..p.geometry
            }
            .equilibrium_hitch_angle(steer)
        };
        let steady = match self.steady {
            Some(s) if ds > 0.0 && (steer - s.steer_rad).abs() <= p.steady_steer_rad => Steady {
                travel_m: s.travel_m + ds,
                ..s
            },
            _ => Steady {
                steer_rad: steer,
                travel_m: 0.0,
                // Reversing never settles: no equilibrium to look up.
                start_deviation_rad: at_length(p.geometry.trailer_length_m)
                    .filter(|_| ds > 0.0)
                    .map_or(std::f64::consts::FRAC_PI_2, |e| (measured - e).abs()),
            },
        };
        self.steady = Some(steady);
        if steady.travel_m < 3.0 * p.geometry.trailer_length_m {
            return;
        }
        let spread = 2.0 * p.trailer_length_sigma_m;
        let (Some(expected), Some(short), Some(long)) = (
            at_length(p.geometry.trailer_length_m),
            at_length(p.geometry.trailer_length_m - spread),
            at_length(p.geometry.trailer_length_m + spread),
        ) else {
            return;
        };
        let tolerance = p
            .equilibrium_tolerance_rad
            .max(4.0 * p.sensor_noise_rad)
            .max(0.1 * expected.abs());
        // Forward, a deviation x from the equilibrium dies away as
        // tan(x/2)·exp(−s·cos φ_e / L_T) (exact with the wheels straight,
        // eq. 5 with δ = 0); bounded with the longest length within 2σ.
        let settling_m = (p.geometry.trailer_length_m + spread) / expected.cos().max(0.1);
        let left = 2.0
            * (0.5 * steady.start_deviation_rad.min(3.0)).tan()
            * (-steady.travel_m / settling_m).exp();
        if left > 0.5 * tolerance {
            return;
        }
        let (low, high) = (short.min(long) - tolerance, short.max(long) + tolerance);
        self.off_equilibrium =
            (!(low..=high).contains(&measured)).then_some(SensorFault::OffEquilibrium {
                expected_rad: expected,
                measured_rad: measured,
            });
    }

    fn segment(&mut self, open: Open, end_reading: f64) {
        let p = &self.params;
        let measured = end_reading - open.start_reading;
        let sigma = (2.0 * p.sensor_noise_rad.powi(2)
            + (p.model_error_share * open.predicted).powi(2))
        .sqrt();
        let residual = Residual {
            measured,
            predicted: open.predicted,
            predicted_flipped: open.predicted_flipped,
            sigma,
        };
        self.recent.push(residual);
        if self.recent.len() > SIGN_WINDOW {
            self.recent.remove(0);
        }
        if self.latched.is_some() {
            return;
        }
        self.watch_sign();
        if self.latched.is_some() {
            return;
        }
        let r = measured - open.predicted;
        self.watch_jump(r, sigma);
        // CUSUM of the normalised residual, both ways.
        let z = r / sigma;
        let k = self.params.cusum_slack;
        self.cusum.0 = (self.cusum.0 + z - k).max(0.0);
        self.cusum.1 = (self.cusum.1 - z - k).max(0.0);
        if self.latched.is_none() && self.cusum.0.max(self.cusum.1) > self.params.cusum_limit {
            let drift: f64 = self.recent.iter().map(|s| s.measured - s.predicted).sum();
            self.latched = Some(SensorFault::BiasStep { step_rad: drift });
        }
    }

    /// A jump that the next two segments do not take back is a step.
    fn watch_jump(&mut self, r: f64, sigma: f64) {
        let jump = self.params.jump_sigmas * sigma;
        match self.pending_jump {
            Some((step, _)) if (r + step).abs() < 0.5 * step.abs() => {
                // Taken back: a glitch.
                self.pending_jump = None;
            }
            Some((step, seen)) if seen >= 2 => {
                self.pending_jump = None;
                self.latched = Some(SensorFault::BiasStep { step_rad: step });
            }
            Some((step, seen)) => self.pending_jump = Some((step, seen + 1)),
            None if r.abs() > jump => self.pending_jump = Some((r, 0)),
            None => {}
        }
    }

    /// Over the last metre: the sum of squared normalised residuals as
    /// read, against read the other way round.
    fn watch_sign(&mut self) {
        if self.recent.len() < SIGN_WINDOW {
            return;
        }
        let sse = |flipped: bool| -> f64 {
            self.recent
                .iter()
                .map(|s| {
                    let r = if flipped {
                        s.measured - s.predicted_flipped
                    } else {
                        s.measured - s.predicted
                    };
                    (r / s.sigma).powi(2)
                })
                .sum()
        };
        let (as_read, flipped) = (sse(false), sse(true));
        // As read is far outside the noise (χ² of 4 segments at 99.99 %:
        // 23.5) and flipped fits four times better.
        if as_read > 23.5 && flipped * 4.0 < as_read {
            self.latched = Some(SensorFault::WrongSign);
        }
    }
}
