//! Decoding agrees with Python cantools (scripts/cantools-decode.py, run
//! with `python3` from PATH): every signal of every message involved, for
//! random payloads; every mapped role through the decoder, for random
//! in-range values; and hand-made frames of the two opendbc configs
//! (SAS11, WHL_SPD11, LVR12, SteeringPinion_Data, WheelSpeed,
//! PowertrainData_10, TrailerAid_Stat2_FD1) against hand-computed values.
//! The E2E CRCs are compared with the script's own bitwise CRC.
//!
//! Needs cantools and the opendbc DBCs: scripts/fetch-test-deps. Missing
//! ones fail the test with that advice.

// Helpers outside #[test] functions unwrap too: a failure is a test failure.
#![allow(clippy::unwrap_used)]

mod can_support;

use can_support::*;
use serde_json::{Value, json};
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use trailer_advisor::can::plan::RoleKind;
use trailer_advisor::can::{
    CanFrame, DbcFile, DecodePlan, Decoder, E2eKind, MessageEncoder, Role, TimedFrame,
};
use trailer_advisor::core::advisor::CycleInputs;
use trailer_advisor::core::learn::LearnState;
use trailer_advisor::core::monitor::SensorFault;
use trailer_advisor::daemon::{TrailerEncoder, TrailerSummary};

struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        self.0 >> 11
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n.max(1)
    }
}

/// Frames to decode: (frame, optional E2E for the script's CRC).
type Sample = Vec<(CanFrame, Option<Value>)>;

/// Runs the script; one reply object per frame.
fn cantools(dbc: &Path, strip_bare_cm: bool, frames: &Sample) -> Vec<Value> {
    cantools_request(dbc, strip_bare_cm, false, frames)
}

/// [`cantools`], with the `VAL_` names of the values that have one when
/// `choices`.
fn cantools_request(dbc: &Path, strip_bare_cm: bool, choices: bool, frames: &Sample) -> Vec<Value> {
    let request = json!({
        "dbc": dbc,
        "strip_bare_cm": strip_bare_cm,
        "choices": choices,
        "frames": frames.iter().map(|(f, e2e)| {
            let mut o = json!({"id": f.id, "extended": f.extended, "data": hex(f.payload())});
            if let Some(e2e) = e2e {
                o["e2e"] = e2e.clone();
            }
            o
        }).collect::<Vec<_>>(),
    });
    let mut child = Command::new("python3")
        .arg(manifest("scripts/cantools-decode.py"))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot run python3: {e}"));
    child
        .stdin
        .take()
        .unwrap()
        .write_all(request.to_string().as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "cantools-decode.py failed ({}); if cantools is missing run scripts/fetch-test-deps:\n{stderr}",
        out.status
    );
    let reply: Vec<Value> = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(reply.len(), frames.len());
    reply
}

fn signal_value(reply: &Value, name: &str) -> f64 {
    reply["signals"][name]
        .as_f64()
        .unwrap_or_else(|| panic!("{name} missing in cantools reply {reply}"))
}

fn assert_close(rust: f64, python: f64, what: &str) {
    let tolerance = 1e-9 * python.abs().max(1.0);
    assert!(
        (rust - python).abs() <= tolerance,
        "{what}: Rust {rust} != cantools {python}"
    );
}

/// Every signal of `messages`, random payloads, generic layout decode.
fn compare_all_signals(dbc_path: &Path, strip: bool, messages: &[&str], seed: u64) -> usize {
    let dbc = DbcFile::load(dbc_path).unwrap_or_else(|e| panic!("{e}"));
    let mut rng = Lcg(seed);
    let mut sample: Sample = Vec::new();
    let mut encoders = Vec::new();
    for name in messages {
        let enc = MessageEncoder::new(&dbc, name, E2eKind::None, None, None, 0)
            .unwrap_or_else(|e| panic!("{e}"));
        for _ in 0..40 {
            let payload: Vec<u8> = (0..enc.len).map(|_| rng.below(256) as u8).collect();
            let frame = if enc.fd {
                CanFrame::fd(enc.id, enc.extended, &payload).unwrap()
            } else {
                CanFrame::classical(enc.id, enc.extended, &payload).unwrap()
            };
            sample.push((frame, None));
            encoders.push(enc.clone());
        }
    }
    let replies = cantools(dbc_path, strip, &sample);
    let mut compared = 0;
    for (((frame, _), reply), enc) in sample.iter().zip(&replies).zip(&encoders) {
        assert_eq!(reply["message"], enc.name.as_str());
        for (i, s) in enc.signals.iter().enumerate() {
            let rust = enc.decode(trailer_advisor::can::SignalId(i), &frame.data);
            assert_close(
                rust,
                signal_value(reply, &s.name),
                &format!("{}.{} in {}", enc.name, s.name, hex(frame.payload())),
            );
            compared += 1;
        }
    }
    compared
}

/// Random in-range raw value for a role, or `None` to retry.
fn random_raw(role: &trailer_advisor::can::plan::RolePlan, rng: &mut Lcg) -> Option<i64> {
    match &role.kind {
        RoleKind::Direction(map) => {
            let all: Vec<i64> = [&map.reverse, &map.forward, &map.neutral, &map.park]
                .into_iter()
                .flatten()
                .copied()
                .collect();
            Some(all[rng.below(all.len() as u64) as usize])
        }
        RoleKind::Status { ok } => Some(ok[rng.below(ok.len() as u64) as usize]),
        RoleKind::Value => {
            let (lo, hi) = role.layout.raw_range();
            let raw = lo + rng.below((hi - lo + 1) as u64) as i64;
            let phys = raw as f64 * role.layout.factor + role.layout.offset;
            let in_dbc = role.dbc_range.is_none_or(|(a, b)| phys >= a && phys <= b);
            let v = role.transform(phys);
            (in_dbc && !role.sna.contains(&raw) && v >= role.range.0 && v <= role.range.1)
                .then_some(raw)
        }
    }
}

/// Every mapped role through the decoder: random in-range values encoded
/// with counter and CRC, one fresh decoder per frame, against cantools'
/// value of the same signal with the role's transform applied here.
fn compare_roles(plan: &DecodePlan, dbcs: &[PathBuf], strip: &[bool], seed: u64) -> usize {
    let mut rng = Lcg(seed);
    let mut compared = 0;
    for (dbc_path, &strip) in dbcs.iter().zip(strip) {
        let dbc = DbcFile::load(dbc_path).unwrap();
        let mut sample: Sample = Vec::new();
        let mut expected_roles: Vec<Vec<(Role, String)>> = Vec::new();
        for (mi, m) in plan.messages.iter().enumerate() {
            if dbc.message(&m.name).is_none() {
                continue;
            }
            let mut enc = MessageEncoder::new(
                &dbc,
                &m.name,
                m.e2e,
                m.counter.as_ref().map(|c| c.signal.as_str()),
                m.crc.as_ref().map(|c| c.signal.as_str()),
                m.crc.as_ref().map_or(0, |c| c.data_id),
            )
            .unwrap();
            let roles: Vec<_> = plan.roles.iter().filter(|r| r.message == mi).collect();
            for n in 0..30u16 {
                for r in &roles {
                    let raw = loop {
                        if let Some(raw) = random_raw(r, &mut rng) {
                            break raw;
                        }
                    };
                    enc.set_raw(enc.signal(&r.signal).unwrap(), raw);
                }
                enc.set_next_counter(n);
                let frame = enc.finish();
                let e2e = m.crc.as_ref().map(
                    |c| json!({"kind": m.e2e.name(), "data_id": c.data_id, "crc_byte": c.byte}),
                );
                sample.push((frame, e2e));
                expected_roles.push(roles.iter().map(|r| (r.role, r.signal.clone())).collect());
            }
        }
        let replies = cantools(dbc_path, strip, &sample);
        for (((frame, e2e), reply), roles) in sample.iter().zip(&replies).zip(&expected_roles) {
            if e2e.is_some() {
                let crc_byte = plan.messages[plan.message_by_key(frame.key()).unwrap()]
                    .crc
                    .as_ref()
                    .unwrap()
                    .byte;
                assert_eq!(
                    u64::from(frame.data[crc_byte]),
                    reply["crc"].as_u64().unwrap(),
                    "CRC of {}",
                    hex(frame.payload())
                );
            }
            let mut d = Decoder::new(plan.clone());
            d.ingest(&TimedFrame {
                timestamp_ns: 0,
                frame: *frame,
            });
            let inputs = d.snapshot(0);
            for (role, signal) in roles {
                let reading = inputs.get(*role).unwrap();
                let python = signal_value(reply, signal);
                let rp = plan.role(*role).unwrap();
                let expected = match rp.kind {
                    RoleKind::Value => {
                        let v = if rp.invert { -python } else { python };
                        v * rp.scale + rp.offset
                    }
                    _ => python,
                };
                assert!(
                    reading.is_valid(),
                    "{role} from {}: {:?}",
                    hex(frame.payload()),
                    reading.validity
                );
                assert_close(
                    reading.value.unwrap(),
                    expected,
                    &format!("{role} ({signal}) from {}", hex(frame.payload())),
                );
                compared += 1;
            }
        }
    }
    compared
}

#[test]
fn reference_dbc_matches_cantools() {
    let dbc = manifest("dbc/reference.dbc");
    let n = compare_all_signals(
        &dbc,
        false,
        &[
            "SAS_STEERING",
            "WHEEL_SPEEDS",
            "HITCH_ANGLE",
            "TRAILER_ADVISORY",
            "ADVISOR_HEALTH",
            "ADVISOR_TRAILER",
        ],
        1,
    );
    assert_eq!(n, 40 * (4 + 7 + 5 + 10 + 7 + 13));
    for config in ["default.toml", "semi-tractor.toml"] {
        let plan = plan(config);
        let n = compare_roles(&plan, std::slice::from_ref(&dbc), &[false], 2);
        assert_eq!(n, 30 * 9, "{config}");
    }
    // The advisory frames the encoder builds carry the CRC cantools'
    // companion computes.
    let dbc_file = DbcFile::load(&dbc).unwrap();
    let mut enc = config("default.toml")
        .output_encoder(None)
        .unwrap()
        .unwrap();
    let mut rng = Lcg(3);
    let mut sample: Sample = Vec::new();
    for _ in 0..20 {
        for s in 0..enc.signals.len() {
            let (lo, hi) = enc.signals[s].layout.raw_range();
            let raw = lo + rng.below((hi - lo + 1) as u64) as i64;
            enc.set_raw(trailer_advisor::can::SignalId(s), raw);
        }
        sample.push((
            enc.finish(),
            Some(json!({"kind": "crc8_sae_j1850", "data_id": 0x0201, "crc_byte": 0})),
        ));
    }
    let replies = cantools(&dbc, false, &sample);
    for (n, ((frame, _), reply)) in sample.iter().zip(&replies).enumerate() {
        assert!(frame.is_fd() && frame.len == 16);
        assert_eq!(u64::from(frame.data[0]), reply["crc"].as_u64().unwrap());
        assert_eq!(signal_value(reply, "AdvisoryCounter"), (n % 15) as f64);
    }
    assert!(dbc_file.message("TRAILER_ADVISORY").is_some());
}

/// One hand-made frame: its bytes, and (signal, hand-computed value) pairs.
/// (id, bytes, [(signal, hand-computed value)]).
type HandFrame<'a> = (u32, &'a [u8], &'a [(&'a str, f64)]);

fn hand_frames(dbc: &Path, strip: bool, frames: &[HandFrame<'_>]) {
    let dbc_file = DbcFile::load(dbc).unwrap();
    let sample: Sample = frames
        .iter()
        .map(|(id, bytes, _)| (CanFrame::classical(*id, false, bytes).unwrap(), None))
        .collect();
    let replies = cantools(dbc, strip, &sample);
    for (((id, bytes, expected), reply), (frame, _)) in frames.iter().zip(&replies).zip(&sample) {
        let m = dbc_file
            .dbc
            .messages
            .iter()
            .find(|m| m.id.raw() == *id)
            .unwrap();
        let enc = MessageEncoder::new(&dbc_file, &m.name, E2eKind::None, None, None, 0).unwrap();
        for (signal, value) in *expected {
            let python = signal_value(reply, signal);
            assert!(
                (python - value).abs() < 1e-9,
                "cantools {signal} = {python}, hand-computed {value} ({})",
                hex(bytes)
            );
            let rust = enc.decode(enc.signal(signal).unwrap(), &frame.data);
            assert_close(rust, python, signal);
        }
    }
}

#[test]
fn hyundai_genesis_matches_cantools_and_hand_values() {
    let dir = opendbc_dir();
    let dbc = dir.join("hyundai_kia_generic.dbc");
    // SAS11: angle 0xFB2E = -1234 -> -123.4 deg; MsgCount 3 (byte 4 low
    // nibble); SAS_Stat 7.
    // WHL_SPD11: raw 320, 640, 96, 1600 x 0.03125 = 10, 20, 3, 50 km/h.
    // LVR12: CF_Lvr_Gear 7 (R) in byte 4's low nibble.
    let sas11: &[u8] = &[0x2E, 0xFB, 0x00, 0x07, 0x03];
    let whl: &[u8] = &[0x40, 0x01, 0x80, 0x02, 0x60, 0x00, 0x40, 0x06];
    let lvr: &[u8] = &[0, 0, 0, 0, 0x07, 0, 0, 0];
    hand_frames(
        &dbc,
        true,
        &[
            (
                0x2B0,
                sas11,
                &[("SAS_Angle", -123.4), ("MsgCount", 3.0), ("SAS_Stat", 7.0)],
            ),
            (
                0x386,
                whl,
                &[
                    ("WHL_SPD_FL", 10.0),
                    ("WHL_SPD_FR", 20.0),
                    ("WHL_SPD_RL", 3.0),
                    ("WHL_SPD_RR", 50.0),
                ],
            ),
            (0x367, lvr, &[("CF_Lvr_Gear", 7.0)]),
        ],
    );
    // Through the decoder, as the daemon sees them.
    let mut d = decoder("hyundai-genesis.toml");
    for (id, bytes) in [(0x2B0, sas11), (0x386, whl), (0x367, lvr)] {
        let outcome = d.ingest(&at(0.0, CanFrame::classical(id, false, bytes).unwrap()));
        assert!(
            matches!(
                outcome,
                trailer_advisor::can::IngestOutcome::Decoded {
                    invalid_roles: 0,
                    ..
                }
            ),
            "{id:X}: {outcome:?}"
        );
    }
    let inputs = d.snapshot(0);
    assert_close(
        inputs.steering_wheel_angle_deg().unwrap(),
        -123.4,
        "SAS_Angle",
    );
    assert_close(
        inputs.valid(Role::WheelSpeedFrontRight).unwrap(),
        20.0 / 3.6,
        "FR m/s",
    );
    assert_close(
        inputs.speed_magnitude_mps().unwrap(),
        // The rear-axle speed: mean of the rear wheels (RL 3, RR 50 km/h).
        (3.0 + 50.0) / 2.0 / 3.6,
        "rear-axle speed",
    );
    assert_eq!(inputs.gear, Some(trailer_advisor::can::Gear::Reverse));
    // The hitch is the retrofit sensor (reference DBC): not yet received.
    assert_eq!(
        inputs.get(Role::HitchAngle).unwrap().reason(),
        Some(trailer_advisor::can::InvalidReason::NeverReceived)
    );

    let n = compare_all_signals(&dbc, true, &["SAS11", "WHL_SPD11", "LVR12"], 4);
    assert!(n > 200, "{n}");
    let plan = plan("hyundai-genesis.toml");
    let n = compare_roles(
        &plan,
        &[dbc.clone(), manifest("dbc/reference.dbc")],
        &[true, false],
        5,
    );
    assert_eq!(n, 30 * 8);
}

#[test]
fn ford_trailer_aid_matches_cantools_and_hand_values() {
    let dir = opendbc_dir();
    let dbc = dir.join("ford_lincoln_base_pt.dbc");
    // TrailerAid_Stat2_FD1: 12.3 deg -> raw (12.3 + 90) / 0.1 = 1023 =
    // 0x3FF, Motorola from bit 23: byte2 = 0x3F, byte3 high nibble = 0xF;
    // status 8 (HiConfdLrndAngle) in byte 5's high nibble.
    let hitch_ok: &[u8] = &[0, 0, 0x3F, 0xF0, 0, 0x80, 0, 0];
    // -45.6 deg -> raw 444 = 0x1BC: byte2 0x1B, byte3 0xC0.
    let hitch_neg: &[u8] = &[0, 0, 0x1B, 0xC0, 0, 0x80, 0, 0];
    // 4095 = Faulty.
    let hitch_sna: &[u8] = &[0, 0, 0xFF, 0xF0, 0, 0x80, 0, 0];
    // SteeringPinion_Data: -123.4 deg -> raw (-123.4 + 1600) / 0.1 = 14766 =
    // 0x39AE, 15 bits Motorola from bit 22: byte2 low 7 bits 0x39, byte3 0xAE;
    // counter 5 in byte 5's high nibble.
    let steer: &[u8] = &[0, 0, 0x39, 0xAE, 0, 0x50, 0, 0];
    // WheelSpeed: 25 rad/s = 2500 = 0x09C4 in each 15-bit Motorola field.
    let wheels: &[u8] = &[0x09, 0xC4, 0x09, 0xC4, 0x09, 0xC4, 0x09, 0xC4];
    // PowertrainData_10: TrnRng_D_Rq 1 (Reverse) in byte 3's low nibble.
    let gear: &[u8] = &[0, 0, 0, 0x01, 0, 0, 0, 0];
    hand_frames(
        &dbc,
        false,
        &[
            (
                0x457,
                hitch_ok,
                &[("TrlrHitchYaw_An_Actl", 12.3), ("TrlrHitchYaw_D_Stat", 8.0)],
            ),
            (0x457, hitch_neg, &[("TrlrHitchYaw_An_Actl", -45.6)]),
            (0x457, hitch_sna, &[("TrlrHitchYaw_An_Actl", 319.5)]),
            (
                0x07E,
                steer,
                &[("StePinComp_An_Est", -123.4), ("StePinAn_No_Cnt", 5.0)],
            ),
            (
                0x217,
                wheels,
                &[
                    ("WhlFl_W_Meas", 25.0),
                    ("WhlFr_W_Meas", 25.0),
                    ("WhlRl_W_Meas", 25.0),
                    ("WhlRr_W_Meas", 25.0),
                ],
            ),
            (0x176, gear, &[("TrnRng_D_Rq", 1.0)]),
        ],
    );
    let mut d = decoder("ford-trailer-aid.toml");
    for (id, bytes) in [
        (0x457, hitch_ok),
        (0x07E, steer),
        (0x217, wheels),
        (0x176, gear),
    ] {
        d.ingest(&at(0.0, CanFrame::classical(id, false, bytes).unwrap()));
    }
    let inputs = d.snapshot(0);
    assert_close(inputs.hitch_angle_deg().unwrap(), 12.3, "hitch");
    assert_close(
        inputs.steering_wheel_angle_deg().unwrap(),
        -123.4,
        "steering",
    );
    assert_close(inputs.speed_magnitude_mps().unwrap(), 25.0 * 0.408, "speed");
    assert_close(
        CycleInputs::from_snapshot(&inputs, 0.05)
            .signed_speed_mps()
            .unwrap(),
        -25.0 * 0.408,
        "signed",
    );
    d.ingest(&at(
        10.0,
        CanFrame::classical(0x457, false, hitch_sna).unwrap(),
    ));
    assert_eq!(
        d.snapshot(ms(10.0)).get(Role::HitchAngle).unwrap().reason(),
        Some(trailer_advisor::can::InvalidReason::Sna { raw: 4095 })
    );

    let n = compare_all_signals(
        &dbc,
        false,
        &[
            "TrailerAid_Stat2_FD1",
            "SteeringPinion_Data",
            "WheelSpeed",
            "PowertrainData_10",
        ],
        6,
    );
    assert!(n > 500, "{n}");
    let plan = plan("ford-trailer-aid.toml");
    let n = compare_roles(&plan, &[dbc], &[false], 7);
    assert_eq!(n, 30 * 8);
}

#[test]
fn reference_dbc_loads_strictly_in_cantools() {
    let out = Command::new("python3")
        .arg(manifest("scripts/cantools-decode.py"))
        .arg("--check")
        .arg(manifest("dbc/reference.dbc"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("10 messages"), "{text}");
    // Sent at every summary: the DBC says the default interval.
    assert!(
        text.contains(
            "ADVISOR_HEALTH       0x3C1 standard classical 8 bytes, cycle 60000 ms, 7 signals"
        ),
        "{text}"
    );
    assert!(
        text.contains("ADVISOR_TRAILER      0x3C2 standard FD 16 bytes, cycle 1000 ms, 13 signals"),
        "{text}"
    );
    assert!(
        text.contains("HITCH_ANGLE          0x18FF2A42 extended"),
        "{text}"
    );
    assert!(
        text.contains("TRAILER_ADVISORY     0x3C0 standard FD 16 bytes, cycle 20 ms"),
        "{text}"
    );
}

/// A trailer summary as the daemon reports it (the fields the tests vary
/// first; learning and the monitor on, nothing scored).
fn summary(state: LearnState, length_m: f64, sigma_m: f64) -> TrailerSummary {
    TrailerSummary {
        learn_state: state,
        learning: true,
        monitoring: true,
        length_m,
        length_sigma_m: sigma_m,
        hitch_offset_m: 1.05,
        sensor_offset_deg: 0.0,
        learned_in_use: false,
        sensor_fault: None,
        scored: 0,
        error_p50_deg: 0.0,
        error_p95_deg: 0.0,
    }
}

/// `daemon.trailer_message`: known statuses encoded by the daemon's
/// encoder and decoded by cantools: the state and the fault by their
/// `VAL_` names, the numbers to the DBC's steps (1 mm, 0.001°; written out
/// by hand here), SNA for the error percentiles until a prediction was
/// scored, the largest value short of SNA for an error beyond the range,
/// the flags, the counter stepping 0..14 and the CRC the script computes.
#[test]
fn advisor_trailer_frames_decode_in_cantools() {
    let dbc = manifest("dbc/reference.dbc");
    let mut config = config("default.toml");
    config.daemon.trailer_message = Some("ADVISOR_TRAILER".into());
    let mut encoder = TrailerEncoder::new(&config, None).unwrap().unwrap();
    assert_eq!(encoder.period_ns(), 1_000_000_000, "GenMsgCycleTime 1000");

    let prior = summary(LearnState::Prior, 2.5, 0.75);
    let mut learning = summary(LearnState::Learning, 2.5, 0.0801);
    learning.scored = 120;
    learning.error_p50_deg = 1.5751;
    learning.error_p95_deg = 2.6617;
    let mut learned = summary(LearnState::Learned, 2.5123, 0.0262);
    learned.learned_in_use = true;
    learned.hitch_offset_m = 1.0587;
    learned.sensor_offset_deg = 0.0413;
    learned.scored = 1601;
    learned.error_p50_deg = 0.1126;
    learned.error_p95_deg = 0.3335;
    let mut differs = summary(LearnState::DiffersFromProfile, 3.4968, 0.0226);
    differs.learned_in_use = true;
    differs.hitch_offset_m = 1.0511;
    differs.sensor_offset_deg = 1.5052;
    // Learning off: the estimate is learned, the config stays in use.
    let mut off = summary(LearnState::Learned, 2.5, 0.021);
    off.learning = false;
    // A fifth wheel ahead of the axle, a sensor reading low, no monitor,
    // and an error beyond the range.
    let mut semi = summary(LearnState::Learning, 12.5, 3.75);
    semi.hitch_offset_m = -0.3;
    semi.sensor_offset_deg = -2.3456;
    semi.monitoring = false;
    semi.scored = 3;
    semi.error_p50_deg = 12.0;
    semi.error_p95_deg = 70.0;
    // Beyond what the bits hold: saturated.
    let mut huge = summary(LearnState::Learning, 70.0, 80.0);
    huge.hitch_offset_m = -40.0;
    huge.sensor_offset_deg = 40.0;
    let faults = [
        (SensorFault::Stuck { expected_rad: 0.1 }, "Stuck"),
        (SensorFault::BiasStep { step_rad: 0.05 }, "BiasStep"),
        (SensorFault::WrongSign, "WrongSign"),
        (SensorFault::WrongScale { scale: 1.5 }, "WrongScale"),
        (
            SensorFault::OffEquilibrium {
                expected_rad: 0.1,
                measured_rad: 0.3,
            },
            "OffEquilibrium",
        ),
    ];
    // (summary, state name, fault name, TrailerLength, HitchOffset,
    // SensorOffset, TrailerLengthSigma, p50, p95 (None: SNA),
    // LearnedInUse, LearningEnabled, MonitorEnabled).
    type Expected = (
        TrailerSummary,
        &'static str,
        &'static str,
        [f64; 4],
        Option<[f64; 2]>,
        [f64; 3],
    );
    let mut cases: Vec<Expected> = vec![
        (
            prior,
            "Prior",
            "None",
            [2.5, 1.05, 0.0, 0.75],
            None,
            [0.0, 1.0, 1.0],
        ),
        (
            learning,
            "Learning",
            "None",
            [2.5, 1.05, 0.0, 0.08],
            Some([1.575, 2.662]),
            [0.0, 1.0, 1.0],
        ),
        (
            learned,
            "Learned",
            "None",
            [2.512, 1.059, 0.041, 0.026],
            Some([0.113, 0.334]),
            [1.0, 1.0, 1.0],
        ),
        (
            differs,
            "DiffersFromProfile",
            "None",
            [3.497, 1.051, 1.505, 0.023],
            None,
            [1.0, 1.0, 1.0],
        ),
        (
            off,
            "Learned",
            "None",
            [2.5, 1.05, 0.0, 0.021],
            None,
            [0.0, 0.0, 1.0],
        ),
        (
            semi,
            "Learning",
            "None",
            [12.5, -0.3, -2.346, 3.75],
            Some([12.0, 65.534]),
            [0.0, 1.0, 0.0],
        ),
        (
            huge,
            "Learning",
            "None",
            [65.535, -32.768, 32.767, 65.535],
            None,
            [0.0, 1.0, 1.0],
        ),
    ];
    for (fault, name) in faults {
        // A fault returns the tracker to the config's trailer.
        let mut s = prior;
        s.sensor_fault = Some(fault);
        cases.push((
            s,
            "Prior",
            name,
            [2.5, 1.05, 0.0, 0.75],
            None,
            [0.0, 1.0, 1.0],
        ));
    }
    // Twice over, so the counter wraps from 14 to 0.
    let all: Vec<&Expected> = cases.iter().chain(&cases).collect();
    let sample: Sample = all
        .iter()
        .map(|(s, ..)| {
            (
                encoder.encode(s),
                Some(json!({"kind": "crc8_sae_j1850", "data_id": 0x0203, "crc_byte": 0})),
            )
        })
        .collect();
    let replies = cantools_request(&dbc, false, true, &sample);
    for (n, (((frame, _), reply), (_, state, fault, numbers, errors, flags))) in
        sample.iter().zip(&replies).zip(&all).enumerate()
    {
        let what = format!("frame {n} ({state}, {fault}): {reply}");
        assert_eq!(reply["message"], "ADVISOR_TRAILER", "{what}");
        assert!(
            frame.is_fd() && frame.len == 16 && frame.id == 0x3C2,
            "{what}"
        );
        assert_eq!(
            u64::from(frame.data[0]),
            reply["crc"].as_u64().unwrap(),
            "{what}"
        );
        assert_eq!(
            signal_value(reply, "TrailerCounter"),
            (n % 15) as f64,
            "{what}"
        );
        assert_eq!(reply["choices"]["LearnState"], *state, "{what}");
        assert_eq!(reply["choices"]["SensorFault"], *fault, "{what}");
        for (signal, expected) in [
            "TrailerLength",
            "HitchOffset",
            "SensorOffset",
            "TrailerLengthSigma",
        ]
        .iter()
        .zip(numbers)
        {
            let got = signal_value(reply, signal);
            assert!(
                (got - expected).abs() < 1e-9,
                "{signal} {got}, expected {expected}: {what}"
            );
        }
        match errors {
            None => {
                assert_eq!(reply["choices"]["PredErrorP50"], "SNA", "{what}");
                assert_eq!(reply["choices"]["PredErrorP95"], "SNA", "{what}");
            }
            Some(expected) => {
                for (signal, expected) in ["PredErrorP50", "PredErrorP95"].iter().zip(expected) {
                    let got = signal_value(reply, signal);
                    assert!(
                        (got - expected).abs() < 1e-9,
                        "{signal} {got}, expected {expected}: {what}"
                    );
                    assert!(reply["choices"].get(*signal).is_none(), "{what}");
                }
            }
        }
        for (signal, expected) in ["LearnedInUse", "LearningEnabled", "MonitorEnabled"]
            .iter()
            .zip(flags)
        {
            assert_eq!(signal_value(reply, signal), *expected, "{signal}: {what}");
        }
    }
}
