//! The trailer as driven: once per cycle, around the advisor, the
//! estimator learns the trailer ([`super::learn`]), the monitor checks the
//! hitch sensor against the model ([`super::monitor`]) and the scorer
//! compares each prediction with what happened ([`super::score`]).
//!
//! What the tracker decides for the advisory:
//!
//! - the geometry and sensor offset in use: the profile's (the config's)
//!   until the estimate is learned, then the estimate's, when learning is
//!   on;
//! - whether the advice stands: a sensor fault withdraws it, and the
//!   status says why;
//! - a new hitch connection: the reading absent for `reconnect_ns`
//!   restarts learning from the profile and clears the monitor.

use super::learn::{LearnParams, LearnSample, LearnState, TrailerEstimate, TrailerEstimator};
use super::model::Geometry;
use super::monitor::{HitchMonitor, MonitorParams, SensorFault};
use super::score::{
    ErrorHistogram, Measured, PredictionScorer, Score, ScoreInput, ScoreParams, ScoreSummary,
};

/// What a tracker is built from (the config module builds it).
#[derive(Debug, Clone, PartialEq)]
pub struct TrailerParams {
    /// The estimator's prior is the profile's geometry and offset.
    pub learn: LearnParams,
    pub monitor: MonitorParams,
    pub score: ScoreParams,
    /// Learned values replace the profile's in the advisory.
    pub learning: bool,
    /// The monitor's faults withdraw the advice (else it is not run).
    pub monitoring: bool,
    /// The hitch reading absent this long: a new connection.
    pub reconnect_ns: i64,
    /// How much older a hitch reading is than the steering and speed that
    /// arrive with it: each reading is paired with those of that much
    /// earlier (`learning.hitch_lag_ms`).
    pub hitch_lag_ns: i64,
}

/// The steering and speed at the hitch readings taken, newest last: what a
/// reading `hitch_lag_ns` old is paired with.
#[derive(Debug, Clone, Default)]
struct InputHistory {
    samples: std::collections::VecDeque<(i64, f64, f64)>,
}

impl InputHistory {
    /// Kept for at least this long beyond the lag.
    const SPAN_NS: i64 = 250_000_000;

    fn push(&mut self, time_ns: i64, road_wheel_rad: f64, speed_mps: f64, lag_ns: i64) {
        if self.samples.back().is_some_and(|&(t, _, _)| time_ns <= t) {
            self.samples.clear();
        }
        self.samples.push_back((time_ns, road_wheel_rad, speed_mps));
        let keep_from = time_ns.saturating_sub(lag_ns.saturating_add(Self::SPAN_NS));
        while self.samples.len() > 2 && self.samples[1].0 <= keep_from {
            self.samples.pop_front();
        }
    }

    /// The road-wheel angle and speed at `time_ns`, interpolated between
    /// the samples around it; `None` before the first or across a gap of
    /// more than 0.2 s (the estimator's own bridge).
    fn at(&self, time_ns: i64) -> Option<(f64, f64)> {
        let after = self.samples.iter().position(|&(t, _, _)| t >= time_ns)?;
        let (t1, d1, v1) = self.samples[after];
        if t1 == time_ns {
            return Some((d1, v1));
        }
        let (t0, d0, v0) = *self.samples.get(after.checked_sub(1)?)?;
        if t1 - t0 > 200_000_000 {
            return None;
        }
        let f = (time_ns - t0) as f64 / (t1 - t0) as f64;
        Some((d0 + f * (d1 - d0), v0 + f * (v1 - v0)))
    }

    fn clear(&mut self) {
        self.samples.clear();
    }
}

/// The hitch sensor's reading (`φ + c`) and when its frame arrived.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HitchReading {
    pub measured_rad: f64,
    pub received_ns: i64,
}

/// The trailer length, hitch offset and sensor offset the advisory uses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InUse {
    pub trailer_length_m: f64,
    pub hitch_offset_m: f64,
    pub sensor_offset_rad: f64,
    /// From the estimate (else the profile's).
    pub learned: bool,
}

/// One cycle's view of the trailer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrailerStatus {
    pub estimate: TrailerEstimate,
    /// What this cycle's advisory was made with.
    pub in_use: InUse,
    /// Learning is on (`learning.enabled`).
    pub learning: bool,
    /// The hitch sensor does not fit the model: the advice is withdrawn.
    pub fault: Option<SensorFault>,
    /// The prediction made a horizon ago, scored this cycle.
    pub score: Option<Score>,
}

/// Prediction errors split by whether the geometry in use was learned
/// when the prediction was made.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ScoreSplit {
    pub all: ScoreSummary,
    pub before_learned: Percentiles,
    pub after_learned: Percentiles,
}

/// Absolute errors' percentiles, radians.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Percentiles {
    pub count: u64,
    pub p50_rad: f64,
    pub p90_rad: f64,
    pub p95_rad: f64,
}

impl Percentiles {
    fn of(errors: &ErrorHistogram) -> Self {
        let at = |q: f64| errors.quantile_rad(q).unwrap_or(0.0);
        Self {
            count: errors.count(),
            p50_rad: at(0.5),
            p90_rad: at(0.9),
            p95_rad: at(0.95),
        }
    }
}

/// A learned hitch offset this far from the vehicle's (the drawbar moves
/// the ball a few centimetres, an adjustable one a few decimetres) is a
/// scale error, once the offset's σ is at most `SCALE_CHECK_SIGMA_M`.
pub const MAX_HITCH_OFFSET_MOVE_M: f64 = 0.5;
const SCALE_CHECK_SIGMA_M: f64 = 0.05;

#[derive(Debug, Clone)]
pub struct TrailerTracker {
    params: TrailerParams,
    estimator: TrailerEstimator,
    monitor: HitchMonitor,
    scorer: PredictionScorer,
    in_use: InUse,
    /// Since when the learned values are in use.
    learned_since_ns: Option<i64>,
    /// The learned hitch offset says the sensor's scale is wrong.
    scale_fault: Option<SensorFault>,
    /// The receive time of the last reading taken.
    last_received_ns: Option<i64>,
    /// Since when the hitch reading has been absent.
    hitch_absent_since_ns: Option<i64>,
    reconnections: u64,
    /// The steering and speed of the recent readings (with a lag).
    history: InputHistory,
    before: ErrorHistogram,
    after: ErrorHistogram,
}

impl TrailerTracker {
    pub fn new(params: TrailerParams) -> Self {
        let in_use = Self::prior_in_use(&params.learn);
        Self {
            estimator: TrailerEstimator::new(params.learn.clone()),
            monitor: HitchMonitor::new(params.monitor.clone()),
            scorer: PredictionScorer::new(params.score.clone()),
            in_use,
            learned_since_ns: None,
            hitch_absent_since_ns: None,
            last_received_ns: None,
            scale_fault: None,
            reconnections: 0,
            history: InputHistory::default(),
            before: ErrorHistogram::new(),
            after: ErrorHistogram::new(),
            params,
        }
    }

    fn prior_in_use(learn: &LearnParams) -> InUse {
        InUse {
            trailer_length_m: learn.trailer_length_m,
            hitch_offset_m: learn.hitch_offset_m,
            sensor_offset_rad: learn.sensor_offset_rad,
            learned: false,
        }
    }

    pub fn params(&self) -> &TrailerParams {
        &self.params
    }

    pub fn in_use(&self) -> InUse {
        self.in_use
    }

    /// New connections seen (the reading absent `reconnect_ns`, then back).
    pub fn reconnections(&self) -> u64 {
        self.reconnections
    }

    /// The monitor's fault now (`None` while monitoring is off).
    pub fn fault(&self) -> Option<SensorFault> {
        self.monitor
            .fault()
            .or(self.scale_fault)
            .filter(|_| self.params.monitoring)
    }

    pub fn estimate(&self) -> TrailerEstimate {
        self.estimator.estimate()
    }

    /// The hitch angle from the sensor's reading: `φ = φ_m − c`.
    pub fn corrected(&self, hitch_measured_rad: f64) -> f64 {
        hitch_measured_rad - self.in_use.sensor_offset_rad
    }

    /// Starts over from the profile: a new hitch connection.
    pub fn reset(&mut self) {
        self.scale_fault = None;
        self.estimator.reset();
        self.monitor.reset();
        self.monitor.set_params(self.params.monitor.clone());
        self.in_use = Self::prior_in_use(&self.params.learn);
        self.learned_since_ns = None;
    }

    /// The prediction scores so far.
    pub fn scores(&self) -> ScoreSplit {
        ScoreSplit {
            all: self.scorer.summary(),
            before_learned: Percentiles::of(&self.before),
            after_learned: Percentiles::of(&self.after),
        }
    }

    /// One hitch reading as its frame arrives, with the road-wheel angle
    /// and signed speed valid at that time (as the advisor reads them):
    /// the estimator and the monitor take every reading, once, at its
    /// receive time, so what they learn is the frames', not the cycles'
    /// phase (the same drive gives the same estimate live and replayed).
    /// A reading the decoder still holds (its `received_ns` seen before)
    /// is not taken again: a reading held while its frames are late is
    /// not a sensor that stopped moving.
    pub fn take_reading(
        &mut self,
        road_wheel_rad: Option<f64>,
        speed_mps: Option<f64>,
        hitch: HitchReading,
    ) {
        if !hitch.measured_rad.is_finite() || Some(hitch.received_ns) == self.last_received_ns {
            return;
        }
        self.last_received_ns = Some(hitch.received_ns);
        // Back after an absence: a new connection before the reading counts.
        self.watch_connection(hitch.received_ns, Some(hitch.measured_rad));
        let (Some(d), Some(v)) = (road_wheel_rad, speed_mps) else {
            self.history.clear();
            return;
        };
        if !(d.is_finite() && v.is_finite()) {
            self.history.clear();
            return;
        }
        let lag_ns = self.params.hitch_lag_ns;
        // The reading describes the rig `lag_ns` ago: with the steering
        // and speed of then (none yet: nothing to take).
        let (time_ns, d, v) = if lag_ns > 0 {
            self.history.push(hitch.received_ns, d, v, lag_ns);
            let then = hitch.received_ns - lag_ns;
            let Some((d, v)) = self.history.at(then) else {
                return;
            };
            (then, d, v)
        } else {
            (hitch.received_ns, d, v)
        };
        let s = LearnSample {
            time_ns,
            speed_mps: v,
            road_wheel_angle_rad: d,
            hitch_measured_rad: hitch.measured_rad,
        };
        // No new reading, or an input missing: nothing to take. Both bridge
        // a gap of up to 0.2 s by its end points and start afresh after a
        // longer one, so a reading the decoder refused (a jump its rate
        // check caught) still shows in the change across the gap.
        let had_fault = self.fault().is_some();
        // With monitoring off (`learning.monitor = false`) the monitor's
        // verdict is not acted on: learning goes on whatever it finds.
        let fault = self.monitor.observe(s).filter(|_| self.params.monitoring);
        if fault.is_none() && !had_fault {
            self.estimator.observe(s);
        } else if !had_fault {
            // What was learned includes the fault's onset: back to the
            // profile, and no learning until a new connection.
            self.estimator.reset();
            self.in_use = Self::prior_in_use(&self.params.learn);
            self.learned_since_ns = None;
        }
    }

    /// One cycle: the road-wheel angle and signed speed the advisor used,
    /// the sensor's raw reading (the readings themselves went to
    /// [`Self::take_reading`] as they came), and the heading change the
    /// advisor predicted (over the horizon, at the geometry in use).
    /// Returns the status; [`Self::apply`] gives the advisor's geometry
    /// for the next cycle.
    pub fn observe(
        &mut self,
        time_ns: i64,
        road_wheel_rad: Option<f64>,
        speed_mps: Option<f64>,
        hitch_measured_rad: Option<f64>,
        predicted_heading_change_rad: Option<f64>,
    ) -> TrailerStatus {
        let hitch_measured_rad = hitch_measured_rad.filter(|h| h.is_finite());
        // What this cycle's advisory was made with (adopting the estimate
        // below changes the next cycle's).
        let used = self.in_use;
        self.watch_connection(time_ns, hitch_measured_rad);
        let now = match (hitch_measured_rad, road_wheel_rad, speed_mps) {
            (Some(h), Some(d), Some(v)) if d.is_finite() && v.is_finite() => Some(LearnSample {
                time_ns,
                speed_mps: v,
                road_wheel_angle_rad: d,
                hitch_measured_rad: h,
            }),
            _ => None,
        };
        let fault = self
            .monitor
            .fault()
            .or(self.scale_fault)
            .filter(|_| self.params.monitoring);
        let score = self.score(time_ns, now, predicted_heading_change_rad, fault);
        let estimate = self.estimator.estimate();
        self.adopt(time_ns, &estimate);
        TrailerStatus {
            estimate,
            in_use: used,
            learning: self.params.learning,
            fault,
            score,
        }
    }

    fn watch_connection(&mut self, time_ns: i64, hitch: Option<f64>) {
        match (hitch, self.hitch_absent_since_ns) {
            (None, None) => self.hitch_absent_since_ns = Some(time_ns),
            (Some(_), Some(since)) => {
                self.hitch_absent_since_ns = None;
                if time_ns.saturating_sub(since) >= self.params.reconnect_ns {
                    self.reconnections += 1;
                    self.reset();
                }
            }
            _ => {}
        }
    }

    fn score(
        &mut self,
        time_ns: i64,
        sample: Option<LearnSample>,
        predicted: Option<f64>,
        fault: Option<SensorFault>,
    ) -> Option<Score> {
        // A faulty reading realises nothing: the window is broken.
        let measured = sample.filter(|_| fault.is_none()).map(|s| Measured {
            speed_mps: s.speed_mps,
            road_wheel_angle_rad: s.road_wheel_angle_rad,
            hitch_rad: self.corrected(s.hitch_measured_rad),
        });
        let score = self.scorer.observe(ScoreInput {
            time_ns,
            measured,
            predicted_trailer_heading_change_rad: predicted,
        })?;
        let learned = self
            .learned_since_ns
            .is_some_and(|since| score.made_at_ns >= since);
        let errors = if learned {
            &mut self.after
        } else {
            &mut self.before
        };
        errors.add(score.error_rad());
        Some(score)
    }

    /// Once learned (and learning is on), the estimate is what the
    /// advisory and the monitor use, cycle by cycle.
    fn adopt(&mut self, time_ns: i64, estimate: &TrailerEstimate) {
        let learned = matches!(
            estimate.state,
            LearnState::Learned | LearnState::DiffersFromProfile
        );
        if !learned || self.fault().is_some() {
            return;
        }
        // The hitch offset pinned far from the vehicle's: a scale error
        // (or a hitch not where the config says), not a trailer to adopt.
        let prior = &self.params.learn;
        let moved = estimate.hitch_offset_m - prior.hitch_offset_m;
        if self.params.monitoring
            && estimate.hitch_offset_sigma_m() <= SCALE_CHECK_SIGMA_M
            && moved.abs() > MAX_HITCH_OFFSET_MOVE_M
        {
            let b0 = prior.hitch_offset_m / estimate.trailer_length_m;
            let b = estimate.hitch_offset_m / estimate.trailer_length_m;
            self.scale_fault = Some(SensorFault::WrongScale {
                scale: (1.0 + b) / (1.0 + b0),
            });
            // Not learned: what was fitted is the scale error.
            self.estimator.reset();
            self.in_use = Self::prior_in_use(&self.params.learn);
            self.learned_since_ns = None;
            return;
        }
        if !self.params.learning {
            return;
        }
        self.in_use = InUse {
            trailer_length_m: estimate.trailer_length_m,
            hitch_offset_m: estimate.hitch_offset_m,
            sensor_offset_rad: estimate.sensor_offset_rad,
            learned: true,
        };
        self.learned_since_ns.get_or_insert(time_ns);
        let mut monitor = self.params.monitor.clone();
        monitor.geometry = self.apply(&monitor.geometry);
        monitor.sensor_offset_rad = estimate.sensor_offset_rad;
        monitor.trailer_length_sigma_m = estimate.length_sigma_m();
        self.monitor.set_params(monitor);
    }

    /// `geometry` with the trailer length and hitch offset in use.
    pub fn apply(&self, geometry: &Geometry) -> Geometry {
        Geometry {
            trailer_length_m: self.in_use.trailer_length_m,
            hitch_offset_m: self.in_use.hitch_offset_m,
            ..*geometry
        }
    }
}
