//! `daemon.trailer_message` through the daemon's state machine
//! ([`DaemonState::handle`], no I/O, the clock passed in): when the frames
//! go out, and that a learning drive fed to it as the bus would deliver it
//! ends on the values `replay` of the same log writes into its review, and
//! on the drive's truth (its scenario's `[plant]`). The kernel's part is
//! the vcan harness's (`learning_drive_live_matches_replay` in
//! tests/vcan.rs).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod can_support;
mod trailer_frames;

use std::path::{Path, PathBuf};
use std::process::Command;
use trailer_advisor::can::CanFrame;
use trailer_advisor::config::Config;
use trailer_advisor::daemon::{Action, DaemonState, Event, Outgoing, ProcessUsage, Setup};
use trailer_advisor::logs::candump;
use trailer_frames::{ReplayedTrailer, TrailerDecoder, TrailerFrame, assert_near_truth, truth};

const MS: i64 = 1_000_000;

fn manifest(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// The default config with an absolute DBC path and `daemon` lines added,
/// written to `dir/vehicle.toml`.
fn write_config(dir: &Path, daemon: &str) -> PathBuf {
    let text = std::fs::read_to_string(manifest("firmware-config/default.toml")).unwrap();
    let dbc = manifest("dbc/reference.dbc");
    let text = text.replace(
        "dbc = \"../dbc/reference.dbc\"",
        &format!("dbc = {:?}", dbc.display().to_string()),
    );
    let path = dir.join("vehicle.toml");
    std::fs::write(&path, format!("{text}\n[daemon]\n{daemon}\n")).unwrap();
    path
}

fn state(path: &Path) -> DaemonState {
    let config = Config::load(path).unwrap();
    DaemonState::new(
        config,
        Setup {
            config_path: path.to_owned(),
            dbc_override: None,
            bus_name: "test0".into(),
            display_fps: None,
            watchdog: None,
        },
    )
    .unwrap()
}

/// The trailer frames among `actions`.
fn trailer_sends(actions: Vec<Action>) -> Vec<CanFrame> {
    actions
        .into_iter()
        .filter_map(|a| match a {
            Action::Send {
                frame,
                what: Outgoing::Trailer,
            } => Some(frame),
            _ => None,
        })
        .collect()
}

/// Started and the bus open at `t0_ns`.
fn open(state: &mut DaemonState, t0_ns: i64) {
    let started = state.handle(
        t0_ns,
        Event::Started {
            usage: ProcessUsage::default(),
        },
    );
    assert!(started.iter().any(|a| matches!(a, Action::OpenBus(_))));
    state.handle(t0_ns, Event::BusOpened);
}

/// With no input at all: a frame at the first cycle and then every second
/// (GenMsgCycleTime 1000 ms), at the 20 ms cycles; none while the bus is
/// closed (a read failure at 1950 ms closes it, 100 ms of back-off reopen
/// it), the one due at 2000 ms at the first cycle after the reopen (2060
/// ms), then the grid again. The counter steps by one, the CRC is the
/// bitwise one, and the values are the config's: nothing learned (prior),
/// `trailer.length_m` 2.5 m with σ 30 % of it, `vehicle.hitch_offset_m`
/// 1.05 m, no sensor offset, no fault, no prediction scored (SNA).
#[test]
fn a_frame_every_second_with_the_configs_trailer_before_any_input() {
    let dir = tempfile::tempdir().unwrap();
    let path = write_config(dir.path(), "trailer_message = \"ADVISOR_TRAILER\"");
    let mut daemon = state(&path);
    open(&mut daemon, 0);
    let decoder = TrailerDecoder::new(&manifest("dbc/reference.dbc"));
    let mut sent: Vec<(i64, TrailerFrame)> = Vec::new();
    for t_ms in (0..=3500).step_by(10) {
        let t = t_ms * MS;
        let mut actions = Vec::new();
        if t_ms % 20 == 0 {
            actions.extend(daemon.handle(t, Event::CycleDue));
        }
        if t_ms == 1950 {
            actions.extend(daemon.handle(
                t,
                Event::ReadFailed {
                    error: "test".into(),
                },
            ));
        }
        let deadlines = daemon.deadlines(t);
        if deadlines.reopen_ns == Some(t) {
            let reopen = daemon.handle(t, Event::ReopenDue);
            assert!(reopen.iter().any(|a| matches!(a, Action::OpenBus(_))));
            actions.extend(daemon.handle(t, Event::BusOpened));
        }
        actions.extend(daemon.handle(t, Event::Settle));
        for frame in trailer_sends(actions) {
            sent.push((t_ms, decoder.decode(&frame).unwrap()));
        }
    }
    let times: Vec<i64> = sent.iter().map(|(t, _)| *t).collect();
    assert_eq!(times, [0, 1000, 2060, 3000]);
    for (n, (t, f)) in sent.iter().enumerate() {
        let what = format!("at {t} ms: {f:?}");
        assert_eq!(usize::from(f.counter), n, "{what}");
        assert!(f.crc_ok, "{what}");
        assert_eq!(f.learn_state, "prior", "{what}");
        assert_eq!(f.sensor_fault, "none", "{what}");
        assert!(!f.learned_in_use && f.learning && f.monitoring, "{what}");
        assert!((f.length_m - 2.5).abs() < 1e-9, "{what}");
        assert!((f.length_sigma_m - 0.75).abs() < 1e-9, "{what}");
        assert!((f.hitch_offset_m - 1.05).abs() < 1e-9, "{what}");
        assert!(f.sensor_offset_deg.abs() < 1e-9, "{what}");
        assert_eq!((f.error_p50_deg, f.error_p95_deg), (None, None), "{what}");
    }
}

/// Without the key, no trailer frame, ever.
#[test]
fn no_frame_without_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let path = write_config(dir.path(), "summary_interval_s = 1.0");
    let mut daemon = state(&path);
    open(&mut daemon, 0);
    for t_ms in (0..=2000).step_by(20) {
        let actions = daemon.handle(t_ms * MS, Event::CycleDue);
        assert!(trailer_sends(actions).is_empty(), "at {t_ms} ms");
    }
}

/// drives/learn-from-scratch (the true trailer 3.5 m where the config says
/// 2.5 m, the sensor 1.5° high) fed to the daemon's state as the bus gives
/// it: each frame at its log time, the timer's cycles due before it first
/// (the 20 ms grid from the first frame, as `replay` cycles). The last
/// ADVISOR_TRAILER frame, a second after the drive, says what `replay` of
/// the same log wrote into summary.json, within the frame's steps, and
/// is within the learning tolerances of the truth.
#[test]
fn a_learning_drive_through_the_daemon_ends_where_replay_ends() {
    let dir = tempfile::tempdir().unwrap();
    let path = write_config(dir.path(), "trailer_message = \"ADVISOR_TRAILER\"");
    let log_path = manifest("drives/learn-from-scratch.log");
    let log = std::fs::read(&log_path).unwrap();
    let frames: Vec<_> = candump::records(&log).map(|r| r.unwrap().timed()).collect();
    let t0 = frames[0].timestamp_ns;
    let end = frames[frames.len() - 1].timestamp_ns;
    let mut daemon = state(&path);
    open(&mut daemon, t0);
    let decoder = TrailerDecoder::new(&manifest("dbc/reference.dbc"));
    let mut sent: Vec<(i64, TrailerFrame)> = Vec::new();
    // The timer's cycles due before `t`, each frame sent recorded.
    let mut cycles_before = |daemon: &mut DaemonState, t: i64| loop {
        let due = daemon.deadlines(t).cycle_ns;
        if due >= t {
            break;
        }
        for frame in trailer_sends(daemon.handle(due, Event::CycleDue)) {
            sent.push((due, decoder.decode(&frame).unwrap()));
        }
    };
    for frame in &frames {
        cycles_before(&mut daemon, frame.timestamp_ns);
        // The timer runs the cycles: a frame triggers none.
        let actions = daemon.handle(frame.timestamp_ns, Event::Frame(*frame));
        assert!(trailer_sends(actions).is_empty());
    }
    cycles_before(&mut daemon, end + 1_100 * MS);

    let out = dir.path().join("review");
    let replay = Command::new(env!("CARGO_BIN_EXE_trailer-advisor"))
        .arg("replay")
        .arg(&log_path)
        .args(["--no-render", "--config"])
        .arg(&path)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        replay.status.success(),
        "{}",
        String::from_utf8_lossy(&replay.stderr)
    );
    let replayed = ReplayedTrailer::read(&out.join("summary.json"));

    // A frame every second of the drive.
    let span_s = (end - t0) as f64 / 1e9;
    assert!(
        sent.len() as f64 >= span_s.floor(),
        "{} frames over {span_s:.1} s",
        sent.len()
    );
    assert!(sent.iter().all(|(_, f)| f.crc_ok));
    let (last_t, last) = sent[sent.len() - 1];
    assert!(
        last_t > end,
        "the last frame at {last_t} ns, the drive ends at {end} ns"
    );
    let worst = replayed.assert_matches(&last);
    assert_near_truth(&last, truth(&manifest("drives/learn-from-scratch.toml")));
    // Learned, and used, within the drive: the frames say when.
    let learned_at = sent
        .iter()
        .find(|(_, f)| f.learned_in_use)
        .map(|(t, _)| (t - t0) as f64 / 1e9)
        .unwrap();
    println!(
        "MEASURED daemon state vs replay on learn-from-scratch: {} frames; learned in use from \
         {learned_at:.0} s; last: {} L_T {:.3} ± {:.3} m, L_H {:.3} m, offset {:.3}°, p50 {:?}° \
         p95 {:?}°; replay {:?}; largest difference {worst:.2} steps",
        sent.len(),
        last.learn_state,
        last.length_m,
        last.length_sigma_m,
        last.hitch_offset_m,
        last.sensor_offset_deg,
        last.error_p50_deg,
        last.error_p95_deg,
        replayed,
    );
}

/// `check` of a config with `daemon` lines (and the DBC `dbc`): its exit
/// code and stderr.
fn check(dir: &Path, daemon: &str, dbc: Option<&Path>) -> (PathBuf, i32, String) {
    let path = write_config(dir, daemon);
    if let Some(dbc) = dbc {
        let text = std::fs::read_to_string(&path).unwrap().replace(
            &format!("{:?}", manifest("dbc/reference.dbc").display().to_string()),
            &format!("{:?}", dbc.display().to_string()),
        );
        std::fs::write(&path, text).unwrap();
    }
    let out = Command::new(env!("CARGO_BIN_EXE_trailer-advisor"))
        .args(["check", "--config"])
        .arg(&path)
        .output()
        .unwrap();
    (
        path,
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A message the daemon cannot send as the trailer message is refused by
/// `check` (as by `replay` and `run`, which build the same parameters) in
/// one line naming the file, the key's line and why: not in the DBC, one
/// the daemon already sends, one without the signals or the cycle time.
#[test]
fn check_refuses_a_trailer_message_it_cannot_send_in_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let no_cycle = dir.path().join("no-cycle.dbc");
    let dbc = std::fs::read_to_string(manifest("dbc/reference.dbc")).unwrap();
    assert!(dbc.contains("BA_ \"GenMsgCycleTime\" BO_ 962 1000;\n"));
    std::fs::write(
        &no_cycle,
        dbc.replace("BA_ \"GenMsgCycleTime\" BO_ 962 1000;\n", ""),
    )
    .unwrap();
    for (daemon, dbc, reason) in [
        (
            "trailer_message = \"NOPE\"",
            None,
            "message `NOPE` is not in the DBC".to_owned(),
        ),
        (
            "trailer_message = \"TRAILER_ADVISORY\"",
            None,
            "TRAILER_ADVISORY is the [can.output] message: name a message of its own".to_owned(),
        ),
        (
            "health_message = \"ADVISOR_HEALTH\"\ntrailer_message = \"ADVISOR_HEALTH\"",
            None,
            "ADVISOR_HEALTH is daemon.health_message too: name a message of its own".to_owned(),
        ),
        (
            "trailer_message = \"ADVISOR_HEALTH\"",
            None,
            "signal `TrailerCounter` is not in message ADVISOR_HEALTH".to_owned(),
        ),
        (
            "trailer_message = \"ADVISOR_TRAILER\"",
            Some(no_cycle.as_path()),
            "ADVISOR_TRAILER has no GenMsgCycleTime in its DBC: the daemon sends it at that period"
                .to_owned(),
        ),
    ] {
        let (path, code, err) = check(dir.path(), daemon, dbc);
        let text = std::fs::read_to_string(&path).unwrap();
        let line = text
            .lines()
            .position(|l| l.starts_with("trailer_message"))
            .unwrap()
            + 1;
        let prefix = format!("error: {}:{line}: daemon.trailer_message: ", path.display());
        assert_eq!(code, 2, "{daemon}: {err}");
        assert_eq!(err.lines().count(), 1, "{daemon}: {err}");
        assert!(
            err.starts_with(&prefix) && err.trim_end().ends_with(&reason),
            "{daemon}: {err}expected {prefix}…{reason}"
        );
    }
    // The shipped DBC's message is accepted.
    let (_, code, err) = check(dir.path(), "trailer_message = \"ADVISOR_TRAILER\"", None);
    assert_eq!(code, 0, "{err}");
}
