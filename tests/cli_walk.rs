//! What a new user walking through the README ran into: a daemon killed by
//! a closed stderr, a hint naming a flag the command refuses, and an
//! interactive prompt that did not say which steering angle it wants.
#![allow(clippy::expect_used, clippy::unwrap_used)]

mod bad_input_support;

use bad_input_support::{BIN, manifest, s};
use std::io::{BufRead as _, BufReader, Write as _};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// `run` on an interface that does not exist logs its retries to stderr for
/// ever; a reader that closes stderr after the first line (`2>&1 | head -1`)
/// must not kill it: the retries go on, unlogged, and SIGTERM still ends it
/// cleanly with 0 (the README's "SIGTERM/SIGINT: clean exit").
#[test]
fn run_survives_a_closed_stderr_and_exits_0_on_sigterm() {
    let mut child = Command::new(BIN)
        .args([
            "run",
            "--config",
            "firmware-config/default.toml",
            "--iface",
            "nosuch0",
            "--no-display",
        ])
        .current_dir(manifest(""))
        .env("RUST_LOG", "info")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stderr = BufReader::new(child.stderr.take().unwrap());
    let mut first = String::new();
    stderr.read_line(&mut first).unwrap();
    assert!(first.contains("trailer-advisor starting"), "{first}");
    drop(stderr);
    // The back-off retries (100, 200, 400 ms) log a warning each into the
    // closed pipe.
    let start = Instant::now();
    while start.elapsed() < Duration::from_millis(1200) {
        if let Some(status) = child.try_wait().unwrap() {
            panic!("run ended on its own with a closed stderr: {status:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let pid = nix::unistd::Pid::from_raw(i32::try_from(child.id()).unwrap());
    nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGTERM).unwrap();
    let start = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if start.elapsed() > Duration::from_secs(10) {
            let _ = child.kill();
            panic!("run did not stop on SIGTERM");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    assert_eq!(status.code(), Some(0), "{status:?}");
}

/// A command other than the daemon with its stderr closed: its refusal
/// cannot be read, but it still exits 2 (not a panic's 101).
#[test]
fn a_refusal_into_a_closed_stderr_exits_2() {
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let status = Command::new(BIN)
        .args(["check", "--config", "x/none.toml"])
        .current_dir(manifest(""))
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::from(writer))
        .status()
        .unwrap();
    assert_eq!(status.code(), Some(2), "{status:?}");
}

/// `replay --progress-every 0 2>&1 | head -1`: the progress lines meet a
/// closed stderr. The replay still writes its review whole and leaves no
/// staging folder (it used to exit 2 at the first progress line, its
/// `.NAME~HASH.partial-PID` folder left beside `--out`, no review).
#[test]
fn a_replay_whose_progress_meets_a_closed_stderr_writes_its_review_and_no_staging_folder() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("review");
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let status = Command::new(BIN)
        .args([
            "replay",
            "drives/jackknife.log",
            "--progress-every",
            "0",
            "--no-render",
            "--out",
        ])
        .arg(&out)
        .current_dir(manifest(""))
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::from(writer))
        .status()
        .unwrap();
    let entries: Vec<String> = std::fs::read_dir(tmp.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(entries, ["review"], "beside --out ({status:?})");
    let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
    assert!(summary.contains("\"complete\": true"), "{summary}");
    assert_eq!(status.code(), Some(0), "{status:?}");
}

fn sim_study_in(cwd: &Path) -> (Option<i32>, String) {
    let out = Command::new(BIN)
        .args(["sim", "study", "virtual-steer", "--out", "study"])
        .current_dir(cwd)
        .env("RUST_LOG", "warn")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// `sim study virtual-steer` takes `--behind` and `--in-front`, not
/// `--config`: the hint for a missing default names the flag that sets it,
/// for either default.
#[test]
fn sim_study_missing_defaults_hint_at_behind_and_in_front() {
    let empty = tempfile::tempdir().unwrap();
    let (code, stderr) = sim_study_in(empty.path());
    println!("{stderr}");
    assert_eq!(code, Some(2));
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    let first = stderr.lines().next().unwrap();
    assert!(
        first.starts_with(
            "error: firmware-config/default.toml: cannot read: No such file or directory"
        ),
        "{first}"
    );
    assert!(first.contains("pass --behind FILE"), "{first}");
    assert!(!first.contains("--config"), "{first}");

    // Only the hitch-in-front default is missing.
    let half = tempfile::tempdir().unwrap();
    std::fs::create_dir(half.path().join("firmware-config")).unwrap();
    let config = std::fs::read_to_string(manifest("firmware-config/default.toml")).unwrap();
    let dbc = manifest("dbc/reference.dbc");
    assert!(dbc.is_file(), "the test's DBC moved: {}", dbc.display());
    // The copy names the DBC by an absolute path, valid from the temp folder.
    let config = config
        .lines()
        .map(|l| {
            if l.trim_start().starts_with("dbc") && l.contains('=') {
                format!("dbc = {:?}", s(&dbc))
            } else {
                l.to_owned()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(half.path().join("firmware-config/default.toml"), config).unwrap();
    let (code, stderr) = sim_study_in(half.path());
    println!("{stderr}");
    assert_eq!(code, Some(2));
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    let first = stderr.lines().next().unwrap();
    assert!(
        first.starts_with(
            "error: firmware-config/semi-tractor.toml: cannot read: No such file or directory"
        ),
        "{first}"
    );
    assert!(first.contains("pass --in-front FILE"), "{first}");
    assert!(!first.contains("--config"), "{first}");
}

/// The interactive prompt says which angle it wants: the road wheels'.
#[test]
fn the_interactive_prompt_asks_for_the_road_wheel_angle() {
    let dir = tempfile::tempdir().unwrap();
    let mut child = Command::new(BIN)
        .args([
            "sim",
            "--interactive",
            "--config",
            s(&manifest("firmware-config/default.toml")),
            "--out",
            s(&dir.path().join("session")),
        ])
        .current_dir(dir.path())
        .env("RUST_LOG", "warn")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child.stdin.take().unwrap().write_all(b"q\n").unwrap();
    let out = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("speed [m/s] and road-wheel angle [deg] (q to quit)> "),
        "{stdout}"
    );
}

/// `render --width` has the bound of `display.width` (a panel, at most
/// 4096 px a side), named by the flag: it accepted up to 8192 and then
/// failed naming the config's key, which the user never set.
#[test]
fn render_width_is_bounded_like_a_configured_panel_and_named_by_the_flag() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("w.png");
    let run = bad_input_support::bin(&[
        "render",
        "--width",
        "5000",
        "--height",
        "480",
        "--hitch-deg",
        "1",
        "--steer-deg",
        "0",
        "--out",
        s(&out),
    ]);
    assert_eq!(run.code, Some(2), "{}", run.stderr);
    let first = run.first_line();
    assert!(
        first.starts_with("error: --width 5000: expected") && first.contains("240..=4096"),
        "{first}"
    );
    assert!(!out.exists());
    let ok = bad_input_support::bin(&[
        "render",
        "--width",
        "4096",
        "--height",
        "480",
        "--hitch-deg",
        "1",
        "--steer-deg",
        "0",
        "--out",
        s(&out),
    ]);
    assert_eq!(ok.code, Some(0), "{}", ok.stderr);
}
