//! What the binary prints, through the binary: a closed or full stdout, one
//! `error:` line first, numbers without float noise, `predict`'s warning
//! and steering-wheel angles, `check --json` and `check --log`, the default
//! configuration outside a clone, and the small refusals (a scenario start
//! far away, a zero-length segment, a newline in `render --status`).

// Helpers outside #[test] functions unwrap too: a failure is a test failure.
#![allow(clippy::expect_used, clippy::unwrap_used)]

mod bad_input_support;

use bad_input_support::{self as bi, BIN, manifest, s};
use serde_json::Value;
use std::path::Path;
use std::process::{Command, Stdio};

/// Runs the binary in `cwd` with stdout going to `stdout`.
fn run_with_stdout(args: &[&str], stdout: Stdio, cwd: &Path) -> (Option<i32>, String) {
    let out = Command::new(BIN)
        .args(args)
        .current_dir(cwd)
        .env("RUST_LOG", "warn")
        .stdin(Stdio::null())
        .stdout(stdout)
        .stderr(Stdio::piped())
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A pipe whose reading end is already closed, as after `| head -1` has
/// read its line: every write to it fails with EPIPE.
fn closed_pipe() -> Stdio {
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    Stdio::from(writer)
}

fn error_lines(stderr: &str) -> usize {
    stderr.lines().filter(|l| l.starts_with("error:")).count()
}

#[test]
fn a_closed_stdout_is_a_quiet_exit_and_a_full_one_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let review = dir.path().join("review");
    let commands: [Vec<&str>; 3] = [
        vec!["predict", "--hitch-deg", "10", "--steer-deg", "5"],
        vec!["check", "--config", "firmware-config/default.toml"],
        // Printed with println! in its own module: the main's hook.
        vec!["replay", "--no-render", "--out", s(&review)],
    ];
    for args in &commands {
        let (code, stderr) = run_with_stdout(args, closed_pipe(), &manifest(""));
        println!("{args:?} | (closed): exit {code:?}, stderr {stderr:?}");
        assert_eq!(code, Some(0), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
        assert_eq!(error_lines(&stderr), 0, "{args:?}: {stderr}");
    }
    let Ok(full) = std::fs::OpenOptions::new().write(true).open("/dev/full") else {
        println!("no /dev/full here: the full-stdout half is skipped");
        return;
    };
    for args in &commands[..2] {
        let (code, stderr) =
            run_with_stdout(args, Stdio::from(full.try_clone().unwrap()), &manifest(""));
        println!("{args:?} > /dev/full: exit {code:?}, stderr {stderr:?}");
        assert_eq!(code, Some(2), "{args:?}: {stderr}");
        assert_eq!(
            stderr.trim_end(),
            "error: stdout: cannot write: No space left on device (os error 28)",
            "{args:?}"
        );
    }
}

#[test]
fn a_toml_error_is_one_error_line_with_the_whole_reason_first() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(manifest("firmware-config/default.toml"))
        .unwrap()
        .replace("wheelbase_m = 2.80", "wheelbase_m = \"2.80\"");
    let line = text
        .lines()
        .position(|l| l.starts_with("wheelbase_m"))
        .unwrap()
        + 1;
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, text).unwrap();
    for command in ["check", "predict"] {
        let mut args = vec![command, "--config", s(&bad)];
        if command == "predict" {
            args.extend(["--hitch-deg", "0", "--steer-deg", "0"]);
        }
        let run = bi::bin(&args);
        println!("{command}: {}", run.stderr);
        assert_eq!(run.code, Some(2));
        let first = run.first_line();
        assert!(
            first.starts_with(&format!(
                "error: {}: TOML parse error at line {line}, column 15: ",
                s(&bad)
            )) && first.ends_with("invalid type: string \"2.80\", expected f64"),
            "{first}"
        );
        assert_eq!(error_lines(&run.stderr), 1, "{}", run.stderr);
        // The details after it are indented, never a line of their own kind.
        assert!(
            run.stderr.lines().skip(1).all(|l| l.starts_with("  ")),
            "{}",
            run.stderr
        );
    }
}

#[test]
fn numbers_in_messages_have_no_float_noise() {
    // Eq. 12 with the wheels straight: delta_T = atan(L sin(phi) / (L cos(phi))) = phi.
    let run = bi::bin(&["predict", "--hitch-deg", "30", "--steer-deg", "0", "--json"]);
    assert_eq!(run.code, Some(0), "{}", run.stderr);
    let v: Value = serde_json::from_str(&run.stdout).unwrap();
    assert_eq!(
        v["virtual_steer_deg"].as_f64(),
        Some(30.0),
        "{}",
        run.stdout
    );

    // A lock the steering table cannot reach: its last row as written.
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("lock.toml");
    std::fs::write(
        &config,
        std::fs::read_to_string(manifest("firmware-config/default.toml"))
            .unwrap()
            .replace(
                "max_road_wheel_angle_deg = 33.0",
                "max_road_wheel_angle_deg = 34.0",
            ),
    )
    .unwrap();
    let run = bi::bin(&["check", "--config", s(&config)]);
    println!("{}", run.stderr);
    assert!(
        run.first_line().contains(
            "vehicle.steering_table_deg = [.., [480, 33.5]]: expected a last road-wheel angle of at least vehicle.max_road_wheel_angle_deg = 34"
        ),
        "{}",
        run.stderr
    );

    // Huge values in short form.
    let run = bi::bin(&[
        "predict",
        "--hitch-deg",
        "0",
        "--steer-deg",
        "0",
        "--speed",
        "1e300",
    ]);
    println!("{}", run.stderr);
    assert_eq!(
        run.stderr.trim_end(),
        "error: --speed 1e300: expected a number in -10..=10 m/s (prediction.max_speed_mps)"
    );
}

#[test]
fn check_prints_extended_ids_and_dbc_paths_as_a_person_writes_them() {
    let run = bi::bin(&["check", "--config", "firmware-config/default.toml"]);
    assert_eq!(run.code, Some(0), "{}", run.stderr);
    assert!(
        run.stdout.contains("dbc:    dbc/reference.dbc\n"),
        "{}",
        run.stdout
    );
    assert!(!run.stdout.contains("/../"), "{}", run.stdout);
    let hitch = run
        .stdout
        .lines()
        .find(|l| l.trim_start().starts_with("HITCH_ANGLE"))
        .unwrap();
    assert!(hitch.contains(" 0x18FF2A42 (extended) "), "{hitch}");
    assert!(!hitch.contains("0x18FF2A42x"), "{hitch}");
}

/// The default config's steering table, as written in it.
const TABLE: [[f64; 2]; 7] = [
    [0.0, 0.0],
    [90.0, 6.0],
    [180.0, 12.3],
    [270.0, 18.9],
    [360.0, 25.6],
    [450.0, 31.8],
    [480.0, 33.5],
];

/// Linear interpolation in the table, column `from` to column `to`.
fn through_table(x: f64, from: usize, to: usize) -> f64 {
    let w = TABLE.windows(2).find(|w| x.abs() <= w[1][from]).unwrap();
    let t = (x.abs() - w[0][from]) / (w[1][from] - w[0][from]);
    (w[0][to] + t * (w[1][to] - w[0][to])).copysign(x)
}

fn predict_json(args: &[&str]) -> Value {
    let mut all = vec!["predict", "--json"];
    all.extend(args);
    let run = bi::bin(&all);
    assert_eq!(run.code, Some(0), "{args:?}: {}", run.stderr);
    serde_json::from_str(&run.stdout).unwrap()
}

#[test]
fn predict_says_the_warning_the_search_limit_and_steering_wheel_angles() {
    // The kinematic jackknife angle of default.toml from the closed form:
    // phi_e at full lock (L = 2.8, L_H = 1.05, L_T = 2.5, lock 33 deg).
    let (l, lh, lt) = (2.8_f64, 1.05_f64, 2.5_f64);
    let tan = 33f64.to_radians().tan();
    let jackknife = ((lh * tan).atan2(l)
        + (lt * tan / (l * l + lh * lh * tan * tan).sqrt()).asin())
    .to_degrees();
    // Forward (the distance rule is for reversing): the margin alone decides,
    // against the default thresholds (caution 15 deg, imminent 5 deg).
    for (margin, warning) in [
        (20.0, "none"),
        (10.0, "caution"),
        (3.0, "jackknife_imminent"),
    ] {
        let hitch = format!("{}", jackknife - margin);
        let v = predict_json(&["--hitch-deg", &hitch, "--steer-deg", "0", "--speed", "1"]);
        assert_eq!(v["warning"], warning, "margin {margin}: {v}");
        assert!(
            (v["jackknife_margin_deg"].as_f64().unwrap() - margin).abs() < 1e-6,
            "{v}"
        );
    }

    // Straight and reversing, the hitch angle stays 0: no jackknife within
    // the search limit, and the table says so.
    let run = bi::bin(&["predict", "--hitch-deg", "0", "--steer-deg", "0"]);
    let line = run
        .stdout
        .lines()
        .find(|l| l.starts_with("distance_to_jackknife_m"))
        .unwrap();
    assert!(
        line.ends_with("beyond 50 m (prediction.max_jackknife_search_m)"),
        "{line}"
    );

    // 135 deg of steering wheel is half-way from [90, 6] to [180, 12.3].
    let by_wheel = predict_json(&["--hitch-deg", "10", "--steering-wheel-deg", "135"]);
    assert!(
        (by_wheel["steer_deg"].as_f64().unwrap() - 9.15).abs() < 1e-9,
        "{by_wheel}"
    );
    let by_road = predict_json(&["--hitch-deg", "10", "--steer-deg", "9.15"]);
    assert_eq!(
        by_wheel["trailer_heading_change_deg"],
        by_road["trailer_heading_change_deg"]
    );
    assert!((by_road["steering_wheel_deg"].as_f64().unwrap() - 135.0).abs() < 1e-9);
    for advice in ["hold", "straight_back"] {
        let road = by_road[format!("{advice}_steer_deg")].as_f64().unwrap();
        let wheel = by_road[format!("{advice}_steering_wheel_deg")]
            .as_f64()
            .unwrap();
        assert!(
            (wheel - through_table(road, 1, 0)).abs() < 1e-6,
            "{advice}: {road} deg road wheel, {wheel} deg steering wheel"
        );
    }
    // The steering wheel's range is the wheel at the lock: 450 + 30 * 1.2 / 1.7.
    let run = bi::bin(&["predict", "--hitch-deg", "0", "--steering-wheel-deg", "500"]);
    println!("{}", run.stderr);
    assert_eq!(run.code, Some(2));
    let at_lock = through_table(33.0, 1, 0);
    assert!((at_lock - (450.0 + 30.0 * 1.2 / 1.7)).abs() < 1e-9);
    assert!(
        run.first_line().starts_with(&format!(
            "error: --steering-wheel-deg 500: expected a number in -{at_lock:.9}..={at_lock:.9} deg"
        )),
        "{}",
        run.stderr
    );
}

/// Frames per id in a candump log, counted from its text.
fn frames_with_id(log: &str, id: &str) -> u64 {
    log.lines()
        .filter(|l| {
            l.split(' ')
                .nth(2)
                .is_some_and(|f| f.starts_with(&format!("{id}#")))
        })
        .count() as u64
}

#[test]
fn check_json_is_one_object_with_the_plan() {
    let run = bi::bin(&[
        "check",
        "--config",
        "firmware-config/default.toml",
        "--json",
    ]);
    assert_eq!(run.code, Some(0), "{}", run.stderr);
    let v: Value = serde_json::from_str(&run.stdout).unwrap();
    assert_eq!(v["dbc"][0], "dbc/reference.dbc");
    let hitch = v["messages"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["name"] == "HITCH_ANGLE")
        .unwrap();
    assert_eq!(hitch["id"], 0x18FF_2A42);
    assert_eq!(hitch["extended"], true);
    assert_eq!(hitch["e2e"], "crc8h2f");
    assert_eq!(hitch["crc"]["data_id"], 0x0103);
    let role = v["roles"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["role"] == "hitch_angle")
        .unwrap();
    assert_eq!(role["message"], "HITCH_ANGLE");
    assert_eq!(role["signal"], "HitchAngle");
    assert_eq!(role["layout"]["factor"], 0.01);
    assert_eq!(v["roles"].as_array().unwrap().len(), 9);
    assert_eq!(v["output"]["name"], "TRAILER_ADVISORY");
    assert_eq!(v["output"]["id"], 0x3C0);
    assert_eq!(v["output"]["fd"], true);
    assert_eq!(v["output"]["len"], 16);
}

#[test]
fn check_log_counts_the_mapped_messages_and_names_the_roles_that_never_arrive() {
    let log = std::fs::read_to_string(manifest("drives/faults.log")).unwrap();
    let run = bi::bin(&[
        "check",
        "--config",
        "firmware-config/default.toml",
        "--log",
        "drives/faults.log",
        "--json",
    ]);
    assert_eq!(run.code, Some(0), "{}", run.stderr);
    let v: Value = serde_json::from_str(&run.stdout).unwrap();
    let seen = &v["log"];
    let message = |name: &str| {
        seen["messages"]
            .as_array()
            .unwrap()
            .iter()
            .find(|m| m["name"] == name)
            .unwrap()
            .clone()
    };
    let steering = message("SAS_STEERING");
    assert_eq!(steering["frames"], frames_with_id(&log, "110"));
    assert_eq!(
        message("WHEEL_SPEEDS")["frames"],
        frames_with_id(&log, "1A0")
    );
    let hitch_frames = frames_with_id(&log, "18FF2A42");
    assert_eq!(message("HITCH_ANGLE")["frames"], hitch_frames);
    // drives/faults.toml: steering CRC errors for 1.0 s and the hitch
    // sensor's fault status for 1.0 s, at 10 ms cycles.
    assert_eq!(steering["rejected"]["crc_mismatch"], 100, "{steering}");
    let status = seen["roles"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["role"] == "hitch_status")
        .unwrap();
    assert_eq!(status["valid"], hitch_frames - 100, "{status}");
    assert_eq!(seen["never_received"], serde_json::json!([]));

    // The same log without the hitch sensor's frames.
    let dir = tempfile::tempdir().unwrap();
    let lacking = dir.path().join("no-hitch.log");
    let kept: String = log
        .lines()
        .filter(|l| !l.contains(" 18FF2A42#"))
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(&lacking, kept).unwrap();
    let run = bi::bin(&[
        "check",
        "--config",
        "firmware-config/default.toml",
        "--log",
        s(&lacking),
    ]);
    assert_eq!(run.code, Some(0), "{}", run.stderr);
    println!("{}", run.stdout);
    assert!(
        run.stdout
            .contains("\nroles never received: hitch_angle, hitch_status\n"),
        "{}",
        run.stdout
    );
    let (_, log_part) = run.stdout.split_once("\nlog: ").unwrap();
    let line = log_part
        .lines()
        .find(|l| l.trim_start().starts_with("HITCH_ANGLE "))
        .unwrap();
    assert_eq!(
        line.split_whitespace().nth(3),
        Some("0"),
        "HITCH_ANGLE frames: {line}"
    );

    // Not a candump log at all.
    let text = dir.path().join("notes.log");
    std::fs::write(&text, "hello\nworld\n").unwrap();
    let run = bi::bin(&[
        "check",
        "--config",
        "firmware-config/default.toml",
        "--log",
        s(&text),
    ]);
    println!("{}", run.stderr);
    assert_eq!(run.code, Some(2));
    assert!(
        run.first_line().starts_with(&format!(
            "error: {}: 0 of 2 lines are candump -L frames (line 1, ",
            s(&text)
        )),
        "{}",
        run.stderr
    );

    // Empty, and blank lines only: no frame to check either.
    for (name, content, lines) in [("empty.log", "", 0), ("blank.log", "\n\n", 2)] {
        let log = dir.path().join(name);
        std::fs::write(&log, content).unwrap();
        let run = bi::bin(&[
            "check",
            "--config",
            "firmware-config/default.toml",
            "--log",
            s(&log),
        ]);
        assert_eq!(run.code, Some(2), "{name}: {}", run.stderr);
        assert_eq!(
            run.first_line(),
            format!(
                "error: {}: no CAN frame to check: 0 of {lines} lines are candump -L frames \
                 `(seconds) iface id#data`",
                s(&log)
            ),
            "{name}"
        );
    }
}

#[test]
fn outside_a_clone_the_default_config_is_the_installed_one_or_the_error_says_what_was_tried() {
    let dir = tempfile::tempdir().unwrap();
    let (code, stderr) = run_with_stdout(
        &["predict", "--hitch-deg", "0", "--steer-deg", "0"],
        Stdio::null(),
        dir.path(),
    );
    println!("{stderr}");
    if Path::new("/etc/trailer-advisor/config.toml").is_file() {
        assert_eq!(code, Some(0), "the installed config was not used: {stderr}");
        return;
    }
    assert_eq!(code, Some(2));
    assert_eq!(error_lines(&stderr), 1, "{stderr}");
    let first = stderr.lines().next().unwrap();
    for needle in [
        "firmware-config/default.toml",
        "there is no installed /etc/trailer-advisor/config.toml",
        "pass --config FILE",
    ] {
        assert!(first.contains(needle), "{needle} not in {first}");
    }
    // render falls back to the clone's config only; its error says the same.
    let raw = dir.path().join("frame.raw");
    let (code, stderr) = run_with_stdout(
        &[
            "render",
            "--hitch-deg",
            "0",
            "--steer-deg",
            "0",
            "--raw",
            s(&raw),
        ],
        Stdio::null(),
        dir.path(),
    );
    assert_eq!(code, Some(2), "{stderr}");
    assert_eq!(stderr.lines().next(), Some(first), "{stderr}");
}

fn scenario_with(dir: &Path, start: &str, duration: &str) -> std::path::PathBuf {
    let path = dir.join("drive.toml");
    std::fs::write(
        &path,
        format!(
            "config = {:?}\n[start]\n{start}\n[[segment]]\nduration_s = {duration}\nspeed_mps = -1.0\nsteer_deg = 0.0\n",
            s(&manifest("firmware-config/default.toml"))
        ),
    )
    .unwrap();
    path
}

#[test]
fn a_scenario_start_far_away_and_a_zero_length_segment_are_refused_with_the_range() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("drive.log");
    let scenario = scenario_with(dir.path(), "x_m = 1e300", "1.0");
    let run = bi::bin(&["sim", s(&scenario), "--out", s(&out)]);
    println!("{}", run.stderr);
    assert_eq!(run.code, Some(2), "{}", run.stdout);
    assert_eq!(
        run.stderr.trim_end(),
        format!(
            "error: {}: start.x_m = 1e300: expected a number in -10000..=10000 m",
            s(&scenario)
        )
    );
    assert!(!out.exists());

    let scenario = scenario_with(dir.path(), "x_m = 0.0", "0");
    let run = bi::bin(&["sim", s(&scenario), "--out", s(&out)]);
    println!("{}", run.stderr);
    assert_eq!(run.code, Some(2));
    assert!(
        run.first_line()
            .ends_with("segment[0].duration_s = 0: expected more than 0 and at most 3600 s"),
        "{}",
        run.stderr
    );
    assert!(!out.exists());
}

#[test]
fn a_newline_in_render_status_is_refused_and_nothing_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("frame.png");
    let run = bi::bin(&[
        "render",
        "--hitch-deg",
        "0",
        "--steer-deg",
        "0",
        "--status",
        "CRC ERRORS\nSTEERING",
        "--out",
        s(&png),
    ]);
    println!("{}", run.stderr);
    assert_eq!(run.code, Some(2));
    assert_eq!(
        run.stderr.trim_end(),
        "error: --status \"CRC ERRORS\\nSTEERING\": expected one line of text without control characters; give --status once per message"
    );
    assert!(!png.exists());
}
