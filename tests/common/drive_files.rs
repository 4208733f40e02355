//! A drive's files and its review's, for the tests that judge a replay
//! against the simulator's ground truth rather than against the advisor:
//! the truth CSV (`X.truth.csv`), `advisory.csv` and `summary.json`, and
//! the 1 s heading prediction scored against the truth.

use serde_json::Value;
use std::collections::HashMap;
use std::path::Path;

/// One CSV row: column name → text.
pub type Row = HashMap<String, String>;

/// A CSV as rows of column name → text.
pub fn csv(path: &Path) -> Vec<Row> {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap_or_else(|| panic!("{} is empty", path.display()))
        .split(',')
        .map(str::to_owned)
        .collect();
    lines
        .map(|l| {
            header
                .iter()
                .cloned()
                .zip(l.split(',').map(str::to_owned))
                .collect()
        })
        .collect()
}

/// A cell as a number (`None` when empty or absent).
pub fn num(row: &Row, key: &str) -> Option<f64> {
    row.get(key).and_then(|v| v.parse().ok())
}

/// A review's `summary.json`.
pub fn summary(review: &Path) -> Value {
    let path = review.join("summary.json");
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Ground truth, one entry per 10 ms sample: time, |distance| travelled so
/// far, signed speed, the true road-wheel angle (deg, behind the commanded
/// one by any steering lag), vehicle and trailer yaw (deg).
pub struct Truth {
    pub time_s: Vec<f64>,
    pub travel_m: Vec<f64>,
    pub speed_mps: Vec<f64>,
    pub road_wheel_deg: Vec<f64>,
    pub vehicle_yaw_deg: Vec<f64>,
    pub trailer_yaw_deg: Vec<f64>,
}

impl Truth {
    pub fn read(path: &Path) -> Self {
        let mut t = Truth {
            time_s: Vec::new(),
            travel_m: Vec::new(),
            speed_mps: Vec::new(),
            road_wheel_deg: Vec::new(),
            vehicle_yaw_deg: Vec::new(),
            trailer_yaw_deg: Vec::new(),
        };
        let column = |r: &Row, key: &str| {
            num(r, key).unwrap_or_else(|| panic!("{}: no number in {key}", path.display()))
        };
        let mut travel = 0.0;
        for r in &csv(path) {
            let time = column(r, "time_s");
            let v = column(r, "speed_mps");
            if let Some(&t0) = t.time_s.last() {
                travel += v.abs() * (time - t0);
            }
            t.time_s.push(time);
            t.travel_m.push(travel);
            t.speed_mps.push(v);
            t.road_wheel_deg.push(column(r, "road_wheel_deg"));
            t.vehicle_yaw_deg.push(column(r, "vehicle_yaw_deg"));
            t.trailer_yaw_deg.push(column(r, "trailer_yaw_deg"));
        }
        t
    }

    /// The sample at `time_s` (or the last).
    pub fn at(&self, time_s: f64) -> usize {
        self.time_s
            .partition_point(|&t| t < time_s - 1e-6)
            .min(self.time_s.len() - 1)
    }

    /// The time at which the travel first reaches `distance_m`.
    pub fn time_at_travel(&self, distance_m: f64) -> f64 {
        let i = self.travel_m.partition_point(|&d| d < distance_m);
        self.time_s[i.min(self.time_s.len() - 1)]
    }

    /// Travel between `from_s` and `to_s` (|distance|, or only reversing).
    pub fn travel(&self, from_s: f64, to_s: f64, reversing_only: bool) -> f64 {
        let (i, j) = (self.at(from_s), self.at(to_s));
        (i..j)
            .filter(|&k| !reversing_only || self.speed_mps[k] < 0.0)
            .map(|k| self.speed_mps[k].abs() * (self.time_s[k + 1] - self.time_s[k]))
            .sum()
    }
}

/// The 1 s heading prediction's absolute errors against the plant, deg:
/// each cycle's `pred_heading_change_deg` against the trailer's true yaw
/// change over the next `horizon_s`, on the cycles of [`windows`], split
/// by whether the geometry in use was the config's (`config_length_m`) or
/// a learned one.
pub struct HeadingErrors {
    pub before: Vec<f64>,
    pub after: Vec<f64>,
}

impl HeadingErrors {
    pub fn of(rows: &[Row], truth: &Truth, horizon_s: f64, config_length_m: f64) -> Self {
        let mut errors = HeadingErrors {
            before: Vec::new(),
            after: Vec::new(),
        };
        for w in windows(rows, truth, horizon_s) {
            let error = (w.predicted_deg - w.realised_deg).abs();
            let learned =
                num(&rows[w.row], "in_use_length_m").is_some_and(|l| l != config_length_m);
            if learned {
                errors.after.push(error);
            } else {
                errors.before.push(error);
            }
        }
        errors
    }
}

/// A cycle whose prediction can be judged against the truth.
pub struct Window {
    /// Its index in the rows.
    pub row: usize,
    /// The truth's samples at the cycle and a horizon later.
    pub from: usize,
    pub to: usize,
    pub predicted_deg: f64,
    /// The trailer's true yaw change over the horizon.
    pub realised_deg: f64,
}

/// The cycles of `rows` (`advisory.csv`) with a heading prediction over
/// whose horizon the speed and the road-wheel angle it assumed held, as
/// the truth says (within 0.05 m/s and 0.5°), moving at 0.2 m/s or more.
pub fn windows(rows: &[Row], truth: &Truth, horizon_s: f64) -> Vec<Window> {
    let mut out = Vec::new();
    for (row, r) in rows.iter().enumerate() {
        let (Some(time), Some(predicted_deg)) =
            (num(r, "time_s"), num(r, "pred_heading_change_deg"))
        else {
            continue;
        };
        let i = truth.at(time);
        let j = truth.at(time + horizon_s);
        if (truth.time_s[j] - time - horizon_s).abs() > 0.006 || truth.speed_mps[i].abs() < 0.2 {
            continue;
        }
        let held = (i..=j).all(|k| {
            (truth.speed_mps[k] - truth.speed_mps[i]).abs() < 0.05
                && (truth.road_wheel_deg[k] - truth.road_wheel_deg[i]).abs() <= 0.5
        });
        if held {
            out.push(Window {
                row,
                from: i,
                to: j,
                predicted_deg,
                realised_deg: truth.trailer_yaw_deg[j] - truth.trailer_yaw_deg[i],
            });
        }
    }
    out
}

/// The `q` quantile of `values` (nearest rank); sorts them.
pub fn percentile(values: &mut [f64], q: f64) -> f64 {
    assert!(!values.is_empty(), "no values for a percentile");
    values.sort_by(f64::total_cmp);
    values[((values.len() - 1) as f64 * q).round() as usize]
}
