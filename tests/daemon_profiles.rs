//! The daemon's trailer profiles on any host: the [`DaemonState`] of `run`
//! with a state directory, driven by the bundled drives' frames on their
//! recorded clock (a timer cycle every 20 ms, as the loop runs it), its
//! profile actions carried out on a real [`ProfileStore`] in a temporary
//! folder, as the loop does. What it must write is judged against each
//! drive's truth (its scenario's `[plant]`, else the config's trailer),
//! never against what the code computed. The kernel's part (the daemon on
//! vcan, SIGTERM, a kill mid-write) is tests/vcan.rs's, under QEMU.
#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use trailer_advisor::can::TimedFrame;
use trailer_advisor::config::Config;
use trailer_advisor::core::learn::LearnState;
use trailer_advisor::daemon::{
    Action, DaemonState, Event, ProfileOptions, Report, Setup, Signal, StateDir, WriteOutcome,
};
use trailer_advisor::profile::{Profile, ProfileStore, TrailerName, WriteReason};

const MS: i64 = 1_000_000;
const CYCLE_NS: i64 = 20 * MS;

fn manifest(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// The default config with an absolute DBC path and `edit` applied.
fn write_config(dir: &Path, edit: impl Fn(&str) -> String) -> PathBuf {
    let text = std::fs::read_to_string(manifest("firmware-config/default.toml")).unwrap();
    let dbc = manifest("dbc/reference.dbc");
    let text = text.replace(
        "dbc = \"../dbc/reference.dbc\"",
        &format!("dbc = {:?}", dbc.display().to_string()),
    );
    let path = dir.join("vehicle.toml");
    std::fs::write(&path, edit(&text)).unwrap();
    path
}

fn frames_of(log: &Path) -> Vec<TimedFrame> {
    let bytes = std::fs::read(log).unwrap();
    trailer_advisor::logs::candump::records(&bytes)
        .map(|r| r.unwrap().timed())
        .collect()
}

/// The truth of a drive: its `[plant]` trailer length and sensor offset,
/// where the scenario sets them, else the config's (2.5 m, 0°).
fn truth(drive: &str) -> (f64, f64) {
    let text = std::fs::read_to_string(manifest(&format!("drives/{drive}.toml"))).unwrap();
    let scenario: toml::Value = toml::from_str(&text).unwrap();
    let plant = scenario.get("plant");
    let number = |key: &str| {
        plant
            .and_then(|p| p.get(key))
            .and_then(toml::Value::as_float)
    };
    (
        number("trailer_length_m").unwrap_or(2.5),
        number("hitch_offset_deg").unwrap_or(0.0),
    )
}

/// What the daemon asked the store for, with the daemon's clock.
#[derive(Debug, Default)]
struct Record {
    saves: Vec<(i64, Profile, WriteReason)>,
    loads: Vec<TrailerName>,
    actives: Vec<TrailerName>,
    logs: Vec<Report>,
    exited: bool,
}

/// A daemon state and the store its actions are carried out on.
struct Harness {
    state: DaemonState,
    store: ProfileStore,
    record: Record,
    /// When the next timer cycle is due.
    next_cycle_ns: Option<i64>,
}

impl Harness {
    fn start(config_path: &Path, state_dir: &Path, trailer: Option<&str>, now_ns: i64) -> Self {
        let config = Config::load(config_path).unwrap();
        let setup = Setup {
            config_path: config_path.to_owned(),
            dbc_override: None,
            bus_name: "fake0".into(),
            display_fps: None,
            watchdog: None,
        };
        let options = ProfileOptions {
            state_dir: Some(state_dir.to_owned()),
            trailer: trailer.map(|t| TrailerName::new(t).unwrap()),
        };
        let store = ProfileStore::open(state_dir).unwrap();
        let state = DaemonState::with_profiles(
            config,
            setup,
            options,
            StateDir::Open(state_dir.to_owned()),
        )
        .unwrap();
        let mut h = Self {
            state,
            store,
            record: Record::default(),
            next_cycle_ns: None,
        };
        h.handle(
            now_ns,
            Event::Started {
                usage: Default::default(),
            },
        );
        h.handle(now_ns, Event::BusOpened);
        h
    }

    /// Hands `event` to the state and carries out what it returns, as the
    /// loop does (answers first).
    fn handle(&mut self, now_ns: i64, event: Event) {
        let mut queue: std::collections::VecDeque<Action> = self.state.handle(now_ns, event).into();
        while let Some(action) = queue.pop_front() {
            let answer = match action {
                Action::ReadActive => Some(Event::ActiveRead(
                    self.store.active().map_err(|e| e.to_string()),
                )),
                Action::LoadProfile(name) => {
                    self.record.loads.push(name.clone());
                    Some(Event::ProfileLoaded {
                        path: self.store.path_of(&name),
                        result: self.store.load(&name).map_err(|e| e.to_string()),
                        name,
                    })
                }
                Action::SaveProfile { profile, reason } => {
                    self.record.saves.push((now_ns, (*profile).clone(), reason));
                    Some(Event::ProfileWritten(WriteOutcome {
                        result: self.store.save(&profile).map_err(|e| e.to_string()),
                        profile: Some(profile),
                        reason: Some(reason),
                    }))
                }
                Action::SetActive(name) => {
                    self.record.actives.push(name.clone());
                    Some(Event::ProfileWritten(WriteOutcome {
                        result: self
                            .store
                            .set_active(&name)
                            .map(|()| self.store.active_path())
                            .map_err(|e| e.to_string()),
                        profile: None,
                        reason: None,
                    }))
                }
                Action::Log(report) => {
                    self.record.logs.push(report);
                    None
                }
                Action::Exit => {
                    self.record.exited = true;
                    None
                }
                Action::LoadConfig(path) => {
                    Some(Event::ConfigLoaded(Config::load(&path).map(Box::new)))
                }
                _ => None,
            };
            if let Some(answer) = answer {
                for a in self.state.handle(now_ns, answer).into_iter().rev() {
                    queue.push_front(a);
                }
            }
        }
    }

    /// The frames on their clock, with every timer cycle due before each.
    fn drive(&mut self, frames: &[TimedFrame]) {
        for f in frames {
            let mut next = *self.next_cycle_ns.get_or_insert(f.timestamp_ns);
            while next <= f.timestamp_ns {
                self.handle(next, Event::CycleDue);
                next += CYCLE_NS;
            }
            self.next_cycle_ns = Some(next);
            self.handle(f.timestamp_ns, Event::Frame(*f));
        }
    }

    fn stop(&mut self, now_ns: i64) {
        self.handle(now_ns, Event::Signal(Signal::Terminate));
        assert!(self.record.exited, "no exit after SIGTERM");
    }

    /// The profile logs, as text.
    fn profile_logs(&self) -> Vec<String> {
        self.record
            .logs
            .iter()
            .filter_map(|r| match r {
                Report::Profile(p) => Some(format!("{p:?}")),
                _ => None,
            })
            .collect()
    }
}

/// Within 3 % of the true length and 0.2° of the true offset: what the
/// estimator promises once learned (the README's learning targets).
fn near_truth(p: &Profile, (length_m, offset_deg): (f64, f64)) -> bool {
    (p.trailer_length_m - length_m).abs() <= 0.03 * length_m
        && (p.sensor_offset_deg - offset_deg).abs() <= 0.2
}

/// `drives/learn-from-scratch` (true L_T 3.5 m, offset 1.5°; the config
/// says 2.5 m, 0°) with a state directory: the profile is written once
/// learned (after its confirmation travel) and at SIGTERM, within 3 % and
/// 0.2° of the truth; `active` names the trailer. A restart reads it as
/// the prior: the first cycle already predicts with its length, the
/// tracker's prior is its values.
#[test]
fn the_daemon_writes_the_learned_profile_and_starts_from_it() {
    let dir = tempfile::tempdir().unwrap();
    let config = write_config(dir.path(), str::to_owned);
    let state_dir = dir.path().join("state");
    let frames = frames_of(&manifest("drives/learn-from-scratch.log"));
    let t0 = frames[0].timestamp_ns;
    let end = frames.last().unwrap().timestamp_ns;
    let truth = truth("learn-from-scratch");
    assert_eq!(truth, (3.5, 1.5));

    let mut daemon = Harness::start(&config, &state_dir, None, t0);
    let default = TrailerName::new("default").unwrap();
    assert_eq!(daemon.record.loads, vec![default.clone()]);
    assert_eq!(daemon.record.actives, vec![default.clone()]);
    daemon.drive(&frames);
    let during = daemon.record.saves.len();
    daemon.stop(end + CYCLE_NS);
    let saves = &daemon.record.saves;
    println!(
        "MEASURED learn-from-scratch: {} writes: {}",
        saves.len(),
        saves
            .iter()
            .map(|(t, p, why)| format!(
                "{:.2} s {} L_T {:.4} m offset {:.3} deg at {:.1} m",
                (t - t0) as f64 * 1e-9,
                why.name(),
                p.trailer_length_m,
                p.sensor_offset_deg,
                p.distance_m
            ))
            .collect::<Vec<_>>()
            .join("; ")
    );
    assert!(during >= 1, "nothing written while driving");
    assert_eq!(saves[0].2, WriteReason::Learned);
    assert_eq!(saves.last().unwrap().2, WriteReason::Finish);
    // The rate bound: writes while driving at least 60 s apart.
    for pair in saves[..during].windows(2) {
        assert!(pair[1].0 - pair[0].0 >= 60_000 * MS, "{saves:?}");
    }
    for (_, p, _) in saves {
        assert!(
            matches!(
                p.state,
                LearnState::Learned | LearnState::DiffersFromProfile
            ),
            "{p:?}"
        );
    }
    let last = &saves.last().unwrap().1;
    assert!(near_truth(last, truth), "{last:?}");
    let on_disk = daemon.store.load(&default).unwrap().unwrap();
    assert_eq!(on_disk, *last);
    assert_eq!(daemon.store.active().unwrap(), Some(default.clone()));

    // The restart: the profile is the prior from the first cycle on.
    let mut again = Harness::start(&config, &state_dir, None, t0);
    assert!(again.record.actives.is_empty(), "active unchanged");
    let logs = again.profile_logs();
    assert!(logs.iter().any(|l| l.starts_with("Loaded")), "{logs:?}");
    let tracker = again.state.pipeline().trailer.as_ref().unwrap();
    let prior = &tracker.params().learn;
    assert_eq!(prior.trailer_length_m, last.trailer_length_m);
    assert_eq!(prior.sensor_offset_rad, last.sensor_offset_deg.to_radians());
    again.drive(&frames[..50]);
    let geometry = &again.state.pipeline().advisor.predictor.geometry;
    assert!(
        (geometry.trailer_length_m - truth.0).abs() <= 0.03 * truth.0,
        "the first cycles predict with {} m",
        geometry.trailer_length_m
    );
}

/// SIGHUP with a learned profile loaded: the profile stays the prior and
/// the tracker keeps what it learned since the start, whether the new
/// config changes nothing of the trailer (another summary interval) or is
/// refused (broken TOML); the advisory goes on predicting with the learned
/// trailer, and the drive ends on the truth.
#[test]
fn sighup_with_a_profile_loaded_keeps_the_profile_and_the_learning() {
    let dir = tempfile::tempdir().unwrap();
    let config = write_config(dir.path(), str::to_owned);
    let state_dir = dir.path().join("state");
    let frames = frames_of(&manifest("drives/learn-from-scratch.log"));
    let t0 = frames[0].timestamp_ns;
    let end = frames.last().unwrap().timestamp_ns;
    let truth = truth("learn-from-scratch");
    // A first run learns the trailer and writes its profile.
    let mut first = Harness::start(&config, &state_dir, None, t0);
    first.drive(&frames);
    first.stop(end + CYCLE_NS);
    let written = first.record.saves.last().unwrap().1.clone();
    assert!(near_truth(&written, truth), "{written:?}");

    let mut daemon = Harness::start(&config, &state_dir, None, t0);
    let third = frames.len() / 3;
    daemon.drive(&frames[..third]);
    let tracker = |h: &Harness| h.state.pipeline().trailer.clone().unwrap();
    let before = tracker(&daemon);
    assert_eq!(
        before.params().learn.trailer_length_m,
        written.trailer_length_m
    );
    assert!(
        before.estimate().distance_m > 10.0,
        "{:?}",
        before.estimate()
    );
    let at = frames[third].timestamp_ns;
    for (what, text) in [
        (
            "another summary interval",
            std::fs::read_to_string(&config).unwrap() + "\n[daemon]\nsummary_interval_s = 5.0\n",
        ),
        ("broken TOML", "[vehicle\n".to_owned()),
    ] {
        std::fs::write(&config, text).unwrap();
        let logs = daemon.record.logs.len();
        daemon.handle(at, Event::Signal(Signal::Hangup));
        let reports: Vec<String> = daemon.record.logs[logs..]
            .iter()
            .map(|r| format!("{r:?}"))
            .collect();
        let expected = if what == "broken TOML" {
            "ReloadRefused"
        } else {
            "Reloaded"
        };
        assert!(
            reports.iter().any(|r| r.starts_with(expected)),
            "{what}: {reports:?}"
        );
        let after = tracker(&daemon);
        assert_eq!(after.params(), before.params(), "{what}: the prior changed");
        assert_eq!(
            after.estimate(),
            before.estimate(),
            "{what}: learning restarted"
        );
        assert_eq!(after.in_use(), before.in_use(), "{what}");
        assert_eq!(
            daemon
                .state
                .pipeline()
                .advisor
                .predictor
                .geometry
                .trailer_length_m,
            before.in_use().trailer_length_m,
            "{what}: the advisor's trailer"
        );
    }
    daemon.drive(&frames[third..]);
    let last = tracker(&daemon).estimate();
    assert!(
        last.distance_m > before.estimate().distance_m + 100.0,
        "{last:?}"
    );
    assert!(
        (last.trailer_length_m - truth.0).abs() <= 0.03 * truth.0
            && (last.sensor_offset_rad.to_degrees() - truth.1).abs() <= 0.2,
        "{last:?}"
    );
    println!(
        "MEASURED SIGHUP with the profile loaded (L_T {:.4} m): the tracker kept, {:.1} m learned before it, at the end L_T {:.4} m, offset {:.3}°",
        written.trailer_length_m,
        before.estimate().distance_m,
        last.trailer_length_m,
        last.sensor_offset_rad.to_degrees()
    );
}

/// The sensor-fault drives (stuck at 12 s, a +3° bias step at 12 s, a
/// wrong scale, a wrong sign): whatever is written is the trailer before
/// the fault (the config's 2.5 m, offset 0, the truth of these drives),
/// never what the fault made of it.
#[test]
fn a_sensor_fault_never_writes_a_wrong_profile() {
    for drive in [
        "hitch-stuck",
        "hitch-bias-step",
        "hitch-wrong-scale",
        "hitch-wrong-sign",
        "faults",
    ] {
        let dir = tempfile::tempdir().unwrap();
        let config = write_config(dir.path(), str::to_owned);
        let state_dir = dir.path().join("state");
        let frames = frames_of(&manifest(&format!("drives/{drive}.log")));
        let t0 = frames[0].timestamp_ns;
        let mut daemon = Harness::start(&config, &state_dir, Some("t"), t0);
        daemon.drive(&frames);
        daemon.stop(frames.last().unwrap().timestamp_ns + CYCLE_NS);
        let truth = truth(drive);
        println!(
            "MEASURED {drive}: {} writes {:?}",
            daemon.record.saves.len(),
            daemon
                .record
                .saves
                .iter()
                .map(|(_, p, _)| (p.trailer_length_m, p.hitch_offset_m, p.sensor_offset_deg))
                .collect::<Vec<_>>()
        );
        for (_, p, _) in &daemon.record.saves {
            assert!(near_truth(p, truth), "{drive}: wrote {p:?}");
            assert!(
                (p.hitch_offset_m - 1.05).abs() <= 0.5,
                "{drive}: wrote {p:?}"
            );
        }
    }
}

/// `learn-from-scratch` with a fault once it is learned and written (the
/// first write comes at 12.0 s): the sensor stuck from 14 s, or its zero
/// stepping by +3° at 14 s, while the rig still weaves. The candidate
/// waiting for its confirmation travel then holds the fault's onset: it
/// is never written, and what is on disk stays the trailer before the
/// fault (3.5 m, 1.5°), at SIGTERM too.
#[test]
fn a_fault_after_learning_keeps_the_profile_from_before_it() {
    for (what, plant) in [
        ("stuck at 14 s", "hitch_stuck_at_s = 14.0"),
        (
            "+3 deg bias step at 14 s",
            "hitch_bias_step_deg = 3.0\nhitch_bias_step_at_s = 14.0",
        ),
    ] {
        let dir = tempfile::tempdir().unwrap();
        let text = std::fs::read_to_string(manifest("drives/learn-from-scratch.toml")).unwrap();
        let scenario = text
            .replace(
                "config = \"../firmware-config/default.toml\"",
                &format!(
                    "config = {:?}",
                    manifest("firmware-config/default.toml")
                        .display()
                        .to_string()
                ),
            )
            .replace("[plant]\n", &format!("[plant]\n{plant}\n"));
        let scenario_path = dir.path().join("faulty.toml");
        std::fs::write(&scenario_path, scenario).unwrap();
        let log = dir.path().join("faulty-drive.log");
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_trailer-advisor"))
            .arg("sim")
            .arg(&scenario_path)
            .arg("--out")
            .arg(&log)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let config = write_config(dir.path(), str::to_owned);
        let state_dir = dir.path().join("state");
        let frames = frames_of(&log);
        let t0 = frames[0].timestamp_ns;
        let mut daemon = Harness::start(&config, &state_dir, None, t0);
        daemon.drive(&frames);
        daemon.stop(frames.last().unwrap().timestamp_ns + CYCLE_NS);
        let saves = &daemon.record.saves;
        println!(
            "MEASURED learn-from-scratch, {what}: writes at {:?} s",
            saves
                .iter()
                .map(|(t, p, _)| (
                    ((t - t0) as f64 * 1e-7).round() / 100.0,
                    p.trailer_length_m,
                    p.sensor_offset_deg
                ))
                .collect::<Vec<_>>()
        );
        assert!(
            !saves.is_empty(),
            "{what}: learned before the fault, written"
        );
        for (t, p, _) in saves {
            assert!(
                *t - t0 < 14_000 * MS,
                "{what}: a write after the fault: {p:?}"
            );
            assert!(near_truth(p, truth("learn-from-scratch")), "{what}: {p:?}");
        }
        let on_disk = daemon
            .store
            .load(&TrailerName::new("default").unwrap())
            .unwrap()
            .unwrap();
        assert!(
            near_truth(&on_disk, truth("learn-from-scratch")),
            "{what}: {on_disk:?}"
        );
    }
}

/// A corrupt profile in the state directory: refused with its path and
/// reason in one log line, the config's trailer is the prior, and the
/// next write replaces the file with a valid one.
#[test]
fn a_corrupt_profile_is_refused_and_the_config_used() {
    let dir = tempfile::tempdir().unwrap();
    let config = write_config(dir.path(), str::to_owned);
    let state_dir = dir.path().join("state");
    std::fs::create_dir_all(state_dir.join("trailers")).unwrap();
    let path = state_dir.join("trailers/boat.toml");
    std::fs::write(
        &path,
        "format_version = 1\nname = \"boat\"\ntrailer_length_m = nan\n",
    )
    .unwrap();
    let frames = frames_of(&manifest("drives/learn-from-scratch.log"));
    let mut daemon = Harness::start(&config, &state_dir, Some("boat"), frames[0].timestamp_ns);
    let refused: Vec<String> = daemon
        .profile_logs()
        .into_iter()
        .filter(|l| l.starts_with("Refused"))
        .collect();
    assert_eq!(refused.len(), 1, "{:?}", daemon.profile_logs());
    assert!(
        refused[0].contains(&path.display().to_string()),
        "{refused:?}"
    );
    let prior = &daemon
        .state
        .pipeline()
        .trailer
        .as_ref()
        .unwrap()
        .params()
        .learn;
    assert_eq!(prior.trailer_length_m, 2.5, "the config's length");
    daemon.drive(&frames);
    daemon.stop(frames.last().unwrap().timestamp_ns + CYCLE_NS);
    let loaded = daemon
        .store
        .load(&TrailerName::new("boat").unwrap())
        .unwrap()
        .unwrap();
    assert!(
        near_truth(&loaded, truth("learn-from-scratch")),
        "{loaded:?}"
    );
}

/// The trailer lights (`BODY_STATUS.TrailerLightsConnected`, mapped by
/// `[can.trailer_select]` with `1 = "boat"`; `trailer.profile = "box"`)
/// switch on at 30 s of `learn-from-scratch`: after 1 s of readings the
/// daemon writes box's profile (learned by then) and reads boat's (none:
/// the tracker starts over from the config), and `active` names boat.
#[test]
fn a_mapped_can_signal_changes_the_trailer_and_its_profile() {
    let dir = tempfile::tempdir().unwrap();
    let config = write_config(dir.path(), |t| {
        t.replace("[trailer]\n", "[trailer]\nprofile = \"box\"\n")
            + "\n[can.trailer_select]\nmessage = \"BODY_STATUS\"\nsignal = \"TrailerLightsConnected\"\n\n[can.trailer_select.trailers]\n1 = \"boat\"\n"
    });
    let state_dir = dir.path().join("state");
    let mut frames = frames_of(&manifest("drives/learn-from-scratch.log"));
    let t0 = frames[0].timestamp_ns;
    let end = frames.last().unwrap().timestamp_ns;
    let switch_ns = t0 + 30_000 * MS;
    // BODY_STATUS (0x3A0) every 100 ms: TrailerLightsConnected is bit 20
    // (byte 2, bit 4), little-endian, as the DBC lays it out.
    let mut t = t0;
    while t <= end {
        let lights = if t >= switch_ns { 0x10 } else { 0x00 };
        frames.push(TimedFrame {
            timestamp_ns: t,
            frame: trailer_advisor::can::CanFrame::classical(
                0x3A0,
                false,
                &[0, 0, lights, 0, 0, 0, 0, 0],
            )
            .unwrap(),
        });
        t += 100 * MS;
    }
    frames.sort_by_key(|f| f.timestamp_ns);
    let mut daemon = Harness::start(&config, &state_dir, None, t0);
    let box_name = TrailerName::new("box").unwrap();
    let boat = TrailerName::new("boat").unwrap();
    assert_eq!(daemon.record.loads, vec![box_name.clone()]);
    daemon.drive(&frames);
    daemon.stop(end + CYCLE_NS);
    assert_eq!(daemon.record.loads, vec![box_name.clone(), boat.clone()]);
    assert_eq!(daemon.record.actives, vec![box_name.clone(), boat.clone()]);
    let box_saves: Vec<_> = daemon
        .record
        .saves
        .iter()
        .filter(|(_, p, _)| p.name == box_name)
        .collect();
    let (at, last_box, why) = box_saves.last().unwrap();
    assert_eq!(*why, WriteReason::Finish, "written at the change");
    // The change after 1 s of readings (within a cycle and a frame).
    let after = at - switch_ns;
    assert!(
        (1_000 * MS..=1_000 * MS + 100 * MS + CYCLE_NS).contains(&after),
        "box written {} ms after the lights came on",
        after / MS
    );
    assert!(
        near_truth(last_box, truth("learn-from-scratch")),
        "{last_box:?}"
    );
    assert_eq!(
        daemon.store.load(&box_name).unwrap().as_ref(),
        Some(last_box)
    );
    assert_eq!(daemon.store.active().unwrap(), Some(boat.clone()));
    // Boat started over: only the drive after the change is in its
    // travel (a write of boat, if any, rests on less than box's).
    for (_, p, _) in daemon
        .record
        .saves
        .iter()
        .filter(|(_, p, _)| p.name == boat)
    {
        assert!(p.distance_m < 156.0 - last_box.distance_m + 1.0, "{p:?}");
    }
}
