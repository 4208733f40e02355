//! Trailer profiles through the binary: `replay` writes what it learned
//! as `trailers/NAME.toml` in the review, `replay --state` starts from
//! such a file (and refuses a corrupt one, naming it), `--trailer` takes
//! only a trailer name, `[can.trailer_select]` is checked as hard as the
//! rest of the config and switches the trailer mid-replay, and `run`
//! refuses a corrupt profile in its state directory without stopping.
//!
//! The learned values are judged against the drive's truth, the `[plant]`
//! of `drives/learn-from-scratch.toml` (read here as TOML), not against
//! the program's own output.
#![allow(clippy::expect_used, clippy::unwrap_used)]

mod bad_input_support;

use bad_input_support::{Run, bin, manifest, s};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const DRIVE: &str = "drives/learn-from-scratch.log";

/// The drive's true trailer length and hitch-sensor offset.
fn plant_truth() -> (f64, f64) {
    let text = std::fs::read_to_string(manifest("drives/learn-from-scratch.toml")).unwrap();
    let scenario: toml::Value = toml::from_str(&text).unwrap();
    let plant = &scenario["plant"];
    (
        plant["trailer_length_m"].as_float().unwrap(),
        plant["hitch_offset_deg"].as_float().unwrap(),
    )
}

/// The config's trailer length (the prior without a profile).
fn config_length() -> f64 {
    let text = std::fs::read_to_string(manifest("firmware-config/default.toml")).unwrap();
    let config: toml::Value = toml::from_str(&text).unwrap();
    config["trailer"]["length_m"].as_float().unwrap()
}

fn ok(run: &Run) {
    assert_eq!(
        run.code,
        Some(0),
        "stdout: {}\nstderr: {}",
        run.stdout,
        run.stderr
    );
}

/// Exit 2, the first line `error: ...` holding every one of `needles`.
fn refused(run: &Run, needles: &[&str]) {
    assert_eq!(
        run.code,
        Some(2),
        "stdout: {}\nstderr: {}",
        run.stdout,
        run.stderr
    );
    let first = run.first_line();
    assert!(first.starts_with("error: "), "{}", run.stderr);
    for n in needles {
        assert!(first.contains(n), "{n:?} not in {first:?}");
    }
}

fn summary(review: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(review.join("summary.json")).unwrap()).unwrap()
}

/// `advisory.csv` as rows of column name to text.
fn csv_rows(review: &Path) -> Vec<std::collections::HashMap<String, String>> {
    let text = std::fs::read_to_string(review.join("advisory.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap()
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

fn number(row: &std::collections::HashMap<String, String>, column: &str) -> f64 {
    row[column]
        .parse()
        .unwrap_or_else(|_| panic!("{column} = {:?}", row[column]))
}

/// A profile file's keys, read as TOML here.
fn profile_toml(path: &Path) -> toml::Value {
    toml::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn replay(out: &Path, extra: &[&str]) -> Run {
    let mut args = vec!["replay", DRIVE, "--no-render", "--out", s(out)];
    args.extend_from_slice(extra);
    bin(&args)
}

/// The replay of the drive (from the config), learned: its review's
/// `trailers/default.toml`.
fn learned_review(dir: &Path) -> PathBuf {
    let out = dir.join("learned");
    ok(&replay(&out, &[]));
    out
}

/// The review's profile holds exactly what `summary.json` says was
/// learned (its values rounded to 4 decimals there), and that is the
/// drive's truth within the learned tolerance: 3 % of the length, 0.2° of
/// the offset.
#[test]
fn replay_writes_the_learned_profile_as_summary_json_reports_it() {
    let dir = tempfile::tempdir().unwrap();
    let review = learned_review(dir.path());
    let sum = summary(&review);
    assert_eq!(
        sum["trailer_profiles"]["written"],
        serde_json::json!(["trailers/default.toml"])
    );
    assert_eq!(sum["trailer_profiles"]["started_from"], Value::Null);
    assert_eq!(
        sum["trailer_profiles"]["trailers"][0]["started_from"],
        "the config"
    );
    let profile = profile_toml(&review.join("trailers/default.toml"));
    let learned = &sum["trailer"]["learned"];
    for (file_key, summary_key) in [
        ("trailer_length_m", "length_m"),
        ("trailer_length_sigma_m", "length_sigma_m"),
        ("hitch_offset_m", "hitch_offset_m"),
        ("hitch_offset_sigma_m", "hitch_offset_sigma_m"),
        ("sensor_offset_deg", "sensor_offset_deg"),
        ("sensor_offset_sigma_deg", "sensor_offset_sigma_deg"),
        ("distance_m", "distance_m"),
    ] {
        let in_file = profile[file_key].as_float().unwrap();
        let in_summary = learned[summary_key].as_f64().unwrap();
        assert!(
            (in_file - in_summary).abs() <= 0.5e-4 + 1e-12,
            "{file_key} = {in_file}, summary {summary_key} = {in_summary}"
        );
    }
    assert_eq!(
        profile["rows"].as_integer().unwrap(),
        learned["rows"].as_i64().unwrap()
    );
    assert_eq!(
        profile["state"].as_str().unwrap(),
        sum["trailer"]["state"].as_str().unwrap()
    );
    assert_eq!(profile["name"].as_str().unwrap(), "default");
    let (length, offset) = plant_truth();
    let learned_length = profile["trailer_length_m"].as_float().unwrap();
    let learned_offset = profile["sensor_offset_deg"].as_float().unwrap();
    println!(
        "MEASURED replay {DRIVE}: profile L_T {learned_length:.4} m (truth {length}), offset \
         {learned_offset:.3} deg (truth {offset})"
    );
    assert!((learned_length - length).abs() <= 0.03 * length);
    assert!((learned_offset - offset).abs() <= 0.2);
    // The file's time is the log's last frame's (the recording's clock),
    // so two replays give the same bytes.
    assert_eq!(
        profile["updated_unix_s"].as_integer().unwrap(),
        1_765_000_060
    );
}

/// `replay --state` of that profile: the first cycles already use the
/// learned length and offset (within the learned tolerance of the truth),
/// where a replay from the config uses the config's 2.5 m; the summary
/// names the file it started from, the file is left as it was, and the
/// new review's profile reads back the same way.
#[test]
fn replay_from_the_state_starts_with_the_learned_trailer() {
    let dir = tempfile::tempdir().unwrap();
    let learned = learned_review(dir.path());
    let state = learned.join("trailers/default.toml");
    let before = std::fs::read(&state).unwrap();
    let out = dir.path().join("from-state");
    ok(&replay(&out, &["--state", s(&state)]));
    assert_eq!(
        std::fs::read(&state).unwrap(),
        before,
        "--state is only read"
    );
    let (length, offset) = plant_truth();
    let rows = csv_rows(&out);
    for row in &rows[..5] {
        let used = number(row, "in_use_length_m");
        let used_offset = number(row, "in_use_sensor_offset_deg");
        assert!(
            (used - length).abs() <= 0.03 * length,
            "{used} m at {}",
            row["time_s"]
        );
        assert!((used_offset - offset).abs() <= 0.2, "{used_offset} deg");
    }
    let from_config = csv_rows(&learned);
    assert_eq!(number(&from_config[0], "in_use_length_m"), config_length());
    let sum = summary(&out);
    let profiles = &sum["trailer_profiles"];
    assert_eq!(profiles["started_from"], s(&state));
    assert_eq!(profiles["trailers"][0]["started_from"], s(&state));
    assert_eq!(profiles["trailers"][0]["chosen_by"], "--state");
    assert_eq!(
        profiles["written"],
        serde_json::json!(["trailers/default.toml"])
    );
    // Its own profile is a valid state file again.
    let again = dir.path().join("again");
    ok(&replay(
        &again,
        &["--state", s(&out.join("trailers/default.toml"))],
    ));
    // The output rule: a review may not be written over its own input.
    let run = replay(&learned, &["--state", s(&state)]);
    refused(&run, &["the state file"]);
    assert_eq!(std::fs::read(&state).unwrap(), before);
}

/// Corrupt state files: each refused with exit 2, one `error:` line that
/// names the file and the fault, and no review written.
#[test]
fn corrupt_state_files_are_refused_naming_the_file_and_the_fault() {
    let dir = tempfile::tempdir().unwrap();
    let learned = learned_review(dir.path());
    let good = std::fs::read_to_string(learned.join("trailers/default.toml")).unwrap();
    let cases: Vec<(&str, String, Vec<&str>)> = vec![
        (
            "default.toml",
            good[..good.len() / 2].to_owned(),
            vec!["missing field"],
        ),
        (
            "default.toml",
            good.replacen("trailer_length_m = ", "trailer_length_m = = ", 1),
            vec!["line 4"],
        ),
        (
            "default.toml",
            replace_value(&good, "trailer_length_m", "nan"),
            vec!["trailer_length_m = NaN", "finite"],
        ),
        (
            "default.toml",
            replace_value(&good, "name", "\"boat\""),
            vec!["name = \"boat\"", "default.toml"],
        ),
        (
            "default.toml",
            format!("{good}colour = \"red\"\n"),
            vec!["unknown field", "colour"],
        ),
        (
            "default.toml",
            String::new(),
            vec!["format_version missing"],
        ),
        (
            "default.toml",
            replace_value(&good, "trailer_length_m", "-3.5"),
            vec!["trailer_length_m = -3.5"],
        ),
        (
            "default.toml",
            replace_value(&good, "hitch_offset_m", "4.0"),
            vec!["hitch_offset_m = 4", "another vehicle"],
        ),
        ("my profile.toml", good.clone(), vec!["NAME.toml"]),
        ("default.txt", good.clone(), vec!["NAME.toml"]),
    ];
    for (i, (file, text, needles)) in cases.iter().enumerate() {
        let case_dir = dir.path().join(format!("case{i}"));
        std::fs::create_dir(&case_dir).unwrap();
        let path = case_dir.join(file);
        std::fs::write(&path, text).unwrap();
        let out = case_dir.join("review");
        let run = replay(&out, &["--state", s(&path)]);
        let mut all = needles.clone();
        all.push(s(&path));
        all.push("--state");
        refused(&run, &all);
        assert!(!out.exists(), "case {i}: a review was written");
    }
    let missing = dir.path().join("nothing/default.toml");
    let run = replay(&dir.path().join("r"), &["--state", s(&missing)]);
    refused(&run, &[s(&missing), "cannot read"]);
}

/// `key = value` of `key` in a profile's text replaced.
fn replace_value(text: &str, key: &str, value: &str) -> String {
    text.lines()
        .map(|l| {
            if l.split(" = ").next() == Some(key) {
                format!("{key} = {value}")
            } else {
                l.to_owned()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
        + "\n"
}

/// `--trailer` takes a trailer name (the file name of its profile) and
/// nothing else, on `replay` and `run` alike, before any work; with
/// `--state` of another trailer it is refused.
#[test]
fn a_trailer_that_is_not_a_name_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["a b", "../boat", "", ".hidden", &"x".repeat(65), "bo/at"] {
        let out = dir.path().join("r");
        let run = replay(&out, &["--trailer", name]);
        refused(&run, &["--trailer", "expected a trailer name"]);
        assert!(!out.exists());
        let run = bin(&[
            "run",
            "--config",
            "firmware-config/default.toml",
            "--no-display",
            "--trailer",
            name,
        ]);
        refused(&run, &["--trailer", "expected a trailer name"]);
    }
    let learned = learned_review(dir.path());
    let state = learned.join("trailers/default.toml");
    let run = replay(
        &dir.path().join("r"),
        &["--state", s(&state), "--trailer", "boat"],
    );
    refused(&run, &["--trailer boat", "default's profile"]);
    // A valid name names the profile the review writes.
    let out = dir.path().join("named");
    ok(&replay(&out, &["--trailer", "boat_2"]));
    assert!(out.join("trailers/boat_2.toml").is_file());
    assert_eq!(
        summary(&out)["trailer_profiles"]["trailers"][0]["chosen_by"],
        "--trailer"
    );
}

/// The default config with an absolute DBC path and `extra` added at the
/// end (and `trailer_line` in `[trailer]`), in `dir`.
fn config_with(dir: &Path, trailer_line: &str, extra: &str) -> PathBuf {
    let text = std::fs::read_to_string(manifest("firmware-config/default.toml")).unwrap();
    let dbc = manifest("dbc/reference.dbc");
    let text = text
        .replace(
            "dbc = \"../dbc/reference.dbc\"",
            &format!("dbc = {:?}", dbc.display().to_string()),
        )
        .replace("[trailer]\n", &format!("[trailer]\n{trailer_line}\n"));
    let path = dir.join("vehicle.toml");
    std::fs::write(&path, format!("{text}\n{extra}")).unwrap();
    path
}

const SELECT: &str =
    "[can.trailer_select]\nmessage = \"BODY_STATUS\"\nsignal = \"TrailerLightsConnected\"\n";

/// `trailer.profile` and `[can.trailer_select]` checked as hard as the
/// rest: a bad name, a key that is not a whole number, a value or a
/// trailer twice, an unknown key, an empty table, an unknown signal: exit
/// 2 naming the file and the line.
#[test]
fn the_trailer_select_table_is_checked_naming_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let good = config_with(
        dir.path(),
        "profile = \"box\"",
        &format!("{SELECT}\n[can.trailer_select.trailers]\n1 = \"boat\"\n"),
    );
    let run = bin(&["check", "--config", s(&good)]);
    ok(&run);
    assert!(run.stdout.contains("trailer_select"), "{}", run.stdout);
    let cases: Vec<(&str, String, &str, Vec<&str>)> = vec![
        (
            "profile = \"my box\"",
            String::new(),
            "profile =",
            vec!["trailer.profile = \"my box\"", "expected 1 to 64 of A-Z"],
        ),
        (
            "",
            format!("{SELECT}\n[can.trailer_select.trailers]\n1 = \"bo at\"\n"),
            "1 = ",
            vec!["trailer name"],
        ),
        (
            "",
            format!("{SELECT}\n[can.trailer_select.trailers]\n1 = \"boat\"\none = \"van\"\n"),
            "one = ",
            vec!["can.trailer_select.trailers.one", "whole number"],
        ),
        (
            "",
            format!("{SELECT}\n[can.trailer_select.trailers]\n01 = \"boat\"\n1 = \"van\"\n"),
            "1 = ",
            vec!["can.trailer_select.trailers.1", "value of its own"],
        ),
        (
            "",
            format!("{SELECT}\n[can.trailer_select.trailers]\n0 = \"boat\"\n1 = \"boat\"\n"),
            "1 = ",
            vec!["can.trailer_select.trailers.1", "trailer of its own"],
        ),
        (
            "",
            format!("{SELECT}colour = \"red\"\n[can.trailer_select.trailers]\n1 = \"boat\"\n"),
            "colour",
            vec!["unknown field", "colour"],
        ),
        (
            "",
            format!("{SELECT}\n[can.trailer_select.trailers]\n"),
            "[can.trailer_select.trailers]",
            vec!["can.trailer_select.trailers", "at least one"],
        ),
        (
            "",
            format!("{SELECT}\n[can.trailer_select.trailers]\n1 = \"boat\"\n1 = \"van\"\n"),
            "1 = \"van\"",
            vec!["duplicate key"],
        ),
        (
            "",
            "[can.trailer_select]\nmessage = \"BODY_STATUS\"\nsignal = \"TrailerLights\"\n[can.trailer_select.trailers]\n1 = \"boat\"\n".to_owned(),
            "signal = \"TrailerLights\"",
            vec!["can.trailer_select", "TrailerLights"],
        ),
    ];
    for (trailer_line, extra, at, needles) in cases {
        let case = tempfile::tempdir().unwrap();
        let path = config_with(case.path(), trailer_line, &extra);
        // The last line starting with `at`: the one refused.
        let text = std::fs::read_to_string(&path).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        let line = lines.iter().rposition(|l| l.starts_with(at)).unwrap() + 1;
        let run = bin(&["check", "--config", s(&path)]);
        // `file:line: key = value: ...`, or serde's `file: TOML parse
        // error at line L, column C: ...`.
        let place = format!("{}:{line}", path.display());
        let toml_place = format!("{}: TOML parse error at line {line},", path.display());
        let first = run.first_line();
        assert!(
            first.contains(&format!("{place}:")) || first.contains(&toml_place),
            "{at:?}: line {line} not named: {first}"
        );
        refused(&run, &needles);
    }
}

/// A log of the drive with the reference vehicle's trailer lights
/// (`BODY_STATUS.TrailerLightsConnected`, id 0x3A0, bit 20: byte 2 bit 4)
/// every 100 ms, on from `on_s` after the first frame.
fn drive_with_lights(dir: &Path, on_s: f64) -> PathBuf {
    let text = std::fs::read_to_string(manifest(DRIVE)).unwrap();
    let stamp = |line: &str| -> f64 { line[1..line.find(')').unwrap()].parse().unwrap() };
    let lines: Vec<&str> = text.lines().filter(|l| l.starts_with('(')).collect();
    let t0 = stamp(lines[0]);
    let end = stamp(lines[lines.len() - 1]);
    let mut all: Vec<(f64, String)> = lines.iter().map(|l| (stamp(l), (*l).to_owned())).collect();
    let mut k = 0;
    loop {
        let t = t0 + f64::from(k) * 0.1;
        if t > end {
            break;
        }
        let byte = if t - t0 >= on_s - 1e-9 { "10" } else { "00" };
        all.push((t, format!("({t:.6}) can0 3A0#0000{byte}0000000000")));
        k += 1;
    }
    all.sort_by(|a, b| a.0.total_cmp(&b.0));
    let path = dir.join("lights.log");
    let body: Vec<String> = all.into_iter().map(|(_, l)| l).collect();
    std::fs::write(&path, body.join("\n") + "\n").unwrap();
    path
}

/// The trailer lights come on at 30 s (`1 = "boat"`; `trailer.profile =
/// "box"`): the replay follows the signal as `run` does, after 1 s of
/// readings. Box's profile (learned on the weave, within the learned
/// tolerance of the truth) and boat's (the tracker started over from the
/// config: the length is the config's again right after the change) are
/// both in the review.
#[test]
fn the_trailer_lights_change_the_trailer_mid_replay() {
    let dir = tempfile::tempdir().unwrap();
    let config = config_with(
        dir.path(),
        "profile = \"box\"",
        &format!("{SELECT}\n[can.trailer_select.trailers]\n1 = \"boat\"\n"),
    );
    let log = drive_with_lights(dir.path(), 30.0);
    let out = dir.path().join("review");
    ok(&bin(&[
        "replay",
        s(&log),
        "--config",
        s(&config),
        "--no-render",
        "--out",
        s(&out),
    ]));
    let sum = summary(&out);
    let profiles = &sum["trailer_profiles"];
    let used: Vec<(&str, &str)> = profiles["trailers"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| {
            (
                t["name"].as_str().unwrap(),
                t["chosen_by"].as_str().unwrap(),
            )
        })
        .collect();
    assert_eq!(
        used,
        vec![("box", "the config"), ("boat", "the CAN signal")]
    );
    assert_eq!(
        profiles["written"],
        serde_json::json!(["trailers/box.toml", "trailers/boat.toml"])
    );
    let (length, offset) = plant_truth();
    let boxed = profile_toml(&out.join("trailers/box.toml"));
    let box_length = boxed["trailer_length_m"].as_float().unwrap();
    assert!((box_length - length).abs() <= 0.03 * length, "{box_length}");
    // Each tracker's travel is its own part of the drive (the scenario's
    // segments: until 31 s, and after).
    let (before_m, total_m) = travel_until(31.0);
    let boat = profile_toml(&out.join("trailers/boat.toml"));
    assert!(
        boxed["distance_m"].as_float().unwrap() <= before_m + 0.5,
        "{boxed:?}"
    );
    assert!(
        boat["distance_m"].as_float().unwrap() <= total_m - before_m + 0.5,
        "{boat:?}"
    );
    assert!(
        boat["distance_m"].as_float().unwrap() >= total_m - before_m - 10.0,
        "{boat:?}"
    );
    // The change 1 s after the lights (the first reading at 30.0 s),
    // within a cycle and a frame: the length in use is the config's again.
    let rows = csv_rows(&out);
    let changed = rows
        .iter()
        .find(|r| number(r, "time_s") > 30.0 && number(r, "in_use_length_m") == config_length())
        .unwrap();
    let at = number(changed, "time_s");
    assert!(
        (31.0..=31.0 + 0.1 + 0.021).contains(&at),
        "changed at {at} s"
    );
    let before = rows.iter().rfind(|r| number(r, "time_s") < 30.9).unwrap();
    assert!((number(before, "in_use_length_m") - length).abs() <= 0.03 * length);
    let box_offset = boxed["sensor_offset_deg"].as_float().unwrap();
    // The weave pins the offset only roughly; the straight after the
    // change is boat's.
    assert!((box_offset - offset).abs() <= 1.0, "{box_offset}");
}

/// The travel of `drives/learn-from-scratch.toml`'s segments until `t_s`,
/// and in all.
fn travel_until(t_s: f64) -> (f64, f64) {
    let text = std::fs::read_to_string(manifest("drives/learn-from-scratch.toml")).unwrap();
    let scenario: toml::Value = toml::from_str(&text).unwrap();
    let (mut t, mut before, mut total) = (0.0, 0.0, 0.0);
    for segment in scenario["segment"].as_array().unwrap() {
        let duration = segment["duration_s"].as_float().unwrap();
        let speed = segment["speed_mps"].as_float().unwrap().abs();
        before += speed * (t_s - t).clamp(0.0, duration);
        total += speed * duration;
        t += duration;
    }
    (before, total)
}

/// `run` with a corrupt profile in its state directory: one warning line
/// naming the file and the fault, and the daemon runs on (it waits for
/// its CAN interface, absent on this host) until SIGTERM, exit 0.
/// `$STATE_DIRECTORY` is the state directory without `--state-dir`;
/// with neither, it says once that nothing is kept.
#[test]
fn run_refuses_a_corrupt_profile_and_runs_on() {
    let dir = tempfile::tempdir().unwrap();
    let state = dir.path().join("state");
    std::fs::create_dir_all(state.join("trailers")).unwrap();
    let profile = state.join("trailers/boat.toml");
    std::fs::write(
        &profile,
        "format_version = 1\nname = \"boat\"\ntrailer_length_m = -4.0\n\
         trailer_length_sigma_m = 0.05\nhitch_offset_m = 1.05\nhitch_offset_sigma_m = 0.02\n\
         sensor_offset_deg = 0.5\nsensor_offset_sigma_deg = 0.05\nstate = \"learned\"\n\
         distance_m = 50.0\nrows = 100\nupdated_unix_s = 1797500000\n",
    )
    .unwrap();
    let log = run_daemon(&["--trailer", "boat", "--iface", "ta-none0"], Some(&state));
    let refusals: Vec<&str> = log
        .lines()
        .filter(|l| l.contains("trailer profile refused"))
        .collect();
    assert_eq!(refusals.len(), 1, "{log}");
    assert!(refusals[0].contains(s(&profile)), "{log}");
    assert!(refusals[0].contains("trailer_length_m = -4"), "{log}");
    assert!(log.contains("stopped"), "{log}");
    assert_eq!(
        std::fs::read_to_string(state.join("active")).unwrap(),
        "boat\n"
    );
    // No state directory at all: said once.
    let log = run_daemon(&["--iface", "ta-none0"], None);
    assert_eq!(log.matches("no state directory").count(), 1, "{log}");
}

/// `run` for 1.5 s (with `STATE_DIRECTORY` set to `state`, or unset),
/// then SIGTERM: its log; it must exit 0 within 5 s.
fn run_daemon(args: &[&str], state: Option<&Path>) -> String {
    let mut command = Command::new(env!("CARGO_BIN_EXE_trailer-advisor"));
    command
        .current_dir(manifest(""))
        .args([
            "run",
            "--config",
            "firmware-config/default.toml",
            "--no-display",
        ])
        .args(args)
        .env("RUST_LOG", "info")
        .env("NO_COLOR", "1")
        .env_remove("STATE_DIRECTORY")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    if let Some(state) = state {
        command.env("STATE_DIRECTORY", state);
    }
    let mut child = command.spawn().unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    assert!(child.try_wait().unwrap().is_none(), "the daemon exited");
    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(i32::try_from(child.id()).unwrap()),
        nix::sys::signal::Signal::SIGTERM,
    )
    .unwrap();
    let start = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        assert!(
            start.elapsed() < Duration::from_secs(5),
            "no exit after SIGTERM"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut log = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut log).unwrap();
    assert!(status.success(), "{status}: {log}");
    log
}
