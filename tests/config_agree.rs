//! Every command that reads a configuration refuses the same files with the
//! same first line: `check` (which deploy runs on the installed config)
//! refuses what `replay` and `run` refuse (`daemon.sync_message`,
//! `daemon.health_message`), and a value out of range is named by
//! `file:line:` in every command, with the value as the file writes it.
#![allow(clippy::expect_used, clippy::unwrap_used)]

mod bad_input_support;

use bad_input_support::{BIN, Run, manifest, run_for, s};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

/// `firmware-config/default.toml` in a temp tree (beside a link to `dbc/`,
/// so its relative `can.dbc` holds), edited by `edit`.
fn config_copy(dir: &Path, edit: impl Fn(String) -> String) -> PathBuf {
    let text = std::fs::read_to_string(manifest("firmware-config/default.toml")).unwrap();
    std::fs::create_dir_all(dir.join("firmware-config")).unwrap();
    let link = dir.join("dbc");
    if !link.exists() {
        std::os::unix::fs::symlink(manifest("dbc"), &link).unwrap();
    }
    let path = dir.join("firmware-config").join("x.toml");
    let edited = edit(text.clone());
    assert_ne!(edited, text, "the edit changed nothing");
    std::fs::write(&path, edited).unwrap();
    path
}

fn bin(args: &[&str]) -> Run {
    let mut command = Command::new(BIN);
    command.args(args);
    run_for(command, Duration::from_secs(60))
}

/// The commands that read `config`, each as it is run on it.
fn commands(dir: &Path, config: &Path) -> Vec<(&'static str, Run)> {
    let c = s(config);
    let out = dir.join("out");
    let png = dir.join("frame.png");
    vec![
        ("check", bin(&["check", "--config", c])),
        (
            "replay",
            bin(&[
                "replay",
                "drives/jackknife.log",
                "--config",
                c,
                "--out",
                s(&out),
                "--no-render",
            ]),
        ),
        (
            "run",
            bin(&[
                "run",
                "--config",
                c,
                "--iface",
                "ta-no-such-if0",
                "--no-display",
            ]),
        ),
    ]
    .into_iter()
    .chain(
        // The model-only commands do not read [daemon] or the DBC.
        std::iter::once(()).flat_map(move |()| {
            let c = c.to_owned();
            let png = png.clone();
            vec![
                (
                    "predict",
                    bin(&[
                        "predict",
                        "--config",
                        &c,
                        "--hitch-deg",
                        "0",
                        "--steer-deg",
                        "0",
                    ]),
                ),
                (
                    "render",
                    bin(&[
                        "render",
                        "--config",
                        &c,
                        "--hitch-deg",
                        "0",
                        "--steer-deg",
                        "0",
                        "--out",
                        s(&png),
                    ]),
                ),
                (
                    "sim soak",
                    bin(&["sim", "soak", "--hours", "0.001", "--config", &c]),
                ),
            ]
        }),
    )
    .collect()
}

/// Exit 2, first stderr line exactly `first`, no panic.
fn refused(name: &str, run: &Run, first: &str) {
    assert_eq!(run.code, Some(2), "{name}: {}", run.stderr);
    assert_eq!(run.first_line(), first, "{name}: {}", run.stderr);
    assert!(!run.stderr.contains("panicked"), "{name}: {}", run.stderr);
}

/// The 1-based line of the first line of `path` that starts with `start`
/// after `[section]`.
fn line_of(path: &Path, section: &str, start: &str) -> usize {
    let text = std::fs::read_to_string(path).unwrap();
    let from = text
        .lines()
        .position(|l| l.trim() == section)
        .expect("section");
    from + 1
        + text
            .lines()
            .skip(from)
            .position(|l| l.starts_with(start))
            .expect("key")
}

/// The first lines of `check`, `replay` and `run` on default.toml with
/// `[daemon]` `extra`: each exits 2, all say the same.
fn daemon_refusals(extra: &str) -> (PathBuf, String, tempfile::TempDir) {
    let dir = tempfile::tempdir().unwrap();
    let config = config_copy(dir.path(), |t| format!("{t}\n[daemon]\n{extra}\n"));
    let runs = commands(dir.path(), &config);
    let first = runs[0].1.first_line().to_owned();
    for (name, run) in runs.iter().take(3) {
        println!("{name}: {}", run.first_line());
        refused(name, run, &first);
    }
    (config, first, dir)
}

#[test]
fn check_replay_and_run_refuse_a_sync_message_that_is_not_mapped() {
    for message in ["NOPE", "ENGINE_DATA"] {
        let (config, first, _dir) = daemon_refusals(&format!("sync_message = \"{message}\""));
        let line = line_of(&config, "[daemon]", "sync_message");
        assert_eq!(
            first,
            format!(
                "error: {}:{line}: daemon.sync_message = \"{message}\": expected one of the mapped \
                 messages (SAS_STEERING, WHEEL_SPEEDS, HITCH_ANGLE)",
                s(&config)
            )
        );
    }
}

/// The file and the key once each.
fn once(first: &str, config: &Path) {
    assert_eq!(first.matches(s(config)).count(), 1, "{first}");
    assert_eq!(first.matches("daemon.health_message").count(), 1, "{first}");
}

#[test]
fn check_replay_and_run_refuse_a_health_message_not_in_the_dbc_naming_file_and_key_once() {
    let (config, first, _dir) = daemon_refusals("health_message = \"NOPE\"");
    let line = line_of(&config, "[daemon]", "health_message");
    let prefix = format!("error: {}:{line}: daemon.health_message: ", s(&config));
    assert!(first.starts_with(&prefix), "{first}");
    assert!(
        first.ends_with("reference.dbc: message `NOPE` is not in the DBC"),
        "{first}"
    );
    once(&first, &config);
}

#[test]
fn check_replay_and_run_refuse_a_health_message_lacking_its_signals() {
    // SAS_STEERING is in the DBC but has none of the health signals.
    let (config, first, _dir) = daemon_refusals("health_message = \"SAS_STEERING\"");
    let line = line_of(&config, "[daemon]", "health_message");
    let prefix = format!("error: {}:{line}: daemon.health_message: ", s(&config));
    assert!(first.starts_with(&prefix), "{first}");
    assert!(first.contains("SAS_STEERING"), "{first}");
    once(&first, &config);
}

#[test]
fn every_command_names_the_line_of_a_value_out_of_range() {
    let dir = tempfile::tempdir().unwrap();
    let config = config_copy(dir.path(), |t| {
        t.replace("wheelbase_m = 2.80", "wheelbase_m = 0.1")
    });
    let line = line_of(&config, "[vehicle]", "wheelbase_m");
    let want = format!(
        "error: {}:{line}: vehicle.wheelbase_m = 0.1: expected a number in 0.5..=12 m",
        s(&config)
    );
    for (name, run) in commands(dir.path(), &config) {
        println!("{name}: {}", run.first_line());
        refused(name, &run, &want);
    }
}

#[test]
fn the_line_is_the_key_in_its_own_section() {
    // `width_m` is in [vehicle] first: the trailer's is the one named.
    let dir = tempfile::tempdir().unwrap();
    let config = config_copy(dir.path(), |t| t.replace("width_m = 1.80", "width_m = 9.0"));
    let line = line_of(&config, "[trailer]", "width_m");
    let want = format!(
        "error: {}:{line}: trailer.width_m = 9: expected a number in 0.3..=3.5 m",
        s(&config)
    );
    for (name, run) in commands(dir.path(), &config) {
        println!("{name}: {}", run.first_line());
        refused(name, &run, &want);
    }
}

#[test]
fn a_negative_nominal_speed_is_quoted_as_written() {
    let dir = tempfile::tempdir().unwrap();
    let config = config_copy(dir.path(), |t| {
        t.replace("nominal_speed_mps = -1.0", "nominal_speed_mps = -5.1")
    });
    let line = line_of(&config, "[prediction]", "nominal_speed_mps");
    let want = format!(
        "error: {}:{line}: prediction.nominal_speed_mps = -5.1: expected a number in 0.1..=5 \
         m/s in magnitude",
        s(&config)
    );
    for (name, run) in commands(dir.path(), &config).iter().take(2) {
        println!("{name}: {}", run.first_line());
        refused(name, run, &want);
    }
}
