//! `replay` end to end on the shipped drives: summaries against what the
//! scenarios and their ground truth say, determinism, the advisory log
//! against cantools, and malformed logs.
#![allow(clippy::expect_used, clippy::unwrap_used)]

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_trailer-advisor"));
    c.current_dir(root());
    c
}

fn config_of(drive: &str) -> String {
    let text =
        std::fs::read_to_string(root().join("drives").join(format!("{drive}.toml"))).unwrap();
    let line = text.lines().find(|l| l.starts_with("config")).unwrap();
    line.split('"')
        .nth(1)
        .unwrap()
        .trim_start_matches("../")
        .to_owned()
}

/// Replays a shipped drive into a fresh folder; returns it and the summary.
fn replay(drive: &str, out: &Path) -> Value {
    let result = bin()
        .args([
            "replay",
            &format!("drives/{drive}.log"),
            "--config",
            &config_of(drive),
            "--out",
        ])
        .arg(out)
        .output()
        .unwrap();
    assert!(
        result.status.success(),
        "{}",
        String::from_utf8_lossy(&result.stderr)
    );
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

fn csv(out: &Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(out.join("advisory.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_owned).collect())
        .collect()
}

/// Ground truth: (time, hitch deg).
fn truth(drive: &str) -> Vec<(f64, f64)> {
    std::fs::read_to_string(root().join("drives").join(format!("{drive}.truth.csv")))
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            (f[0], f[5])
        })
        .collect()
}

#[test]
fn noise_free_drives_give_back_the_ground_truth() {
    let dir = tempfile::tempdir().unwrap();
    for drive in ["park-fig11", "park-fig12", "semi-reverse", "jackknife"] {
        let s = replay(drive, &dir.path().join(drive));
        assert_eq!(s["complete"], true);
        assert_eq!(s["bad_lines"], 0, "{drive}");
        assert_eq!(s["warning_cycles"]["unavailable"], 0, "{drive}");
        let t = &s["truth"];
        // The hitch angle travels at 0.01 deg resolution: at most half of it.
        assert!(
            t["max_hitch_error_deg"].as_f64().unwrap() <= 0.005 + 1e-9,
            "{drive}: {t}"
        );
        // Trailer heading and position are dead-reckoned from quantized wheel
        // speeds (0.01 m/s) and steering (0.1 deg of wheel, ~0.007 deg of road
        // wheel): their drift over a 40 s drive stays well inside 0.5 deg and 0.1 m.
        assert!(
            t["max_trailer_heading_error_deg"].as_f64().unwrap() < 0.5,
            "{drive}: {t}"
        );
        assert!(
            t["max_trailer_axle_error_m"].as_f64().unwrap() < 0.1,
            "{drive}: {t}"
        );
        // One cycle per 20 ms of log.
        let cycles = s["cycles"].as_f64().unwrap();
        let duration = s["duration_s"].as_f64().unwrap();
        assert!(
            (cycles - (duration / 0.02 + 1.0)).abs() <= 1.0,
            "{drive}: {cycles} cycles over {duration} s"
        );
    }
}

#[test]
fn the_jackknife_drive_warns_before_the_jackknife_angle() {
    let dir = tempfile::tempdir().unwrap();
    let s = replay("jackknife", dir.path());
    // The default rig jackknifes at 47.975 deg; "imminent" within 5 deg of it
    // or with less than 1 m of reversing left. From the ground truth:
    let t = truth("jackknife");
    let reaches_jackknife = t
        .iter()
        .find(|(_, h)| h.abs() >= 47.975)
        .map(|r| r.0)
        .unwrap();
    let first = s["first_jackknife_imminent_s"].as_f64().unwrap();
    assert!(
        first < reaches_jackknife,
        "warned at {first} s, jackknifed at {reaches_jackknife} s"
    );
    assert!(s["min_jackknife_margin_deg"].as_f64().unwrap() < 0.0);
    // Every row past the jackknife angle says imminent.
    for row in csv(dir.path()) {
        let time: f64 = row[0].parse().unwrap();
        let hitch: f64 = row[5].parse().unwrap();
        if hitch.abs() >= 47.975 {
            assert_eq!(row[17], "2", "t = {time}: hitch {hitch}");
        }
    }
}

#[test]
fn the_faults_drive_marks_each_fault_in_its_window() {
    let dir = tempfile::tempdir().unwrap();
    replay("faults", dir.path());
    let rows = csv(dir.path());
    // (window from drives/faults.toml, the reason expected in it). Detection
    // may take the 100 ms timeout plus a 20 ms cycle; CRC, counter and status
    // faults show on the next frame.
    let windows: [(f64, f64, f64, &str); 5] = [
        (2.0, 3.5, 0.12, "hitch_angle: timeout"),
        (4.5, 5.5, 0.02, "steering_wheel_angle: crc_mismatch"),
        (6.5, 7.0, 0.02, "steering_wheel_angle: counter_jump"),
        (8.0, 9.5, 0.12, "wheel_speeds.rear_left: timeout"),
        (11.0, 12.0, 0.02, "hitch_status: status_not_ok"),
    ];
    for row in &rows {
        let t: f64 = row[0].parse().unwrap();
        let invalid = &row[10];
        for (start, end, delay, reason) in windows {
            if t >= start + delay && t < end {
                assert!(
                    invalid.contains(reason),
                    "t = {t}: expected {reason}, got {invalid:?}"
                );
            }
        }
        // Recovery within a cycle (two for the counter rule) of the fault's end.
        let inside = windows.iter().any(|(s, e, _, _)| t >= *s && t < e + 0.05);
        if !inside && t > 0.1 {
            assert!(invalid.is_empty(), "t = {t}: unexpected {invalid:?}");
        }
        // No valid hitch angle: no prediction and WarningLevel 3.
        if row[9] == "0" {
            assert_eq!(row[17], "3", "t = {t}");
            assert_eq!(row[11], "", "t = {t}: prediction without a hitch angle");
        }
    }
}

#[test]
fn replay_is_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    replay("faults", &a);
    replay("faults", &b);
    fn files(dir: &Path, base: &Path, out: &mut Vec<PathBuf>) {
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                files(&path, base, out);
            } else {
                out.push(path.strip_prefix(base).unwrap().to_owned());
            }
        }
    }
    let mut names = Vec::new();
    files(&a, &a, &mut names);
    names.sort();
    // The tables, the log, the summary, three plots, the report, the animation
    // and the overlay frames.
    assert!(names.len() >= 10, "{names:?}");
    for name in names {
        assert_eq!(
            std::fs::read(a.join(&name)).unwrap(),
            std::fs::read(b.join(&name)).unwrap(),
            "{name:?} differs"
        );
    }
}

#[test]
fn advisory_log_decodes_in_cantools_to_the_csv() {
    let dir = tempfile::tempdir().unwrap();
    for drive in ["faults", "jackknife"] {
        let out = dir.path().join(drive);
        replay(drive, &out);
        let check = Command::new("python3")
            .arg(root().join("scripts/check-advisory-log.py"))
            .arg(root().join("dbc/reference.dbc"))
            .arg(&out)
            .output()
            .expect("python3 with cantools (scripts/fetch-test-deps installs it)");
        let text = String::from_utf8_lossy(&check.stdout);
        assert!(
            check.status.success(),
            "{drive}: {text}{}",
            String::from_utf8_lossy(&check.stderr)
        );
        assert!(text.contains(" passed, 0 failed"), "{text}");
    }
}

#[test]
fn malformed_and_truncated_lines_are_counted_with_their_numbers() {
    let dir = tempfile::tempdir().unwrap();
    let good = std::fs::read_to_string(root().join("drives/jackknife.log")).unwrap();
    let mut lines: Vec<&str> = good.lines().take(300).collect();
    lines.insert(10, "this is not a candump line");
    lines.insert(20, "(1765000000.100000) can0 110#GG");
    lines.insert(30, "(1765000000.200000) can0 12345#00");
    let mut text = lines.join("\n");
    text.push_str("\n(1765000003.000000) can0 110#0102"); // truncated last line, no newline
    text.truncate(text.len() - 1);
    let log = dir.path().join("broken.log");
    std::fs::write(&log, &text).unwrap();
    let out = dir.path().join("review");
    let result = bin()
        .args([
            "replay",
            "--config",
            "firmware-config/default.toml",
            "--out",
        ])
        .arg(&out)
        .arg(&log)
        .output()
        .unwrap();
    assert!(
        result.status.success(),
        "{}",
        String::from_utf8_lossy(&result.stderr)
    );
    let s: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    // Three garbage lines and the truncated last one ("0102" lost its final
    // digit: an odd number of hex digits).
    assert_eq!(s["bad_lines"], 4, "{s}");
    let lines: Vec<u64> = s["bad_line_examples"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| b["line"].as_u64().unwrap())
        .collect();
    assert_eq!(lines, [11, 21, 31, 304]);
    assert_eq!(s["frames"].as_u64().unwrap(), 300, "{s}");

    let strict = bin()
        .args([
            "replay",
            "--strict",
            "--config",
            "firmware-config/default.toml",
            "--out",
        ])
        .arg(dir.path().join("strict"))
        .arg(&log)
        .output()
        .unwrap();
    assert!(!strict.status.success());
    let err = String::from_utf8_lossy(&strict.stderr);
    assert!(
        err.contains("broken.log") && err.contains("line 11"),
        "{err}"
    );
    // Nothing half-written is left behind by the failed run.
    assert!(!dir.path().join("strict").exists());
}

#[test]
fn no_arguments_replays_the_bundled_drive_into_review() {
    let dir = tempfile::tempdir().unwrap();
    for sub in ["drives", "firmware-config", "dbc"] {
        std::fs::create_dir_all(dir.path().join(sub)).unwrap();
    }
    for file in [
        "drives/park-fig11.log",
        "drives/park-fig11.toml",
        "drives/park-fig11.truth.csv",
        "firmware-config/default.toml",
        "dbc/reference.dbc",
    ] {
        std::fs::copy(root().join(file), dir.path().join(file)).unwrap();
    }
    let started = std::time::Instant::now();
    let result = Command::new(env!("CARGO_BIN_EXE_trailer-advisor"))
        .arg("replay")
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert!(
        result.status.success(),
        "{}",
        String::from_utf8_lossy(&result.stderr)
    );
    let elapsed = started.elapsed().as_secs_f64();
    for file in [
        "advisory.csv",
        "advisory.log",
        "summary.json",
        "report.html",
        "trajectory.png",
        "hitch.png",
        "inputs.png",
        "trailer.png",
    ] {
        assert!(
            dir.path().join("review").join(file).is_file(),
            "missing {file}"
        );
    }
    // The bound is 5 s after the build; a debug build on a loaded
    // machine is allowed twice that.
    assert!(elapsed < 10.0, "{elapsed} s");
}

#[test]
fn an_unwritable_output_folder_is_an_error_that_names_it_and_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    // A path through a regular file cannot be created, even by root.
    let file = dir.path().join("not-a-folder");
    std::fs::write(&file, b"x").unwrap();
    let out = file.join("review");
    let result = bin()
        .args(["replay", "drives/jackknife.log", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(result.status.code(), Some(2));
    let err = String::from_utf8_lossy(&result.stderr);
    assert!(err.contains("not-a-folder"), "{err}");
    assert_eq!(
        err.matches("os error").count(),
        1,
        "cause printed once: {err}"
    );
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(left.len(), 1, "only the file itself remains");
}
