//! The simulator's plant (`[plant]`, `[[trailer_swap]]` in a scenario),
//! checked through the binary's `sim` output: the candump log decoded here
//! by hand from `dbc/reference.dbc`'s bit layout (not with the crate's
//! decoder), against the ground-truth CSV and against the independent,
//! constraint-based rig of `tests/common/reference.rs`.
#![allow(clippy::expect_used, clippy::unwrap_used)]

#[path = "bad_input_support/mod.rs"]
mod bad_input_support;
mod common;

use bad_input_support as bi;
use common::reference::{self, Rig, State};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// The default config's rig (`firmware-config/default.toml`).
const WHEELBASE: f64 = 2.80;
const CONFIG_HITCH_OFFSET: f64 = 1.05;
const CONFIG_TRAILER_LENGTH: f64 = 2.5;
const TRACK: f64 = 1.60;

/// One scenario on the default config.
struct Scenario<'a> {
    hitch0_deg: f64,
    hitch_noise_deg: f64,
    seed: u64,
    steer_rate: f64,
    plant: &'a str,
    extra: &'a str,
    /// (duration s, speed m/s, road-wheel deg)
    segments: &'a [(f64, f64, f64)],
}

impl Default for Scenario<'_> {
    fn default() -> Self {
        Self {
            hitch0_deg: 0.0,
            hitch_noise_deg: 0.0,
            seed: 1,
            steer_rate: 40.0,
            plant: "",
            extra: "",
            segments: &[],
        }
    }
}

impl Scenario<'_> {
    fn text(&self) -> String {
        let config = bi::manifest("firmware-config/default.toml");
        let mut t = format!(
            "config = {:?}\ndescription = \"sim_plant\"\nsteer_rate_deg_s = {:?}\n\
             [start]\nhitch_deg = {:?}\n[noise]\nhitch_deg = {:?}\nseed = {}\n",
            bi::s(&config),
            self.steer_rate,
            self.hitch0_deg,
            self.hitch_noise_deg,
            self.seed
        );
        if !self.plant.is_empty() {
            t.push_str(&format!("[plant]\n{}\n", self.plant));
        }
        for (d, v, s) in self.segments {
            t.push_str(&format!(
                "[[segment]]\nduration_s = {d:?}\nspeed_mps = {v:?}\nsteer_deg = {s:?}\n"
            ));
        }
        t.push_str(self.extra);
        t
    }

    /// `sim` into a temporary folder: the decoded log and the truth.
    fn run(&self) -> Drive {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.toml");
        std::fs::write(&path, self.text()).unwrap();
        let log = dir.path().join("x.log");
        let run = bi::bin(&["sim", bi::s(&path), "--out", bi::s(&log)]);
        assert_eq!(run.code, Some(0), "{}", run.stderr);
        Drive::read(&log)
    }
}

/// A weave of `n` half-periods of `half_s` at `speed`, ±`amp` deg.
fn weave(n: usize, half_s: f64, speed: f64, amp: f64) -> Vec<(f64, f64, f64)> {
    (0..n)
        .map(|i| (half_s, speed, if i % 2 == 0 { amp } else { -amp }))
        .collect()
}

/// A frame of the log: time since the drive's start, id, payload.
struct Frame {
    time_s: f64,
    id: u32,
    data: Vec<u8>,
}

/// The ground truth, by column name.
struct Truth {
    columns: HashMap<String, usize>,
    rows: Vec<Vec<f64>>,
}

impl Truth {
    fn col(&self, name: &str) -> usize {
        *self
            .columns
            .get(name)
            .unwrap_or_else(|| panic!("no column {name} in {:?}", self.columns))
    }
    /// Column `name` at the sample of `time_s` (10 ms samples from 0).
    fn at(&self, name: &str, time_s: f64) -> f64 {
        let i = (time_s / 0.01).round() as usize;
        let row = &self.rows[i];
        assert!((row[0] - time_s).abs() < 0.006, "{time_s} vs {}", row[0]);
        row[self.col(name)]
    }
}

struct Drive {
    frames: Vec<Frame>,
    truth: Truth,
    log_bytes: Vec<u8>,
    truth_text: String,
}

/// The log's epoch (`sim::EPOCH_NS`): 2025-12-06 05:46:40 UTC.
const EPOCH_S: i64 = 1_765_000_000;

impl Drive {
    fn read(log: &Path) -> Drive {
        let log_bytes = std::fs::read(log).unwrap();
        let text = String::from_utf8(log_bytes.clone()).unwrap();
        let frames = text
            .lines()
            .map(|line| {
                // (1765000000.010000) can0 18FF2A42#F500FFEF00000000
                let (stamp, rest) = line[1..].split_once(") ").unwrap();
                let (secs, micros) = stamp.split_once('.').unwrap();
                let time_s = (secs.parse::<i64>().unwrap() - EPOCH_S) as f64
                    + micros.parse::<f64>().unwrap() * 1e-6;
                let (id, hex) = rest.split_once(' ').unwrap().1.split_once('#').unwrap();
                let data = (0..hex.len() / 2)
                    .map(|i| u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).unwrap())
                    .collect();
                Frame {
                    time_s,
                    id: u32::from_str_radix(id, 16).unwrap(),
                    data,
                }
            })
            .collect();
        let truth_path = log.with_extension("truth.csv");
        let truth_text = std::fs::read_to_string(truth_path).unwrap();
        let mut lines = truth_text.lines();
        let columns = lines
            .next()
            .unwrap()
            .split(',')
            .enumerate()
            .map(|(i, c)| (c.to_owned(), i))
            .collect();
        let rows = lines
            .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
            .collect();
        Drive {
            frames,
            truth: Truth { columns, rows },
            log_bytes,
            truth_text,
        }
    }

    /// HITCH_ANGLE (0x18FF2A42): HitchAngle is `23|16@0-` (Motorola, start
    /// bit 23 = the MSB of byte 2: bytes 2-3 big-endian, signed), 0.01 deg.
    fn hitch_readings(&self) -> Vec<(f64, f64)> {
        self.frames
            .iter()
            .filter(|f| f.id == 0x18FF_2A42)
            .map(|f| {
                let raw = i16::from_be_bytes([f.data[2], f.data[3]]);
                (f.time_s, f64::from(raw) * 0.01)
            })
            .collect()
    }

    /// WHEEL_SPEEDS (0x1A0): WheelSpeedRL `40|12@1+`, RR `52|12@1+`
    /// (Intel), 0.01 m/s: their mean.
    fn rear_wheel_speeds(&self) -> Vec<(f64, f64)> {
        self.frames
            .iter()
            .filter(|f| f.id == 0x1A0)
            .map(|f| {
                let bits = u64::from_le_bytes(f.data[..8].try_into().unwrap());
                let rl = (bits >> 40) & 0xFFF;
                let rr = (bits >> 52) & 0xFFF;
                (f.time_s, (rl + rr) as f64 * 0.01 / 2.0)
            })
            .collect()
    }

    /// SAS_STEERING (0x110): SteeringWheelAngle `16|16@1-` (Intel,
    /// signed), 0.1 deg.
    fn steering_wheel(&self) -> Vec<(f64, f64)> {
        self.frames
            .iter()
            .filter(|f| f.id == 0x110)
            .map(|f| {
                let raw = i16::from_le_bytes([f.data[2], f.data[3]]);
                (f.time_s, f64::from(raw) * 0.1)
            })
            .collect()
    }

    /// The true hitch angle at `time_s`.
    fn true_hitch(&self, time_s: f64) -> f64 {
        self.truth.at("hitch_deg", time_s)
    }
}

fn mean_sd(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt())
}

/// Half the DBC step of the hitch angle, with float slack.
const HITCH_LSB_HALF: f64 = 0.005 + 1e-9;

#[test]
fn a_sensor_offset_shifts_the_reading_by_it_plus_noise() {
    let segs = weave(6, 2.0, 1.5, 10.0);
    let d = Scenario {
        hitch_noise_deg: 0.1,
        seed: 5,
        plant: "hitch_offset_deg = 1.5",
        segments: &segs,
        ..Default::default()
    }
    .run();
    let diffs: Vec<f64> = d
        .hitch_readings()
        .iter()
        .map(|(t, r)| r - d.true_hitch(*t))
        .collect();
    let (mean, sd) = mean_sd(&diffs);
    println!(
        "offset 1.5: reading - truth over {} frames: mean {mean:.4} deg, sd {sd:.4} deg",
        diffs.len()
    );
    // sd of the mean 0.1/sqrt(600) = 0.004; the DBC step adds 0.003 of sd.
    assert!((mean - 1.5).abs() < 0.02, "{mean}");
    assert!((sd - 0.1).abs() < 0.015, "{sd}");
    // The truth moves: the offset is not hidden by a still hitch.
    let range = d
        .truth
        .rows
        .iter()
        .map(|r| r[d.truth.col("hitch_deg")])
        .fold((f64::MAX, f64::MIN), |(lo, hi), v| (lo.min(v), hi.max(v)));
    assert!(range.1 - range.0 > 10.0, "{range:?}");
}

#[test]
fn latency_reads_the_truth_of_that_long_ago() {
    let segs = weave(6, 2.0, 2.0, 12.0);
    let d = Scenario {
        plant: "hitch_latency_ms = 120",
        segments: &segs,
        ..Default::default()
    }
    .run();
    let (mut late, mut now) = (0.0_f64, 0.0_f64);
    for (t, r) in d.hitch_readings() {
        let delayed = d.true_hitch((t - 0.12).max(0.0));
        late = late.max((r - delayed).abs());
        now = now.max((r - d.true_hitch(t)).abs());
    }
    println!(
        "latency 120 ms: |reading - truth(t - 0.12 s)| <= {late:.4} deg; against truth(t): {now:.3} deg"
    );
    // The truth CSV rounds to 1e-4 deg, the DBC to 0.01 deg.
    assert!(late <= HITCH_LSB_HALF + 1e-4, "{late}");
    assert!(now > 0.5, "{now}");
}

#[test]
fn a_stuck_sensor_keeps_its_value_from_then_on() {
    let segs = weave(6, 2.0, 1.5, 10.0);
    let d = Scenario {
        hitch_noise_deg: 0.1,
        seed: 9,
        plant: "hitch_stuck_at_s = 5.0",
        segments: &segs,
        ..Default::default()
    }
    .run();
    let readings = d.hitch_readings();
    let (before, after): (Vec<_>, Vec<_>) =
        readings.into_iter().partition(|&(t, _)| t < 5.0 - 1e-9);
    let frozen = after[0].1;
    assert!(after.iter().all(|(_, r)| *r == frozen), "not frozen");
    // Before: the truth plus noise of sd 0.1 (5 sd).
    let worst = before
        .iter()
        .map(|(t, r)| (r - d.true_hitch(*t)).abs())
        .fold(0.0, f64::max);
    assert!(worst < 0.5, "{worst}");
    assert!((frozen - d.true_hitch(after[0].0)).abs() < 0.5);
    let moved = after
        .iter()
        .map(|(t, _)| (d.true_hitch(*t) - frozen).abs())
        .fold(0.0, f64::max);
    println!(
        "stuck at 5 s: {} frames at {frozen} deg while the truth moved up to {moved:.2} deg away",
        after.len()
    );
    assert!(moved > 5.0, "{moved}");
}

#[test]
fn a_wrong_sign_and_a_wrong_scale_multiply_the_truth() {
    let segs = weave(4, 2.0, 1.5, 10.0);
    for scale in [-1.0, 1.5] {
        let plant = format!("hitch_scale = {scale:?}");
        let d = Scenario {
            plant: &plant,
            segments: &segs,
            ..Default::default()
        }
        .run();
        let worst = d
            .hitch_readings()
            .iter()
            .map(|(t, r)| (r - scale * d.true_hitch(*t)).abs())
            .fold(0.0, f64::max);
        println!("scale {scale}: |reading - scale * truth| <= {worst:.4} deg");
        assert!(worst <= HITCH_LSB_HALF + 1e-4 * scale.abs(), "{worst}");
    }
}

#[test]
fn quantization_rounds_the_reading_to_its_step() {
    let segs = weave(4, 2.0, 1.5, 10.0);
    let d = Scenario {
        plant: "hitch_quantization_deg = 0.5",
        segments: &segs,
        ..Default::default()
    }
    .run();
    let readings = d.hitch_readings();
    for (t, r) in &readings {
        let steps = r / 0.5;
        assert!((steps - steps.round()).abs() < 1e-6, "{r} at {t}");
        assert!((r - d.true_hitch(*t)).abs() <= 0.25 + 1e-4, "{r} at {t}");
    }
    let distinct: std::collections::BTreeSet<i64> = readings
        .iter()
        .map(|(_, r)| (r * 2.0).round() as i64)
        .collect();
    println!("quantization 0.5 deg: {} distinct values", distinct.len());
    assert!(distinct.len() > 20);
}

#[test]
fn a_bias_step_adds_its_size_from_its_time_on() {
    let segs = weave(6, 2.0, 1.5, 10.0);
    let d = Scenario {
        hitch_noise_deg: 0.1,
        seed: 11,
        plant: "hitch_bias_step_deg = 3.0\nhitch_bias_step_at_s = 6.0",
        segments: &segs,
        ..Default::default()
    }
    .run();
    let (mut before, mut after) = (Vec::new(), Vec::new());
    for (t, r) in d.hitch_readings() {
        let diff = r - d.true_hitch(t);
        if t < 6.0 - 1e-9 {
            &mut before
        } else {
            &mut after
        }
        .push(diff);
    }
    let (b, _) = mean_sd(&before);
    let (a, _) = mean_sd(&after);
    println!("bias step 3 deg at 6 s: reading - truth {b:.4} before, {a:.4} after");
    assert!(b.abs() < 0.03, "{b}");
    assert!((a - 3.0).abs() < 0.03, "{a}");
}

#[test]
fn a_wheel_speed_scale_scales_the_reported_speed() {
    // Straight at 2 m/s: both rear wheels roll at the axle's speed.
    let d = Scenario {
        plant: "wheel_speed_scale = 1.04",
        segments: &[(0.5, 0.0, 0.0), (5.0, 2.0, 0.0)],
        ..Default::default()
    }
    .run();
    let ratios: Vec<f64> = d
        .rear_wheel_speeds()
        .iter()
        .filter(|(t, _)| *t > 0.6)
        .map(|(t, w)| w / d.truth.at("speed_mps", *t).abs())
        .collect();
    let (mean, _) = mean_sd(&ratios);
    let worst = ratios.iter().map(|r| (r - 1.04).abs()).fold(0.0, f64::max);
    println!("wheel_speed_scale 1.04: reported / true {mean:.5}, worst off {worst:.5}");
    // 2.08 m/s at 0.01 m/s per bit: within half a bit, 0.0025 of 2 m/s.
    assert!(worst <= 0.0025 + 1e-9, "{worst}");
    // Turning, the mean of the rear wheels is still the axle's speed.
    let d = Scenario {
        plant: "wheel_speed_scale = 0.95",
        segments: &[(0.5, 0.0, 20.0), (5.0, -1.5, 20.0)],
        ..Default::default()
    }
    .run();
    for (t, w) in d.rear_wheel_speeds().iter().filter(|(t, _)| *t > 0.6) {
        let v = d.truth.at("speed_mps", *t).abs();
        if v == 0.0 {
            // Collided (the rig stops at the mechanical limit).
            continue;
        }
        let yaw_side = v * 20_f64.to_radians().tan() / WHEELBASE * TRACK / 2.0;
        assert!(yaw_side < v);
        assert!((w - 0.95 * v).abs() <= 0.005 + 1e-9, "{w} vs {v} at {t}");
    }
}

/// The steering table of the default config, steering wheel from road
/// wheel (left turns; it is odd).
fn steering_wheel_from_road_wheel(road_deg: f64) -> f64 {
    let table = [
        (0.0, 0.0),
        (90.0, 6.0),
        (180.0, 12.3),
        (270.0, 18.9),
        (360.0, 25.6),
        (450.0, 31.8),
        (480.0, 33.5),
    ];
    let a = road_deg.abs();
    for w in table.windows(2) {
        let ((s0, r0), (s1, r1)) = (w[0], w[1]);
        if a <= r1 {
            return (s0 + (a - r0) / (r1 - r0) * (s1 - s0)).copysign(road_deg);
        }
    }
    panic!("{road_deg} beyond the table");
}

#[test]
fn the_road_wheels_lag_the_commanded_angle_the_sensor_reports() {
    let tau = 0.3;
    let d = Scenario {
        plant: "steering_lag_ms = 300",
        segments: &[(1.0, 1.0, 0.0), (3.0, 1.0, 10.0), (3.0, 1.0, -5.0)],
        ..Default::default()
    }
    .run();
    let t = &d.truth;
    let (cmd, act) = (t.col("commanded_road_wheel_deg"), t.col("road_wheel_deg"));
    // The commanded angle ramps at 40 deg/s to each segment's; the true one
    // follows d(act)/dt = (cmd - act) / tau, integrated here at 0.1 ms with
    // the commanded angle interpolated between samples.
    let mut a = t.rows[0][act];
    let mut worst = 0.0_f64;
    for w in t.rows.windows(2) {
        let (c0, c1) = (w[0][cmd], w[1][cmd]);
        for k in 0..100 {
            let c = c0 + (c1 - c0) * (k as f64 + 0.5) / 100.0;
            a += (c - a) / tau * 1e-4;
        }
        worst = worst.max((a - w[1][act]).abs());
    }
    println!(
        "steering lag 300 ms: true road wheel within {worst:.4} deg of an independent first-order lag"
    );
    // The simulator holds each 1 ms step's command (a lead of half a step
    // on the 40 deg/s ramps: 0.02 deg); a lag of 330 ms instead would be
    // 0.3 deg off.
    assert!(worst < 0.03, "{worst}");
    // At 1.25 s the command has reached 10 deg; the wheels have not.
    assert!((t.at("commanded_road_wheel_deg", 1.25) - 10.0).abs() < 1e-3);
    assert!(t.at("road_wheel_deg", 1.25) < 6.0);
    // The steering-wheel sensor reports the commanded angle.
    for (time, swa) in d.steering_wheel() {
        let want = steering_wheel_from_road_wheel(t.at("commanded_road_wheel_deg", time));
        assert!(
            (swa - want).abs() <= 0.05 + 0.02,
            "{swa} vs {want} at {time}"
        );
    }
}

/// Integrates the reference rig from `start` over the truth's samples from
/// `from_s` to `to_s` with the controls held (`speed`, `steer_deg`); the
/// largest differences of hitch angle (deg) and trailer axle (m) from the
/// truth's columns.
fn against_reference(
    d: &Drive,
    rig: &Rig,
    start: State,
    from_s: f64,
    to_s: f64,
    speed: f64,
    steer_deg: f64,
) -> (f64, f64) {
    let mut s = start;
    let (mut hitch, mut axle) = (0.0_f64, 0.0_f64);
    let mut t = from_s;
    while t < to_s - 1e-9 {
        s = reference::drive(rig, s, speed, steer_deg.to_radians(), 0.1, 1e-4);
        t += 0.1;
        let phi = s.hitch_angle(rig).to_degrees();
        hitch = hitch.max((phi - d.truth.at("hitch_deg", t)).abs());
        let (x, y) = (d.truth.at("trailer_x_m", t), d.truth.at("trailer_y_m", t));
        axle = axle.max((s.0[3] - x).hypot(s.0[4] - y));
    }
    (hitch, axle)
}

#[test]
fn the_true_trailer_is_the_plants_not_the_configs() {
    // One segment, steering from t = 0: the controls are constant.
    let d = Scenario {
        hitch0_deg: 2.0,
        plant: "trailer_length_m = 4.0\nhitch_offset_m = 0.7",
        segments: &[(10.0, -1.0, 4.0)],
        ..Default::default()
    }
    .run();
    let plant = Rig {
        wheelbase: WHEELBASE,
        hitch_offset: 0.7,
        trailer_length: 4.0,
    };
    let config = Rig {
        wheelbase: WHEELBASE,
        hitch_offset: CONFIG_HITCH_OFFSET,
        trailer_length: CONFIG_TRAILER_LENGTH,
    };
    let start = |rig: &Rig| State::start(rig, 2_f64.to_radians());
    let (h_plant, a_plant) = against_reference(&d, &plant, start(&plant), 0.0, 10.0, -1.0, 4.0);
    let (h_config, _) = against_reference(&d, &config, start(&config), 0.0, 10.0, -1.0, 4.0);
    println!(
        "true trailer 4.0 m / 0.7 m: truth vs reference rig with the plant's geometry {h_plant:.5} deg, \
         trailer axle {a_plant:.5} m; with the config's {h_config:.2} deg"
    );
    assert!(h_plant < 1e-3, "{h_plant}");
    assert!(a_plant < 1e-3, "{a_plant}");
    assert!(h_config > 2.0, "{h_config}");
    for row in &d.truth.rows {
        assert_eq!(row[d.truth.col("true_trailer_length_m")], 4.0);
        assert_eq!(row[d.truth.col("true_hitch_offset_m")], 0.7);
    }
}

#[test]
fn a_trailer_swap_changes_the_true_geometry_and_drops_the_hitch_frames() {
    let d = Scenario {
        hitch0_deg: 1.0,
        segments: &[(12.0, 1.0, 6.0)],
        extra: "[[trailer_swap]]\nat_s = 5.0\ntrailer_length_m = 4.0\nhitch_offset_m = 0.8\n\
                hitch_deg = 3.0\ndisconnect_s = 2.0\n",
        ..Default::default()
    }
    .run();
    let t = &d.truth;
    let (len, off) = (t.col("true_trailer_length_m"), t.col("true_hitch_offset_m"));
    for row in &t.rows {
        let (want_len, want_off) = if row[0] < 5.0 - 1e-9 {
            (2.5, 1.05)
        } else {
            (4.0, 0.8)
        };
        assert_eq!((row[len], row[off]), (want_len, want_off), "at {}", row[0]);
    }
    assert!((t.at("hitch_deg", 5.0) - 3.0).abs() < 1e-9);
    // The hitch frames stop for the 2 s of disconnect, the others do not.
    let hitch = d.hitch_readings();
    let gap: Vec<_> = hitch
        .iter()
        .filter(|(time, _)| *time >= 5.0 - 1e-9 && *time < 7.0 - 1e-9)
        .collect();
    assert!(gap.is_empty(), "{} hitch frames in the gap", gap.len());
    assert!(hitch.iter().any(|(time, _)| (*time - 7.0).abs() < 0.021));
    assert!(
        d.steering_wheel()
            .iter()
            .any(|(time, _)| *time > 5.5 && *time < 6.5)
    );
    // After the swap the truth is the new rig's, integrated independently
    // from the truth's pose at 5 s.
    let rig = Rig {
        wheelbase: WHEELBASE,
        hitch_offset: 0.8,
        trailer_length: 4.0,
    };
    let start = State([
        t.at("rear_x_m", 5.0),
        t.at("rear_y_m", 5.0),
        t.at("vehicle_yaw_deg", 5.0).to_radians(),
        t.at("trailer_x_m", 5.0),
        t.at("trailer_y_m", 5.0),
    ]);
    let (h, a) = against_reference(&d, &rig, start, 5.0, 12.0, 1.0, 6.0);
    println!("trailer swap at 5 s: the new rig's reference within {h:.5} deg and {a:.5} m");
    // The start is read from the CSV's 4 decimals.
    assert!(h < 5e-3, "{h}");
    assert!(a < 5e-3, "{a}");
}

#[test]
fn without_a_plant_every_shipped_drive_regenerates_byte_for_byte() {
    let dir = tempfile::tempdir().unwrap();
    for drive in [
        "park-fig11",
        "park-fig12",
        "jackknife",
        "faults",
        "semi-reverse",
    ] {
        let log = dir.path().join(format!("{drive}.log"));
        let run = bi::bin(&["sim", &format!("drives/{drive}.toml"), "--out", bi::s(&log)]);
        assert_eq!(run.code, Some(0), "{}", run.stderr);
        let d = Drive::read(&log);
        assert!(
            d.log_bytes == std::fs::read(bi::manifest(&format!("drives/{drive}.log"))).unwrap(),
            "{drive}.log differs"
        );
        assert!(
            d.truth_text
                == std::fs::read_to_string(bi::manifest(&format!("drives/{drive}.truth.csv")))
                    .unwrap(),
            "{drive}.truth.csv differs"
        );
    }
}

/// The shipped plant drives: what each shows, from its own files.
#[test]
fn the_plant_drives_show_what_they_say() {
    let drive = |name: &str| Drive::read(&bi::manifest(&format!("drives/{name}.log")));
    let travel = |d: &Drive, from: f64, to: f64, reverse: Option<bool>| {
        let v = d.truth.col("speed_mps");
        d.truth
            .rows
            .iter()
            .filter(|r| r[0] >= from && r[0] < to)
            .filter(|r| reverse.is_none_or(|rev| (r[v] < 0.0) == rev))
            .map(|r| r[v].abs() * 0.01)
            .sum::<f64>()
    };
    // Learning from scratch: the config's 2.5 m against the true 3.5 m
    // (29 % off), 1.5 deg of offset; 50 m of steering, then 100 m straight.
    let d = drive("learn-from-scratch");
    assert!(
        d.truth
            .rows
            .iter()
            .all(|r| r[d.truth.col("true_trailer_length_m")] == 3.5)
    );
    let rw = d.truth.col("road_wheel_deg");
    let straight_from = d
        .truth
        .rows
        .iter()
        .rev()
        .find(|r| r[rw].abs() > 1.0)
        .unwrap()[0];
    let steering = travel(&d, 0.0, straight_from, None);
    let reversing = travel(&d, 0.0, straight_from, Some(true));
    let straight = travel(&d, straight_from, 1e9, None);
    let offset: Vec<f64> = d
        .hitch_readings()
        .iter()
        .map(|(t, r)| r - d.true_hitch(*t))
        .collect();
    let (mean, _) = mean_sd(&offset);
    println!(
        "learn-from-scratch: {steering:.1} m with steering ({reversing:.1} m reversing), \
         then {straight:.1} m with |road wheel| <= 1 deg; reading - truth {mean:.3} deg"
    );
    assert!(steering >= 50.0 && reversing >= 10.0 && straight >= 95.0);
    assert!((mean - 1.5).abs() < 0.02, "{mean}");
    // Stuck from 12 s, with travel and steering either side.
    let d = drive("hitch-stuck");
    let after: Vec<f64> = d
        .hitch_readings()
        .iter()
        .filter(|(t, _)| *t >= 12.0)
        .map(|(_, r)| *r)
        .collect();
    assert!(after.iter().all(|r| *r == after[0]));
    assert!(travel(&d, 0.0, 12.0, None) > 2.0 * CONFIG_TRAILER_LENGTH * 2.0);
    assert!(travel(&d, 12.0, 1e9, None) > 2.0 * CONFIG_TRAILER_LENGTH * 2.0);
    // A 3 deg bias step at 12 s.
    let d = drive("hitch-bias-step");
    let (mut before, mut after) = (Vec::new(), Vec::new());
    for (t, r) in d.hitch_readings() {
        if t < 12.0 { &mut before } else { &mut after }.push(r - d.true_hitch(t));
    }
    let (b, a) = (mean_sd(&before).0, mean_sd(&after).0);
    println!("hitch-bias-step: reading - truth {b:.3} deg before 12 s, {a:.3} after");
    assert!(b.abs() < 0.03 && (a - 3.0).abs() < 0.03);
    assert!(travel(&d, 12.0, 1e9, None) > 3.0 * CONFIG_TRAILER_LENGTH * 2.0);
    // Wrong sign and wrong scale, with reversing.
    for (name, scale) in [("hitch-wrong-sign", -1.0), ("hitch-wrong-scale", 1.5)] {
        let d = drive(name);
        let worst = d
            .hitch_readings()
            .iter()
            .map(|(t, r)| (r - scale * d.true_hitch(*t)).abs())
            .fold(0.0, f64::max);
        // Noise of sd 0.1 deg: 5 sd.
        assert!(worst < 0.5, "{name}: {worst}");
        assert!(travel(&d, 0.0, 1e9, Some(true)) > 5.0, "{name}");
    }
    // The swap: two geometries, a gap in the hitch frames.
    let d = drive("trailer-swap");
    let lengths: std::collections::BTreeSet<u64> = d
        .truth
        .rows
        .iter()
        .map(|r| (r[d.truth.col("true_trailer_length_m")] * 1000.0) as u64)
        .collect();
    assert_eq!(lengths.into_iter().collect::<Vec<_>>(), [2500, 4000]);
    let hitch = d.hitch_readings();
    let longest_gap = hitch
        .windows(2)
        .map(|w| w[1].0 - w[0].0)
        .fold(0.0, f64::max);
    assert!(longest_gap > 2.9, "{longest_gap}");
}

/// `[plant]` keys are checked like every other scenario key.
#[test]
fn plant_keys_out_of_range_or_unknown_are_refused_naming_them() {
    let dir = tempfile::tempdir().unwrap();
    let segs = [(1.0, 1.0, 0.0)];
    for (plant, extra, message) in [
        (
            "hitch_scale = 5.0",
            "",
            "plant.hitch_scale = 5: expected a number in -3..=3",
        ),
        (
            "hitch_scale = 0.0",
            "",
            "plant.hitch_scale = 0: expected at least 0.1 in magnitude",
        ),
        (
            "trailer_length_m = 0.1",
            "",
            "plant.trailer_length_m = 0.1: expected a number in 0.5..=20 m",
        ),
        (
            "hitch_offset_m = -2.9",
            "",
            "plant.hitch_offset_m = -2.9: expected a hitch behind the front axle",
        ),
        (
            "hitch_latency_ms = 5000",
            "",
            "plant.hitch_latency_ms = 5000: expected a number in 0..=1000 ms",
        ),
        (
            "wheel_speed_scale = 2.0",
            "",
            "plant.wheel_speed_scale = 2: expected a number in 0.5..=1.5",
        ),
        (
            "hitch_bias_step_deg = 3.0",
            "",
            "plant.hitch_bias_step_deg: expected plant.hitch_bias_step_at_s with it",
        ),
        (
            "hitch_ofset_deg = 1.0",
            "",
            "unknown field `hitch_ofset_deg`",
        ),
        (
            "",
            "[[trailer_swap]]\nat_s = 5.0\ntrailer_length_m = 4.0\nhitch_offset_m = 1.0\n",
            "trailer_swap[0].at_s = 5: expected a number in 0..=1 s",
        ),
    ] {
        let path: PathBuf = dir.path().join("s.toml");
        let text = Scenario {
            plant,
            extra,
            segments: &segs,
            ..Default::default()
        }
        .text();
        std::fs::write(&path, text).unwrap();
        let run = bi::bin(&["sim", bi::s(&path)]);
        assert_eq!(run.code, Some(2), "{plant}: {}", run.stderr);
        assert!(
            run.first_line().contains(message),
            "{message:?} not in {}",
            run.stderr
        );
    }
}

/// Bisection of `f` on `[lo, hi]`, where it changes sign.
fn bisect(f: impl Fn(f64) -> f64, mut lo: f64, mut hi: f64) -> f64 {
    assert!(f(lo) * f(hi) <= 0.0, "no sign change");
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if f(lo) * f(mid) <= 0.0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    0.5 * (lo + hi)
}

#[test]
fn side_slip_moves_the_steady_circle_where_slipping_axles_put_it() {
    let (v, delta, k_deg) = (4.0_f64, 12.0_f64.to_radians(), 1.0_f64);
    let segs = [(40.0, v, 12.0)];
    let d = Scenario {
        plant: "side_slip_deg_per_mps2 = 1.0",
        segments: &segs,
        ..Default::default()
    }
    .run();
    // Steady state on a circle, from each axle's slip (k times its lateral
    // acceleration, outward) in the vehicle frame: the yaw rate solves
    // w = v (tan(delta - s) + tan(s)) / L with s = k v w; the trailer turns
    // at the same rate where its axle's lateral velocity, w_H - L_T w, is
    // -|u_H| tan(k u_H w).
    let steady = |k: f64| {
        let w = bisect(
            |w| v * ((delta - k * v * w).tan() + (k * v * w).tan()) / WHEELBASE - w,
            0.0,
            2.0 * v * delta.tan() / WHEELBASE,
        );
        let w_rear = -v * (k * v * w).tan();
        let lateral = w_rear - CONFIG_HITCH_OFFSET * w;
        let phi = bisect(
            |phi: f64| {
                let u = v * phi.cos() - lateral * phi.sin();
                let wh = v * phi.sin() + lateral * phi.cos();
                (wh + u.abs() * (k * u * w).tan()) / CONFIG_TRAILER_LENGTH - w
            },
            0.0,
            80_f64.to_radians(),
        );
        (w, phi.to_degrees())
    };
    let (w, phi) = steady(k_deg.to_radians());
    let (w0, phi0) = steady(0.0);
    let end = 40.0;
    let got = d.true_hitch(end);
    let yaw_rate =
        (d.truth.at("vehicle_yaw_deg", end) - d.truth.at("vehicle_yaw_deg", end - 10.0)) / 10.0;
    println!(
        "side slip 1 deg per m/s^2 at 4 m/s, 12 deg: hitch {got:.4} deg (steady state {phi:.4}, \
         without slip {phi0:.4}); yaw rate {yaw_rate:.4} deg/s ({:.4}, without slip {:.4})",
        w.to_degrees(),
        w0.to_degrees()
    );
    assert!((got - phi).abs() < 0.005, "{got} vs {phi}");
    assert!((yaw_rate - w.to_degrees()).abs() < 0.002, "{yaw_rate}");
    // Ten times the tolerance above: the slip is what the plant followed.
    assert!((phi - phi0).abs() > 0.05, "{phi} vs {phi0}");
    assert!((w - w0).to_degrees().abs() > 0.05);
}
