//! `sim SCENARIO --out X.log` streams the drive into staged files:
//! a scenario longer in all than the cap is refused before any
//! work, a long allowed drive is written in bounded memory, and an
//! interrupted one leaves the previous log as it was.
#![allow(clippy::expect_used, clippy::unwrap_used)]

#[path = "bad_input_support/mod.rs"]
mod bad_input_support;

use bad_input_support as bi;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// A scenario on the default config: `segments` of (duration s, speed m/s),
/// driving straight.
fn scenario(dir: &Path, name: &str, segments: &[(f64, f64)]) -> std::path::PathBuf {
    let config = bi::manifest("firmware-config/default.toml");
    let mut text = format!(
        "config = {:?}\ndescription = \"sim_stream\"\n[start]\nx_m = 0.0\n",
        bi::s(&config)
    );
    for (duration, speed) in segments {
        text.push_str(&format!(
            "[[segment]]\nduration_s = {duration:?}\nspeed_mps = {speed:?}\nsteer_deg = 0.0\n"
        ));
    }
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// The largest peak RSS of this process's waited-for children, bytes.
fn children_peak_rss_bytes() -> u64 {
    use nix::sys::resource::{UsageWho, getrusage};
    let usage = getrusage(UsageWho::RUSAGE_CHILDREN).unwrap();
    // Linux gives ru_maxrss in KiB.
    u64::try_from(usage.max_rss()).unwrap() * 1024
}

#[test]
fn a_scenario_longer_in_all_than_an_hour_is_refused_and_nothing_is_written() {
    let dir = tempfile::tempdir().unwrap();
    // Each segment within its own 3600 s, the three together 3601 s.
    let path = scenario(
        dir.path(),
        "long.toml",
        &[(1800.0, 1.0), (1800.0, 0.0), (1.0, 0.0)],
    );
    let out = dir.path().join("out");
    std::fs::create_dir(&out).unwrap();
    let log = out.join("x.log");
    let run = bi::bin(&["sim", bi::s(&path), "--out", bi::s(&log)]);
    println!("{}", run.stderr);
    assert_eq!(run.code, Some(2), "{}", run.stderr);
    assert_eq!(
        run.first_line(),
        format!(
            "error: {}: segment total duration_s = 3601: expected at most 3600 s in all \
             (the sum of every [[segment]]'s duration_s)",
            path.display()
        )
    );
    assert_eq!(run.stderr.lines().count(), 1, "{}", run.stderr);
    assert_eq!(bi::entries(&out), Vec::<String>::new(), "something written");

    // Exactly the cap is a drive.
    let path = scenario(dir.path(), "hour.toml", &[(1800.0, 0.0), (1800.0, 0.0)]);
    let run = bi::bin(&["sim", bi::s(&path)]);
    assert_eq!(run.code, Some(0), "{}", run.stderr);
    // The truth's header, then the row at the end of the hour.
    let last = run.stdout.lines().nth(1).unwrap_or_default();
    assert!(last.starts_with("3600.00,"), "{}", run.stdout);
}

/// The bound on the peak RSS of `sim` writing a 1800 s drive. A 5 s drive
/// peaks at about 8 MB (the binary, its libraries, the config and DBC); the
/// streamed writer adds two 256 KiB buffers. Building the drive in memory
/// first needs at least its log and truth CSV (39 MB, asserted below) on
/// top, plus 540 000 frames (99 MB peak measured before the change).
const PEAK_RSS_BOUND: u64 = 32 << 20;

#[test]
fn a_half_hour_drive_is_written_in_bounded_memory() {
    let dir = tempfile::tempdir().unwrap();
    let path = scenario(dir.path(), "half.toml", &[(900.0, 0.5), (900.0, 0.0)]);
    let log = dir.path().join("half.log");
    let mut command = Command::new(bi::BIN);
    command.args(["sim", bi::s(&path), "--out", bi::s(&log)]);
    // Seconds in release; a debug build on a busy machine takes longer.
    let run = bi::run_for(command, Duration::from_secs(600));
    assert_eq!(run.code, Some(0), "{}", run.stderr);
    let peak = children_peak_rss_bytes();
    let written = std::fs::metadata(&log).unwrap().len()
        + std::fs::metadata(dir.path().join("half.truth.csv"))
            .unwrap()
            .len();
    println!(
        "MEASURED peak RSS of sim writing 1800 s: {:.1} MiB (bound {} MiB; {:.1} MiB written)",
        peak as f64 / f64::from(1 << 20),
        PEAK_RSS_BOUND >> 20,
        written as f64 / f64::from(1 << 20)
    );
    assert!(
        run.stdout.contains("(540003 frames, 1800.0 s)"),
        "{}",
        run.stdout
    );
    // The bound means something: holding the outputs would exceed it.
    assert!(written > PEAK_RSS_BOUND, "{written}");
    assert!(peak > 0 && peak < PEAK_RSS_BOUND, "peak RSS {peak} bytes");
    let csv = std::fs::read_to_string(dir.path().join("half.truth.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 180_001);
    assert!(
        csv.ends_with(
            "\n1800.00,450.0000,0.0000,0.0000,0.0000,0.0000,446.4500,0.0000,0.000,0.000\n"
        )
    );
    assert_eq!(
        bi::entries(dir.path()),
        ["half.log", "half.toml", "half.truth.csv"],
        "a staging file was left"
    );
}

#[test]
fn an_interrupted_drive_leaves_the_previous_log_as_it_was() {
    use nix::sys::signal::{Signal, kill};
    use nix::unistd::Pid;
    let dir = tempfile::tempdir().unwrap();
    let short = scenario(dir.path(), "short.toml", &[(2.0, 1.0)]);
    let long = scenario(dir.path(), "long.toml", &[(1800.0, 1.0), (1800.0, 0.0)]);
    let out = dir.path().join("out");
    std::fs::create_dir(&out).unwrap();
    let log = out.join("x.log");
    let run = bi::bin(&["sim", bi::s(&short), "--out", bi::s(&log)]);
    assert_eq!(run.code, Some(0), "{}", run.stderr);
    let before: Vec<Vec<u8>> = ["x.log", "x.truth.csv"]
        .iter()
        .map(|n| std::fs::read(out.join(n)).unwrap())
        .collect();

    let mut child = Command::new(bi::BIN)
        .args(["sim", bi::s(&long), "--out", bi::s(&log)])
        .env("RUST_LOG", "warn")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until both staging files exist and the log's holds some frames.
    let start = Instant::now();
    let staging_bytes = || -> Option<u64> {
        let names = bi::entries(&out);
        let staged: Vec<_> = names.iter().filter(|n| n.contains(".partial-")).collect();
        (staged.len() == 2)
            .then(|| {
                staged
                    .iter()
                    .map(|n| std::fs::metadata(out.join(n)).map_or(0, |m| m.len()))
            })
            .map(|sizes| sizes.max().unwrap_or(0))
    };
    while staging_bytes().is_none_or(|b| b < 1 << 20) {
        assert!(child.try_wait().unwrap().is_none(), "finished too soon");
        assert!(
            start.elapsed() < Duration::from_secs(300),
            "no staging file"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    let staged_while_running = bi::entries(&out);
    kill(
        Pid::from_raw(i32::try_from(child.id()).unwrap()),
        Signal::SIGTERM,
    )
    .unwrap();
    let output = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    println!("while running: {staged_while_running:?}\n{stderr}");
    assert_eq!(output.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.starts_with("error: interrupted by SIGTERM; "),
        "{stderr}"
    );
    assert!(
        stderr.contains(&format!("{} left as it was", log.display())),
        "{stderr}"
    );
    assert_eq!(bi::entries(&out), ["x.log", "x.toml", "x.truth.csv"]);
    for (name, bytes) in ["x.log", "x.truth.csv"].iter().zip(&before) {
        assert_eq!(&std::fs::read(out.join(name)).unwrap(), bytes, "{name}");
    }
}

/// `sim SCENARIO` with neither `--out` nor `--to` prints where the drive
/// ended: the truth's header and its last row, the same two lines as the
/// shipped `X.truth.csv` (made by `sim --out` when the drive was designed)
/// begins and ends with.
#[test]
fn sim_without_an_output_prints_the_truths_header_and_last_row() {
    for drive in ["jackknife", "learn-from-scratch"] {
        let run = bi::bin(&["sim", &format!("drives/{drive}.toml")]);
        assert_eq!(run.code, Some(0), "{}", run.stderr);
        let truth =
            std::fs::read_to_string(bi::manifest(&format!("drives/{drive}.truth.csv"))).unwrap();
        let lines: Vec<&str> = truth.lines().collect();
        let printed: Vec<&str> = run.stdout.lines().collect();
        assert_eq!(printed, [lines[0], lines[lines.len() - 1]], "{drive}");
    }
}
