//! Decoding against hand-computed values: frames whose bytes are written out
//! by hand (with an independent bit-by-bit CRC), for Intel and Motorola,
//! signed and unsigned signals with factor and offset; then every signal
//! health reason, driven by a clock the test passes in.
// Helpers outside #[test] functions unwrap too: a failure is a test failure.
#![allow(clippy::unwrap_used)]

mod can_support;

use can_support::*;
use std::path::Path;
use trailer_advisor::can::decoder::{BadFrame, IgnoreReason};
use trailer_advisor::can::{
    CanFrame, DbcFile, Decoder, E2eKind, FrameKind, Gear, IngestOutcome, InvalidReason,
    MessageEncoder, Role,
};
use trailer_advisor::config::Config;
use trailer_advisor::config::can::ConfigLocator;
use trailer_advisor::core::advisor::CycleInputs;

const SAS: u32 = 0x110;
const WHEELS: u32 = 0x1A0;
const HITCH: u32 = 0x18FF_2A42;

/// SAS_STEERING by hand: counter in byte 1, angle i16 LE in bytes 2-3,
/// rate 12-bit two's complement from bit 32.
fn sas(counter: u8, angle_raw: i16, rate_raw: i16) -> CanFrame {
    let mut b = [0u8; 8];
    b[1] = counter & 0xF;
    b[2..4].copy_from_slice(&angle_raw.to_le_bytes());
    let r = (rate_raw as u16) & 0xFFF;
    b[4] = (r & 0xFF) as u8;
    b[5] = (r >> 8) as u8;
    b[0] = e2e_byte0(J1850, 0x0101, &b);
    CanFrame::classical(SAS, false, &b).unwrap()
}

/// WHEEL_SPEEDS by hand: counter and gear nibbles in byte 1, four 12-bit
/// speeds packed LSB-first from bit 16.
fn wheels(counter: u8, gear: u8, speeds_raw: [u16; 4]) -> CanFrame {
    let mut b = [0u8; 8];
    b[1] = (counter & 0xF) | (gear << 4);
    let packed = speeds_raw.iter().enumerate().fold(0u64, |acc, (i, &s)| {
        acc | (u64::from(s & 0xFFF) << (12 * i))
    });
    b[2..8].copy_from_slice(&packed.to_le_bytes()[..6]);
    b[0] = e2e_byte0(J1850, 0x0102, &b);
    CanFrame::classical(WHEELS, false, &b).unwrap()
}

/// HITCH_ANGLE by hand (Motorola): angle big-endian in bytes 2-3, status in
/// byte 4's low nibble, 12-bit rate from byte 5 bit 5 down to byte 6 bit 2.
fn hitch(counter: u8, angle_raw: i16, status: u8, rate_raw: i16) -> CanFrame {
    let mut b = [0u8; 8];
    b[1] = counter & 0xF;
    b[2..4].copy_from_slice(&angle_raw.to_be_bytes());
    b[4] = status & 0xF;
    let r = (rate_raw as u16) & 0xFFF;
    b[5] = ((r >> 6) & 0x3F) as u8;
    b[6] = ((r & 0x3F) << 2) as u8;
    b[0] = e2e_byte0(H2F, 0x0103, &b);
    CanFrame::classical(HITCH, true, &b).unwrap()
}

fn close(actual: Option<f64>, expected: f64, tolerance: f64, what: &str) {
    let actual = actual.unwrap_or_else(|| panic!("{what}: no valid value"));
    assert!(
        (actual - expected).abs() <= tolerance,
        "{what}: {actual} != {expected} (tolerance {tolerance})"
    );
}

/// One frame of each input message at `t_ms`, counters `n`.
fn feed_all(d: &mut Decoder, t_ms: f64, n: u8, angle_raw: i16, hitch_raw: i16) {
    for frame in [
        sas(n, angle_raw, -100),
        wheels(n, 1, [123, 456, 789, 1011]),
        hitch(n, hitch_raw, 0, -35),
    ] {
        let outcome = d.ingest(&at(t_ms, frame));
        assert!(
            matches!(
                outcome,
                IngestOutcome::Decoded {
                    invalid_roles: 0,
                    ..
                }
            ),
            "{frame:?}: {outcome:?}"
        );
    }
}

#[test]
fn reference_frames_decode_to_hand_computed_values() {
    let mut d = decoder("default.toml");
    feed_all(&mut d, 0.0, 0, -1234, -4567);
    let inputs = d.snapshot(ms(5.0));
    close(
        inputs.steering_wheel_angle_deg(),
        -123.4,
        1e-9,
        "steering angle",
    );
    close(inputs.valid(Role::SteeringWheelRate), -100.0, 1e-9, "rate");
    close(inputs.valid(Role::WheelSpeedFrontLeft), 1.23, 1e-9, "FL");
    close(inputs.valid(Role::WheelSpeedFrontRight), 4.56, 1e-9, "FR");
    close(inputs.valid(Role::WheelSpeedRearLeft), 7.89, 1e-9, "RL");
    close(inputs.valid(Role::WheelSpeedRearRight), 10.11, 1e-9, "RR");
    close(inputs.hitch_angle_deg(), -45.67, 1e-9, "hitch");
    assert_eq!(inputs.gear, Some(Gear::Reverse));
    // Rear-axle speed: the mean of the rear wheels (RL 7.89, RR 10.11).
    let mean = (7.89 + 10.11) / 2.0;
    close(
        CycleInputs::from_snapshot(&inputs, 0.05).signed_speed_mps(),
        -mean,
        1e-9,
        "signed speed",
    );
    // Every mapped role valid: bits 0..=5, 7, 8, 9 (no vehicle speed).
    assert_eq!(inputs.valid_mask(), 0b11_1011_1111);
    assert!(inputs.invalid_roles().is_empty());
    let r = inputs.get(Role::HitchAngle).unwrap();
    assert_eq!(r.timestamp_ns, Some(0));

    // The signal no role maps, through the generic layout (encoder side).
    let dbc = DbcFile::load(&manifest("dbc/reference.dbc")).unwrap();
    let enc = MessageEncoder::new(&dbc, "HITCH_ANGLE", E2eKind::None, None, None, 0).unwrap();
    let rate = enc.signal("HitchAngleRate").unwrap();
    let f = hitch(0, 0, 0, -35);
    assert!((enc.decode(rate, &f.data) - (-3.5)).abs() < 1e-9);
    let f = hitch(0, 0, 0, 2000);
    assert!((enc.decode(rate, &f.data) - 200.0).abs() < 1e-9);
}

/// A DBC written for this test: the same value in Intel and Motorola
/// layouts, signed with offsets, crossing byte boundaries.
const ORDERS_DBC: &str = r#"VERSION ""

NS_ :

BS_:

BU_: X

BO_ 256 TEST_INTEL: 8 X
 SG_ AngleI : 3|13@1- (0.05,-10) [-214.8|194.75] "deg" X
 SG_ SpeedI : 16|16@1+ (0.01,0) [0|655.35] "m/s" X
 SG_ GearI : 32|3@1+ (1,0) [0|7] "" X
 SG_ HitchI : 40|10@1- (0.25,2) [-126|129.75] "deg" X

BO_ 257 TEST_MOTO: 8 X
 SG_ AngleM : 3|13@0- (0.05,-10) [-214.8|194.75] "deg" X
 SG_ SpeedM : 31|16@0+ (0.01,0) [0|655.35] "m/s" X
 SG_ GearM : 42|3@0+ (1,0) [0|7] "" X
 SG_ HitchM : 52|10@0- (0.25,2) [-126|129.75] "deg" X

BA_DEF_ BO_ "GenMsgCycleTime" INT 0 65535;
BA_DEF_DEF_ "GenMsgCycleTime" 10;
"#;

pub fn orders_dbc(dir: &Path) -> std::path::PathBuf {
    let path = dir.join("orders.dbc");
    std::fs::write(&path, ORDERS_DBC).unwrap();
    path
}

#[test]
fn intel_and_motorola_hand_encoded() {
    let dir = tempfile::tempdir().unwrap();
    let dbc = DbcFile::load(&orders_dbc(dir.path())).unwrap();
    let intel = MessageEncoder::new(&dbc, "TEST_INTEL", E2eKind::None, None, None, 0).unwrap();
    let moto = MessageEncoder::new(&dbc, "TEST_MOTO", E2eKind::None, None, None, 0).unwrap();
    let get = |e: &MessageEncoder, name: &str, bytes: &[u8]| {
        let f = CanFrame::classical(0x100, false, bytes).unwrap();
        e.decode(e.signal(name).unwrap(), &f.data)
    };
    // 12.35 deg -> raw (12.35 + 10) / 0.05 = 447 = 0x1BF (13 bits).
    // Intel from bit 3: byte0 = low 5 bits << 3 = 0xF8, byte1 = 447 >> 5 = 0x0D.
    assert!((get(&intel, "AngleI", &[0xF8, 0x0D, 0, 0, 0, 0, 0, 0]) - 12.35).abs() < 1e-9);
    // Motorola MSB at bit 3: byte0 bits 3..0 = bits 12..9 (0), byte1 = bits
    // 8..1 (0xDF), byte2 bit 7 = bit 0 (1).
    assert!((get(&moto, "AngleM", &[0x00, 0xDF, 0x80, 0, 0, 0, 0, 0]) - 12.35).abs() < 1e-9);
    // -50 deg -> raw -800 -> 0x1CE0: Intel [0x00, 0xE7]; Motorola
    // [0x0E, 0x70, 0x00].
    assert!((get(&intel, "AngleI", &[0x00, 0xE7, 0, 0, 0, 0, 0, 0]) + 50.0).abs() < 1e-9);
    assert!((get(&moto, "AngleM", &[0x0E, 0x70, 0x00, 0, 0, 0, 0, 0]) + 50.0).abs() < 1e-9);
    // 12.34 m/s = 1234 = 0x04D2: Intel bytes 2-3 LE, Motorola bytes 3-4 BE.
    assert!((get(&intel, "SpeedI", &[0, 0, 0xD2, 0x04, 0, 0, 0, 0]) - 12.34).abs() < 1e-9);
    assert!((get(&moto, "SpeedM", &[0, 0, 0, 0x04, 0xD2, 0, 0, 0]) - 12.34).abs() < 1e-9);
    // Gear 5: Intel byte4 bits 2..0; Motorola MSB at bit 42 = byte5 bits 2..0.
    assert_eq!(get(&intel, "GearI", &[0, 0, 0, 0, 0x05, 0, 0, 0]), 5.0);
    assert_eq!(get(&moto, "GearM", &[0, 0, 0, 0, 0, 0x05, 0, 0]), 5.0);
    // -20.5 deg -> raw (-20.5 - 2) / 0.25 = -90 -> 10 bits 0x3A6.
    // Intel from bit 40: byte5 = 0xA6, byte6 bits 1..0 = 3.
    assert!((get(&intel, "HitchI", &[0, 0, 0, 0, 0, 0xA6, 0x03, 0]) + 20.5).abs() < 1e-9);
    // Motorola MSB at bit 52: byte6 bits 4..0 = top 5 bits (0x1D), byte7
    // bits 7..3 = low 5 bits (0x06 << 3).
    assert!((get(&moto, "HitchM", &[0, 0, 0, 0, 0, 0, 0x1D, 0x30]) + 20.5).abs() < 1e-9);
}

#[test]
fn role_transform_invert_scale_offset() {
    let dir = tempfile::tempdir().unwrap();
    orders_dbc(dir.path());
    let config_path = dir.path().join("orders.toml");
    let base = std::fs::read_to_string(manifest("firmware-config/default.toml")).unwrap();
    let vehicle_and_trailer = &base[..base.find("\n[can]").unwrap()];
    let text = format!(
        r#"{vehicle_and_trailer}
[can]
dbc = "orders.dbc"

[can.steering_wheel_angle]
message = "TEST_MOTO"
signal = "AngleM"
invert = true

[can.vehicle_speed]
message = "TEST_INTEL"
signal = "SpeedI"
scale = 0.5
offset = -1.0

[can.direction]
message = "TEST_MOTO"
signal = "GearM"
reverse = [5]

[can.hitch_angle]
message = "TEST_INTEL"
signal = "HitchI"
"#
    );
    std::fs::write(&config_path, &text).unwrap();
    let config = Config::load(&config_path).unwrap_or_else(|e| panic!("{e}"));
    let plan = config.decode_plan(None).unwrap_or_else(|e| panic!("{e}"));
    let mut d = Decoder::new(plan);
    d.ingest(&at(
        0.0,
        CanFrame::classical(0x101, false, &[0x00, 0xDF, 0x80, 0, 0, 0x05, 0, 0]).unwrap(),
    ));
    d.ingest(&at(
        1.0,
        CanFrame::classical(0x100, false, &[0, 0, 0xD2, 0x04, 0, 0xA6, 0x03, 0]).unwrap(),
    ));
    let inputs = d.snapshot(ms(2.0));
    close(
        inputs.steering_wheel_angle_deg(),
        -12.35,
        1e-9,
        "inverted angle",
    );
    close(
        inputs.valid(Role::VehicleSpeed),
        12.34 * 0.5 - 1.0,
        1e-9,
        "scaled speed",
    );
    close(inputs.hitch_angle_deg(), -20.5, 1e-9, "hitch");
    assert_eq!(inputs.gear, Some(Gear::Reverse));
    close(
        CycleInputs::from_snapshot(&inputs, 0.05).signed_speed_mps(),
        -(12.34 * 0.5 - 1.0),
        1e-9,
        "signed",
    );
    // Unmapped roles are absent, not invalid.
    assert!(inputs.get(Role::HitchStatus).is_none());
    assert!(inputs.get(Role::WheelSpeedFrontLeft).is_none());
    let _ = ConfigLocator::new(&config_path);
}

fn reason(d: &Decoder, now_ms: f64, role: Role) -> Option<InvalidReason> {
    d.snapshot(ms(now_ms)).get(role).unwrap().reason()
}

#[test]
fn never_received_then_valid_then_timeout_by_the_passed_clock() {
    let mut d = decoder("default.toml");
    for role in [Role::SteeringWheelAngle, Role::HitchAngle, Role::Direction] {
        assert_eq!(reason(&d, 0.0, role), Some(InvalidReason::NeverReceived));
    }
    for n in 0..5u8 {
        feed_all(&mut d, f64::from(n) * 10.0, n, 100, 200);
    }
    assert_eq!(reason(&d, 40.0, Role::SteeringWheelAngle), None);
    // Timeout = 10 x 10 ms after the last accepted frame (t = 40 ms).
    assert_eq!(reason(&d, 140.0, Role::SteeringWheelAngle), None);
    assert_eq!(
        reason(&d, 140.5, Role::SteeringWheelAngle),
        Some(InvalidReason::Timeout)
    );
    // The stale value is kept for display, but not offered as valid.
    let inputs = d.snapshot(ms(141.0));
    assert_eq!(
        inputs.get(Role::SteeringWheelAngle).unwrap().value,
        Some(10.0)
    );
    assert_eq!(inputs.steering_wheel_angle_deg(), None);
    assert_eq!(inputs.hitch_angle_deg(), None);
    assert_eq!(inputs.valid_mask(), 0);
    // tick counts each message's fall into timeout once.
    d.tick(ms(141.0));
    d.tick(ms(150.0));
    let timeouts: Vec<u64> = d.all_message_counters().map(|(_, c)| c.timeouts).collect();
    assert_eq!(timeouts, vec![1, 1, 1]);
    // After the timeout the counter resynchronises: any value is accepted.
    let outcome = d.ingest(&at(200.0, sas(9, 100, 0)));
    assert!(
        matches!(outcome, IngestOutcome::Decoded { .. }),
        "{outcome:?}"
    );
    assert_eq!(reason(&d, 200.0, Role::SteeringWheelAngle), None);
    assert_eq!(
        reason(&d, 200.0, Role::HitchAngle),
        Some(InvalidReason::Timeout)
    );
}

#[test]
fn counter_jump_single_and_burst() {
    let mut d = decoder("default.toml");
    d.ingest(&at(0.0, sas(13, 0, 0)));
    d.ingest(&at(10.0, sas(14, 0, 0)));
    // Profile 1: 14 wraps to 0.
    assert!(matches!(
        d.ingest(&at(20.0, sas(0, 0, 0))),
        IngestOutcome::Decoded { .. }
    ));
    // A lost frame: 0 -> 2 is rejected, and invalid at once.
    let outcome = d.ingest(&at(30.0, sas(2, 0, 0)));
    assert_eq!(
        outcome,
        IngestOutcome::Rejected {
            message: 0,
            reason: InvalidReason::CounterJump {
                expected: 1,
                received: 2
            }
        }
    );
    assert_eq!(
        reason(&d, 30.0, Role::SteeringWheelAngle),
        Some(InvalidReason::CounterJump {
            expected: 1,
            received: 2
        })
    );
    // The next in-sequence frame is accepted again.
    assert!(matches!(
        d.ingest(&at(40.0, sas(3, 0, 0))),
        IngestOutcome::Decoded { .. }
    ));
    assert_eq!(reason(&d, 40.0, Role::SteeringWheelAngle), None);
    // A burst of three jumps (incl. a repeated counter) needs three clean frames.
    for (t, c) in [(50.0, 7), (60.0, 7), (70.0, 1)] {
        assert!(matches!(
            d.ingest(&at(t, sas(c, 0, 0))),
            IngestOutcome::Rejected { .. }
        ));
    }
    for (t, c) in [(80.0, 2), (90.0, 3)] {
        assert!(
            matches!(
                d.ingest(&at(t, sas(c, 0, 0))),
                IngestOutcome::Rejected { .. }
            ),
            "{c}"
        );
    }
    assert!(matches!(
        d.ingest(&at(100.0, sas(4, 0, 0))),
        IngestOutcome::Decoded { .. }
    ));
    // Counter value 15 is outside profile 1's 0..14.
    assert!(matches!(
        d.ingest(&at(110.0, sas(15, 0, 0))),
        IngestOutcome::Rejected {
            reason: InvalidReason::CounterJump { .. },
            ..
        }
    ));
    assert_eq!(d.message_counters(0).counter_jump, 7);
}

#[test]
fn crc_mismatch_rejects_the_frame() {
    let mut d = decoder("default.toml");
    d.ingest(&at(0.0, hitch(0, 1000, 0, 0)));
    let mut bad = hitch(1, 1000, 0, 0);
    bad.data[3] ^= 0x01; // hitch angle bit flipped after the CRC was computed
    let outcome = d.ingest(&at(10.0, bad));
    let expected_crc = {
        let mut b = bad.data[..8].to_vec();
        b[0] = 0;
        e2e_byte0(H2F, 0x0103, &b)
    };
    assert_eq!(
        outcome,
        IngestOutcome::Rejected {
            message: 2,
            reason: InvalidReason::CrcMismatch {
                computed: expected_crc,
                received: bad.data[0]
            }
        }
    );
    assert!(matches!(
        reason(&d, 10.0, Role::HitchAngle),
        Some(InvalidReason::CrcMismatch { .. })
    ));
    assert!(matches!(
        reason(&d, 10.0, Role::HitchStatus),
        Some(InvalidReason::CrcMismatch { .. })
    ));
    // The value stays the last good one.
    assert_eq!(
        d.snapshot(ms(10.0)).get(Role::HitchAngle).unwrap().value,
        Some(10.0)
    );
    // A wrong data id is a CRC mismatch too (the same bytes, other message's id).
    let mut b = [0u8; 8];
    b[1] = 2;
    b[0] = e2e_byte0(H2F, 0x0101, &b);
    let f = CanFrame::classical(HITCH, true, &b).unwrap();
    assert!(matches!(
        d.ingest(&at(20.0, f)),
        IngestOutcome::Rejected {
            reason: InvalidReason::CrcMismatch { .. },
            ..
        }
    ));
    assert_eq!(d.message_counters(2).crc_mismatch, 2);
}

#[test]
fn sna_out_of_range_and_implausible_rate() {
    let mut d = decoder("default.toml");
    feed_all(&mut d, 0.0, 0, 0, 0);
    // SNA: steering raw -32768.
    let outcome = d.ingest(&at(10.0, sas(1, i16::MIN, 0)));
    assert_eq!(
        outcome,
        IngestOutcome::Decoded {
            message: 0,
            invalid_roles: 1 << Role::SteeringWheelAngle.index()
        }
    );
    assert_eq!(
        reason(&d, 10.0, Role::SteeringWheelAngle),
        Some(InvalidReason::Sna { raw: -32768 })
    );
    // The other role of the same frame is still fine.
    assert_eq!(reason(&d, 10.0, Role::SteeringWheelRate), None);
    // Out of the DBC range [-1000|1000]: 1200 deg.
    d.ingest(&at(20.0, sas(2, 12000, 0)));
    assert_eq!(
        reason(&d, 20.0, Role::SteeringWheelAngle),
        Some(InvalidReason::OutOfRange { value: 1200.0 })
    );
    // Wheel SNA 4095 and "Invalid" 4094.
    d.ingest(&at(10.0, wheels(1, 1, [4095, 4094, 0, 0])));
    assert_eq!(
        reason(&d, 10.0, Role::WheelSpeedFrontLeft),
        Some(InvalidReason::Sna { raw: 4095 })
    );
    assert_eq!(
        reason(&d, 10.0, Role::WheelSpeedFrontRight),
        Some(InvalidReason::Sna { raw: 4094 })
    );
    assert_eq!(d.snapshot(ms(10.0)).speed_magnitude_mps(), None);
    // Gear SNA 15, gear 4 (no such gear: out of range).
    d.ingest(&at(20.0, wheels(2, 15, [0; 4])));
    assert_eq!(
        reason(&d, 20.0, Role::Direction),
        Some(InvalidReason::Sna { raw: 15 })
    );
    d.ingest(&at(30.0, wheels(3, 4, [0; 4])));
    assert!(matches!(
        reason(&d, 30.0, Role::Direction),
        Some(InvalidReason::OutOfRange { .. })
    ));
    assert_eq!(d.snapshot(ms(30.0)).gear, None);
    // Hitch: 0 -> 30 deg in 10 ms is 3000 deg/s > 200 deg/s.
    d.ingest(&at(10.0, hitch(1, 3000, 0, 0)));
    match reason(&d, 10.0, Role::HitchAngle) {
        Some(InvalidReason::ImplausibleRate { rate_per_s }) => {
            assert!((rate_per_s - 3000.0).abs() < 1e-6, "{rate_per_s}")
        }
        other => panic!("{other:?}"),
    }
    // Held long enough, the step becomes plausible (30 deg over 160 ms
    // from the last accepted value = 187.5 deg/s).
    for (n, t) in (2u8..).zip([
        20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0, 90.0, 100.0, 110.0, 120.0, 130.0, 140.0, 150.0,
        160.0,
    ]) {
        d.ingest(&at(t, hitch(n % 15, 3000, 0, 0)));
    }
    assert_eq!(reason(&d, 160.0, Role::HitchAngle), None);
    let c = d.message_counters(2);
    assert_eq!(c.implausible_rate, 14, "{c:?}");
    assert_eq!(d.message_counters(0).sna, 1);
    assert_eq!(d.message_counters(0).out_of_range, 1);
}

#[test]
fn hitch_status_not_ok_withholds_the_hitch_angle() {
    let mut d = decoder("default.toml");
    feed_all(&mut d, 0.0, 0, 0, 1500);
    assert_eq!(d.snapshot(0).hitch_angle_deg(), Some(15.0));
    d.ingest(&at(10.0, hitch(1, 1500, 1, 0))); // NotCalibrated
    let inputs = d.snapshot(ms(10.0));
    assert_eq!(
        inputs.get(Role::HitchStatus).unwrap().reason(),
        Some(InvalidReason::StatusNotOk { raw: 1 })
    );
    // The angle itself decoded, but is not offered while the status is bad.
    assert_eq!(inputs.valid(Role::HitchAngle), Some(15.0));
    assert_eq!(inputs.hitch_angle_deg(), None);
    d.ingest(&at(20.0, hitch(2, 1500, 2, 0))); // Fault
    assert_eq!(
        reason(&d, 20.0, Role::HitchStatus),
        Some(InvalidReason::StatusNotOk { raw: 2 })
    );
    d.ingest(&at(30.0, hitch(3, 1500, 0, 0)));
    assert_eq!(d.snapshot(ms(30.0)).hitch_angle_deg(), Some(15.0));
}

#[test]
fn bad_frames_unknown_ids_remote_and_error_frames() {
    let mut d = decoder("default.toml");
    feed_all(&mut d, 0.0, 0, 0, 0);
    // Short DLC: 6 of 8 bytes.
    let good = sas(1, 0, 0);
    let short = CanFrame::classical(SAS, false, &good.data[..6]).unwrap();
    assert_eq!(
        d.ingest(&at(10.0, short)),
        IngestOutcome::Rejected {
            message: 0,
            reason: InvalidReason::BadFrame(BadFrame::Short {
                len: 6,
                expected: 8
            })
        }
    );
    assert_eq!(
        reason(&d, 10.0, Role::SteeringWheelAngle),
        Some(InvalidReason::BadFrame(BadFrame::Short {
            len: 6,
            expected: 8
        }))
    );
    // CAN FD where classical is expected.
    let fd = CanFrame::new(
        SAS,
        false,
        FrameKind::Fd {
            brs: true,
            esi: false,
        },
        &good.data[..8],
    )
    .unwrap();
    assert_eq!(
        d.ingest(&at(20.0, fd)),
        IngestOutcome::Rejected {
            message: 0,
            reason: InvalidReason::BadFrame(BadFrame::FdWhereClassical)
        }
    );
    // The same id as a standard frame is not the extended hitch message.
    let std_id = CanFrame::classical(HITCH & 0x7FF, false, &[0; 8]).unwrap();
    assert_eq!(
        d.ingest(&at(20.0, std_id)),
        IngestOutcome::Ignored(IgnoreReason::UnknownId)
    );
    assert_eq!(
        d.ingest(&at(
            20.0,
            CanFrame::classical(0x123, false, &[1, 2]).unwrap()
        )),
        IngestOutcome::Ignored(IgnoreReason::UnknownId)
    );
    assert_eq!(
        d.ingest(&at(20.0, CanFrame::remote(SAS, false, 8).unwrap())),
        IngestOutcome::Ignored(IgnoreReason::Remote)
    );
    // Error frame: controller problem (0x04) and bus off (0x40).
    let err = CanFrame::error(0x04 | 0x40, &[0, 0x10, 0, 0, 0, 0, 0, 0]);
    assert_eq!(
        d.ingest(&at(20.0, err)),
        IngestOutcome::ErrorFrame { class_bits: 0x44 }
    );
    let bus = d.bus_counters();
    assert_eq!(bus.error_frames, 1);
    assert_eq!(bus.error_classes[2], 1);
    assert_eq!(bus.error_classes[6], 1);
    assert_eq!(bus.error_classes.iter().sum::<u64>(), 2);
    assert_eq!(bus.unknown_id, 2);
    assert_eq!(bus.frames, 3 + 6);
    let c = d.message_counters(0);
    assert_eq!((c.bad_frame, c.remote, c.accepted), (2, 1, 1));
    // Nothing crashed and the next good frame restores the role (rejected
    // frames were refused before their counter was read: 1 is next).
    assert!(matches!(
        d.ingest(&at(30.0, sas(1, 0, 0))),
        IngestOutcome::Decoded { .. }
    ));
    assert_eq!(reason(&d, 30.0, Role::SteeringWheelAngle), None);
    d.reset_counters();
    assert_eq!(d.bus_counters().frames, 0);
}

#[test]
fn encoder_frames_match_the_hand_encoded_ones() {
    let dbc = DbcFile::load(&manifest("dbc/reference.dbc")).unwrap();
    let mut enc = MessageEncoder::new(
        &dbc,
        "HITCH_ANGLE",
        E2eKind::Crc8H2f,
        Some("HitchCounter"),
        Some("HitchCrc"),
        0x0103,
    )
    .unwrap();
    enc.set(enc.signal("HitchAngle").unwrap(), -45.67).unwrap();
    enc.set(enc.signal("HitchAngleRate").unwrap(), -3.5)
        .unwrap();
    enc.set_raw(enc.signal("HitchAngleStatus").unwrap(), 0);
    for n in 0..16u8 {
        let frame = enc.finish();
        assert_eq!(frame, hitch(n % 15, -4567, 0, -35), "counter {n}");
    }
    // NaN writes the SNA value; saturation is reported.
    enc.set(enc.signal("HitchAngle").unwrap(), f64::NAN)
        .unwrap();
    assert_eq!(&enc.payload()[2..4], &[0x80, 0x00]);
    assert!(enc.set(enc.signal("HitchAngle").unwrap(), 400.0).is_err());
    assert_eq!(&enc.payload()[2..4], &[0x7F, 0xFF]);
}
