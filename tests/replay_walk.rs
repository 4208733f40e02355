//! `replay` as the README describes it, found walking the README as a new
//! user: an interrupted replay leaves no staging folder even while frames
//! are being written, one failed log gives one `error:` line, a broken
//! scenario's TOML excerpt is indented under one first line, an `--out`
//! through a regular file is `Not a directory`, the missing default config
//! outside a clone names the config to pass, and the help names
//! `candump -L`.

// Helpers outside #[test] functions unwrap too: a failure is a test failure.
#![allow(clippy::expect_used, clippy::unwrap_used)]

#[path = "bad_input_support/mod.rs"]
mod bad_input_support;

use bad_input_support as bi;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

/// The binary with `args` run in `dir` (not the clone: no
/// firmware-config/ there).
fn bin_in(dir: &Path, args: &[&str]) -> bi::Run {
    let out = Command::new(bi::BIN)
        .args(args)
        .current_dir(dir)
        .env("RUST_LOG", "warn")
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let run = bi::Run {
        code: out.status.code(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    };
    println!("{}", run.stderr);
    run
}

/// A copy of the bundled `drives/jackknife.log` as `dir/side/x.log`
/// (without its scenario).
fn side_log(dir: &Path) {
    std::fs::create_dir_all(dir.join("side")).unwrap();
    std::fs::copy(bi::manifest("drives/jackknife.log"), dir.join("side/x.log")).unwrap();
}

fn error_lines(stderr: &str) -> Vec<&str> {
    stderr.lines().filter(|l| l.starts_with("error:")).collect()
}

/// The signal comes while the frames are being written (`--frames-every 1`
/// draws one per cycle for seconds), at several points of the drive: the
/// staging folder is gone when the process has exited, every time.
#[test]
fn a_signal_while_frames_are_written_leaves_no_staging_folder() {
    use nix::sys::signal::{Signal, kill};
    use nix::unistd::Pid;
    for delay_ms in [300, 1000, 2000] {
        for signal in [Signal::SIGINT, Signal::SIGTERM, Signal::SIGHUP] {
            let dir = tempfile::tempdir().unwrap();
            let out = dir.path().join("D");
            let child = Command::new(bi::BIN)
                .current_dir(bi::manifest(""))
                .args([
                    "replay",
                    "drives/park-fig11.log",
                    "--frames-every",
                    "1",
                    "--out",
                ])
                .arg(&out)
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap();
            bi::wait_for("frames in the staging folder", || {
                bi::entries(dir.path())
                    .iter()
                    .any(|e| e.contains(".partial-") && dir.path().join(e).join("frames").is_dir())
            });
            std::thread::sleep(Duration::from_millis(delay_ms));
            kill(Pid::from_raw(child.id() as i32), signal).unwrap();
            let output = child.wait_with_output().unwrap();
            let stderr = String::from_utf8_lossy(&output.stderr);
            let at = format!("{signal} after {delay_ms} ms");
            assert_eq!(output.status.code(), Some(2), "{at}: {stderr}");
            assert_eq!(
                stderr.lines().next(),
                Some(
                    format!(
                        "error: interrupted by {signal}; {} not written",
                        out.display()
                    )
                    .as_str()
                ),
                "{at}"
            );
            let left: Vec<String> = bi::entries(dir.path())
                .into_iter()
                .filter(|e| e.contains(".partial-"))
                .collect();
            assert!(left.is_empty(), "{at}: left {left:?}");
            assert_eq!(bi::entries(dir.path()), Vec::<String>::new(), "{at}");
        }
    }
}

/// With one log its error is the only `error:` line (the `N of M logs
/// failed` summary is for several).
#[test]
fn one_failed_log_gives_one_error_line() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("review");
    let run = bi::bin(&["replay", "x/none.log", "--no-render", "--out", bi::s(&out)]);
    println!("{}", run.stderr);
    assert_eq!(run.code, Some(2));
    assert_eq!(
        error_lines(&run.stderr),
        [format!(
            "error: x/none.log: cannot read: No such file or directory (os error 2); {} not written",
            out.display()
        )]
    );
    // With several, the summary follows.
    let run = bi::bin(&[
        "replay",
        "x/none.log",
        "drives/jackknife.log",
        "--no-render",
        "--out",
        bi::s(&out),
    ]);
    assert_eq!(run.code, Some(2));
    assert_eq!(
        error_lines(&run.stderr).last(),
        Some(&"error: 1 of 2 logs failed")
    );
}

/// A scenario that is no TOML: the whole reason and what was kept on the
/// first line, the excerpt with its caret indented after it.
#[test]
fn a_broken_scenario_is_one_first_line_with_the_excerpt_indented() {
    let dir = tempfile::tempdir().unwrap();
    side_log(dir.path());
    std::fs::write(dir.path().join("side/x.toml"), "config = [\n").unwrap();
    let run = bin_in(dir.path(), &["replay", "side/x.log", "--out", "side-r"]);
    assert_eq!(run.code, Some(2));
    let lines: Vec<&str> = run.stderr.lines().collect();
    assert_eq!(
        lines[0],
        "error: side/x.log: side/x.toml: TOML parse error at line 1, column 11: unclosed array, expected `]`; side-r not written"
    );
    assert_eq!(lines[1..], ["  1 | config = [", "    |           ^"]);
    assert_eq!(error_lines(&run.stderr).len(), 1);
}

/// `--out` through a regular file: `Not a directory`, as render and sim
/// say it, for one review, a folder of reviews and the study.
#[test]
fn an_out_through_a_regular_file_is_not_a_directory() {
    let dir = tempfile::tempdir().unwrap();
    let keep = dir.path().join("keep.txt");
    std::fs::write(&keep, "mine\n").unwrap();
    let review = keep.join("review");
    let run = bi::bin(&[
        "replay",
        "drives/jackknife.log",
        "--no-render",
        "--out",
        bi::s(&review),
    ]);
    println!("{}", run.stderr);
    assert_eq!(run.code, Some(2));
    assert_eq!(
        run.first_line(),
        format!(
            "error: drives/jackknife.log: {}: Not a directory (os error 20); {} not written",
            review.display(),
            review.display()
        )
    );
    let run = bi::bin(&[
        "replay",
        "drives/jackknife.log",
        "drives/faults.log",
        "--no-render",
        "--out",
        bi::s(&review),
    ]);
    println!("{}", run.stderr);
    assert_eq!(run.code, Some(2));
    assert!(
        run.first_line().contains("Not a directory (os error 20)"),
        "{}",
        run.stderr
    );
    let study = keep.join("study");
    let run = bi::bin(&["sim", "study", "virtual-steer", "--out", bi::s(&study)]);
    println!("{}", run.stderr);
    assert_eq!(run.code, Some(2));
    assert_eq!(
        run.first_line(),
        format!(
            "error: {s}: cannot create output folder: Not a directory (os error 20); {s} not written",
            s = study.display()
        )
    );
    assert_eq!(std::fs::read_to_string(&keep).unwrap(), "mine\n");
    assert_eq!(bi::entries(dir.path()), ["keep.txt"]);
}

/// Outside a clone, with no scenario beside the log and no `--config`:
/// the error says where the default config was looked for and what to
/// pass, as predict's and render's do.
#[test]
fn outside_a_clone_the_missing_default_config_says_what_to_pass() {
    let dir = tempfile::tempdir().unwrap();
    side_log(dir.path());
    let run = bin_in(dir.path(), &["replay", "side/x.log", "--out", "side-r"]);
    assert_eq!(run.code, Some(2));
    let first = run.first_line();
    assert!(
        first.starts_with(
            "error: side/x.log: firmware-config/default.toml: cannot read: No such file or directory (os error 2); \
             the default configuration is firmware-config/default.toml in the current folder (a clone)"
        ),
        "{first}"
    );
    assert!(first.contains("pass --config "), "{first}");
    assert!(first.ends_with("; side-r not written"), "{first}");
    assert_eq!(error_lines(&run.stderr).len(), 1, "{}", run.stderr);
}

#[test]
fn the_help_names_the_candump_format_the_readme_does() {
    let run = bi::bin(&["replay", "--help"]);
    assert_eq!(run.code, Some(0));
    assert!(run.stdout.contains("`candump -L` format"), "{}", run.stdout);
    assert!(!run.stdout.contains("candump -l"), "{}", run.stdout);
}
