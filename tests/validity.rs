//! Nonsense that must not be reported as valid, through the binary as a user
//! meets it (`replay`, `predict --json`, `check`): a steering signal that
//! flips on alternate frames, inputs the advisor sets aside without a
//! reason, predictions past the mechanical hitch limit, and DBCs that two
//! readers would read two ways.
//!
//! The candump logs are written here frame by frame from the reference DBC's
//! layout (README: `dbc/reference.dbc`), with their own CRC code, not the
//! simulator's.

#![allow(clippy::unwrap_used)]

mod bad_input_support;
mod common;
use bad_input_support as bi;
use std::path::Path;

/// CRC-8 bit by bit: poly, init 0xFF, xorout 0xFF.
fn crc8(poly: u8, bytes: &[u8]) -> u8 {
    let mut crc = 0xFFu8;
    for &b in bytes {
        crc ^= b;
        for _ in 0..8 {
            crc = if crc & 0x80 != 0 {
                (crc << 1) ^ poly
            } else {
                crc << 1
            };
        }
    }
    crc ^ 0xFF
}

/// Byte 0: the CRC over the data id (low byte, high byte) then bytes 1..8.
fn seal(poly: u8, data_id: u16, mut b: [u8; 8]) -> [u8; 8] {
    let mut bytes = vec![(data_id & 0xFF) as u8, (data_id >> 8) as u8];
    bytes.extend_from_slice(&b[1..]);
    b[0] = crc8(poly, &bytes);
    b
}

const J1850: u8 = 0x1D;
const H2F: u8 = 0x2F;

/// One 10 ms step of the three input messages.
#[derive(Debug, Clone, Copy)]
struct Step {
    steering_wheel_deg: f64,
    /// All four wheels, m/s (magnitude).
    wheel_mps: f64,
    /// 0 P, 1 R, 2 N, 3 D.
    gear: u8,
    hitch_deg: f64,
}

/// A candump log of `steps`, 10 ms apart, in the reference DBC's layout.
fn candump(steps: &[Step]) -> String {
    let mut log = String::new();
    for (n, s) in steps.iter().enumerate() {
        let t = 1_765_000_000.0 + n as f64 * 0.01;
        let counter = (n % 15) as u8;
        // SAS_STEERING: angle i16 LE in bytes 2-3 (0.1 deg), rate 0.
        let mut sas = [0u8; 8];
        sas[1] = counter;
        let angle = ((s.steering_wheel_deg * 10.0).round() as i16).to_le_bytes();
        sas[2..4].copy_from_slice(&angle);
        // WHEEL_SPEEDS: gear in byte 1's high nibble, four 12-bit speeds
        // (0.01 m/s) LSB-first from bit 16.
        let mut wheels = [0u8; 8];
        wheels[1] = counter | (s.gear << 4);
        let raw = u64::from((s.wheel_mps * 100.0).round() as u16 & 0xFFF);
        let packed = raw | raw << 12 | raw << 24 | raw << 36;
        wheels[2..8].copy_from_slice(&packed.to_le_bytes()[..6]);
        // HITCH_ANGLE (Motorola): angle i16 BE in bytes 2-3 (0.01 deg),
        // status 0 (OK).
        let mut hitch = [0u8; 8];
        hitch[1] = counter;
        let angle = ((s.hitch_deg * 100.0).round() as i16).to_be_bytes();
        hitch[2..4].copy_from_slice(&angle);
        for (id, bytes) in [
            ("110", seal(J1850, 0x0101, sas)),
            ("1A0", seal(J1850, 0x0102, wheels)),
            ("18FF2A42", seal(H2F, 0x0103, hitch)),
        ] {
            let hex: String = bytes.iter().map(|b| format!("{b:02X}")).collect();
            log.push_str(&format!("({t:.6}) can0 {id}#{hex}\n"));
        }
    }
    log
}

/// A review of `log`: advisory.csv as rows of named fields, and
/// summary.json.
struct Review {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
    summary: serde_json::Value,
}

impl Review {
    fn column(&self, name: &str) -> usize {
        self.header
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("advisory.csv has no column {name}: {:?}", self.header))
    }

    /// `(time_s, value)` of column `name` in every row.
    fn values(&self, name: &str) -> Vec<(f64, String)> {
        let (t, c) = (self.column("time_s"), self.column(name));
        self.rows
            .iter()
            .map(|r| (r[t].parse().unwrap(), r[c].clone()))
            .collect()
    }
}

fn replay(dir: &Path, log: &str) -> Review {
    let log_path = dir.join("drive.log");
    std::fs::write(&log_path, log).unwrap();
    let out = dir.join("review");
    let run = bi::bin(&[
        "replay",
        bi::s(&log_path),
        "--config",
        bi::s(&bi::manifest("firmware-config/default.toml")),
        "--out",
        bi::s(&out),
        "--no-render",
    ]);
    assert_eq!(run.code, Some(0), "{}", run.stderr);
    let csv = std::fs::read_to_string(out.join("advisory.csv")).unwrap();
    let mut lines = csv.lines();
    let header = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_owned)
        .collect();
    let rows = lines
        .map(|l| l.split(',').map(str::to_owned).collect())
        .collect();
    let summary =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    Review {
        header,
        rows,
        summary,
    }
}

fn steady(frames: usize, step: Step) -> Vec<Step> {
    vec![step; frames]
}

const REVERSING: Step = Step {
    steering_wheel_deg: 0.0,
    wheel_mps: 0.5,
    gear: 1,
    hitch_deg: 5.0,
};

#[test]
fn a_steering_signal_flipping_every_frame_is_invalid_and_its_refusals_counted() {
    // +400 deg, -400 deg, +400 deg, ... every 10 ms: 80 000 deg/s between
    // frames, where a hand reaches about 1000 deg/s. Every other frame
    // matches the last accepted value, so it passes the rate check.
    let frames = 200;
    let steps: Vec<Step> = (0..frames)
        .map(|n| Step {
            steering_wheel_deg: if n % 2 == 0 { 400.0 } else { -400.0 },
            ..REVERSING
        })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let review = replay(dir.path(), &candump(&steps));
    let valid = review.values("valid_steering");
    let invalid = review.values("invalid");
    println!("{:?}\n{:?}", valid[10], invalid[10]);
    println!("rejected_frames: {}", review.summary["rejected_frames"]);
    let late: Vec<_> = valid.iter().filter(|(t, _)| *t >= 0.1).collect();
    assert!(late.len() > 80, "{} cycles", late.len());
    for (t, v) in &late {
        assert_eq!(v, "0", "steering valid at {t} s");
    }
    for (t, why) in invalid.iter().filter(|(t, _)| *t >= 0.1) {
        assert!(
            why.contains("steering_wheel_angle: mostly_implausible_rate"),
            "{t} s: {why:?}"
        );
    }
    // The first frame is accepted, every odd one refused: half of them.
    assert_eq!(
        review.summary["rejected_frames"]["implausible_rate"],
        frames / 2,
        "{}",
        review.summary
    );
}

#[test]
fn a_steady_steering_signal_stays_valid() {
    // The same log with the steering held: no cycle invalid, nothing counted.
    let dir = tempfile::tempdir().unwrap();
    let review = replay(dir.path(), &candump(&steady(200, REVERSING)));
    assert!(
        review
            .values("valid_steering")
            .iter()
            .all(|(_, v)| v == "1"),
        "{:?}",
        review.values("invalid")
    );
    assert_eq!(review.summary["rejected_frames"], serde_json::json!({}));
}

#[test]
fn a_speed_above_max_speed_is_invalid_with_a_reason() {
    // 40 m/s: inside the DBC's [0|40] and the decoder's range, above
    // prediction.max_speed_mps = 10 in default.toml.
    let text = std::fs::read_to_string(bi::manifest("firmware-config/default.toml")).unwrap();
    assert!(text.contains("max_speed_mps = 10.0"));
    let dir = tempfile::tempdir().unwrap();
    let steps = steady(
        100,
        Step {
            wheel_mps: 40.0,
            gear: 3,
            ..REVERSING
        },
    );
    let review = replay(dir.path(), &candump(&steps));
    let speed_valid = review.values("valid_wheel_speed");
    let invalid = review.values("invalid");
    println!("{:?}", invalid[5]);
    for ((t, v), (_, why)) in speed_valid.iter().zip(&invalid).skip(1) {
        assert_eq!(v, "0", "speed valid at {t} s");
        assert!(why.contains("speed: above_max_speed"), "{t} s: {why:?}");
    }
}

#[test]
fn park_while_rolling_is_invalid_with_a_reason() {
    let dir = tempfile::tempdir().unwrap();
    let steps = steady(
        100,
        Step {
            wheel_mps: 5.0,
            gear: 0,
            ..REVERSING
        },
    );
    let review = replay(dir.path(), &candump(&steps));
    let direction_valid = review.values("valid_direction");
    let invalid = review.values("invalid");
    println!("{:?}", invalid[5]);
    for ((t, v), (_, why)) in direction_valid.iter().zip(&invalid).skip(1) {
        assert_eq!(v, "0", "direction valid at {t} s");
        assert!(why.contains("direction: rolling_in_park"), "{t} s: {why:?}");
    }
    // Parked and standing still is a direction (stopped), with no reason.
    let review = replay(
        dir.path(),
        &candump(&steady(
            100,
            Step {
                wheel_mps: 0.0,
                gear: 0,
                ..REVERSING
            },
        )),
    );
    for ((t, v), (_, why)) in review
        .values("valid_direction")
        .iter()
        .zip(&review.values("invalid"))
        .skip(1)
    {
        assert_eq!(v, "1", "{t} s: {why:?}");
        assert!(why.is_empty(), "{t} s: {why:?}");
    }
}

fn mechanical_limit_deg() -> f64 {
    let text = std::fs::read_to_string(bi::manifest("firmware-config/default.toml")).unwrap();
    let line = text
        .lines()
        .find(|l| l.trim_start().starts_with("mechanical_hitch_limit_deg"))
        .unwrap();
    line.split(['=', '#'])
        .nth(1)
        .unwrap()
        .trim()
        .parse()
        .unwrap()
}

fn predict_json(args: &[&str]) -> serde_json::Value {
    let mut all = vec!["predict", "--json"];
    all.extend_from_slice(args);
    let run = bi::bin(&all);
    assert_eq!(run.code, Some(0), "{}", run.stderr);
    serde_json::from_str(&run.stdout).unwrap()
}

#[test]
fn a_prediction_past_the_mechanical_limit_is_capped_and_flagged() {
    let limit = mechanical_limit_deg();
    // Reversing 1 m straight from 60 deg: the independent no-slip model
    // folds the trailer past the limit (81.5 deg).
    let rig = common::reference::Rig {
        wheelbase: 2.8,
        hitch_offset: 1.05,
        trailer_length: 2.5,
    };
    let start = common::reference::State::start(&rig, 60f64.to_radians());
    let end = common::reference::drive(&rig, start, -1.0, 0.0, 1.0, 1e-4);
    let kinematic = end.hitch_angle(&rig).to_degrees();
    println!("kinematic hitch after: {kinematic:.1} deg, limit {limit} deg");
    assert!(kinematic > limit + 1.0, "{kinematic}");

    let p = predict_json(&["--hitch-deg", "60", "--steer-deg", "0"]);
    println!("{p}");
    assert_eq!(p["hitch_limit_reached"], true, "{p}");
    assert_eq!(p["hitch_after_deg"].as_f64().unwrap(), limit, "{p}");
    // Against the vehicle, the trailer turns with it: straight back, the
    // vehicle does not turn, so the trailer yaw changes by -(limit - 60).
    let heading = p["trailer_heading_change_deg"].as_f64().unwrap();
    assert!((heading + (limit - 60.0)).abs() < 1e-9, "{p}");

    // Within the limit nothing is capped.
    let p = predict_json(&["--hitch-deg", "5", "--steer-deg", "2"]);
    assert_eq!(p["hitch_limit_reached"], false, "{p}");
    assert_eq!(p["equilibrium_beyond_limit"], false, "{p}");
    assert!(p["equilibrium_hitch_deg"].is_number(), "{p}");
}

#[test]
fn an_equilibrium_past_the_mechanical_limit_is_null_and_flagged() {
    let limit = mechanical_limit_deg();
    // A 4 m trailer at full lock: tan(d)(L_T + L_H cos(phi)) = L sin(phi),
    // solved by bisection on (0, 90) deg, lies past the limit.
    let (l, lh, lt, d) = (2.8_f64, 1.05_f64, 4.0_f64, 33f64.to_radians());
    let f = |phi: f64| d.tan() * (lt + lh * phi.cos()) - l * phi.sin();
    let (mut lo, mut hi) = (0.0_f64, std::f64::consts::FRAC_PI_2);
    assert!(f(lo) > 0.0 && f(hi) < 0.0);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if f(mid) > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let equilibrium = lo.to_degrees();
    println!("equilibrium {equilibrium:.2} deg, limit {limit} deg");
    assert!(equilibrium > limit, "{equilibrium}");
    let p = predict_json(&[
        "--hitch-deg",
        "10",
        "--steer-deg",
        "33",
        "--trailer-length-m",
        "4.0",
    ]);
    println!("{p}");
    assert_eq!(p["equilibrium_beyond_limit"], true, "{p}");
    assert!(p["equilibrium_hitch_deg"].is_null(), "{p}");
}

#[test]
fn the_review_says_where_the_prediction_was_capped() {
    let limit = mechanical_limit_deg();
    // Reversing at 1 m/s, steering straight, the hitch at 60 deg.
    let steps = steady(
        100,
        Step {
            wheel_mps: 1.0,
            hitch_deg: 60.0,
            ..REVERSING
        },
    );
    let dir = tempfile::tempdir().unwrap();
    let review = replay(dir.path(), &candump(&steps));
    let after = review.values("hitch_after_deg");
    let flags = review.values("past_hitch_limit");
    let faults = review.values("sensor_fault");
    println!("{:?} {:?}", after[5], flags[5]);
    // A hitch angle that stays at 60° while the rig reverses straight
    // cannot be (eq. 5 moves it by about 20° per metre there): within a
    // second the sensor monitor finds it off the model (the residuals'
    // CUSUM, a bias step, or stuck once it has held a second), and from
    // then on the prediction is withdrawn. Until then it is capped.
    let mut capped = 0;
    for (((t, a), (_, flag)), (_, fault)) in after.iter().zip(&flags).zip(&faults).skip(1) {
        if fault.is_empty() {
            capped += 1;
            assert_eq!(a, &format!("{limit:.3}"), "{t} s");
            assert_eq!(flag, "hitch_after", "{t} s");
        } else {
            assert!(fault == "stuck" || fault == "bias_step", "{t} s: {fault}");
            assert!(a.is_empty() && flag.is_empty(), "{t} s: {a} {flag}");
        }
    }
    // 50 Hz: at least half a second capped, the fault within 1.2 s.
    assert!((25..=60).contains(&capped), "{capped} capped cycles");
    assert!(faults.last().is_some_and(|(_, f)| !f.is_empty()));
    // And nothing is flagged at 5 deg.
    let review = replay(dir.path(), &candump(&steady(100, REVERSING)));
    for (t, flag) in review.values("past_hitch_limit").iter().skip(1) {
        assert!(flag.is_empty(), "{t} s: {flag}");
    }
}

/// `check` of default.toml with its DBC replaced by the reference DBC with
/// `edits`; also the edited DBC's text.
fn check_dbc(edits: &[(&str, &str)]) -> (bi::Run, String) {
    let dir = tempfile::tempdir().unwrap();
    let mut dbc = std::fs::read_to_string(bi::manifest("dbc/reference.dbc")).unwrap();
    for (from, to) in edits {
        assert!(dbc.contains(from), "reference.dbc has no {from:?}");
        dbc = dbc.replacen(from, to, 1);
    }
    std::fs::write(dir.path().join("vehicle.dbc"), &dbc).unwrap();
    let text = std::fs::read_to_string(bi::manifest("firmware-config/default.toml")).unwrap();
    let dbc_line = text.lines().find(|l| l.starts_with("dbc =")).unwrap();
    let config = dir.path().join("rig.toml");
    std::fs::write(&config, text.replacen(dbc_line, "dbc = \"vehicle.dbc\"", 1)).unwrap();
    (bi::bin(&["check", "--config", bi::s(&config)]), dbc)
}

/// 1-based line of the first line of `text` starting with `start`.
fn line_of(text: &str, start: &str) -> usize {
    text.lines().position(|l| l.starts_with(start)).unwrap() + 1
}

const CLUSTER: &str = "BO_ 944 CLUSTER_INFO: 8 IC";

#[test]
fn a_dbc_with_two_messages_of_one_id_is_refused_naming_both() {
    let (run, dbc) = check_dbc(&[(
        CLUSTER,
        &format!(
            "BO_ 272 STEERING_COPY: 8 SAS\n SG_ Copy : 8|8@1+ (1,0) [0|255] \"\" TAD\n\n{CLUSTER}"
        ),
    )]);
    println!("{}", run.first_line());
    assert_eq!(run.code, Some(2), "{}", run.stderr);
    let (copy, first) = (
        line_of(&dbc, "BO_ 272 STEERING_COPY"),
        line_of(&dbc, "BO_ 272 SAS_STEERING"),
    );
    assert!(
        run.first_line().starts_with("error: ")
            && run.first_line().contains(&format!(
                "vehicle.dbc:{copy}: message STEERING_COPY has id 0x110 like message SAS_STEERING at line {first}; expected one message per id"
            )),
        "{}",
        run.stderr
    );
    assert_eq!(run.stderr.lines().count(), 1, "{}", run.stderr);
}

#[test]
fn a_dbc_with_two_messages_of_one_name_is_refused_naming_both() {
    let (run, dbc) = check_dbc(&[(
        CLUSTER,
        &format!(
            "BO_ 945 HITCH_ANGLE: 8 HAS\n SG_ Other : 8|8@1+ (1,0) [0|255] \"\" TAD\n\n{CLUSTER}"
        ),
    )]);
    println!("{}", run.first_line());
    assert_eq!(run.code, Some(2), "{}", run.stderr);
    let (second, first) = (
        line_of(&dbc, "BO_ 945 HITCH_ANGLE"),
        line_of(&dbc, "BO_ 2566859330 HITCH_ANGLE"),
    );
    assert!(
        run.first_line().contains(&format!(
            "vehicle.dbc:{second}: message HITCH_ANGLE (id 0x3B1) has the name of the message at line {first} (id 0x18FF2A42 (extended)); expected one message per name"
        )),
        "{}",
        run.stderr
    );
}

#[test]
fn a_mapped_signal_with_max_below_min_is_refused_an_unmapped_one_is_not() {
    let signal = "SG_ HitchAngle : 23|16@0- (0.01,0) [-90|90]";
    let (run, dbc) = check_dbc(&[(signal, "SG_ HitchAngle : 23|16@0- (0.01,0) [90|-90]")]);
    println!("{}", run.first_line());
    assert_eq!(run.code, Some(2), "{}", run.stderr);
    let line = line_of(&dbc, " SG_ HitchAngle");
    assert!(
        run.first_line().contains(&format!(
            "vehicle.dbc:{line}: can.hitch_angle: signal HITCH_ANGLE.HitchAngle has range [90|-90], max below min; expected [min|max] with min <= max, or [0|0] for none"
        )),
        "{}",
        run.stderr
    );
    // opendbc's mazda_2017.dbc has STEER_ANGLE [500|-500] on a message
    // nobody maps here: such a DBC still loads.
    let unmapped = dbc_signal_of("ENGINE_DATA");
    let swapped = swap_range(&unmapped);
    let (run, _) = check_dbc(&[(unmapped.as_str(), swapped.as_str())]);
    assert_eq!(run.code, Some(0), "{}", run.stderr);
}

/// The first ` SG_` line of message `name` in the reference DBC.
fn dbc_signal_of(name: &str) -> String {
    let dbc = std::fs::read_to_string(bi::manifest("dbc/reference.dbc")).unwrap();
    let mut lines = dbc
        .lines()
        .skip_while(|l| !l.contains(&format!(" {name}:")));
    lines.next().unwrap();
    lines
        .find(|l| l.contains('[') && !l.contains("[0|0]"))
        .unwrap()
        .to_owned()
}

/// `[a|b]` written as `[b|a]`.
fn swap_range(line: &str) -> String {
    let open = line.find('[').unwrap();
    let close = line.find(']').unwrap();
    let (lo, hi) = line[open + 1..close].split_once('|').unwrap();
    format!("{}[{hi}|{lo}]{}", &line[..open], &line[close + 1..])
}

#[test]
fn the_shipped_reference_configs_still_load() {
    for config in ["default", "car-short-trailer", "semi-tractor"] {
        let path = bi::manifest(&format!("firmware-config/{config}.toml"));
        let run = bi::bin(&["check", "--config", bi::s(&path)]);
        assert_eq!(run.code, Some(0), "{config}: {}", run.stderr);
    }
}
