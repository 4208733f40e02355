//! Every prediction scored against what happened. Each cycle's predicted
//! trailer heading change over the horizon is kept; `horizon` later it is
//! compared with the realised change, `Δψ2 = Δψ1 − Δφ`, from the vehicle's
//! yaw dead-reckoned from speed and steering (eq. 5 \[I\]) and the hitch
//! sensor's reading. A prediction assumes its inputs hold over the
//! horizon, so it is scored only if they did: the steering within
//! `steer_tolerance_rad` and the speed within `speed_tolerance` of what
//! they were, and every input valid throughout. On a real log this is the
//! model's fidelity, measured.

use std::collections::VecDeque;

/// Scoring rules.
#[derive(Debug, Clone, PartialEq)]
pub struct ScoreParams {
    pub wheelbase_m: f64,
    pub horizon_s: f64,
    pub steer_tolerance_rad: f64,
    /// Share of the starting speed (at least `min_speed_tolerance_mps`).
    pub speed_tolerance: f64,
    pub min_speed_tolerance_mps: f64,
    /// Predictions made standing (slower than this) are not scored.
    pub min_speed_mps: f64,
}

impl ScoreParams {
    pub fn new(wheelbase_m: f64, horizon_s: f64) -> Self {
        Self {
            wheelbase_m,
            horizon_s,
            steer_tolerance_rad: 1f64.to_radians(),
            speed_tolerance: 0.2,
            min_speed_tolerance_mps: 0.2,
            min_speed_mps: 0.2,
        }
    }
}

/// One cycle's measured inputs, and its prediction if it made one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScoreInput {
    pub time_ns: i64,
    /// `None` when an input was invalid this cycle.
    pub measured: Option<Measured>,
    pub predicted_trailer_heading_change_rad: Option<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measured {
    pub speed_mps: f64,
    pub road_wheel_angle_rad: f64,
    /// The hitch angle, offset removed.
    pub hitch_rad: f64,
}

/// A prediction scored.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Score {
    /// When the prediction was made.
    pub made_at_ns: i64,
    pub predicted_rad: f64,
    pub realised_rad: f64,
}

impl Score {
    pub fn error_rad(&self) -> f64 {
        self.predicted_rad - self.realised_rad
    }
}

#[derive(Debug, Clone, Copy)]
struct Pending {
    made_at_ns: i64,
    due_ns: i64,
    predicted_rad: f64,
    vehicle_yaw_rad: f64,
    hitch_rad: f64,
    speed_mps: f64,
    road_wheel_angle_rad: f64,
    /// The inputs have held so far.
    held: bool,
}

/// Percentiles of the absolute errors.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ScoreSummary {
    pub scored: u64,
    /// Predictions not scored because their inputs did not hold.
    pub unscored: u64,
    pub p50_rad: f64,
    pub p90_rad: f64,
    pub p95_rad: f64,
    pub max_rad: f64,
}

/// The distribution of absolute errors in constant memory: counts in
/// logarithmic bins 1 % wide from [`ErrorHistogram::FLOOR_RAD`] to π (a
/// heading error cannot exceed a half turn), so a percentile is within
/// 0.5 % of the exact nearest-rank one however long the drive, and the
/// daemon's memory does not grow with its uptime. The maximum is exact.
#[derive(Debug, Clone, PartialEq)]
pub struct ErrorHistogram {
    counts: Vec<u64>,
    count: u64,
    max_rad: f64,
}

impl Default for ErrorHistogram {
    fn default() -> Self {
        Self::new()
    }
}

impl ErrorHistogram {
    /// Errors below this (10⁻⁶ rad, 0.00006°) fall in the first bin.
    pub const FLOOR_RAD: f64 = 1e-6;
    /// Each bin's upper edge is this times its lower one.
    pub const RATIO: f64 = 1.01;

    fn bins() -> usize {
        ((std::f64::consts::PI / Self::FLOOR_RAD).ln() / Self::RATIO.ln()).ceil() as usize + 1
    }

    pub fn new() -> Self {
        Self {
            counts: vec![0; Self::bins()],
            count: 0,
            max_rad: 0.0,
        }
    }

    /// Adds one error (its absolute value; a non-finite one is not counted).
    pub fn add(&mut self, error_rad: f64) {
        let e = error_rad.abs();
        if !e.is_finite() {
            return;
        }
        let bin = if e <= Self::FLOOR_RAD {
            0
        } else {
            (((e / Self::FLOOR_RAD).ln() / Self::RATIO.ln()).floor() as usize + 1)
                .min(self.counts.len() - 1)
        };
        self.counts[bin] += 1;
        self.count += 1;
        self.max_rad = self.max_rad.max(e);
    }

    pub fn count(&self) -> u64 {
        self.count
    }

    /// The largest error added (0 when none).
    pub fn max_rad(&self) -> f64 {
        self.max_rad
    }

    /// The `q`-quantile by nearest rank (the error at rank
    /// `round((n − 1)·q)` of the sorted errors), as its bin's geometric
    /// centre, never above the maximum; `None` without errors.
    pub fn quantile_rad(&self, q: f64) -> Option<f64> {
        let n = self.count.checked_sub(1)?;
        let rank = ((n as f64 * q.clamp(0.0, 1.0)).round() as u64).min(n);
        let mut seen = 0u64;
        for (bin, &c) in self.counts.iter().enumerate() {
            seen += c;
            if seen > rank {
                let centre = if bin == 0 {
                    Self::FLOOR_RAD / 2.0
                } else {
                    Self::FLOOR_RAD * Self::RATIO.powf(bin as f64 - 0.5)
                };
                return Some(centre.min(self.max_rad));
            }
        }
        Some(self.max_rad)
    }
}

#[derive(Debug, Clone)]
pub struct PredictionScorer {
    params: ScoreParams,
    pending: VecDeque<Pending>,
    /// The vehicle's yaw, dead-reckoned, and the last input.
    vehicle_yaw_rad: f64,
    last: Option<(i64, Measured)>,
    errors: ErrorHistogram,
    scored: u64,
    unscored: u64,
}

impl PredictionScorer {
    pub fn new(params: ScoreParams) -> Self {
        Self {
            params,
            pending: VecDeque::new(),
            vehicle_yaw_rad: 0.0,
            last: None,
            errors: ErrorHistogram::new(),
            scored: 0,
            unscored: 0,
        }
    }

    /// Takes one cycle; returns the prediction made a horizon ago, scored,
    /// if its inputs held.
    pub fn observe(&mut self, input: ScoreInput) -> Option<Score> {
        self.dead_reckon(&input);
        if let Some(m) = input.measured {
            for p in &mut self.pending {
                p.held &= (m.road_wheel_angle_rad - p.road_wheel_angle_rad).abs()
                    <= self.params.steer_tolerance_rad
                    && (m.speed_mps - p.speed_mps).abs()
                        <= (self.params.speed_tolerance * p.speed_mps.abs())
                            .max(self.params.min_speed_tolerance_mps);
            }
        } else {
            for p in &mut self.pending {
                p.held = false;
            }
        }
        let mut score = None;
        while let Some(p) = self.pending.front().copied() {
            if p.due_ns > input.time_ns {
                break;
            }
            self.pending.pop_front();
            match input.measured {
                Some(m) if p.held => {
                    let realised =
                        (self.vehicle_yaw_rad - p.vehicle_yaw_rad) - (m.hitch_rad - p.hitch_rad);
                    let s = Score {
                        made_at_ns: p.made_at_ns,
                        predicted_rad: p.predicted_rad,
                        realised_rad: realised,
                    };
                    self.scored += 1;
                    self.errors.add(s.error_rad());
                    score = Some(s);
                }
                _ => self.unscored += 1,
            }
        }
        if let (Some(m), Some(predicted)) =
            (input.measured, input.predicted_trailer_heading_change_rad)
            && m.speed_mps.abs() >= self.params.min_speed_mps
            && predicted.is_finite()
        {
            self.pending.push_back(Pending {
                made_at_ns: input.time_ns,
                due_ns: input
                    .time_ns
                    .saturating_add((self.params.horizon_s * 1e9).round() as i64),
                predicted_rad: predicted,
                vehicle_yaw_rad: self.vehicle_yaw_rad,
                hitch_rad: m.hitch_rad,
                speed_mps: m.speed_mps,
                road_wheel_angle_rad: m.road_wheel_angle_rad,
                held: true,
            });
        }
        score
    }

    /// Eq. 5 \[I\], trapezoidal between cycles.
    fn dead_reckon(&mut self, input: &ScoreInput) {
        let Some(m) = input.measured else {
            self.last = None;
            return;
        };
        if let Some((t0, m0)) = self.last {
            let dt = (input.time_ns - t0) as f64 * 1e-9;
            let rate = |x: &Measured| x.speed_mps * x.road_wheel_angle_rad.tan();
            self.vehicle_yaw_rad += 0.5 * (rate(&m0) + rate(&m)) * dt / self.params.wheelbase_m;
        }
        self.last = Some((input.time_ns, m));
    }

    /// The errors so far.
    pub fn summary(&self) -> ScoreSummary {
        let at = |q: f64| self.errors.quantile_rad(q).unwrap_or(0.0);
        ScoreSummary {
            scored: self.scored,
            unscored: self.unscored,
            p50_rad: at(0.5),
            p90_rad: at(0.9),
            p95_rad: at(0.95),
            max_rad: self.errors.max_rad(),
        }
    }
}
