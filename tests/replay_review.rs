//! A review is never silently wrong: `replay` through the binary with the
//! scenario's own vehicle config, the screen and the record giving the same
//! advice, side files and logs that cannot be used refused by name, one bus
//! out of several, time going back, progress, frames and the animation.
#![allow(clippy::expect_used, clippy::unwrap_used)]

mod bad_input_support;

use bad_input_support::{BIN, Run, bin, manifest, plot_axes, run_for, s};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

const DRIVES: [&str; 5] = [
    "faults",
    "jackknife",
    "park-fig11",
    "park-fig12",
    "semi-reverse",
];

fn summary(out: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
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

/// Exit 2 with one `error:` line first that contains every one of `needles`.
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

/// The scenario's `config = "../firmware-config/X.toml"`, as a repo path.
fn scenario_config(drive: &str) -> String {
    let text = std::fs::read_to_string(manifest(&format!("drives/{drive}.toml"))).unwrap();
    let line = text.lines().find(|l| l.starts_with("config")).unwrap();
    let path = line.split('"').nth(1).unwrap();
    format!("firmware-config/{}", path.rsplit('/').next().unwrap())
}

/// The lines of a shipped log.
fn log_lines(drive: &str) -> Vec<String> {
    std::fs::read_to_string(manifest(&format!("drives/{drive}.log")))
        .unwrap()
        .lines()
        .map(str::to_owned)
        .collect()
}

/// A copy of `drive`'s log (alone, no side files) in `dir` as `name.log`.
fn copy_log(dir: &Path, drive: &str, name: &str) -> PathBuf {
    let path = dir.join(format!("{name}.log"));
    std::fs::copy(manifest(&format!("drives/{drive}.log")), &path).unwrap();
    path
}

/// A copy of the shipped `firmware-config/NAME` with `extra` appended, in
/// `dir/firmware-config/` beside a link to the repo's `dbc/` (so its
/// relative DBC path holds).
fn config_copy(dir: &Path, name: &str, extra: &str) -> PathBuf {
    let text = std::fs::read_to_string(manifest(&format!("firmware-config/{name}"))).unwrap();
    std::fs::create_dir_all(dir.join("firmware-config")).unwrap();
    let link = dir.join("dbc");
    if !link.exists() {
        std::os::unix::fs::symlink(manifest("dbc"), &link).unwrap();
    }
    let path = dir.join("firmware-config").join(name);
    std::fs::write(&path, format!("{text}\n{extra}\n")).unwrap();
    path
}

/// `default.toml` with `extra` appended.
fn config_with(dir: &Path, extra: &str) -> PathBuf {
    config_copy(dir, "default.toml", extra)
}

fn csv_rows(path: &Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_owned).collect())
        .collect()
}

/// Column `name` of advisory.csv's header.
fn column(name: &str) -> usize {
    let text = trailer_advisor::review::CSV_HEADER;
    text.trim_end().split(',').position(|c| c == name).unwrap()
}

#[test]
fn every_shipped_drive_replays_with_its_own_config_into_its_ground_truth() {
    let dir = tempfile::tempdir().unwrap();
    for drive in DRIVES {
        let out = dir.path().join(drive);
        let run = bin(&[
            "replay",
            &format!("drives/{drive}.log"),
            "--out",
            s(&out),
            "--no-render",
        ]);
        ok(&run);
        let config = scenario_config(drive);
        // The one-line result names what was used.
        for named in [
            format!("config {config}"),
            format!("scenario drives/{drive}.toml"),
            format!("truth drives/{drive}.truth.csv"),
        ] {
            assert!(
                run.stdout.contains(&named),
                "{named:?} not in {}",
                run.stdout
            );
        }
        let sum = summary(&out);
        assert_eq!(sum["config"], config.as_str(), "{drive}");
        let t = &sum["truth"];
        assert_eq!(t["cycles_compared"], sum["cycles"], "{drive}: {t}");
        let hitch = t["max_hitch_error_deg"].as_f64().unwrap();
        let heading = t["max_trailer_heading_error_deg"].as_f64().unwrap();
        let axle = t["max_trailer_axle_error_m"].as_f64().unwrap();
        if drive == "faults" {
            // Hitch noise of sigma 0.1 deg: 5 sigma. Steering (1.5 s of CRC
            // and counter faults) and wheel speeds (1.5 s lost) stop the dead
            // reckoning for about 3 s of reversing at 0.8 m/s: 2.4 m of travel
            // and, at 3.94 deg of road wheel on L = 2.8 m, 1.13 deg/s of yaw
            // (3.4 deg). Measured: 0.35 deg, 3.55 deg, 2.36 m.
            assert!(hitch <= 0.5, "{drive}: {t}");
            assert!(heading < 4.5, "{drive}: {t}");
            assert!(axle < 2.7, "{drive}: {t}");
        } else {
            // Noise-free: the hitch angle travels at 0.01 deg, so at most half
            // of it; heading and position are dead-reckoned from quantized
            // wheel speeds (0.01 m/s) and steering. Measured with their own
            // configs: heading 0.09-0.24 deg, axle 0.024-0.046 m. With the
            // default config, park-fig12 was 1.02 m off and semi-reverse 10.1 m.
            assert!(hitch <= 0.005 + 1e-9, "{drive}: {t}");
            assert!(heading < 0.5, "{drive}: {t}");
            assert!(axle < 0.1, "{drive}: {t}");
        }
        if drive == "park-fig12" {
            // The 1.5 m trailer's jackknife angle is 33.4 deg: the drive spends
            // time in caution (574 cycles measured), the 2.5 m one never.
            assert!(
                sum["warning_cycles"]["caution"].as_u64().unwrap() > 100,
                "{sum}"
            );
            assert!(axle < 0.05, "{t}");
        }
    }
}

#[test]
fn a_config_other_than_the_scenarios_is_used_and_said() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r");
    let run = bin(&[
        "replay",
        "drives/park-fig12.log",
        "--config",
        "firmware-config/default.toml",
        "--out",
        s(&out),
        "--no-render",
    ]);
    ok(&run);
    assert!(
        run.stderr.contains(
            "warning: drives/park-fig12.log: --config firmware-config/default.toml differs from the scenario's config firmware-config/car-short-trailer.toml"
        ),
        "{}",
        run.stderr
    );
    assert!(
        run.stdout.contains("config firmware-config/default.toml"),
        "{}",
        run.stdout
    );
    assert_eq!(summary(&out)["config"], "firmware-config/default.toml");

    // Refused (a folder that is not ours): the error is the one first
    // line, the warning an indented detail under it, never a second line
    // of its own after the error.
    let foreign = dir.path().join("foreign");
    std::fs::create_dir(&foreign).unwrap();
    std::fs::write(foreign.join("a.txt"), "mine").unwrap();
    let run = bin(&[
        "replay",
        "drives/park-fig12.log",
        "--config",
        "firmware-config/default.toml",
        "--out",
        s(&foreign),
        "--no-render",
    ]);
    assert_eq!(run.code, Some(2), "{}", run.stderr);
    let lines: Vec<&str> = run.stderr.lines().collect();
    assert!(lines[0].starts_with("error: "), "{}", run.stderr);
    assert!(
        lines[1..].iter().all(|l| l.starts_with("  ")),
        "{}",
        run.stderr
    );
    assert!(
        lines[1].starts_with("  warning: drives/park-fig12.log: --config"),
        "{}",
        run.stderr
    );
}

#[test]
fn the_csv_advice_is_what_the_overlay_draws_on_every_shipped_drive() {
    let dir = tempfile::tempdir().unwrap();
    let (time, hitch, jackknife) = (
        column("time_s"),
        column("hitch_deg"),
        column("jackknife_deg"),
    );
    let (advice, wheel, clamped) = (
        column("advice"),
        column("advice_steering_wheel_deg"),
        column("advice_clamped"),
    );
    let mut pull_forward_seen = 0;
    for drive in DRIVES {
        let out = dir.path().join(drive);
        let log = format!("drives/{drive}.log");
        // The scenario's config on a small panel: the advice does not depend
        // on the panel, and a debug build draws 800x480 slowly.
        let name = scenario_config(drive).replace("firmware-config/", "");
        let config = config_copy(dir.path(), &name, "[display]\nwidth = 320\nheight = 240");
        let mut c = Command::new(BIN);
        c.args([
            "replay",
            &log,
            "--frames-every",
            "25",
            "--config",
            s(&config),
        ])
        .arg("--out")
        .arg(&out);
        ok(&run_for(c, Duration::from_secs(300)));
        let rows = csv_rows(&out.join("advisory.csv"));
        let hints = csv_rows(&out.join("frames/hints.csv"));
        // One hint per frame drawn, a frame every 25 cycles.
        assert_eq!(hints.len(), rows.len().div_ceil(25), "{drive}");
        for h in &hints {
            let row = rows.iter().find(|r| r[time] == h[1]).unwrap();
            let (kind, first, detail) = (row[advice].as_str(), h[2].as_str(), h[3].as_str());
            let what = format!(
                "{drive} t = {}: csv {kind:?}, overlay {first:?} / {detail:?}",
                h[1]
            );
            // The rule, from the CSV's own columns: past the jackknife angle
            // only pulling forward helps.
            if let (Ok(phi), Ok(jk)) = (row[hitch].parse::<f64>(), row[jackknife].parse::<f64>())
                && !kind.is_empty()
            {
                assert_eq!(kind == "pull_forward", phi.abs() >= jk, "{what}");
            }
            match kind {
                "pull_forward" => {
                    pull_forward_seen += 1;
                    assert_eq!(first, "PULL FORWARD", "{what}");
                }
                "straight_back" => {
                    assert!(detail.starts_with("STRAIGHT "), "{what}");
                    assert_ne!(first, "PULL FORWARD", "{what}");
                    if row[clamped] == "0" {
                        // "STRAIGHT 12° L": the advice's wheel angle, rounded.
                        let shown: f64 = detail["STRAIGHT ".len()..]
                            .split('\u{b0}')
                            .next()
                            .unwrap()
                            .parse()
                            .unwrap();
                        let advised: f64 = row[wheel].parse().unwrap();
                        assert!((shown - advised.abs()).abs() <= 0.5 + 1e-3, "{what}");
                    }
                }
                "hold" => assert!(detail.contains("HITCH ON AXLE"), "{what}"),
                _ => assert_eq!(first, "NO STEERING ADVICE", "{what}"),
            }
        }
        if drive == "jackknife" {
            // t = 4 s: past the 47.975 deg jackknife angle, the overlay said
            // PULL FORWARD where the CSV said straight_back.
            let at4 = rows.iter().find(|r| r[time] == "4.000").unwrap();
            assert_eq!(at4[advice], "pull_forward", "{at4:?}");
            let hint = hints.iter().find(|h| h[1] == "4.000").unwrap();
            assert_eq!(hint[2], "PULL FORWARD");
        }
    }
    assert!(pull_forward_seen > 0);
}

#[test]
fn a_broken_or_unreadable_side_file_is_an_error_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let log = copy_log(dir.path(), "jackknife", "x");
    let out = dir.path().join("r");
    std::fs::write(dir.path().join("x.toml"), "config = [\n").unwrap();
    let run = bin(&["replay", s(&log), "--out", s(&out), "--no-render"]);
    refused(&run, &["x.toml", "TOML parse error at line 1"]);
    assert!(!out.exists());

    // A FIFO (or a folder) beside the log is refused unopened: no hang
    // (run_for fails the test after 60 s).
    for side in ["x.toml", "x.truth.csv"] {
        let _ = std::fs::remove_file(dir.path().join("x.toml"));
        let path = dir.path().join(side);
        let made = Command::new("mkfifo").arg(&path).status().unwrap();
        assert!(made.success());
        let run = bin(&["replay", s(&log), "--out", s(&out), "--no-render"]);
        refused(&run, &[side, "a FIFO, not a file"]);
        std::fs::remove_file(&path).unwrap();
    }
}

#[test]
fn a_short_truth_is_compared_over_its_own_span_and_said() {
    let dir = tempfile::tempdir().unwrap();
    let log = copy_log(dir.path(), "jackknife", "x");
    let truth = std::fs::read_to_string(manifest("drives/jackknife.truth.csv")).unwrap();
    let short: Vec<&str> = truth.lines().take(3).collect();
    std::fs::write(dir.path().join("x.truth.csv"), short.join("\n") + "\n").unwrap();
    let out = dir.path().join("r");
    let run = bin(&["replay", s(&log), "--out", s(&out), "--no-render"]);
    ok(&run);
    // Two rows, t = 0.00 and 0.01: only the cycle at t = 0 is within them.
    let sum = summary(&out);
    let cycles = sum["cycles"].as_u64().unwrap();
    assert_eq!(sum["truth"]["cycles_compared"], 1, "{sum}");
    assert_eq!(sum["truth"]["cycles_outside_truth"], cycles - 1);
    assert!(
        run.stderr
            .contains(&format!("x.truth.csv: covers 0.00..0.01 s of the log's 0.00..5.30 s: compared 1 of {cycles} cycles")),
        "{}",
        run.stderr
    );
    assert!(sum["truth"]["max_hitch_error_deg"].as_f64().unwrap() <= 0.005 + 1e-9);
}

#[test]
fn a_log_with_no_frame_or_none_the_config_maps_is_refused_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r");
    let garbage = dir.path().join("garbage.log");
    std::fs::write(&garbage, "hello world\n".repeat(300)).unwrap();
    for extra in [&[][..], &["--no-render"][..]] {
        let mut args = vec!["replay", s(&garbage), "--out", s(&out)];
        args.extend_from_slice(extra);
        let run = bin(&args);
        refused(
            &run,
            &[
                "garbage.log: no CAN frame to replay: 0 of 300 lines are candump -L frames",
                "line 1 looks like \"hello world\"",
            ],
        );
        assert!(!run.stderr.contains("Zero width"), "{}", run.stderr);
        assert!(!out.exists());
    }
    let foreign = dir.path().join("foreign.log");
    let line = "(1765000000.000000) can0 123#0011223344556677\n";
    std::fs::write(&foreign, line.repeat(300)).unwrap();
    let run = bin(&["replay", s(&foreign), "--out", s(&out), "--no-render"]);
    refused(
        &run,
        &[
            "foreign.log: none of its 300 frames has an id firmware-config/default.toml maps",
            "0x123 (300 frames)",
        ],
    );
    assert!(!out.exists());

    // Mapped frames but never a hitch angle: the largest hitch angle is
    // unknown (null), not 0.
    let no_hitch = dir.path().join("nohitch.log");
    let lines: Vec<String> = log_lines("jackknife")
        .into_iter()
        .filter(|l| !l.contains("18FF2A42#"))
        .collect();
    std::fs::write(&no_hitch, lines.join("\n") + "\n").unwrap();
    ok(&bin(&[
        "replay",
        s(&no_hitch),
        "--out",
        s(&out),
        "--no-render",
    ]));
    assert_eq!(summary(&out)["max_abs_hitch_deg"], Value::Null);
}

/// The jackknife drive recorded on can0 and can1 at once: every frame twice.
fn two_bus_log(dir: &Path) -> PathBuf {
    let mut text = String::new();
    for line in log_lines("jackknife") {
        text.push_str(&line);
        text.push('\n');
        text.push_str(&line.replace(" can0 ", " can1 "));
        text.push('\n');
    }
    let path = dir.join("two.log");
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn one_bus_of_several_is_chosen_with_iface() {
    let dir = tempfile::tempdir().unwrap();
    let log = two_bus_log(dir.path());
    let out = dir.path().join("r");
    let run = bin(&["replay", s(&log), "--out", s(&out), "--no-render"]);
    refused(
        &run,
        &[
            "mapped frames on 2 interfaces",
            "can0 (",
            "can1 (",
            "--iface NAME",
        ],
    );

    let run = bin(&[
        "replay",
        s(&log),
        "--iface",
        "can1",
        "--out",
        s(&out),
        "--no-render",
    ]);
    ok(&run);
    let two = summary(&out);
    let one_out = dir.path().join("one");
    ok(&bin(&[
        "replay",
        "drives/jackknife.log",
        "--out",
        s(&one_out),
        "--no-render",
    ]));
    let one = summary(&one_out);
    // The same review as the drive alone: nothing rejected as a counter jump.
    assert_eq!(two["rejected_frames"], serde_json::json!({}), "{two}");
    assert_eq!(two["warning_cycles"], one["warning_cycles"]);
    assert_eq!(two["frames"], one["frames"]);
    assert_eq!(two["skipped_frames"], one["frames"]);
    let names: Vec<&str> = two["interfaces"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| i["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["can0", "can1"]);

    let run = bin(&[
        "replay",
        s(&log),
        "--iface",
        "can7",
        "--out",
        s(&out),
        "--no-render",
    ]);
    refused(
        &run,
        &["none of its", "can0 (1593 frames), can1 (1593 frames)"],
    );
}

#[test]
fn frames_going_back_in_time_are_said_and_a_time_span_can_be_replayed() {
    let dir = tempfile::tempdir().unwrap();
    let lines = log_lines("jackknife");
    let twice = dir.path().join("twice.log");
    let text = lines.join("\n") + "\n";
    std::fs::write(&twice, text.repeat(2)).unwrap();
    let out = dir.path().join("r");
    let run = bin(&["replay", s(&twice), "--out", s(&out), "--no-render"]);
    ok(&run);
    let back_at = lines.len() + 1;
    for needle in [
        "warning: ".to_owned(),
        "frames go back in time".to_owned(),
        format!("5.300000 s back at line {back_at}"),
        "two captures in one file".to_owned(),
        format!("split it at line {back_at}"),
        "--from/--to".to_owned(),
    ] {
        assert!(
            run.stderr.contains(&needle),
            "{needle:?} not in {}",
            run.stderr
        );
    }
    assert_eq!(summary(&out)["largest_time_reversal"]["line"], back_at);

    // --from/--to: only the frames of that span of log time.
    let run = bin(&[
        "replay",
        "drives/jackknife.log",
        "--from",
        "1765000001",
        "--to",
        "1765000002.5",
        "--out",
        s(&out),
        "--no-render",
    ]);
    ok(&run);
    let inside = lines
        .iter()
        .filter(|l| {
            let t: f64 = l[1..l.find(')').unwrap()].parse().unwrap();
            (1_765_000_001.0..=1_765_000_002.5).contains(&t)
        })
        .count();
    let sum = summary(&out);
    assert_eq!(sum["frames"], inside);
    assert_eq!(sum["skipped_frames"], lines.len() - inside);
    assert_eq!(sum["duration_s"], 1.5);
    refused(
        &bin(&["replay", "--from", "3", "--to", "2", "--out", s(&out)]),
        &["--from 3 --to 2: expected --from at most --to"],
    );
}

#[test]
fn long_replays_show_progress_also_with_several_logs_and_jobs() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r");
    let run = bin(&[
        "replay",
        "drives/jackknife.log",
        "drives/faults.log",
        "--jobs",
        "2",
        "--progress-every",
        "0",
        "--out",
        s(&out),
        "--no-render",
    ]);
    ok(&run);
    for needle in [
        "progress: drives/jackknife.log: 100% replayed",
        "(log 1 of 2)",
        "progress: drives/faults.log: 100% replayed",
        "(log 2 of 2)",
    ] {
        assert!(
            run.stderr.contains(needle),
            "{needle:?} not in {}",
            run.stderr
        );
    }
    // Halfway lines too, not only the end.
    assert!(
        run.stderr
            .contains("progress: drives/faults.log: 50% replayed"),
        "{}",
        run.stderr
    );
}

#[test]
fn a_display_larger_than_a_panel_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let config = config_with(dir.path(), "[display]\nwidth = 8192\nheight = 480");
    let out = dir.path().join("r");
    let run = bin(&[
        "replay",
        "drives/jackknife.log",
        "--config",
        s(&config),
        "--out",
        s(&out),
    ]);
    // Named by its line, as every config error is.
    let text = std::fs::read_to_string(&config).unwrap();
    let line = text.lines().position(|l| l == "width = 8192").unwrap() + 1;
    refused(
        &run,
        &[&format!(
            "default.toml:{line}: display.width = 8192: expected 240..=4096 pixels"
        )],
    );
    let config = config_with(dir.path(), "[display]\nwidth = 4096\nheight = 2160");
    let run = bin(&["check", "--config", s(&config)]);
    ok(&run);
}

#[test]
fn frames_every_says_its_cap_and_zero_writes_no_frames() {
    let dir = tempfile::tempdir().unwrap();
    // A 320x240 panel at 200 Hz: the 5.3 s drive has 1061 cycles, more than
    // the 1000-frame cap.
    let config = config_with(
        dir.path(),
        "[display]\nwidth = 320\nheight = 240\n[daemon]\ncycle_hz = 200",
    );
    let out = dir.path().join("r");
    let mut c = Command::new(BIN);
    c.args([
        "replay",
        "drives/jackknife.log",
        "--config",
        s(&config),
        "--frames-every",
        "1",
    ])
    .arg("--out")
    .arg(&out);
    let run = run_for(c, Duration::from_secs(300));
    ok(&run);
    let sum = summary(&out);
    let cycles = sum["cycles"].as_u64().unwrap();
    assert!(cycles > 1000, "{cycles}");
    assert_eq!(sum["overlay_frames"]["capped_at"], 1000);
    assert!(
        run.stderr.contains(&format!(
            "--frames-every 1 asks for {cycles} overlay frames; wrote the first 1000 (the cap)"
        )),
        "{}",
        run.stderr
    );
    // At 200 Hz, 2.5 animation frames a second of drive is one per 80 cycles,
    // each shown 0.4 s.
    assert_eq!(sum["overlay_frames"]["animation_every_cycles"], 80);
    assert_eq!(apng_delay_s(&out.join("animation.png")), 0.4);

    let run = bin(&[
        "replay",
        "drives/jackknife.log",
        "--frames-every",
        "0",
        "--out",
        s(&out),
    ]);
    ok(&run);
    assert!(!out.join("frames").exists());
    assert!(!out.join("animation.png").exists());
}

/// The first frame's delay of an APNG, in seconds.
fn apng_delay_s(path: &Path) -> f64 {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    reader.next_frame(&mut buf).unwrap();
    let fc = reader.info().frame_control().unwrap();
    f64::from(fc.delay_num) / f64::from(fc.delay_den)
}

#[test]
fn the_animation_plays_at_the_drives_pace() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r");
    ok(&bin(&["replay", "drives/jackknife.log", "--out", s(&out)]));
    // 50 Hz: one frame per 20 cycles (0.4 s of drive), shown 0.4 s: 2.5/s.
    assert_eq!(apng_delay_s(&out.join("animation.png")), 0.4);
    let sum = summary(&out);
    assert_eq!(sum["overlay_frames"]["animation_every_cycles"], 20);

    // 25 Hz: one per 10 cycles, still 0.4 s each.
    let config = config_with(dir.path(), "[daemon]\ncycle_hz = 25");
    ok(&bin(&[
        "replay",
        "drives/jackknife.log",
        "--config",
        s(&config),
        "--out",
        s(&out),
    ]));
    let sum = summary(&out);
    assert_eq!(sum["overlay_frames"]["animation_every_cycles"], 10);
    let cycles = sum["cycles"].as_u64().unwrap();
    assert_eq!(
        sum["overlay_frames"]["animation_frames"],
        cycles.div_ceil(10)
    );
    assert_eq!(apng_delay_s(&out.join("animation.png")), 0.4);
}

#[test]
fn a_utf8_byte_order_mark_costs_no_line() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("bom.log");
    let mut bytes = b"\xEF\xBB\xBF".to_vec();
    bytes.extend(std::fs::read(manifest("drives/jackknife.log")).unwrap());
    std::fs::write(&log, bytes).unwrap();
    let out = dir.path().join("r");
    ok(&bin(&["replay", s(&log), "--out", s(&out), "--no-render"]));
    let sum = summary(&out);
    assert_eq!(sum["bad_lines"], 0, "{sum}");
    assert_eq!(sum["frames"], log_lines("jackknife").len());
}

/// Found by `tests/cli_props.rs`: one frame stamped at the largest time a
/// candump line can carry (9223372036.854775 s, next to `i64::MAX` ns) made
/// the cycle grid wrap round to negative times and cycle for ever (7 GB
/// after 6 minutes). The replay now ends, with that frame counted as a jump
/// and the frames after it as going back in time.
#[test]
fn a_frame_stamped_at_the_end_of_time_does_not_hang_the_replay() {
    let dir = tempfile::tempdir().unwrap();
    let mut lines: Vec<String> = log_lines("park-fig11").into_iter().take(500).collect();
    let rest = lines[400].split_once(')').unwrap().1.to_owned();
    lines[400] = format!("(9223372036.854775){rest}");
    let log = dir.path().join("end.log");
    std::fs::write(&log, lines.join("\n") + "\n").unwrap();
    let out = dir.path().join("r");
    let mut c = Command::new(BIN);
    c.args(["replay", s(&log), "--out", s(&out), "--no-render"]);
    let run = run_for(c, Duration::from_secs(30));
    ok(&run);
    let sum = summary(&out);
    let cycles = sum["cycles"].as_u64().unwrap();
    // 1.65 s of drive at 50 Hz, and a cycle or two around the jump.
    assert!(cycles < 100, "{cycles} cycles for 1.65 s of drive");
    assert!(
        run.stderr.contains("frames go back in time"),
        "{}",
        run.stderr
    );
}

/// The plant's drives (a trailer and a hitch sensor other than the
/// config's) replay into summaries that say what the plant did: the
/// length learned to within 3 % of the truth's (the scenario's `[plant]`,
/// not our estimate), each faulty sensor named once with its fault, and
/// the report's trailer table and `trailer.png` showing the same.
#[test]
fn plant_drives_replay_into_their_ground_truth_and_the_report_shows_the_trailer() {
    // (drive, the fault the plant injects, the plant's true final length)
    let drives: [(&str, Option<&str>, f64); 6] = [
        ("learn-from-scratch", None, 3.5),
        ("trailer-swap", None, 4.0),
        ("hitch-stuck", Some("stuck"), 2.5),
        ("hitch-bias-step", Some("bias_step"), 2.5),
        ("hitch-wrong-sign", Some("wrong_sign"), 2.5),
        ("hitch-wrong-scale", Some("wrong_scale"), 2.5),
    ];
    let dir = tempfile::tempdir().unwrap();
    for (drive, fault, true_length) in drives {
        let plant = std::fs::read_to_string(manifest(&format!("drives/{drive}.toml"))).unwrap();
        assert!(
            plant.contains("[plant]") || plant.contains("[[trailer_swap]]"),
            "{drive}: not a plant drive"
        );
        let out = dir.path().join(drive);
        ok(&bin(&[
            "replay",
            &format!("drives/{drive}.log"),
            "--out",
            s(&out),
            "--no-render",
        ]));
        let sum = summary(&out);
        let (t, truth) = (&sum["trailer"], &sum["truth"]);
        assert_eq!(
            truth["true_trailer_length_m"], true_length,
            "{drive}: {truth}"
        );
        let faults = t["sensor_faults"].as_array().unwrap();
        match fault {
            None => {
                assert!(faults.is_empty(), "{drive}: false alarm {faults:?}");
                let learned = t["learned"]["length_m"].as_f64().unwrap();
                assert!(
                    (learned - true_length).abs() <= 0.03 * true_length,
                    "{drive}: learned {learned} m, truth {true_length} m"
                );
                let error = truth["final_learned_length_error_m"].as_f64().unwrap();
                assert!((error - (learned - true_length)).abs() < 1e-3, "{truth}");
                assert_eq!(t["in_use"]["learned"], true, "{drive}: {t}");
            }
            Some(kind) => {
                assert_eq!(faults.len(), 1, "{drive}: {faults:?}");
                assert_eq!(faults[0]["fault"], kind, "{drive}: {faults:?}");
                // A faulty sensor teaches nothing: the config's trailer is used.
                assert_eq!(t["in_use"]["learned"], false, "{drive}: {t}");
                assert_eq!(t["in_use"]["length_m"], true_length, "{drive}: {t}");
            }
        }
        let report = std::fs::read_to_string(out.join("report.html")).unwrap();
        assert!(
            report.contains("<img class=\"plot\" src=\"trailer.png\""),
            "{drive}"
        );
        let table = report
            .split("<table id=\"trailer\">")
            .nth(1)
            .and_then(|rest| rest.split("</table>").next())
            .unwrap_or_else(|| panic!("{drive}: no trailer table in the report"));
        let learned_row = format!("<td>{} m ± ", t["learned"]["length_m"]);
        assert!(
            table.contains(&learned_row),
            "{drive}: {learned_row:?} not in {table}"
        );
        assert!(
            table.contains(&format!("<td>{true_length} m (learned − true: ")),
            "{drive}: {table}"
        );
        assert!(
            table.contains(&format!(
                "<td>hitch-sensor faults</td><td>{}</td>",
                faults.len()
            )),
            "{drive}: {table}"
        );
        for f in faults {
            let row = format!(
                "<td>fault at {} s</td><td>{} ({})</td>",
                f["time_s"].as_f64().unwrap(),
                f["reason"].as_str().unwrap(),
                f["fault"].as_str().unwrap()
            );
            assert!(table.contains(&row), "{drive}: {row:?} not in {table}");
        }
        // trailer.png's length panel spans the truth.
        let axes = plot_axes(&out.join("trailer.png"));
        assert_eq!(axes.len(), 2, "{drive}: {axes:?}");
        let y = axes[0]["y_range"].as_array().unwrap();
        let (lo, hi) = (y[0].as_f64().unwrap(), y[1].as_f64().unwrap());
        assert!(lo < true_length && true_length < hi, "{drive}: {axes:?}");
    }
}
