//! The real daemon on a real SocketCAN bus: `trailer-advisor run` (the
//! release binary, `TA_BIN`), can-utils and the test's own sockets on vcan
//! interfaces. Run by `scripts/vcan-test`, inside `scripts/vcan-vm` where the
//! host kernel has no CAN (a Debian kernel under QEMU TCG), as root.
//!
//! Each test has its own interface (vcan0..vcan3 exist in the VM, the rest
//! are created here) and the suite is meant to run with `--test-threads=1`:
//! the timing bounds assume one test at a time on two (emulated) CPUs.
//!
//! Timing under TCG: the guest runs several times slower than native and
//! shares two host cores with other work, so every latency bound below is
//! the specified figure plus a stated slack ([`TCG_SLACK`]); each test prints
//! what it measured (`--show-output`).
//!
//! The framebuffer test draws on the VM's vfb `/dev/fb0` as the
//! unprivileged user (group video).
#![cfg(feature = "vcan-tests")]
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod can_support;
#[path = "profile_support/mod.rs"]
mod profile_support;
#[path = "vcan_deploy/mod.rs"]
mod vcan_deploy;
mod vcan_harness;

use nix::sys::signal::Signal;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};
use vcan_harness::{
    AdvisoryLayout, AdvisoryReader, BusInputs, CYCLE, Candump, Daemon, INPUT_CYCLE, InputMessage,
    InputSender, LoggedFrame, Received, SteeringFault, Timed, advisories_of, bin, bit,
    burst_before, compare_with_replay, counter_gaps, default_config_path, first_input_ns, ip,
    load_config, manifest, ms, parse_log, percentile, playback, read_lag_ambiguous, replay,
    scratch, vcan, write_log,
};

/// Added to every latency bound: scheduling and emulation delay under QEMU
/// TCG (measured delays are printed; natively they are a few ms).
const TCG_SLACK: Duration = Duration::from_millis(80);
/// Live against replay: a live advisory is compared with the replay rows
/// within ±2 advisory cycles of its time (the live cycle runs at its own
/// phase, and candump, the player and the daemon jitter under TCG).
const LIVE_WINDOW_S: f64 = 0.040;
/// One step of the 0.01 deg signals, with a little room for rounding.
const QUANTUM_DEG: f64 = 0.011;
/// The advisory rate that must hold, as a share of 50 Hz.
const MIN_RATE_SHARE: f64 = 0.8;

fn run_ok(command: &mut Command, what: &str) -> Output {
    let out = command
        .stdin(Stdio::null())
        .output()
        .unwrap_or_else(|e| panic!("{what}: cannot start: {e}"));
    assert!(
        out.status.success(),
        "{what}: {}\nstdout:\n{}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// The first live advisory after a gap of more than two cycles: the daemon
/// was not scheduled, and its biased `select!` runs the missed cycle before
/// it reads the frames queued meanwhile, so that one advisory is computed
/// from older inputs than a replay's cycle at the same time would be.
fn after_stall(live: &[Timed], i: usize) -> bool {
    i > 0 && live[i].t_s - live[i - 1].t_s > 2.0 * CYCLE.as_secs_f64()
}

/// The drive's steering counter-jump faults (start to end + 150 ms), in
/// drive seconds. Within them the steering's validity flickers (the known
/// health.rs resync, see [`lasting_counter_fault_stays_invalid`]) at frames
/// that sub-millisecond spacing decides, so a replay of the log and the bus
/// cannot agree there; the bus comparison still covers them.
fn counter_fault_windows(scenario: &Path) -> Vec<std::ops::RangeInclusive<f64>> {
    use trailer_advisor::sim::scenario::{FaultKind, Scenario};
    let (scenario, _) = Scenario::load(scenario).unwrap_or_else(|e| panic!("{e}"));
    scenario
        .faults
        .iter()
        .filter(|f| f.kind == FaultKind::SteeringCounterJump)
        .map(|f| f.start_s..=f.start_s + f.duration_s + 0.150)
        .collect()
}

/// Plays `drive_log` onto `iface` with `play` while the daemon listens and
/// candump records everything (inputs and advisories, one kernel clock, time
/// 0 at the first input frame; the log's clock is aligned to it by the
/// median offset of its frames on the bus); then checks the live advisories:
/// - every one has a correct CRC, and the alive counter has no gap;
/// - (bus) against `replay` of the input frames candump recorded, with their
///   recorded times: the same frames at the same times;
/// - (log) against `replay` of `drive_log` itself, for the advisories whose
///   inputs the player put on the bus on time ([`vcan_harness::Playback::on_time`]): TCG
///   stalls the player now and then, and a late or bunched frame changes
///   timeouts and rate checks. At least a sixth of the advisories must
///   qualify (20-60% do under TCG on two busy cores), and they must cover
///   every warning level of the drive. Steering counter-jump faults
///   are left out of this one ([`counter_fault_windows`]).
///
/// Disagreements are allowed only within 40 ms after a burst on the bus (a
/// frame less than 1 ms after the previous one of its id, as a player
/// catching up sends them; see [`vcan_harness::burst_before`]) or where the
/// advisory equals a replay row 40-150 ms older (the daemon read its inputs
/// late, [`vcan_harness::Disagreement::stale`]), for at most 2% of the
/// advisories compared with the bus; against the log, where the player's
/// timing is the uncontrolled part, up to 3% of any kind. Measured: 0-1 of
/// 250-650 against the bus, 0-1 against the log.
///
/// Both comparisons use [`compare_with_replay`] (±[`LIVE_WINDOW_S`],
/// ±[`QUANTUM_DEG`]) against replays cycling at 500 Hz, and leave out the
/// advisories a daemon delay can legitimately change: the first after a
/// stall ([`after_stall`]) and those whose timeout verdict hinges on the
/// last 40 ms of frames ([`vcan_harness::read_lag_ambiguous`]); how many
/// were left out is printed.
fn live_matches_replay(iface: &str, drive_log: &str, play: impl FnOnce() -> Output) {
    let config_path = default_config_path();
    let config = load_config(&config_path);
    let layout = AdvisoryLayout::of(&config);
    let log_path = manifest(drive_log);
    // The daemon's config differs only in its 1 s summaries: per-message
    // error counts in its log, shown if the test fails.
    let config_dir = scratch();
    let live_config = config_copy(config_dir.path(), |t| {
        format!("{t}\n[daemon]\nsummary_interval_s = 1.0\n")
    });
    let mut daemon = Daemon::start(iface, &live_config);
    let mut dump = Candump::start(iface);
    let out = play();
    assert!(
        out.status.success(),
        "player: {}\n{}{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    std::thread::sleep(Duration::from_millis(300));
    let frames = dump.stop();
    daemon.assert_running("after the drive");

    let t0 = first_input_ns(&layout, &frames);
    let live = advisories_of(&layout, &frames, t0);
    let bad_crc = live.iter().filter(|l| !l.advisory.crc_ok).count();
    assert_eq!(bad_crc, 0, "advisories with a wrong CRC");
    let live_advisories: Vec<_> = live.iter().map(|l| l.advisory).collect();
    let gaps = counter_gaps(&live_advisories);
    assert_eq!(gaps, 0, "AdvisoryCounter did not step by one {gaps} times");
    let inputs: Vec<&LoggedFrame> = frames
        .iter()
        .filter(|f| layout.decode(&f.frame).is_none())
        .collect();
    let stalls: Vec<bool> = (0..live.len())
        .map(|i| {
            after_stall(&live, i)
                || read_lag_ambiguous(
                    &inputs,
                    t0 + (live[i].t_s * 1e9) as i64,
                    2 * CYCLE,
                    Duration::from_millis(100),
                )
        })
        .collect();

    // (bus) The same frames at the same times.
    let dir = scratch();
    let bus_log = dir.path().join("bus.log");
    write_log(&inputs, &bus_log);
    // Replays cycle at 500 Hz: the live cycle runs at its own phase, and a
    // 50 Hz replay would sample only every other frame of a noisy input.
    let replay_config = config_copy_as(config_dir.path(), "replay.toml", |t| {
        format!("{t}\n[daemon]\ncycle_hz = 500.0\n")
    });
    let bus_replay = replay(&bus_log, &replay_config, &layout, t0);
    let judged: Vec<Timed> = live
        .iter()
        .zip(&stalls)
        .filter(|(_, stalled)| !**stalled)
        .map(|(l, _)| *l)
        .collect();
    let bus = compare_with_replay(&judged, &bus_replay, LIVE_WINDOW_S, QUANTUM_DEG);

    // (log) The drive as logged, where the player kept time.
    let drive = parse_log(
        &std::fs::read_to_string(&log_path).unwrap(),
        &log_path.display().to_string(),
    );
    let played = playback(&inputs, &drive);
    assert!(
        played.missing as f64 <= drive.len() as f64 * 0.005,
        "{} of the {} frames of {drive_log} never reached the bus",
        played.missing,
        drive.len()
    );
    // Log times on the bus clock, relative to the live time 0.
    let log_replay = replay(&log_path, &replay_config, &layout, t0 - played.offset_ns);
    let on_time = |t_s: f64| played.on_time(t0 + (t_s * 1e9) as i64);
    let chaotic = counter_fault_windows(&log_path.with_extension("toml"));
    let in_time: Vec<Timed> = judged
        .iter()
        .filter(|l| on_time(l.t_s) && !chaotic.iter().any(|w| w.contains(&l.t_s)))
        .copied()
        .collect();
    let logged = compare_with_replay(&in_time, &log_replay, LIVE_WINDOW_S, QUANTUM_DEG);

    let duration_s = log_replay.last().unwrap().t_s;
    let span = live
        .iter()
        .filter(|l| l.t_s >= 0.0 && l.t_s <= duration_s)
        .count();
    println!(
        "MEASURED {drive_log} ({duration_s:.1} s, {span} live advisories in it, {} after a \
         daemon stall or read lag left out): vs the recorded bus {} compared, {} differ, exact twin \
         median {:.0} ms / max {:.0} ms away; vs the log {} compared ({:.0}% of the drive \
         played on time; player lag max {:.0} ms), {} differ, exact twin median {:.0} ms / \
         max {:.0} ms away",
        stalls.iter().filter(|s| **s).count(),
        bus.compared,
        bus.failures.len(),
        percentile(&bus.exact_offsets_ms, 0.5),
        percentile(&bus.exact_offsets_ms, 1.0),
        logged.compared,
        100.0 * logged.compared as f64 / bus.compared.max(1) as f64,
        played.max_lag_ms,
        logged.failures.len(),
        percentile(&logged.exact_offsets_ms, 0.5),
        percentile(&logged.exact_offsets_ms, 1.0),
    );
    // Disagreements are allowed only right after a burst on the bus or where
    // the daemon read late (up to 2% of the advisories against the bus, 3%
    // against the log).
    let at_burst = |t_s: f64| {
        burst_before(
            &inputs,
            t0 + (t_s * 1e9) as i64,
            2 * CYCLE,
            Duration::from_millis(1),
        )
    };
    // Against the log, the player's timing is the uncontrolled part (the bus
    // comparison pins the daemon down): any kind counts, 3% may.
    for (what, c, percent, strict) in [
        ("the recorded bus", &bus, 2, true),
        (drive_log, &logged, 3, false),
    ] {
        let bursty = c.failures.iter().filter(|d| at_burst(d.t_s)).count();
        let stale = c
            .failures
            .iter()
            .filter(|d| d.stale && !at_burst(d.t_s))
            .count();
        let clean: Vec<_> = c
            .failures
            .iter()
            .filter(|d| strict && !d.stale && !at_burst(d.t_s))
            .collect();
        let allowed = c.compared * percent / 100;
        println!(
            "MEASURED {drive_log} vs {what}: {} disagreements: {bursty} after a burst, {stale} \
             from late reads, {} other",
            c.failures.len(),
            clean.len()
        );
        assert!(
            clean.is_empty() && c.failures.len() <= allowed,
            "{} of {} live advisories disagree with the replay of {what} (at most {allowed} \
             may): {bursty} within 40 ms after a burst, {stale} from late reads, {} other (none \
             may against the bus); the first ones:\n{}",
            c.failures.len(),
            c.compared,
            clean.len(),
            clean
                .iter()
                .copied()
                .chain(c.failures.iter())
                .take(8)
                .map(|d| d.text.clone())
                .collect::<Vec<_>>()
                .join("\n")
        );
    }
    assert!(
        bus.compared as f64 >= 0.6 * duration_s * 50.0,
        "only {} live advisories compared over the {duration_s:.1} s drive",
        bus.compared
    );
    assert!(
        logged.compared * 6 >= bus.compared,
        "the player kept time for only {} of {} advisories: too jittery to compare with the log",
        logged.compared,
        bus.compared
    );
    // Not a vacuous match: every warning level of the drive occurs among
    // the advisories compared with the log.
    let levels = |rows: &[Timed]| {
        let mut l: Vec<u8> = rows.iter().map(|r| r.advisory.warning).collect();
        l.sort_unstable();
        l.dedup();
        l
    };
    let compared: Vec<Timed> = in_time
        .iter()
        .filter(|l| l.t_s >= 0.0 && l.t_s <= duration_s)
        .copied()
        .collect();
    assert_eq!(
        levels(&compared),
        levels(&log_replay),
        "warning levels compared with the log"
    );
}

/// The players run at nice -10: they stand in for the vehicle's ECUs, and
/// the closer the bus keeps the log's timing the more of the drive the log
/// comparison can judge.
fn player() -> Command {
    let mut c = Command::new("nice");
    c.args(["-n", "-10"]);
    c
}

/// live = offline: `sim drives/jackknife.toml --to vcan0` (5.3 s, warning
/// levels 3 → 0 → 1 → 2) drives `run`; the advisories candump records agree
/// with `replay` of the recorded bus and of `drives/jackknife.log` within
/// ±2 cycles (40 ms): the same WarningLevel and InputsValid bits as some
/// replay row in the window, HitchAngle and PredTrailerHeadingChange within
/// the window's range ±0.011 deg (see [`live_matches_replay`]).
#[test]
fn live_sim_drive_matches_replay() {
    let iface = vcan("vcan0");
    live_matches_replay(&iface, "drives/jackknife.log", || {
        run_ok(
            player()
                .arg(bin())
                .arg("sim")
                .arg(manifest("drives/jackknife.toml"))
                .arg("--to")
                .arg(&iface),
            "trailer-advisor sim --to",
        )
    });
}

/// canplayer: `canplayer -I drives/faults.log vcan1=can0` (14 s with a
/// hitch dropout, steering CRC and counter errors, wheel-speed loss and a
/// hitch fault status) drives `run` the same way; the same comparison and
/// tolerances as [`live_sim_drive_matches_replay`].
#[test]
fn canplayer_log_matches_replay() {
    let iface = vcan("vcan1");
    live_matches_replay(&iface, "drives/faults.log", || {
        run_ok(
            player()
                .arg("canplayer")
                .arg("-I")
                .arg(manifest("drives/faults.log"))
                .arg(format!("{iface}=can0")),
            "canplayer",
        )
    });
}

const ALL_INPUTS: [InputMessage; 3] = [
    InputMessage::Steering,
    InputMessage::Wheels,
    InputMessage::Hitch,
];

/// The advisories among `rows` that a steady-state check can judge: the
/// sender wrote each of `messages` at least every 50 ms over the 150 ms
/// before ([`InputSender::kept_up`]), and the daemon was not stalled (the
/// previous advisory came at most two cycles before; after a stall it runs
/// the due cycle before reading the frames queued meanwhile). At least half
/// of `rows` (when 10 or more) must qualify, or the run was too jittery to
/// judge.
fn judgeable(
    reader: &AdvisoryReader,
    sender: &InputSender,
    rows: &[Received],
    messages: &[InputMessage],
) -> Vec<Received> {
    try_judgeable(reader, sender, rows, messages).unwrap_or_else(|why| panic!("{why}"))
}

/// [`judgeable`], with the reason when too few qualify.
fn try_judgeable(
    reader: &AdvisoryReader,
    sender: &InputSender,
    rows: &[Received],
    messages: &[InputMessage],
) -> Result<Vec<Received>, String> {
    let all = reader.all();
    let (mut daemon_late, mut sender_late) = (0, 0);
    let judged: Vec<Received> = rows
        .iter()
        .filter(|r| {
            let previous = all.iter().rev().find(|p| p.at < r.at);
            let on_time = previous.is_some_and(|p| r.at - p.at <= 2 * CYCLE);
            let kept_up = sender.kept_up(
                messages,
                r.at,
                Duration::from_millis(150),
                Duration::from_millis(50),
            );
            daemon_late += usize::from(!on_time);
            sender_late += usize::from(!kept_up);
            on_time && kept_up
        })
        .copied()
        .collect();
    let span = match (rows.first(), rows.last()) {
        (Some(a), Some(b)) => messages
            .iter()
            .map(|m| {
                let (gap, n) = sender.gaps(*m, a.at - Duration::from_millis(150), b.at);
                format!("{m:?}: {n} frames, longest gap {:.0} ms", ms(gap))
            })
            .collect::<Vec<_>>()
            .join(", "),
        _ => String::new(),
    };
    if rows.len() >= 10 && judged.len() * 2 < rows.len() {
        return Err(format!(
            "only {} of {} advisories can be judged: {daemon_late} came over two cycles after \
             the previous one, {sender_late} had a sender gap over 50 ms in the 150 ms before \
             ({span})",
            judged.len(),
            rows.len()
        ));
    }
    Ok(judged)
}

fn hitch_ok(a: &vcan_harness::Advisory, deg: f64) -> bool {
    a.hitch_deg.is_some_and(|h| (h - deg).abs() < 0.006)
}

/// Everything valid: all mapped roles' bits, the hitch angle as sent.
fn all_valid(a: &vcan_harness::Advisory, hitch_deg: f64) -> bool {
    a.inputs_valid == bit::ALL_MAPPED && hitch_ok(a, hitch_deg) && a.warning != 3
}

struct Rig {
    daemon: Daemon,
    reader: AdvisoryReader,
    sender: InputSender,
    t0: Instant,
    /// The first advisory with every input valid.
    ready: Instant,
}

/// Daemon, advisory reader and input sender on `iface`, once the inputs
/// show as valid in the advisory.
fn rig(iface: &str, inputs: BusInputs) -> Rig {
    let config_path = default_config_path();
    let config = load_config(&config_path);
    let daemon = Daemon::start(iface, &config_path);
    let reader = AdvisoryReader::start(iface, &AdvisoryLayout::of(&config));
    let t0 = Instant::now();
    let sender = InputSender::start(iface, &config, inputs);
    let ready = reader
        .wait_for(t0, Duration::from_secs(10), |a| {
            all_valid(a, inputs.hitch_deg)
        })
        .unwrap_or_else(|| {
            panic!(
                "no advisory with every input valid within 10 s of sending them:\n{}",
                reader.tail(10, t0)
            )
        })
        .at;
    Rig {
        daemon,
        reader,
        sender,
        t0,
        ready,
    }
}

/// Hitch-sensor dropout: HITCH_ANGLE frames stop while steering and wheel
/// speeds go on. Within the timeout (10 x 10 ms) plus one 20 ms cycle plus
/// [`TCG_SLACK`] of the last hitch frame, WarningLevel is 3 (unavailable),
/// the hitch bits of InputsValid are clear and HitchAngle is SNA, while the
/// other bits stay set; never earlier than 90 ms. When the frames return,
/// the advisory is whole again (level 0, hitch 10.00 deg as sent) within
/// one cycle plus [`TCG_SLACK`] of the first one.
#[test]
fn hitch_dropout_and_recovery() {
    let iface = vcan("vcan2");
    let mut rig = rig(&iface, BusInputs::default());
    std::thread::sleep(Duration::from_millis(500));
    let steady = rig.reader.since(rig.ready);
    assert!(steady.len() > 10, "few advisories: {}", steady.len());
    let steady = judgeable(&rig.reader, &rig.sender, &steady, &ALL_INPUTS);
    let ok = steady
        .iter()
        .filter(|r| all_valid(&r.advisory, 10.0) && r.advisory.warning == 0)
        .count();
    assert_eq!(
        ok,
        steady.len(),
        "steady inputs (hitch 10 deg, straight, parked) should give level 0:\n{}",
        rig.reader.tail(20, rig.t0)
    );

    let stop = rig.sender.set(|i| i.send_hitch = false);
    std::thread::sleep(Duration::from_millis(50));
    let last_hitch = rig
        .sender
        .last_before(InputMessage::Hitch, Instant::now())
        .unwrap();
    let lost = rig
        .reader
        .wait_for(last_hitch, Duration::from_secs(3), |a| {
            a.warning == 3 && a.inputs_valid & bit::HITCH == 0 && a.hitch_deg.is_none()
        })
        .unwrap_or_else(|| {
            panic!(
                "no WarningLevel 3 within 3 s of the hitch frames stopping:\n{}",
                rig.reader.tail(20, stop)
            )
        });
    let detect = lost.at - last_hitch;
    std::thread::sleep(Duration::from_millis(700));
    let during = rig
        .reader
        .between(lost.at, Instant::now() - Duration::from_millis(5));
    let during = judgeable(
        &rig.reader,
        &rig.sender,
        &during,
        &[InputMessage::Steering, InputMessage::Wheels],
    );
    assert!(
        during
            .iter()
            .all(|r| r.advisory.warning == 3
                && r.advisory.inputs_valid == bit::ALL_MAPPED & !bit::HITCH),
        "during the dropout: level 3 with every other input valid expected:\n{}",
        rig.reader.tail(20, stop)
    );
    let early = rig
        .reader
        .between(last_hitch, last_hitch + Duration::from_millis(90));
    assert!(
        early
            .iter()
            .all(|r| r.advisory.inputs_valid & bit::HITCH == bit::HITCH),
        "the hitch angle was declared lost before its 100 ms timeout:\n{}",
        rig.reader.tail(40, stop)
    );

    let resume = rig.sender.set(|i| i.send_hitch = true);
    let back = rig
        .reader
        .wait_for(resume, Duration::from_secs(3), |a| {
            all_valid(a, 10.0) && a.warning == 0
        })
        .unwrap_or_else(|| {
            panic!(
                "not whole again within 3 s of the hitch frames returning:\n{}",
                rig.reader.tail(20, resume)
            )
        });
    let first_hitch = rig.sender.wait_sent(InputMessage::Hitch, resume, |_| true);
    let recover = back.at.saturating_duration_since(first_hitch);
    println!(
        "MEASURED hitch dropout: WarningLevel 3 {:.1} ms after the last hitch frame \
         (bound {:.0} ms); whole again {:.1} ms after the first returning frame (bound {:.0} ms)",
        ms(detect),
        ms(Duration::from_millis(120) + TCG_SLACK),
        ms(recover),
        ms(CYCLE + TCG_SLACK)
    );
    assert!(
        detect <= Duration::from_millis(100) + CYCLE + TCG_SLACK,
        "hitch loss shown {:.1} ms after the last frame",
        ms(detect)
    );
    assert!(
        detect >= Duration::from_millis(90),
        "hitch loss shown after {:.1} ms, before the timeout",
        ms(detect)
    );
    assert!(
        recover <= CYCLE + TCG_SLACK,
        "recovery {:.1} ms after the first returning frame",
        ms(recover)
    );
    rig.daemon.assert_running("after the dropout");
}

/// Puts `fault` on SAS_STEERING for `duration` and checks what the
/// advisory shows: the steering bits (0, 1) of InputsValid clear and
/// WarningLevel 3 within one cycle + [`TCG_SLACK`] of the first bad frame,
/// clear throughout the fault with every other bit set, and whole again
/// within `recovery_bound` of the first good frame. Returns the figures. An
/// attempt during which the test's own sender stalled through most of the
/// fault is inconclusive and repeated, up to three times.
fn steering_fault(
    rig: &mut Rig,
    fault: SteeringFault,
    duration: Duration,
    recovery_bound: Duration,
) -> String {
    let mut inconclusive = Vec::new();
    for _ in 0..3 {
        match steering_fault_once(rig, fault, duration, recovery_bound) {
            Ok(figures) if inconclusive.is_empty() => return figures,
            Ok(figures) => {
                return format!(
                    "{figures} (after {} inconclusive: {})",
                    inconclusive.len(),
                    inconclusive.join("; ")
                );
            }
            Err(why) => inconclusive.push(why),
        }
    }
    panic!(
        "{fault:?}: three inconclusive attempts: {}",
        inconclusive.join("; ")
    );
}

/// The advisory of a rig whose steering is refused: the steering bits of
/// InputsValid clear, no prediction (PredTrailerHeadingChange SNA), and the
/// warning from the jackknife margin alone, level 0 at the 10 deg the
/// sender holds (the hitch angle is still valid; level 3 would say the
/// advisory knows nothing).
fn steering_flagged(a: &vcan_harness::Advisory) -> bool {
    a.inputs_valid & bit::STEERING == 0
        && a.heading_change_deg.is_none()
        && a.warning == 0
        && hitch_ok(a, 10.0)
}

/// One attempt of [`steering_fault`]: `Err` when the test's sender or the
/// daemon stalled through most of the fault (nothing to judge), and the
/// attempt is repeated.
fn steering_fault_once(
    rig: &mut Rig,
    fault: SteeringFault,
    duration: Duration,
    recovery_bound: Duration,
) -> Result<String, String> {
    let on = rig.sender.set(|i| i.steering_fault = fault);
    std::thread::sleep(duration);
    let off = rig.sender.set(|i| i.steering_fault = SteeringFault::None);
    let first_bad = rig
        .sender
        .wait_sent(InputMessage::Steering, on, |faulty| faulty);
    let first_good = rig
        .sender
        .wait_sent(InputMessage::Steering, off, |faulty| !faulty);
    let last_bad = rig
        .sender
        .last_before(InputMessage::Steering, first_good)
        .unwrap();
    let flagged = rig
        .reader
        .wait_for(first_bad, Duration::from_secs(1), steering_flagged)
        .unwrap_or_else(|| {
            panic!(
                "{fault:?}: steering never flagged:\n{}",
                rig.reader.tail(30, on)
            )
        });
    let detect = flagged.at - first_bad;
    assert!(
        detect <= CYCLE + TCG_SLACK,
        "{fault:?}: steering flagged {:.1} ms after the first bad frame",
        ms(detect)
    );
    // Throughout the fault, once flagged: steering invalid, all else valid.
    let during = rig.reader.between(flagged.at, last_bad);
    let during = match try_judgeable(
        &rig.reader,
        &rig.sender,
        &during,
        &[InputMessage::Wheels, InputMessage::Hitch],
    ) {
        Ok(during) => during,
        Err(why) => {
            // Let the steering recover before the next attempt.
            std::thread::sleep(Duration::from_millis(500));
            return Err(why);
        }
    };
    let wrong: Vec<_> = during
        .iter()
        .filter(|r| {
            r.advisory.inputs_valid != bit::ALL_MAPPED & !bit::STEERING
                || !steering_flagged(&r.advisory)
        })
        .collect();
    assert!(
        wrong.is_empty(),
        "{fault:?} for {:.0} ms: {} of {} advisories during the fault show the steering \
         valid (or another input invalid), the first {:.0} ms after the first bad frame:\n{}",
        ms(duration),
        wrong.len(),
        during.len(),
        ms(wrong[0].at.saturating_duration_since(first_bad)),
        rig.reader.tail(30, on)
    );
    let back = rig
        .reader
        .wait_for(first_good, Duration::from_secs(2), |a| all_valid(a, 10.0))
        .unwrap_or_else(|| {
            panic!(
                "{fault:?}: steering not valid again within 2 s:\n{}",
                rig.reader.tail(30, off)
            )
        });
    let recover = back.at.saturating_duration_since(first_good);
    assert!(
        recover <= recovery_bound,
        "{fault:?}: steering valid again {:.1} ms after the first good frame",
        ms(recover)
    );
    std::thread::sleep(Duration::from_millis(300));
    Ok(format!(
        "{fault:?} for {:.0} ms: flagged {:.1} ms after the first bad frame, valid {:.1} ms \
         after the first good one (bound {:.0} ms)",
        ms(duration),
        ms(detect),
        ms(recover),
        ms(recovery_bound)
    ))
}

/// Injected E2E errors on SAS_STEERING, everything else good (checks and
/// bounds in [`steering_fault`]):
/// - 300 ms of CRC errors (counter in sequence): whole again within one
///   cycle + slack of the first good frame, as the counter resynchronises
///   after 100 ms without an accepted frame;
/// - 60 ms of counter jumps (+4 per frame, CRC right): whole again within
///   the 5 in-sequence frames `max_bad_counters` asks for + one cycle + slack.
#[test]
fn steering_crc_and_counter_errors() {
    let iface = vcan("vcan4");
    let mut rig = rig(&iface, BusInputs::default());
    std::thread::sleep(Duration::from_millis(300));
    let crc = steering_fault(
        &mut rig,
        SteeringFault::BadCrc,
        Duration::from_millis(300),
        CYCLE + TCG_SLACK,
    );
    let counter = steering_fault(
        &mut rig,
        SteeringFault::CounterJump,
        Duration::from_millis(60),
        5 * INPUT_CYCLE + CYCLE + TCG_SLACK,
    );
    println!("MEASURED steering E2E: {crc}; {counter}");
    rig.daemon.assert_running("after the E2E errors");
}

/// A counter fault that lasts (500 ms of jumps) keeps the steering invalid
/// throughout: the counter resynchronises only after the sender fell
/// silent for the timeout, not after 100 ms without an accepted frame
/// (which once let one jumped frame in about eleven through).
#[test]
fn lasting_counter_fault_stays_invalid() {
    let iface = vcan("vcan9");
    let mut rig = rig(&iface, BusInputs::default());
    std::thread::sleep(Duration::from_millis(300));
    let figures = steering_fault(
        &mut rig,
        SteeringFault::CounterJump,
        Duration::from_millis(500),
        5 * INPUT_CYCLE + CYCLE + TCG_SLACK,
    );
    println!("MEASURED {figures}");
}

/// Interface loss: `ip link set vcan3 down` for 1.5 s then `up`; and
/// `ip link delete vcan3` for 2 s then re-created. The daemon keeps running
/// throughout; advisories come back within 5 s (the back-off cap) + 0.5 s
/// of the interface returning; after the re-creation, inputs are decoded
/// again (the new socket has its filters).
#[test]
fn interface_down_up_and_recreated() {
    let iface = vcan("vcan3");
    let mut rig = rig(&iface, BusInputs::default());
    let bound = Duration::from_millis(5500);
    let mut figures = Vec::new();

    vcan_harness::ip(&["link", "set", &iface, "down"]);
    let down = Instant::now();
    std::thread::sleep(Duration::from_millis(1500));
    rig.daemon.assert_running("with the interface down");
    vcan_harness::ip(&["link", "set", &iface, "up"]);
    let up = Instant::now();
    let resumed = rig
        .reader
        .wait_for(up, Duration::from_secs(10), |_| true)
        .unwrap_or_else(|| panic!("no advisory within 10 s of `ip link set {iface} up`"));
    let silent = rig
        .reader
        .between(down + Duration::from_millis(50), up)
        .len();
    figures.push(format!(
        "down 1.5 s: advisories back {:.0} ms after `up` ({silent} seen while down)",
        ms(resumed.at - up)
    ));
    assert!(
        resumed.at - up <= bound,
        "advisories resumed {:.0} ms after up",
        ms(resumed.at - up)
    );

    vcan_harness::ip(&["link", "delete", &iface]);
    std::thread::sleep(Duration::from_millis(2000));
    rig.daemon.assert_running("with the interface deleted");
    vcan_harness::ip(&["link", "add", "dev", &iface, "type", "vcan"]);
    vcan_harness::ip(&["link", "set", &iface, "up"]);
    let recreated = Instant::now();
    let resumed = rig
        .reader
        .wait_for(recreated, Duration::from_secs(10), |_| true)
        .unwrap_or_else(|| panic!("no advisory within 10 s of re-creating {iface}"));
    let decoded = rig
        .reader
        .wait_for(recreated, Duration::from_secs(10), |a| all_valid(a, 10.0))
        .unwrap_or_else(|| {
            panic!(
                "inputs not decoded within 10 s of re-creating {iface}:\n{}",
                rig.reader.tail(20, recreated)
            )
        });
    figures.push(format!(
        "deleted 2 s: advisories back {:.0} ms after re-creation, inputs valid after {:.0} ms",
        ms(resumed.at - recreated),
        ms(decoded.at - recreated)
    ));
    assert!(
        resumed.at - recreated <= bound,
        "advisories resumed {:.0} ms after re-creation",
        ms(resumed.at - recreated)
    );
    rig.daemon.assert_running("after the interface came back");
    let log = rig.daemon.log();
    let opens = log.matches("CAN socket open").count();
    println!(
        "MEASURED interface loss: {}; {opens} socket opens, {} `interface gone`, {} `CAN read \
         failed` and {} `cannot open` log lines",
        figures.join("; "),
        log.matches("CAN interface gone").count(),
        log.matches("CAN read failed").count(),
        log.matches("cannot open CAN socket").count()
    );
    assert!(
        opens >= 2 && log.contains("cannot open CAN socket"),
        "the deletion should show as failed opens and a reopen:\n{log}"
    );
}

/// Frames written to `iface` since the last call (the interface's TX
/// counter: every socket's frames, advisories included).
fn tx_packets(iface: &str) -> u64 {
    std::fs::read_to_string(format!("/sys/class/net/{iface}/statistics/tx_packets"))
        .unwrap()
        .trim()
        .parse()
        .unwrap()
}

/// A 4 s flood: `cangen -g 0 -m -I 555` at nice 10 (full rate, every frame
/// kind, a foreign id the kernel filter drops) plus a thread writing random
/// payloads on the three mapped ids (one each per millisecond at most, 100x
/// their cycle; what it achieves under TCG is printed). During it the
/// advisories average at least 80% of 50 per second and no second has fewer
/// than 30 (calibrated under TCG on two shared, busy cores, where 25-49 per
/// second were seen against 45-50 unflooded; natively 50); the daemon's
/// RSS stays under 30 MiB and grows less than 1 MiB from the first to the
/// last second of the flood. After it, valid inputs (hitch 23.45 deg) show
/// within 5 cycles + [`TCG_SLACK`] of the first frame: no backlog.
#[test]
fn flood_keeps_rate_memory_and_latency() {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
    let iface = vcan("vcan5");
    let config_path = default_config_path();
    let config = load_config(&config_path);
    let mut daemon = Daemon::start(&iface, &config_path);
    let reader = AdvisoryReader::start(&iface, &AdvisoryLayout::of(&config));
    assert!(
        reader
            .wait_for(Instant::now(), Duration::from_secs(10), |_| true)
            .is_some(),
        "no advisory before the flood"
    );
    let calm = Instant::now();
    std::thread::sleep(Duration::from_millis(2000));
    let baseline = reader.between(calm, calm + Duration::from_secs(2)).len() as f64 / 2.0;
    let rss_before = daemon.rss_kib();

    let tx_before = tx_packets(&iface);
    let flood_start = Instant::now();
    // At nice 10: a generator busy-looping on one of the two emulated CPUs
    // would otherwise measure CPU share, not how the daemon copes with the
    // load (its kernel filter drops these; the mapped garbage it decodes).
    let mut cangen = Command::new("nice")
        .args([
            "-n", "10", "cangen", &iface, "-g", "0", "-m", "-I", "555", "-L", "r", "-D", "r", "-i",
        ])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .spawn()
        .expect("cannot start cangen");
    let stop = Arc::new(AtomicBool::new(false));
    let garbage_sent = Arc::new(AtomicU64::new(0));
    let garbage = {
        let (stop, count, iface) = (stop.clone(), garbage_sent.clone(), iface.clone());
        std::thread::spawn(move || {
            let mut socket = None;
            let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
            let ids = [(0x110, false), (0x1A0, false), (0x18FF_2A42, true)];
            while !stop.load(Ordering::Relaxed) {
                for (id, extended) in ids {
                    // xorshift64: garbage, not a pattern the CRC could match often.
                    x ^= x << 13;
                    x ^= x >> 7;
                    x ^= x << 17;
                    let frame =
                        trailer_advisor::can::CanFrame::classical(id, extended, &x.to_le_bytes())
                            .unwrap();
                    if vcan_harness::write(&mut socket, &iface, &frame) {
                        count.fetch_add(1, Ordering::Relaxed);
                    }
                }
                // About 1000 of each id per second (100x their cycle): a
                // babbling node, without taking a whole emulated CPU.
                std::thread::sleep(Duration::from_millis(1));
            }
        })
    };
    let mut rss = Vec::new();
    let mut per_second = Vec::new();
    for second in 0..4u32 {
        let from = flood_start + Duration::from_secs(u64::from(second));
        for quarter in 1..=4u32 {
            let until = from + Duration::from_millis(u64::from(quarter) * 250);
            std::thread::sleep(until.saturating_duration_since(Instant::now()));
            rss.push(daemon.rss_kib());
        }
        per_second.push(reader.between(from, from + Duration::from_secs(1)).len());
    }
    stop.store(true, Ordering::Relaxed);
    // per_second is counted again below, once the reader has caught up.
    let _ = nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(cangen.id() as i32),
        Signal::SIGTERM,
    );
    let _ = cangen.wait();
    garbage.join().unwrap();
    let flood_s = flood_start.elapsed().as_secs_f64();
    std::thread::sleep(Duration::from_millis(300));
    let per_second: Vec<usize> = (0..per_second.len() as u64)
        .map(|second| {
            let from = flood_start + Duration::from_secs(second);
            reader.between(from, from + Duration::from_secs(1)).len()
        })
        .collect();
    let bus_rate = (tx_packets(&iface) - tx_before) as f64 / flood_s;
    let garbage_rate = garbage_sent.load(Ordering::Relaxed) as f64 / flood_s;
    daemon.assert_running("after the flood");

    // No backlog: fresh, valid inputs show within a few cycles.
    let inputs = BusInputs {
        hitch_deg: 23.45,
        ..BusInputs::default()
    };
    let after = Instant::now();
    let sender = InputSender::start(&iface, &config, inputs);
    let seen = reader
        .wait_for(after, Duration::from_secs(5), |a| all_valid(a, 23.45))
        .unwrap_or_else(|| {
            panic!(
                "valid inputs not reflected within 5 s after the flood:\n{}",
                reader.tail(20, after)
            )
        });
    let first = sender.wait_sent(InputMessage::Hitch, after, |_| true);
    let latency = seen.at.saturating_duration_since(first);
    let rss_after = daemon.rss_kib();
    let rss_max = rss.iter().copied().max().unwrap();
    println!(
        "MEASURED flood {flood_s:.1} s: {bus_rate:.0} frames/s on the bus ({garbage_rate:.0}/s garbage \
         on mapped ids); advisories per second {per_second:?} (mean needs >= {:.0}, each >= 30; \
         {baseline:.1}/s in the 2 s before); RSS {rss_before} KiB \
         before, max {rss_max} KiB during ({} -> {} KiB first to last second), {rss_after} KiB after; \
         valid inputs shown {:.1} ms after the first frame",
        MIN_RATE_SHARE * 50.0,
        rss[3],
        rss[rss.len() - 1],
        ms(latency)
    );
    let mean = per_second.iter().sum::<usize>() as f64 / per_second.len() as f64;
    assert!(
        mean >= MIN_RATE_SHARE * 50.0,
        "{mean:.1} advisories per second during the flood ({per_second:?})"
    );
    for (second, n) in per_second.iter().enumerate() {
        assert!(*n >= 30, "flood second {second}: {n} advisories");
    }
    assert!(rss_max < 30 * 1024, "RSS {rss_max} KiB during the flood");
    assert!(
        rss[rss.len() - 1] < rss[3] + 1024,
        "RSS grew from {} to {} KiB during the flood",
        rss[3],
        rss[rss.len() - 1]
    );
    assert!(
        latency <= 5 * CYCLE + TCG_SLACK,
        "valid inputs shown {:.1} ms after the flood",
        ms(latency)
    );
}

/// SIGTERM (and SIGINT) stop the daemon cleanly: exit status 0 within 1 s
/// of the signal (measured from `kill`; no TCG slack needed), with its
/// "stopped" line logged.
#[test]
fn sigterm_and_sigint_exit_cleanly() {
    let iface = vcan("vcan6");
    let config = default_config_path();
    let layout = AdvisoryLayout::of(&load_config(&config));
    let mut figures = Vec::new();
    for signal in [Signal::SIGTERM, Signal::SIGINT] {
        let mut daemon = Daemon::start(&iface, &config);
        let reader = AdvisoryReader::start(&iface, &layout);
        assert!(
            reader
                .wait_for(Instant::now(), Duration::from_secs(10), |_| true)
                .is_some(),
            "no advisory before {signal}"
        );
        std::thread::sleep(Duration::from_millis(300));
        let sent = Instant::now();
        daemon.signal(signal);
        let status = vcan_harness::wait_exit(&mut daemon.child, Duration::from_secs(5));
        let took = sent.elapsed();
        figures.push(format!(
            "{signal}: exit {status:?} after {:.1} ms",
            ms(took)
        ));
        let status = status.unwrap_or_else(|| panic!("still running 5 s after {signal}"));
        assert!(status.success(), "{signal}: exit status {status}");
        assert!(
            took <= Duration::from_secs(1),
            "{signal}: exit took {:.0} ms",
            ms(took)
        );
        let log = daemon.log();
        assert!(log.contains("stopping") && log.contains("stopped"), "{log}");
    }
    println!("MEASURED {}", figures.join("; "));
}

/// The first 19 s of `drives/learn-from-scratch.toml` (40 m of weaving
/// at 2.5 m/s, 5 m straight, a stop: the length and offset are learned
/// within it) as a scenario in `dir`, its config path absolute.
fn learning_scenario(dir: &Path) -> std::path::PathBuf {
    let text = std::fs::read_to_string(manifest("drives/learn-from-scratch.toml")).unwrap();
    let head = text.split("[[segment]]").next().unwrap().to_owned();
    let scenario: toml::Value = toml::from_str(&text).unwrap();
    let mut out = head.replace(
        "config = \"../firmware-config/default.toml\"",
        &format!("config = {:?}", default_config_path().display().to_string()),
    );
    let mut t = 0.0;
    for segment in scenario["segment"].as_array().unwrap() {
        if t >= 19.0 {
            break;
        }
        t += segment["duration_s"].as_float().unwrap();
        out.push_str("[[segment]]\n");
        out.push_str(&toml::to_string(segment).unwrap());
    }
    assert!(
        (t - 19.0).abs() < 1e-9,
        "the weave and the stop end at 19 s, not {t}"
    );
    let path = dir.join("learning.toml");
    std::fs::write(&path, out).unwrap();
    path
}

/// The heading change of a trailer `length_m` long over `horizon_s` of
/// reversing at 1 m/s with the wheels straight from hitch angle
/// `hitch_deg` (eq. 5 with tan δ = 0: dψ2/dt = V/L_T sin φ, φ = ψ1 − ψ2,
/// ψ1 fixed), by RK4 at 1 ms: what `TRAILER_ADVISORY` predicts standing
/// still in park, computed here.
fn straight_reverse_heading_change_deg(length_m: f64, hitch_deg: f64, horizon_s: f64) -> f64 {
    let speed = -1.0;
    let rate = |phi: f64| -speed / length_m * phi.sin();
    let (mut phi, dt) = (hitch_deg.to_radians(), 1e-3);
    let steps = (horizon_s / dt).round() as usize;
    for _ in 0..steps {
        let k1 = rate(phi);
        let k2 = rate(phi + 0.5 * dt * k1);
        let k3 = rate(phi + 0.5 * dt * k2);
        let k4 = rate(phi + dt * k3);
        phi += dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
    }
    // ψ2 changes by the opposite of φ.
    -(phi.to_degrees() - hitch_deg)
}

/// The daemon learns the trailer from a drive played onto the bus and
/// keeps it across a restart: `sim` plays the first 19 s of
/// `drives/learn-from-scratch` (true L_T 3.5 m, sensor offset 1.5°; the
/// config says 2.5 m and 0°) onto vcan20 while `run --state-dir` listens;
/// after SIGTERM (exit 0) `trailers/default.toml` holds L_T within 3 % and
/// the offset within 0.2° of the truth (the scenario's `[plant]`), and
/// `active` names it. Restarted on the same directory, the daemon reads it
/// as the prior: standing in park with the hitch reading 10° and the
/// wheels straight, its first advisories predict the heading change of
/// the learned trailer from the corrected angle (10° less the learned
/// offset), computed here by RK4, not the config's.
#[test]
fn the_learned_profile_survives_sigterm_and_is_the_prior_after_a_restart() {
    let iface = vcan("vcan20");
    let dir = scratch();
    let state = dir.path().join("state");
    let scenario = learning_scenario(dir.path());
    let config_path = default_config_path();
    let config = load_config(&config_path);
    let layout = AdvisoryLayout::of(&config);
    let truth: toml::Value = toml::from_str(
        &std::fs::read_to_string(manifest("drives/learn-from-scratch.toml")).unwrap(),
    )
    .unwrap();
    let true_length = truth["plant"]["trailer_length_m"].as_float().unwrap();
    let true_offset = truth["plant"]["hitch_offset_deg"].as_float().unwrap();

    let state_arg = [std::ffi::OsStr::new("--state-dir"), state.as_os_str()];
    let mut daemon = vcan_harness::Daemon::start_with_args(&iface, &config_path, &state_arg);
    let reader = AdvisoryReader::start(&iface, &layout);
    assert!(
        reader
            .wait_for(Instant::now(), Duration::from_secs(10), |_| true)
            .is_some(),
        "no advisory before the drive"
    );
    drop(reader);
    run_ok(
        player()
            .arg(bin())
            .arg("sim")
            .arg(&scenario)
            .arg("--to")
            .arg(&iface),
        "trailer-advisor sim --to",
    );
    daemon.assert_running("after the drive");
    let (status, took) = daemon.terminate(Duration::from_secs(5));
    let status = status.expect("still running 5 s after SIGTERM");
    assert!(status.success(), "exit status {status}");
    let log = daemon.log();
    let written: Vec<&str> = log
        .lines()
        .filter(|l| l.contains("trailer profile written"))
        .collect();
    assert!(!written.is_empty(), "no profile written:\n{log}");
    let profile_path = state.join("trailers/default.toml");
    let profile: toml::Value =
        toml::from_str(&std::fs::read_to_string(&profile_path).unwrap()).unwrap();
    let length = profile["trailer_length_m"].as_float().unwrap();
    let offset = profile["sensor_offset_deg"].as_float().unwrap();
    assert_eq!(
        std::fs::read_to_string(state.join("active")).unwrap(),
        "default\n"
    );
    let first = trailer_advisor::profile::ProfileStore::open(&state)
        .unwrap()
        .load(&trailer_advisor::profile::TrailerName::new("default").unwrap())
        .unwrap()
        .expect("the profile loads");
    assert_eq!(first.trailer_length_m, length);

    // The restart.
    let mut again = vcan_harness::Daemon::start_with_args(&iface, &config_path, &state_arg);
    let reader = AdvisoryReader::start(&iface, &layout);
    let sender = InputSender::start(&iface, &config, BusInputs::default());
    let started = Instant::now();
    let advisory = reader
        .wait_for(started, Duration::from_secs(10), |a| {
            a.heading_change_deg.is_some() && a.hitch_deg.is_some()
        })
        .expect("no prediction after the restart");
    drop(sender);
    let predicted = advisory.advisory.heading_change_deg.unwrap();
    let expected = straight_reverse_heading_change_deg(length, 10.0 - offset, 1.0);
    let from_config = straight_reverse_heading_change_deg(config.trailer.length_m, 10.0, 1.0);
    let restart_log = again.log();
    println!(
        "MEASURED learned on vcan: L_T {length:.4} m (truth {true_length}), offset {offset:.3} \
         deg (truth {true_offset}); {} writes; SIGTERM exit after {:.0} ms; after the restart \
         the first prediction {predicted:.2} deg (learned trailer {expected:.2}, the config's \
         {from_config:.2}), hitch {:.2} deg (10 less the offset)",
        written.len(),
        ms(took),
        advisory.advisory.hitch_deg.unwrap()
    );
    assert!(
        (length - true_length).abs() <= 0.03 * true_length,
        "L_T {length}"
    );
    assert!((offset - true_offset).abs() <= 0.2, "offset {offset}");
    assert!(
        restart_log.contains("trailer profile loaded as the prior"),
        "{restart_log}"
    );
    assert!(
        (advisory.advisory.hitch_deg.unwrap() - (10.0 - offset)).abs() <= QUANTUM_DEG,
        "{}",
        advisory.advisory
    );
    assert!(
        (predicted - expected).abs() <= 0.03,
        "predicted {predicted}, the learned trailer gives {expected}"
    );
    assert!(
        (from_config - expected).abs() > 0.5,
        "the test cannot tell them apart"
    );
    again.assert_running("after the restart");
}

/// The kill test's writer, in the guest: the vcan test binary re-run on
/// this test (see tests/profile_support); a no-op as a test.
#[test]
fn profile_kill_writer() {
    profile_support::writer_if_asked();
}

/// The state file survives a kill mid-write in the QEMU guest: a writer
/// saves a profile in a loop, alternating two values, and is SIGKILLed at
/// random moments (up to 200 kills or 20 s); after every kill the file
/// parses and is exactly the old or the new value, never partial, and
/// the temporary file a kill left is never listed as a profile.
#[test]
fn the_state_file_survives_sigkill_mid_write() {
    let dir = scratch();
    let options = profile_support::KillOptions {
        time_budget: Duration::from_secs(20),
        start_timeout: Duration::from_secs(20),
        ..profile_support::KillOptions::default()
    };
    let report = profile_support::kill_loop(
        dir.path(),
        || profile_support::writer_command("profile_kill_writer"),
        &options,
    );
    println!(
        "MEASURED profile kill test in the guest: {} kills in {:.1} s, {} mid-write, {} held \
         the old value, {} the new",
        report.kills,
        report.elapsed.as_secs_f64(),
        report.mid_write,
        report.held_a,
        report.held_b
    );
    report.assert_meaningful();
}

/// The default config, copied to `dir` with an absolute DBC path and
/// `edit` applied to its text.
fn config_copy(dir: &Path, edit: impl Fn(&str) -> String) -> std::path::PathBuf {
    config_copy_as(dir, "vehicle.toml", edit)
}

/// [`config_copy`] to the file `name`.
fn config_copy_as(dir: &Path, name: &str, edit: impl Fn(&str) -> String) -> std::path::PathBuf {
    let text = std::fs::read_to_string(default_config_path()).unwrap();
    let dbc = manifest("dbc/reference.dbc");
    let text = text.replace(
        "dbc = \"../dbc/reference.dbc\"",
        &format!("dbc = {:?}", dbc.display().to_string()),
    );
    assert!(text.contains(&dbc.display().to_string()), "no can.dbc line");
    let path = dir.join(name);
    std::fs::write(&path, edit(&text)).unwrap();
    path
}

/// SIGHUP: with a broken config (wheelbase 0.1 m, out of range) the daemon
/// logs the refusal (naming the key), keeps running with the old config
/// (level 0 for hitch 20 deg, straight, parked) and the advisories go on at
/// 80% of 50 Hz or more over the next 2 s; with a valid new config (caution
/// margin 30 deg instead of 15) it logs the reload, the same inputs give
/// level 1 within 1 s, and the rate holds over the 2 s after.
#[test]
fn sighup_refuses_a_broken_config_and_applies_a_good_one() {
    let iface = vcan("vcan7");
    let dir = scratch();
    let config_path = config_copy(dir.path(), str::to_owned);
    let config = load_config(&config_path);
    let mut daemon = Daemon::start(&iface, &config_path);
    let reader = AdvisoryReader::start(&iface, &AdvisoryLayout::of(&config));
    let inputs = BusInputs {
        hitch_deg: 20.0,
        ..BusInputs::default()
    };
    let t0 = Instant::now();
    let sender = InputSender::start(&iface, &config, inputs);
    assert!(
        reader
            .wait_for(t0, Duration::from_secs(10), |a| all_valid(a, 20.0)
                && a.warning == 0)
            .is_some(),
        "hitch 20 deg should give level 0 with the default margins:\n{}",
        reader.tail(10, t0)
    );

    config_copy(dir.path(), |t| {
        let broken = t.replace("wheelbase_m = 2.80", "wheelbase_m = 0.1");
        assert_ne!(broken, t, "no wheelbase line to break");
        broken
    });
    let hup = Instant::now();
    daemon.signal(Signal::SIGHUP);
    let deadline = hup + Duration::from_secs(3);
    while !daemon.log().contains("new configuration refused") {
        assert!(Instant::now() < deadline, "no refusal logged within 3 s");
        std::thread::sleep(Duration::from_millis(10));
    }
    let refused_after = hup.elapsed();
    std::thread::sleep(Duration::from_millis(2100));
    daemon.assert_running("after SIGHUP with a broken config");
    let after = reader.between(hup, hup + Duration::from_millis(2000));
    assert!(
        after.len() as f64 >= MIN_RATE_SHARE * 100.0,
        "{} advisories in the 2 s after SIGHUP",
        after.len()
    );
    assert!(
        judgeable(&reader, &sender, &after, &ALL_INPUTS)
            .iter()
            .all(|r| all_valid(&r.advisory, 20.0) && r.advisory.warning == 0),
        "the old config should go on unchanged:\n{}",
        reader.tail(20, hup)
    );
    let log = daemon.log();
    let refusal = log
        .lines()
        .find(|l| l.contains("new configuration refused"))
        .unwrap();
    assert!(
        refusal.contains("wheelbase_m"),
        "the refusal should name the key: {refusal}"
    );

    config_copy(dir.path(), |t| {
        t.replace("caution_margin_deg = 15.0", "caution_margin_deg = 30.0")
    });
    let hup = Instant::now();
    daemon.signal(Signal::SIGHUP);
    let caution = reader
        .wait_for(hup, Duration::from_secs(1), |a| {
            all_valid(a, 20.0) && a.warning == 1
        })
        .unwrap_or_else(|| {
            panic!(
                "the reloaded caution margin did not take within 1 s:\n{}",
                reader.tail(20, hup)
            )
        });
    std::thread::sleep(Duration::from_millis(2000));
    daemon.assert_running("after SIGHUP with a good config");
    assert!(daemon.log().contains("configuration reloaded"));
    // The reload runs inside the daemon's loop: no cycle while it parses
    // the config and the DBC. Judged: the 2 s after the new config took.
    let around = reader.between(hup - Duration::from_millis(200), caution.at);
    let longest_gap = around
        .windows(2)
        .map(|w| w[1].at - w[0].at)
        .max()
        .unwrap_or_default();
    let reloaded = reader.between(caution.at, caution.at + Duration::from_millis(2000));
    let unavailable = reader
        .between(hup, caution.at)
        .iter()
        .filter(|r| r.advisory.warning == 3)
        .count();
    println!(
        "MEASURED SIGHUP: refusal logged after {:.0} ms, {} advisories in the next 2 s; \
         good config in force after {:.0} ms (longest advisory gap {:.0} ms, {unavailable} \
         level-3 advisories while the new decoder waited for inputs), {} advisories in the 2 s after",
        ms(refused_after),
        after.len(),
        ms(caution.at - hup),
        ms(longest_gap),
        reloaded.len()
    );
    assert!(reloaded.len() as f64 >= MIN_RATE_SHARE * 100.0);
}

/// Unprivileged: `as-user vcanuser trailer-advisor run` (uid 1000, groups
/// 1000 and video only, no capabilities) reads the bus and publishes the
/// advisory like root does (a CAN_RAW socket needs no privilege): inputs
/// decoded (hitch 10.00 deg), at least 80% of 50 advisories per second over
/// 2 s.
#[test]
fn runs_unprivileged() {
    let iface = vcan("vcan8");
    let user = std::env::var("VCAN_VM_USER").unwrap_or_else(|_| "vcanuser".to_owned());
    let config_path = default_config_path();
    let config = load_config(&config_path);
    let mut daemon = Daemon::start_as(Some(&user), &iface, &config_path);
    let reader = AdvisoryReader::start(&iface, &AdvisoryLayout::of(&config));
    let t0 = Instant::now();
    let sender = InputSender::start(&iface, &config, BusInputs::default());
    let whole = reader
        .wait_for(t0, Duration::from_secs(10), |a| all_valid(a, 10.0))
        .unwrap_or_else(|| {
            panic!(
                "the unprivileged daemon did not decode the inputs within 10 s:\n{}",
                reader.tail(10, t0)
            )
        });
    std::thread::sleep(Duration::from_millis(2100));
    daemon.assert_running("as an unprivileged user");
    let uid = daemon.status_field("Uid");
    let groups = daemon.status_field("Groups");
    let caps = daemon.status_field("CapEff");
    let second = reader.between(whole.at, whole.at + Duration::from_secs(2));
    println!(
        "MEASURED unprivileged: Uid {uid}, Groups {groups}, CapEff {caps}; {} advisories in 2 s",
        second.len()
    );
    assert!(
        uid.split_whitespace().all(|u| u != "0"),
        "runs as root: Uid {uid}"
    );
    assert!(
        groups.split_whitespace().all(|g| g != "0"),
        "in group root: {groups}"
    );
    assert_eq!(caps, "0000000000000000", "has capabilities");
    assert!(
        second.len() as f64 >= MIN_RATE_SHARE * 100.0,
        "{} advisories in 2 s",
        second.len()
    );
    assert!(
        judgeable(&reader, &sender, &second, &ALL_INPUTS)
            .iter()
            .all(|r| all_valid(&r.advisory, 10.0)),
        "inputs should stay valid:\n{}",
        reader.tail(20, whole.at)
    );
}

/// Bytes of `/dev/fb0` as the daemon left them: the visible mode's rows.
fn read_fb0(width: usize, height: usize, bytes_per_pixel: usize) -> Vec<u8> {
    let stride: usize = std::fs::read_to_string("/sys/class/graphics/fb0/stride")
        .ok()
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or(width * bytes_per_pixel);
    let all = std::fs::read("/dev/fb0").expect("cannot read /dev/fb0");
    let row = width * bytes_per_pixel;
    assert!(
        all.len() >= stride * height,
        "/dev/fb0 holds {} bytes",
        all.len()
    );
    (0..height)
        .flat_map(|y| all[y * stride..y * stride + row].iter().copied())
        .collect()
}

fn png_pixels(path: &Path) -> (u32, u32, Vec<u8>) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf)
}

/// The framebuffer: `run`, as the unprivileged user with only group video
/// for `/dev/fb0`, draws the bus state (parked, steering straight, hitch
/// 12.5 deg) on the vfb device; `/dev/fb0` read back equals byte for byte
/// `render --raw` of the same state in the same pixel format (BGR565, the
/// layout vfb offers at 16 bpp). SIGUSR1 then writes a PNG dump into
/// `display.dump_dir` (within 5 s under TCG) whose pixels equal
/// `render --out` of that state.
#[test]
fn framebuffer_shows_render_of_the_bus_state_and_sigusr1_dumps() {
    let iface = vcan("vcan11");
    let user = std::env::var("VCAN_VM_USER").unwrap_or_else(|_| "vcanuser".to_owned());
    let dir = scratch();
    let dumps = dir.path().join("dumps");
    std::fs::create_dir(&dumps).unwrap();
    // The daemon's user writes the dumps; the scratch dir is root's.
    for d in [dir.path(), dumps.as_path()] {
        std::fs::set_permissions(d, std::os::unix::fs::PermissionsExt::from_mode(0o777)).unwrap();
    }
    let display = format!(
        "\n[display]\nwidth = 800\nheight = 480\npixel_format = \"bgr565\"\nfps = 30\n\
         device = \"/dev/fb0\"\nset_mode = true\ndump_dir = {:?}\ndump_on_warning_change = false\n",
        dumps.display().to_string()
    );
    let config_path = config_copy(dir.path(), |t| format!("{t}{display}"));
    let config = load_config(&config_path);
    let hitch_raw = 1250_i64;
    // The value the decoder makes of the raw 1250 (factor 0.01), printed
    // exactly, so `render` draws the very same f64.
    let hitch_deg = hitch_raw as f64 * 0.01;
    let inputs = BusInputs {
        hitch_deg,
        ..BusInputs::default()
    };
    let mut daemon = Daemon::start_with(Some(&user), &iface, &config_path, true);
    let reader = AdvisoryReader::start(&iface, &AdvisoryLayout::of(&config));
    let t0 = Instant::now();
    let _sender = InputSender::start(&iface, &config, inputs);
    reader
        .wait_for(t0, Duration::from_secs(10), |a| all_valid(a, hitch_deg))
        .unwrap_or_else(|| {
            panic!(
                "no whole advisory within 10 s:\n{}\n{}",
                reader.tail(10, t0),
                daemon.log()
            )
        });
    // A second of frames at 30 fps with the same state.
    std::thread::sleep(Duration::from_millis(1000));
    daemon.assert_running("drawing on /dev/fb0");
    let groups = daemon.status_field("Groups");
    let shown = read_fb0(800, 480, 2);

    let expected_raw = dir.path().join("expected.raw");
    let expected_png = dir.path().join("expected.png");
    run_ok(
        Command::new(bin())
            .args(["render", "--learn-state", "prior", "--config"])
            .arg(&config_path)
            .args([
                "--hitch-deg",
                &format!("{hitch_deg}"),
                "--steer-deg",
                "0",
                "--speed",
                "0",
                "--pixel-format",
                "bgr565",
                "--raw",
            ])
            .arg(&expected_raw)
            .arg("--out")
            .arg(&expected_png),
        "render of the bus state",
    );
    let expected = std::fs::read(&expected_raw).unwrap();
    let differ = |shown: &[u8]| shown.iter().zip(&expected).filter(|(a, b)| a != b).count();
    let mut differing = differ(&shown);
    let mut shown = shown;
    println!(
        "MEASURED framebuffer: {} bytes read back from /dev/fb0 (daemon in groups {groups}), {differing} differ from render --raw \
         ({} zero bytes shown, {} expected)",
        shown.len(),
        shown.iter().filter(|&&b| b == 0).count(),
        expected.iter().filter(|&&b| b == 0).count(),
    );
    if differing > 0 {
        // The daemon paints and presents the whole frame at least once a
        // second (in case something else drew on the device): read again
        // after that, and say what the first read was.
        std::thread::sleep(Duration::from_millis(1500));
        shown = read_fb0(800, 480, 2);
        differing = differ(&shown);
        println!(
            "MEASURED framebuffer read again 1.5 s later: {differing} bytes differ; daemon log:\n{}",
            daemon.log()
        );
    }
    if differing > 0
        && let Some(keep) = std::env::var_os("TA_VCAN_KEEP")
    {
        let keep = std::path::PathBuf::from(keep);
        std::fs::create_dir_all(&keep).unwrap();
        std::fs::write(keep.join("fb0-shown.raw"), &shown).unwrap();
        std::fs::copy(&expected_raw, keep.join("fb0-expected.raw")).unwrap();
    }
    assert_eq!(shown.len(), expected.len(), "frame sizes differ");
    assert_eq!(
        differing, 0,
        "/dev/fb0 differs from render in {differing} bytes"
    );

    // SIGUSR1: a PNG dump of the current frame.
    assert_eq!(
        std::fs::read_dir(&dumps).unwrap().count(),
        0,
        "dumps before SIGUSR1"
    );
    let asked = Instant::now();
    daemon.signal(Signal::SIGUSR1);
    let deadline = asked + Duration::from_secs(5);
    let dump = loop {
        let pngs: Vec<_> = std::fs::read_dir(&dumps)
            .unwrap()
            .filter_map(Result::ok)
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|x| x == "png"))
            .collect();
        if let Some(p) = pngs.first() {
            break p.clone();
        }
        assert!(
            Instant::now() < deadline,
            "no PNG dump within 1 s of SIGUSR1:\n{}",
            daemon.log()
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    let took = asked.elapsed();
    let (w, h, pixels) = png_pixels(&dump);
    let (ew, eh, expected_pixels) = png_pixels(&expected_png);
    let png_differing = pixels
        .iter()
        .zip(&expected_pixels)
        .filter(|(a, b)| a != b)
        .count();
    println!(
        "MEASURED SIGUSR1: {} after {} ms, {w}x{h}, {png_differing} bytes differ from render --out",
        dump.display(),
        took.as_millis()
    );
    assert_eq!((w, h), (ew, eh));
    assert_eq!(png_differing, 0, "the dump differs from render");
    daemon.assert_running("after SIGUSR1");
    assert!(
        daemon.log().contains("SIGUSR1: PNG dump requested"),
        "{}",
        daemon.log()
    );
}

/// `daemon.sync_message`: with the cycle on the hitch sensor's frames, the
/// advisory follows its newest input within the processing time. The
/// summary line (every second here) reports the latency percentiles and
/// histogram (one sample per advisory sent), CPU and memory, and the
/// ADVISOR_HEALTH frame carries the same figures. The latency itself is
/// printed, not bounded: under TCG it measures the emulator (the native
/// figure is `cargo bench --bench latency`).
#[test]
fn sync_cycle_latency_and_health_report() {
    let iface = vcan("vcan10");
    let dir = scratch();
    let config_path = config_copy(dir.path(), |t| {
        format!(
            "{t}\n[daemon]\nsync_message = \"HITCH_ANGLE\"\nhealth_message = \"ADVISOR_HEALTH\"\nsummary_interval_s = 1.0\n"
        )
    });
    let config = load_config(&config_path);
    let mut daemon = Daemon::start(&iface, &config_path);
    let mut dump = Candump::start(&iface);
    let reader = AdvisoryReader::start(&iface, &AdvisoryLayout::of(&config));
    let t0 = Instant::now();
    let _sender = InputSender::start(&iface, &config, BusInputs::default());
    reader
        .wait_for(t0, Duration::from_secs(10), |a| all_valid(a, 10.0))
        .unwrap_or_else(|| panic!("no whole advisory within 10 s:\n{}", reader.tail(10, t0)));
    std::thread::sleep(Duration::from_millis(3500));
    daemon.assert_running("with a sync message");
    let frames = dump.stop();
    let log = daemon.log();
    let summaries: Vec<&str> = log.lines().filter(|l| l.contains(" summary ")).collect();
    assert!(summaries.len() >= 3, "summary lines:\n{log}");
    let field = |line: &str, name: &str| -> String {
        line.split_whitespace()
            .find_map(|w| w.strip_prefix(&format!("{name}=")))
            .unwrap_or_else(|| panic!("no {name} in {line}"))
            .trim_matches('"')
            .to_owned()
    };
    // An advisory answers a hitch frame, or, when the sensor's frames came
    // late (a TCG stall), the timer's fallback cycle answers what came
    // before: each interval's histogram counts one sample per advisory that
    // had a new input, at least 80% of those sent (the first interval may
    // hold the start-up before the sensor came).
    for line in &summaries[1..] {
        let sent: u64 = field(line, "sent").parse().unwrap();
        let counted: u64 = field(line, "latency_hist")
            .split(',')
            .map(|bin| bin.split(':').nth(1).unwrap().parse::<u64>().unwrap())
            .sum();
        assert!(
            counted <= sent && counted * 10 >= sent * 8,
            "histogram {counted} samples against {sent} advisories sent: {line}"
        );
    }
    let last = summaries[summaries.len() - 1];
    let (p50_us, p99_us): (u64, u64) = (
        field(last, "latency_p50_us").parse().unwrap(),
        field(last, "latency_p99_us").parse().unwrap(),
    );
    let per_second: Vec<u64> = summaries[1..]
        .iter()
        .map(|l| field(l, "sent").parse().unwrap())
        .collect();
    let mean = per_second.iter().sum::<u64>() as f64 / per_second.len() as f64;
    println!(
        "MEASURED sync latency under TCG (not the native figure): p50 {p50_us} us, p99 {p99_us} us; \
         advisories per second {per_second:?}; last histogram {}",
        field(last, "latency_hist")
    );
    // The flood test's rule: the mean holds the rate, no second below 30.
    assert!(
        mean >= MIN_RATE_SHARE * 50.0,
        "advisories per second {per_second:?}"
    );
    assert!(
        per_second.iter().all(|&n| n >= 30),
        "advisories per second {per_second:?}"
    );
    // In sync mode the advisory follows a HITCH_ANGLE frame: on the bus, every
    // advisory's nearest earlier input is a hitch frame. Before the sensor's
    // first frame the timer runs the cycle (the advisory says "unavailable"),
    // so the count starts at that frame.
    let adv_id = AdvisoryLayout::of(&config).id();
    let hitch_id = 0x18FF_2A42;
    let is_hitch = |f: &LoggedFrame| f.frame.id == hitch_id && f.frame.extended;
    let first_hitch = frames
        .iter()
        .position(&is_hitch)
        .expect("no HITCH_ANGLE frame on the bus");
    let before_sensor = frames[..first_hitch]
        .iter()
        .filter(|f| f.frame.id == adv_id && !f.frame.extended)
        .count();
    let mut after_hitch = 0;
    let mut advisories = 0;
    let mut previous: Option<&LoggedFrame> = None;
    for f in &frames[first_hitch..] {
        if f.frame.id == adv_id && !f.frame.extended {
            advisories += 1;
            if previous.is_some_and(is_hitch) {
                after_hitch += 1;
            }
        } else if f.frame.id != 0x3C1 {
            previous = Some(f);
        }
    }
    println!(
        "MEASURED sync: {after_hitch} of {advisories} advisories from the sensor's first frame on \
         right after a HITCH_ANGLE frame ({before_sensor} timer advisories before it)"
    );
    assert!(advisories > 100, "{advisories} advisories");
    assert!(
        after_hitch * 10 >= advisories * 9,
        "{after_hitch} of {advisories}"
    );

    // ADVISOR_HEALTH, decoded with the DBC, against the summary line of the
    // same interval.
    let dbc = trailer_advisor::can::DbcFile::load(&manifest("dbc/reference.dbc")).unwrap();
    let health = trailer_advisor::can::MessageEncoder::new(
        &dbc,
        "ADVISOR_HEALTH",
        trailer_advisor::can::E2eKind::Crc8SaeJ1850,
        Some("HealthCounter"),
        Some("HealthCrc"),
        0x0202,
    )
    .unwrap();
    let healths: Vec<&LoggedFrame> = frames.iter().filter(|f| f.frame.id == 0x3C1).collect();
    assert!(
        healths.len() >= 2,
        "{} ADVISOR_HEALTH frames",
        healths.len()
    );
    let h = healths[healths.len() - 1];
    let get = |name: &str| health.decode(health.signal(name).unwrap(), &h.frame.data);
    let (cpu, rss, lat, online) = (
        get("CpuLoad"),
        get("PeakRss"),
        get("LatencyP99"),
        get("BusOnline"),
    );
    println!(
        "MEASURED ADVISOR_HEALTH: CpuLoad {cpu:.1} %, PeakRss {rss:.1} MiB, LatencyP99 {lat} us, BusOnline {online}"
    );
    let crc = can_support::e2e_byte0(can_support::J1850, 0x0202, &h.frame.data[..8]);
    assert_eq!(h.frame.data[0], crc, "ADVISOR_HEALTH CRC");
    assert_eq!(online, 1.0);
    assert!((1.0..=20.0).contains(&rss), "PeakRss {rss} MiB");
    let peak_kib: f64 = summaries
        .iter()
        .map(|l| field(l, "peak_rss_kib").parse::<f64>().unwrap())
        .fold(0.0, f64::max);
    assert!(
        (rss - peak_kib / 1024.0).abs() <= 0.2,
        "PeakRss {rss} MiB, log {peak_kib} KiB"
    );
    assert!((0.0..=100.0).contains(&cpu));
}

/// The unit installs and starts in the QEMU harness: deploy/install into the
/// guest, ExecStart run as systemd would, checked, reloaded, stopped and
/// uninstalled (tests/vcan_deploy/mod.rs, deploy/vm-start-check).
#[test]
fn unit_installs_and_starts() {
    vcan_deploy::unit_installs_and_starts();
}

/// The README's hand recipe, run as a user runs it: `scripts/vcan-recipe
/// vcan12` as root (`TA_BIN` the harness's binary) on an interface that does
/// not exist yet, so the script makes it. Its printed count of
/// `TRAILER_ADVISORY` frames must equal the `3C0##` lines of the bus log it
/// names, and be plausible against figures taken from the files, not from
/// the daemon: at least [`MIN_RATE_SHARE`] of the drive's duration (the sum
/// of `drives/jackknife.toml`'s segments) × `daemon.cycle_hz` (the config's,
/// 50 when absent, as the README's table says), since the daemon runs for
/// the whole drive; at most the script's wall time × the rate. The replay
/// of the recorded bus must have succeeded: its review has `report.html`
/// and a complete `summary.json` whose `cycles` are the recorded bus's span
/// (first to last frame of the log) × the rate, + 1, within 2, and also at
/// least the drive's; the advisories sent are at least [`MIN_RATE_SHARE`] of
/// those cycles and at most one more than them; the interface seen is the
/// recipe's; and the drive's jackknife shows as `jackknife_imminent` cycles.
#[test]
fn the_readme_recipe_runs_and_its_figures_hold() {
    const IFACE: &str = "vcan12";
    let scenario: toml::Value =
        toml::from_str(&std::fs::read_to_string(manifest("drives/jackknife.toml")).unwrap())
            .unwrap();
    let drive_s: f64 = scenario["segment"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["duration_s"].as_float().unwrap())
        .sum();
    let config: toml::Value =
        toml::from_str(&std::fs::read_to_string(default_config_path()).unwrap()).unwrap();
    let cycle_hz = config
        .get("daemon")
        .and_then(|d| d.get("cycle_hz"))
        .and_then(toml::Value::as_float)
        .unwrap_or(50.0);
    if Path::new("/sys/class/net").join(IFACE).exists() {
        ip(&["link", "del", IFACE]);
    }
    let started = Instant::now();
    let out = Command::new("bash")
        .arg(manifest("scripts/vcan-recipe"))
        .arg(IFACE)
        .env("TA_BIN", bin())
        .stdin(Stdio::null())
        .output()
        .unwrap_or_else(|e| panic!("cannot run scripts/vcan-recipe: {e}"));
    let wall_s = started.elapsed().as_secs_f64();
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    println!("---- scripts/vcan-recipe {IFACE} ({wall_s:.1} s) ----\n{stdout}{stderr}----");
    let made = Path::new("/sys/class/net").join(IFACE).exists();
    if made {
        ip(&["link", "del", IFACE]);
    }
    assert!(out.status.success(), "scripts/vcan-recipe: {}", out.status);
    assert!(made, "the recipe did not make {IFACE}");
    let sent: usize = stdout
        .lines()
        .find_map(|l| l.strip_prefix("TRAILER_ADVISORY frames sent: "))
        .unwrap_or_else(|| panic!("no `TRAILER_ADVISORY frames sent:` line"))
        .trim()
        .parse()
        .unwrap();
    let named = |key: &str| -> std::path::PathBuf {
        let line = stdout.lines().last().unwrap_or_default();
        let at = line
            .find(key)
            .unwrap_or_else(|| panic!("no `{key}` in the last line: {line}"))
            + key.len();
        let path = line[at..].split(';').next().unwrap().trim();
        std::path::PathBuf::from(path)
    };
    let bus_log = named("recorded bus: ");
    let report = named("review: ");
    let review = report.parent().unwrap().to_path_buf();
    let out_dir = review.parent().unwrap().to_path_buf();
    let _cleanup = scopeguard(out_dir.clone());
    assert_eq!(bus_log.parent(), Some(out_dir.as_path()));

    // The count it printed is the bus log's.
    let text = std::fs::read_to_string(&bus_log).unwrap();
    let frames = parse_log(&text, &bus_log.display().to_string());
    let advisory_lines = text.lines().filter(|l| l.contains(" 3C0##")).count();
    assert_eq!(sent, advisory_lines, "the printed count against the log");
    let min_sent = (drive_s * cycle_hz * MIN_RATE_SHARE).floor() as usize;
    let max_sent = (wall_s * cycle_hz).ceil() as usize + 1;
    assert!(
        (min_sent..=max_sent).contains(&sent),
        "{sent} advisories: expected {min_sent}..={max_sent} \
         ({drive_s} s of drive and {wall_s:.1} s of recipe at {cycle_hz} Hz)"
    );

    // The replay of it.
    assert!(report.is_file(), "no {}", report.display());
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(review.join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["complete"], true);
    let span_s =
        (frames.last().unwrap().timestamp_ns - frames.first().unwrap().timestamp_ns) as f64 / 1e9;
    let expected_cycles = (span_s * cycle_hz).floor() as i64 + 1;
    let cycles = summary["cycles"].as_i64().unwrap();
    assert!(
        (cycles - expected_cycles).abs() <= 2,
        "{cycles} cycles replayed: the bus log spans {span_s:.3} s, {expected_cycles} at {cycle_hz} Hz"
    );
    assert!(
        cycles as f64 >= drive_s * cycle_hz,
        "{cycles} cycles: fewer than the {drive_s} s drive's"
    );
    assert!(
        sent as f64 >= cycles as f64 * MIN_RATE_SHARE && sent as i64 <= cycles + 1,
        "{sent} advisories sent against {cycles} cycles of the recorded bus"
    );
    assert_eq!(summary["frames"].as_u64(), Some(frames.len() as u64));
    let interfaces: Vec<&str> = summary["interfaces"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| i["name"].as_str().unwrap())
        .collect();
    assert_eq!(interfaces, [IFACE]);
    let imminent = summary["warning_cycles"]["jackknife_imminent"]
        .as_u64()
        .unwrap();
    assert!(imminent > 0, "the jackknife drive never reached imminent");
    println!(
        "MEASURED recipe: {sent} TRAILER_ADVISORY frames sent (expected {min_sent}..={max_sent}), \
         {} frames on the bus over {span_s:.3} s, replay {cycles} cycles (expected {expected_cycles}), \
         {imminent} imminent, recipe wall time {wall_s:.1} s",
        frames.len()
    );
}

/// Removes the recipe's output folder (it is made under /tmp) when dropped.
fn scopeguard(dir: std::path::PathBuf) -> impl Drop {
    struct Remove(std::path::PathBuf);
    impl Drop for Remove {
        fn drop(&mut self) {
            if !std::thread::panicking() && self.0.starts_with("/tmp") {
                let _ = std::fs::remove_dir_all(&self.0);
            }
        }
    }
    Remove(dir)
}

// ------------------------------------------------- learning, live and replayed

mod trailer_frames;

/// How much of drives/learn-from-scratch the live test plays: the forward
/// weave (length learned), the straight, the reversing weave and the stop
/// after it (the drive's first 34 s; the 100 m straight after it would
/// double the VM time for the offset's last hundredth of a degree).
const LEARNING_DRIVE_S: f64 = 33.9;

/// The review `replay --no-render` writes of `log` with `config`.
fn replayed_trailer(log: &Path, config: &Path) -> trailer_frames::ReplayedTrailer {
    let dir = scratch();
    let review = dir.path().join("review");
    let out = Command::new(bin())
        .arg("replay")
        .arg(log)
        .args(["--no-render", "--config"])
        .arg(config)
        .arg("--out")
        .arg(&review)
        .stdin(Stdio::null())
        .output()
        .expect("cannot run trailer-advisor replay");
    assert!(
        out.status.success(),
        "replay {}: {}\n{}",
        log.display(),
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    trailer_frames::ReplayedTrailer::read(&review.join("summary.json"))
}

/// `name="value"` (or `name=value`) of a summary line.
fn summary_field<'a>(line: &'a str, name: &str) -> &'a str {
    line.split_whitespace()
        .find_map(|w| w.strip_prefix(&format!("{name}=")))
        .unwrap_or_else(|| panic!("no {name} in {line}"))
        .trim_matches('"')
}

/// A learning drive live: the first [`LEARNING_DRIVE_S`] of
/// drives/learn-from-scratch (the true trailer 3.5 m where the config says
/// 2.5 m, the sensor 1.5° high) played with `canplayer` to `run` (the
/// default config, with `daemon.trailer_message` on), which sends
/// ADVISOR_TRAILER every second. Decoded from candump's recording:
/// - every frame's CRC is right, the counter steps by one, one goes out
///   each second of the drive;
/// - the learned values are in use during the forward weave (as in
///   replay, at 8 s); the frames after the drive all hold the same values,
///   and they are the daemon's own summary line's (to its 1 mm / 0.001°);
/// - the last one is what `replay` of the recorded bus (the frames the
///   daemon got, at their kernel times) learned, to the frame's step (L_T,
///   L_H, the offset and σ(L_T); the state, the values in use, no fault);
///   and within the learning tolerances (L_T 3 %, offset 0.2°, L_H 0.05 m)
///   of `replay` of the drive's own log and of the plant's truth; how far
///   apart they are is printed, in steps and in σ(L_T).
///
/// To the step because the tracker takes every hitch frame as it is
/// ingested (not the newest one at each cycle, on the cycle's phase) and
/// the estimator's rows fall at exact distances, the reading interpolated
/// (not at the first sample past the row before, where a reading some
/// microseconds earlier moved every later row of its stretch: ±20 µs of
/// jitter moved L_T 22 mm, now 0.014 mm, `core::learn`'s
/// `the_readings_timing_jitter_does_not_move_the_estimate`). The log as
/// written is another matter: canplayer sends each frame up to a
/// millisecond off its recorded time, a millimetre of travel, and that is
/// information changed, not rounding. The prediction errors are not
/// compared to the step: live cycles run on the daemon's own clock, a
/// replay's on the log's, so the predictions scored are others.
#[test]
fn learning_drive_live_matches_replay() {
    let iface = vcan("vcan20");
    let dir = scratch();
    let config_path = config_copy(dir.path(), |t| {
        format!("{t}\n[daemon]\ntrailer_message = \"ADVISOR_TRAILER\"\nsummary_interval_s = 1.0\n")
    });
    // The drive's first seconds, as its own log.
    let drive_log = manifest("drives/learn-from-scratch.log");
    let drive = parse_log(
        &std::fs::read_to_string(&drive_log).unwrap(),
        &drive_log.display().to_string(),
    );
    let start = drive[0].timestamp_ns;
    let played: Vec<&LoggedFrame> = drive
        .iter()
        .filter(|f| (f.timestamp_ns - start) as f64 / 1e9 <= LEARNING_DRIVE_S)
        .collect();
    let learn_log = dir.path().join("learn-from-scratch-34s.log");
    write_log(&played, &learn_log);

    let mut daemon = Daemon::start(&iface, &config_path);
    let mut dump = Candump::start(&iface);
    let began = Instant::now();
    run_ok(
        player()
            .arg("canplayer")
            .arg("-I")
            .arg(&learn_log)
            .arg(format!("{iface}=can0")),
        "canplayer",
    );
    let played_s = began.elapsed().as_secs_f64();
    // Past the next frame of the 1 s schedule and the next summary.
    std::thread::sleep(Duration::from_millis(2_200));
    let frames = dump.stop();
    daemon.assert_running("after the learning drive");
    let log = daemon.log();

    let decoder = trailer_frames::TrailerDecoder::new(&manifest("dbc/reference.dbc"));
    let sent: Vec<(i64, trailer_frames::TrailerFrame)> = frames
        .iter()
        .filter_map(|f| decoder.decode(&f.frame).map(|d| (f.timestamp_ns, d)))
        .collect();
    // What the daemon got: everything but its own frames.
    let own = [0x3C0, 0x3C1, trailer_frames::TRAILER_ID];
    let inputs: Vec<&LoggedFrame> = frames
        .iter()
        .filter(|f| f.frame.extended || !own.contains(&f.frame.id))
        .collect();
    assert!(
        inputs.len() + 5 >= played.len(),
        "{} of the {} frames played reached the bus",
        inputs.len(),
        played.len()
    );
    let (first_in, last_in) = (
        inputs[0].timestamp_ns,
        inputs[inputs.len() - 1].timestamp_ns,
    );
    assert!(sent.iter().all(|(_, f)| f.crc_ok), "an ADVISOR_TRAILER CRC");
    let gaps = sent
        .windows(2)
        .filter(|w| (w[0].1.counter + 1) % 15 != w[1].1.counter)
        .count();
    assert_eq!(gaps, 0, "TrailerCounter did not step by one {gaps} times");
    let during = sent
        .iter()
        .filter(|(t, _)| (first_in..=last_in).contains(t))
        .count();
    let drive_s = (last_in - first_in) as f64 / 1e9;
    assert!(
        during as f64 >= drive_s.floor() - 1.0,
        "{during} ADVISOR_TRAILER frames over the {drive_s:.1} s drive"
    );
    let after: Vec<&trailer_frames::TrailerFrame> = sent
        .iter()
        .filter(|(t, _)| *t > last_in)
        .map(|(_, f)| f)
        .collect();
    let Some(last) = after.last().copied() else {
        panic!("no ADVISOR_TRAILER frame after the drive: {sent:?}");
    };
    assert!(
        after.iter().all(|f| f.same_values(last)),
        "the frames after the drive differ: {after:?}"
    );
    let learned_at_s = sent
        .iter()
        .find(|(_, f)| f.learned_in_use)
        .map(|(t, _)| (t - first_in) as f64 / 1e9);

    // The daemon's own line, a second after the drive, says the same.
    let line = log
        .lines()
        .rfind(|l| l.contains(" summary "))
        .unwrap_or_else(|| panic!("no summary line:\n{log}"));
    assert_eq!(
        summary_field(line, "learn_state"),
        last.learn_state,
        "{line}"
    );
    assert_eq!(
        summary_field(line, "sensor_fault"),
        last.sensor_fault,
        "{line}"
    );
    assert_eq!(
        summary_field(line, "learned_in_use") == "true",
        last.learned_in_use,
        "{line}"
    );
    // No prediction scored (the line's 0): SNA in the frame.
    let scored: u64 = summary_field(line, "predictions_scored").parse().unwrap();
    assert_eq!(
        (last.error_p50_deg.is_some(), last.error_p95_deg.is_some()),
        (scored > 0, scored > 0),
        "{line}"
    );
    for (name, value) in [
        ("trailer_length_m", last.length_m),
        ("trailer_length_sigma_m", last.length_sigma_m),
        ("trailer_hitch_offset_m", last.hitch_offset_m),
        ("sensor_offset_deg", last.sensor_offset_deg),
        ("pred_err_p50_deg", last.error_p50_deg.unwrap_or(0.0)),
        ("pred_err_p95_deg", last.error_p95_deg.unwrap_or(0.0)),
    ] {
        let logged: f64 = summary_field(line, name).parse().unwrap();
        assert!(
            (logged - value).abs() <= trailer_frames::STEP + 1e-9,
            "{name}: the frame says {value}, the summary line {logged}: {line}"
        );
    }

    // (bus) The frames the daemon got, at their kernel times.
    let bus_log = dir.path().join("bus.log");
    write_log(&inputs, &bus_log);
    let bus = replayed_trailer(&bus_log, &config_path);
    // (log) The drive as logged.
    let logged = replayed_trailer(&learn_log, &config_path);
    let truth = trailer_frames::truth(&manifest("drives/learn-from-scratch.toml"));
    // The player's bunches: hitch frames less than 2 ms after the one
    // before (the decoder's rate check can refuse those readings, and a
    // refused reading leaves the predictions around it unscored).
    let hitch_times: Vec<i64> = inputs
        .iter()
        .filter(|f| f.frame.extended)
        .map(|f| f.timestamp_ns)
        .collect();
    let bunched = hitch_times
        .windows(2)
        .filter(|w| w[1] - w[0] < 2_000_000)
        .count();
    let apart = |replayed: &trailer_frames::ReplayedTrailer| {
        format!(
            "L_T {:.4} ({:+.0} steps, {:+.2}σ), L_H {:.4} ({:+.0}), offset {:.4}° ({:+.0})",
            replayed.length_m,
            (replayed.length_m - last.length_m) / trailer_frames::STEP,
            (replayed.length_m - last.length_m) / last.length_sigma_m,
            replayed.hitch_offset_m,
            (replayed.hitch_offset_m - last.hitch_offset_m) / trailer_frames::STEP,
            replayed.sensor_offset_deg,
            (replayed.sensor_offset_deg - last.sensor_offset_deg) / trailer_frames::STEP,
        )
    };
    println!(
        "MEASURED learning live ({drive_s:.1} s of drive played in {played_s:.1} s, {bunched} of \
         {} hitch frames less than 2 ms after the one before; learned in use {learned_at_s:?} s \
         in; {} frames): {} L_T {:.3} ± {:.3} m, L_H {:.3} m, offset \
         {:.3}°, {} predictions scored, errors p50 {:?}° p95 {:?}°; replay of the recorded bus {} \
         ({} scored, p50 {:?}° p95 {:?}°); replay of the log {} ({} scored, p50 {:?}° p95 {:?}°); truth \
         L_T {} m, L_H {} m, offset {}°",
        hitch_times.len(),
        sent.len(),
        last.learn_state,
        last.length_m,
        last.length_sigma_m,
        last.hitch_offset_m,
        last.sensor_offset_deg,
        scored,
        last.error_p50_deg,
        last.error_p95_deg,
        apart(&bus),
        bus.scored,
        bus.error_p50_deg,
        bus.error_p95_deg,
        apart(&logged),
        logged.scored,
        logged.error_p50_deg,
        logged.error_p95_deg,
        truth.0,
        truth.1,
        truth.2,
    );
    assert!(
        learned_at_s.is_some_and(|s| s < 16.0),
        "not learned within the forward weave: {learned_at_s:?}"
    );
    // The frames the daemon got learn, replayed, what it learned live: to
    // the frame's step.
    let worst = bus.assert_learned_matches(last);
    println!(
        "MEASURED learning live against the replay of the recorded bus: {worst:.2} steps apart at most"
    );
    // The log as written: canplayer's timing moves each reading up to a
    // millisecond, a millimetre of travel: within the learning tolerances.
    {
        let (what, replayed) = ("the log", &logged);
        assert_eq!(replayed.state, last.learn_state, "replay of {what}");
        assert_eq!(
            replayed.learned_in_use, last.learned_in_use,
            "replay of {what}"
        );
        for (name, live, other, tolerance) in [
            (
                "L_T",
                last.length_m,
                replayed.length_m,
                trailer_frames::LENGTH_TOLERANCE_SHARE * truth.0,
            ),
            (
                "L_H",
                last.hitch_offset_m,
                replayed.hitch_offset_m,
                trailer_frames::HITCH_OFFSET_TOLERANCE_M,
            ),
            (
                "offset",
                last.sensor_offset_deg,
                replayed.sensor_offset_deg,
                trailer_frames::OFFSET_TOLERANCE_DEG,
            ),
        ] {
            assert!(
                (live - other).abs() <= tolerance,
                "{name}: live {live}, replay of {what} {other}: more than {tolerance} apart"
            );
        }
    }
    trailer_frames::assert_near_truth(last, truth);
}
