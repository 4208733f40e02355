//! The bad-input table of README.md ("Bad input"): the layers below the
//! daemon (candump log lines, CAN frames, DBC files, configuration files,
//! the numbers the advisor is given) and, through the real binary, the
//! command line and the files around it (arguments, missing and huge files,
//! read-only and full output folders, devices as outputs, the overlay
//! dumper). One test per row group; each asserts the documented behaviour
//! (the message names the file, the line or column, the key or the flag;
//! the exit status; nothing panics; nothing partial is left) and prints the
//! message it checked (`cargo test --release --test bad_input -- --nocapture`
//! shows them).

// Helpers outside #[test] functions unwrap too: a failure is a test failure.
#![allow(clippy::expect_used, clippy::unwrap_used)]

mod bad_input_support;
mod can_support;

use bad_input_support as bi;
use trailer_advisor::overlay::StillState;

use can_support::*;
use std::path::{Path, PathBuf};
use std::process::Command;
use trailer_advisor::can::decoder::{BadFrame, IgnoreReason};
use trailer_advisor::can::{
    CanFrame, DbcFile, DecodePlan, Decoder, IngestOutcome, InvalidReason, MessageEncoder, Role,
    TimedFrame,
};
use trailer_advisor::config::Config;
use trailer_advisor::core::advisor::{Advisor, CycleInputs, Direction};
use trailer_advisor::core::warning::WarningLevel;
use trailer_advisor::logs::candump::{LogError, ReadError, Reader, parse_line, records};

// ---------------------------------------------------------------- log lines

/// A line read: its frame's payload, or (line, column, expected).
type Line = Result<Vec<u8>, (usize, usize, &'static str)>;

/// Every line of a log.
fn read_log(log: &[u8]) -> Vec<Line> {
    let in_memory: Vec<_> = records(log)
        .map(|r| match r {
            Ok(r) => Ok(r.frame.payload().to_vec()),
            Err(e) => Err((e.line, e.error.column, e.error.expected)),
        })
        .collect();
    // The streaming reader (what `replay` reads files with) agrees.
    let mut reader = Reader::new(log);
    let mut streamed = Vec::new();
    loop {
        match reader.next_record() {
            Ok(Some(r)) => streamed.push(Ok(r.frame.payload().to_vec())),
            Ok(None) => break,
            Err(ReadError::Line(e)) => {
                streamed.push(Err((e.line, e.error.column, e.error.expected)))
            }
            Err(ReadError::Io(e)) => panic!("{e}"),
        }
    }
    assert_eq!(in_memory, streamed);
    in_memory
}

fn first_error(log: &[u8]) -> LogError {
    records(log)
        .find_map(Result::err)
        .unwrap_or_else(|| panic!("no error in {:?}", String::from_utf8_lossy(log)))
}

#[test]
fn log_garbage_and_binary_lines_are_refused_with_line_and_column() {
    let log = b"(1.000000) can0 123#00\nhello world\n(1.010000) can0 123#01\n";
    assert_eq!(
        read_log(log),
        vec![
            Ok(vec![0x00]),
            Err((2, 1, "'(' opening the timestamp")),
            Ok(vec![0x01]),
        ]
    );
    let e = first_error(log);
    println!("garbage: {e}");
    assert_eq!(
        e.to_string(),
        "line 2, column 1: expected '(' opening the timestamp: \"hello world\""
    );

    // Every byte value; the message stays printable.
    let binary: Vec<u8> = (0..=255u8).rev().collect();
    let e = first_error(&binary);
    println!("binary: {e}");
    assert_eq!((e.line, e.error.column), (1, 1));
    assert!(e.to_string().chars().all(|c| !c.is_control()), "{e}");
}

#[test]
fn log_huge_line_is_one_error_with_a_short_message() {
    let mut log = vec![b'('; 4 << 20];
    log.extend_from_slice(b"\n(1.000000) can0 123#AA\n");
    let lines = read_log(&log);
    assert_eq!(lines.len(), 2);
    assert_eq!(lines[0], Err((1, 2, "seconds (at most 10 digits)")));
    assert_eq!(lines[1], Ok(vec![0xAA]));
    let e = first_error(&log);
    println!("huge line: {}", e.to_string().len());
    // The line is quoted cut to 120 bytes, not 4 MiB.
    assert!(e.to_string().len() < 200, "{} bytes", e.to_string().len());
}

#[test]
fn log_nul_bytes_are_refused_where_they_are() {
    let e = first_error(b"(1.000000) can0 123#00\0");
    println!("NUL after the data: {e}");
    assert_eq!(
        (e.error.column, e.error.expected),
        (23, "hex data bytes, '.', or the end of the frame")
    );
    let e = first_error(b"(1.000000) ca\0n0 123#00");
    println!("NUL in the interface name: {e}");
    assert_eq!(
        (e.error.column, e.error.expected),
        (14, "an interface name without control characters")
    );
    let e = first_error(b"\0\0\0\0");
    assert_eq!((e.line, e.error.column), (1, 1));
}

#[test]
fn log_truncated_last_line() {
    // Cut inside the id, inside a data byte, inside the timestamp: each an
    // error naming the last line, after the intact lines.
    for (tail, column, expected) in [
        (
            &b"(1.010000) can0 12"[..],
            17,
            "a CAN id of 3 (standard) or 8 (extended) hex digits, then '#'",
        ),
        (
            b"(1.010000) can0 123#00112",
            26,
            "a second hex digit of the data byte",
        ),
        (b"(1.0100", 4, "6 or 9 fraction digits"),
    ] {
        let mut log = b"(1.000000) can0 123#0011\n".to_vec();
        log.extend_from_slice(tail);
        let lines = read_log(&log);
        assert_eq!(
            lines,
            vec![Ok(vec![0x00, 0x11]), Err((2, column, expected))],
            "{tail:?}"
        );
        println!("truncated: {}", first_error(&log));
    }
    // Cut between two data bytes the line is still grammatical: the decoder
    // refuses the shorter frame (BadFrame::Short), it never decodes it.
    let r = parse_line(b"(1.010000) can0 110#3C0A2C01F4")
        .unwrap()
        .unwrap();
    let mut d = decoder("default.toml");
    assert_eq!(
        d.ingest(&r.timed()),
        IngestOutcome::Rejected {
            message: 0,
            reason: InvalidReason::BadFrame(BadFrame::Short {
                len: 5,
                expected: 8
            })
        }
    );
}

#[test]
fn log_blank_crlf_and_empty_are_accepted_timestamps_past_2262_are_not() {
    assert!(read_log(b"").is_empty());
    assert_eq!(
        read_log(b"\n  \r\n(1.000000)  can0\t123#01 \r\n\n"),
        vec![Ok(vec![0x01])]
    );
    let e = first_error(b"(9999999999.000000) can0 123#00");
    println!("timestamp: {e}");
    assert_eq!(
        (e.error.column, e.error.expected),
        (2, "a timestamp of at most 9223372036.854775 s (year 2262)")
    );
    assert!(
        parse_line(b"(9223372036.854775) can0 123#00")
            .unwrap()
            .is_some()
    );
}

// --------------------------------------------------------------- CAN frames

const SAS: u32 = 0x110;

struct Bus {
    decoder: Decoder,
    sas: MessageEncoder,
    wheels: MessageEncoder,
    hitch: MessageEncoder,
}

impl Bus {
    fn new() -> Self {
        let dbc = DbcFile::load(&manifest("dbc/reference.dbc")).unwrap();
        let encoder = |name: &str, counter: &str, crc: &str, data_id: u16, kind| {
            MessageEncoder::new(&dbc, name, kind, Some(counter), Some(crc), data_id).unwrap()
        };
        use trailer_advisor::can::E2eKind::{Crc8H2f, Crc8SaeJ1850};
        Self {
            decoder: decoder("default.toml"),
            sas: encoder(
                "SAS_STEERING",
                "SteeringCounter",
                "SteeringCrc",
                0x0101,
                Crc8SaeJ1850,
            ),
            wheels: encoder(
                "WHEEL_SPEEDS",
                "WheelSpeedCounter",
                "WheelSpeedCrc",
                0x0102,
                Crc8SaeJ1850,
            ),
            hitch: encoder("HITCH_ANGLE", "HitchCounter", "HitchCrc", 0x0103, Crc8H2f),
        }
    }

    fn ingest(&mut self, t_ms: f64, frame: CanFrame) -> IngestOutcome {
        self.decoder.ingest(&at(t_ms, frame))
    }

    /// A valid SAS_STEERING frame with this angle.
    fn sas(&mut self, angle_deg: f64) -> CanFrame {
        let s = self.sas.signal("SteeringWheelAngle").unwrap();
        self.sas.set(s, angle_deg).unwrap();
        self.sas.finish()
    }

    fn reason(&self, t_ms: f64, role: Role) -> Option<InvalidReason> {
        self.decoder.snapshot(ms(t_ms)).get(role).unwrap().reason()
    }
}

#[test]
fn can_frames_of_every_bad_kind_are_refused_and_named() {
    let mut bus = Bus::new();
    let good = bus.sas(10.0);
    assert!(matches!(
        bus.ingest(0.0, good),
        IngestOutcome::Decoded { .. }
    ));

    let mut rows: Vec<(&str, IngestOutcome, Option<InvalidReason>)> = Vec::new();
    // Short.
    let short = CanFrame::classical(SAS, false, &bus.sas(10.0).data[..3]).unwrap();
    rows.push((
        "short",
        bus.ingest(10.0, short),
        bus.reason(10.0, Role::SteeringWheelAngle),
    ));
    // CAN FD on a classical id.
    let fd = CanFrame::fd(SAS, false, bus.sas(10.0).payload()).unwrap();
    rows.push((
        "fd",
        bus.ingest(20.0, fd),
        bus.reason(20.0, Role::SteeringWheelAngle),
    ));
    // CRC broken.
    let mut crc = bus.sas(10.0);
    crc.data[3] ^= 0x40;
    rows.push((
        "crc",
        bus.ingest(30.0, crc),
        bus.reason(30.0, Role::SteeringWheelAngle),
    ));
    // Counter jump: skip three frames.
    for _ in 0..3 {
        bus.sas(10.0);
    }
    let jump = bus.sas(10.0);
    rows.push((
        "jump",
        bus.ingest(40.0, jump),
        bus.reason(40.0, Role::SteeringWheelAngle),
    ));
    for (name, outcome, reason) in &rows {
        println!(
            "{name}: {outcome:?} -> {}",
            reason.map_or("valid".into(), |r| r.to_string())
        );
    }
    assert_eq!(
        rows[0].1,
        IngestOutcome::Rejected {
            message: 0,
            reason: InvalidReason::BadFrame(BadFrame::Short {
                len: 3,
                expected: 8
            })
        }
    );
    assert_eq!(
        rows[0].2.unwrap().to_string(),
        "short frame (3 bytes, expected 8)"
    );
    assert_eq!(
        rows[1].2.unwrap().to_string(),
        "CAN FD frame where classical CAN is expected"
    );
    assert!(
        matches!(rows[2].2, Some(InvalidReason::CrcMismatch { .. })),
        "{rows:?}"
    );
    assert!(
        rows[2]
            .2
            .unwrap()
            .to_string()
            .starts_with("CRC mismatch (computed 0x")
    );
    assert!(
        matches!(rows[3].2, Some(InvalidReason::CounterJump { .. })),
        "{rows:?}"
    );

    // Remote, error, unknown id, the right id in the wrong format: ignored
    // or counted, nothing else changes.
    let before = bus.decoder.snapshot(ms(40.0));
    assert_eq!(
        bus.ingest(40.0, CanFrame::remote(SAS, false, 8).unwrap()),
        IngestOutcome::Ignored(IgnoreReason::Remote)
    );
    assert_eq!(
        bus.ingest(40.0, CanFrame::error(0x40, &[0; 8])),
        IngestOutcome::ErrorFrame { class_bits: 0x40 }
    );
    assert_eq!(
        bus.ingest(40.0, CanFrame::classical(0x7FF, false, &[0; 8]).unwrap()),
        IngestOutcome::Ignored(IgnoreReason::UnknownId)
    );
    assert_eq!(
        bus.ingest(40.0, CanFrame::classical(SAS, true, &[0; 8]).unwrap()),
        IngestOutcome::Ignored(IgnoreReason::UnknownId)
    );
    assert_eq!(bus.decoder.snapshot(ms(40.0)), before);
    assert_eq!(bus.decoder.bus_counters().error_classes[6], 1, "bus_off");

    // A frame struct claiming more bytes than it holds (its fields are
    // public): judged as its 64 bytes, no panic.
    let mut liar = bus.sas(10.0);
    liar.len = 200;
    assert!(matches!(
        bus.ingest(50.0, liar),
        IngestOutcome::Rejected { .. } | IngestOutcome::Decoded { .. }
    ));
}

#[test]
fn can_signals_sna_out_of_range_implausible_and_timeout() {
    let mut bus = Bus::new();
    let angle = bus.sas.signal("SteeringWheelAngle").unwrap();
    let mut t = 0.0;
    let mut step = |bus: &mut Bus, raw: Option<i64>, deg: f64| {
        t += 10.0;
        match raw {
            Some(raw) => bus.sas.set_raw(angle, raw),
            None => bus.sas.set(angle, deg).unwrap(),
        }
        let f = bus.sas.finish();
        bus.ingest(t, f);
        (t, bus.reason(t, Role::SteeringWheelAngle))
    };
    let (_, r) = step(&mut bus, None, 0.0);
    assert_eq!(r, None);
    // The DBC's SNA value (-32768).
    let (_, r) = step(&mut bus, Some(-32768), 0.0);
    println!("sna: {}", r.unwrap());
    assert_eq!(r, Some(InvalidReason::Sna { raw: -32768 }));
    // Beyond the DBC's [-1000|1000] (the bits hold 3276.7).
    let (_, r) = step(&mut bus, Some(20000), 0.0);
    println!("out of range: {}", r.unwrap());
    assert_eq!(r, Some(InvalidReason::OutOfRange { value: 2000.0 }));
    // 0 (the last accepted value, 30 ms ago) to 900 deg: 30 000 deg/s, over
    // the 2000 deg/s limit.
    let (_, r) = step(&mut bus, None, 900.0);
    println!("implausible: {}", r.unwrap());
    match r {
        Some(InvalidReason::ImplausibleRate { rate_per_s }) => {
            assert!((rate_per_s - 30_000.0).abs() < 1.0, "{rate_per_s}");
        }
        other => panic!("{other:?}"),
    }
    // Silence: 10 cycles of 10 ms, then Timeout.
    let (t, _) = step(&mut bus, None, 0.0);
    assert_eq!(bus.reason(t + 100.0, Role::SteeringWheelAngle), None);
    let r = bus.reason(t + 100.1, Role::SteeringWheelAngle);
    println!("timeout: {}", r.unwrap());
    assert_eq!(r, Some(InvalidReason::Timeout));
}

#[test]
fn can_gear_and_status_values_outside_their_lists() {
    let mut bus = Bus::new();
    let gear = bus.wheels.signal("GearPosition").unwrap();
    bus.wheels.set_raw(gear, 7); // no gear 7 in [can.direction]
    let f = bus.wheels.finish();
    bus.ingest(0.0, f);
    let r = bus.reason(0.0, Role::Direction);
    println!("gear 7: {}", r.unwrap());
    assert_eq!(r, Some(InvalidReason::OutOfRange { value: 7.0 }));
    let status = bus.hitch.signal("HitchAngleStatus").unwrap();
    bus.hitch.set_raw(status, 2); // Fault
    let f = bus.hitch.finish();
    bus.ingest(0.0, f);
    let snapshot = bus.decoder.snapshot(0);
    assert_eq!(
        snapshot.get(Role::HitchStatus).unwrap().reason(),
        Some(InvalidReason::StatusNotOk { raw: 2 })
    );
    // A hitch angle with its sensor at fault is not given to the advisor.
    assert_eq!(snapshot.hitch_angle_deg(), None);
}

#[test]
fn can_clock_going_backwards_or_to_the_ends_of_i64() {
    let mut bus = Bus::new();
    for t in [0, -5_000_000_000, i64::MAX, i64::MIN, 0, i64::MAX - 1] {
        let f = bus.sas(5.0);
        bus.decoder.ingest(&TimedFrame {
            timestamp_ns: t,
            frame: f,
        });
        for now in [t, i64::MIN, i64::MAX] {
            let s = bus.decoder.snapshot(now);
            if let Some(v) = s.steering_wheel_angle_deg() {
                assert!(v.is_finite());
            }
        }
        bus.decoder.tick(t);
    }
}

// --------------------------------------------------------------- DBC files

/// The reference config in a temp dir, its `can.dbc` pointing at `dbc`
/// written beside it (`None`: not written).
fn plan_with_dbc(dbc: Option<&[u8]>) -> (tempfile::TempDir, Result<DecodePlan, String>) {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(manifest("firmware-config/default.toml"))
        .unwrap()
        .replace("dbc = \"../dbc/reference.dbc\"", "dbc = \"bad.dbc\"");
    let config_path = dir.path().join("bad.toml");
    std::fs::write(&config_path, text).unwrap();
    if let Some(bytes) = dbc {
        std::fs::write(dir.path().join("bad.dbc"), bytes).unwrap();
    }
    let config = Config::load(&config_path).unwrap();
    let plan = config.decode_plan(None).map_err(|e| e.to_string());
    (dir, plan)
}

fn reference_dbc() -> String {
    std::fs::read_to_string(manifest("dbc/reference.dbc")).unwrap()
}

#[test]
fn dbc_missing_empty_binary() {
    let (dir, plan) = plan_with_dbc(None);
    let e = plan.unwrap_err();
    println!("missing: {e}");
    let path = dir.path().join("bad.dbc");
    assert!(
        e.starts_with(&format!("{}: cannot read: ", path.display())),
        "{e}"
    );

    // Empty: parses as a DBC without messages; every role is then unknown.
    let (dir, plan) = plan_with_dbc(Some(b""));
    let e = plan.unwrap_err();
    println!("empty: {}", e.lines().next().unwrap());
    let config = dir.path().join("bad.toml").display().to_string();
    assert!(e.lines().count() >= 4, "{e}");
    for line in e.lines() {
        assert!(line.starts_with(&config), "{line}");
        assert!(
            line.contains("is not in") && line.contains("bad.dbc"),
            "{line}"
        );
    }

    // Binary: every byte decodes as Windows-1252, and the first line starts
    // no DBC statement.
    let binary: Vec<u8> = (0..=255u8).cycle().take(4096).collect();
    let (dir, plan) = plan_with_dbc(Some(&binary));
    let e = plan.unwrap_err();
    println!("binary: {e}");
    assert_eq!(
        e,
        format!(
            "{}:1: cannot parse DBC: column 1: expected a DBC statement (BO_, SG_, CM_, BA_, VAL_, ...)",
            dir.path().join("bad.dbc").display()
        )
    );
    // Windows-1252 bytes that are not UTF-8 but no DBC either: a parse error
    // with the line.
    let (_dir, plan) = plan_with_dbc(Some(b"VERSION \"\"\n\xe9\xe8\xe0 garbage\n"));
    let e = plan.unwrap_err();
    println!("cp1252 garbage: {e}");
    assert!(e.contains("bad.dbc:2: cannot parse DBC"), "{e}");
}

#[test]
fn dbc_truncated_and_unknown_message() {
    let text = reference_dbc();
    // Cut in the middle of the HITCH_ANGLE signal lines.
    let cut = text.find(" SG_ HitchAngle : 23").unwrap() + 12;
    let (_dir, plan) = plan_with_dbc(Some(&text.as_bytes()[..cut]));
    let e = plan.unwrap_err();
    println!("truncated: {e}");
    let line = text[..cut].lines().count();
    assert!(
        e.contains(&format!("bad.dbc:{line}: cannot parse DBC")),
        "{e}"
    );

    // Cut at a statement boundary: it parses, and the messages it lost are
    // named, with the config line that asks for them.
    let cut = text.find("BO_ 2566859330 HITCH_ANGLE").unwrap();
    let (_dir, plan) = plan_with_dbc(Some(&text.as_bytes()[..cut]));
    let e = plan.unwrap_err();
    println!("truncated at a boundary: {}", e.lines().next().unwrap());
    assert!(
        e.contains("can.hitch_angle: message `HITCH_ANGLE` is not in"),
        "{e}"
    );
    assert!(e.contains("bad.toml:"), "{e}");

    // A config naming a message the DBC does not have.
    let dir = tempfile::tempdir().unwrap();
    let config_text = std::fs::read_to_string(manifest("firmware-config/default.toml"))
        .unwrap()
        .replace(
            "dbc = \"../dbc/reference.dbc\"",
            &format!(
                "dbc = {:?}",
                manifest("dbc/reference.dbc").display().to_string()
            ),
        )
        .replace(
            "message = \"HITCH_ANGLE\"\nsignal = \"HitchAngle\"",
            "message = \"Hitch_Angle\"\nsignal = \"HitchAngle\"",
        );
    let config_path = dir.path().join("typo.toml");
    std::fs::write(&config_path, &config_text).unwrap();
    let config = Config::load(&config_path).unwrap();
    let e = config.decode_plan(None).unwrap_err().to_string();
    println!("unknown message: {e}");
    let line = config_text
        .lines()
        .position(|l| l.contains("Hitch_Angle"))
        .unwrap()
        + 1;
    assert!(
        e.contains(&format!(
            "{}:{line}: can.hitch_angle: message `Hitch_Angle` is not in",
            config_path.display()
        )) && e.contains("(did you mean `HITCH_ANGLE`?)"),
        "{e}"
    );
}

// ----------------------------------------------------------------- configs

fn default_toml() -> String {
    std::fs::read_to_string(manifest("firmware-config/default.toml")).unwrap()
}

fn refused(text: &str) -> String {
    match Config::from_toml(text, Path::new("bad.toml")) {
        Ok(_) => panic!("accepted:\n{text}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn config_missing_file_not_toml_and_empty() {
    let missing = PathBuf::from("/nonexistent/trailer.toml");
    let e = Config::load(&missing).unwrap_err().to_string();
    println!("missing: {e}");
    assert!(
        e.starts_with("/nonexistent/trailer.toml: cannot read: "),
        "{e}"
    );
    let e = refused("this is not TOML = = \n");
    println!("not TOML: {e}");
    assert!(
        e.starts_with("bad.toml: TOML parse error at line 1, column"),
        "{e}"
    );
    let e = refused("");
    println!("empty: {e}");
    assert!(
        e.starts_with("bad.toml: ") && e.contains("missing field `vehicle`"),
        "{e}"
    );
    let binary: Vec<u8> = (0..=255u8).collect();
    let e = refused(&String::from_utf8_lossy(&binary));
    assert!(e.starts_with("bad.toml: TOML parse error at line 1"), "{e}");
}

#[test]
fn config_wrong_types_unknown_keys_non_finite_and_out_of_range() {
    let t = default_toml();
    let cases: Vec<(String, Vec<&str>)> = vec![
        // Wrong types: the TOML line and the expected type.
        (
            t.replace("wheelbase_m = 2.80", "wheelbase_m = \"2.80\""),
            vec![
                "bad.toml: TOML parse error at line 7",
                "invalid type: string \"2.80\", expected f64",
            ],
        ),
        (
            t.replace("max_bad_counters = 5", "max_bad_counters = 300"),
            vec!["bad.toml: TOML parse error at line", "max_bad_counters"],
        ),
        (
            t.replace("reverse = [1]", "reverse = 1"),
            vec![
                "bad.toml: TOML parse error at line",
                "reverse",
                "expected a sequence",
            ],
        ),
        // Unknown keys, in the model sections and in [can].
        (
            t.replace("width_m = 1.86", "width_m = 1.86\nwidht_m = 1.9"),
            vec![
                "bad.toml: TOML parse error at line",
                "unknown field `widht_m`",
            ],
        ),
        (
            t.replace("[can.hitch_angle]", "[can.hitch_angle]\nscael = 2.0"),
            vec!["unknown field `scael`"],
        ),
        // NaN and infinity (TOML spells them nan, inf).
        (
            t.replace("length_m = 2.5 ", "length_m = nan "),
            vec!["bad.toml:24: trailer.length_m = NaN: expected a number in 0.5..=20 m"],
        ),
        (
            t.replace("horizon_s = 1.0 ", "horizon_s = inf "),
            vec!["bad.toml:32: prediction.horizon_s = inf: expected a number in 0.01..=60 s"],
        ),
        (
            t.replace("max = 90.0", "max = -inf"),
            vec![
                "bad.toml:79: can.hitch_angle.max = -inf: expected a number in -1000000000..=1000000000",
            ],
        ),
        (
            t.replace("timeout_cycles = 10 ", "timeout_cycles = nan "),
            vec!["bad.toml:51: can.timeout_cycles = NaN: expected a number in 1..=1000 cycles"],
        ),
        // Out of range.
        (
            t.replace(
                "mechanical_hitch_limit_deg = 75.0",
                "mechanical_hitch_limit_deg = 120.0",
            ),
            vec![
                "bad.toml:25: trailer.mechanical_hitch_limit_deg = 120: expected a number in 5..=90 deg",
            ],
        ),
        (
            t.replace("hitch_offset_m = 1.05", "hitch_offset_m = -2.8"),
            vec![
                "bad.toml:8: vehicle.hitch_offset_m = -2.8: expected a hitch behind the front axle: more than -vehicle.wheelbase_m = -2.8",
            ],
        ),
        (
            t.replace("step_m = 0.05 ", "step_m = 0.001 ")
                .replace("path_length_m = 4.0", "path_length_m = 100.0"),
            vec![
                "bad.toml:35: prediction.step_m = 0.001: expected a step giving at most 10000 path steps",
            ],
        ),
        (
            t.replace("max = 90.0", "max = -95.0"),
            vec![
                "bad.toml:79: can.hitch_angle.max = -95: expected more than can.hitch_angle.min = -90",
            ],
        ),
    ];
    for (text, wanted) in cases {
        let e = refused(&text);
        println!("{}", e.lines().next().unwrap());
        for w in wanted {
            assert!(e.contains(w), "{w:?} not in:\n{e}");
        }
    }
}

#[test]
fn check_command_exits_2_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, bytes: &[u8]| {
        let p = dir.path().join(name);
        std::fs::write(&p, bytes).unwrap();
        p.display().to_string()
    };
    let binary: Vec<u8> = (0..=255u8).cycle().take(1000).collect();
    let good_dbc = manifest("dbc/reference.dbc").display().to_string();
    let cases = [
        (
            vec![
                "--config".to_owned(),
                dir.path().join("none.toml").display().to_string(),
            ],
            "none.toml: cannot read",
        ),
        (
            vec!["--config".to_owned(), write("binary.toml", &binary)],
            "binary.toml: cannot read: stream did not contain valid UTF-8",
        ),
        (
            vec![
                "--config".to_owned(),
                manifest("firmware-config/default.toml")
                    .display()
                    .to_string(),
                "--dbc".to_owned(),
                write("binary.dbc", &binary),
            ],
            "binary.dbc:1: cannot parse DBC: column 1: expected a DBC statement",
        ),
        (
            vec![
                "--config".to_owned(),
                manifest("firmware-config/default.toml")
                    .display()
                    .to_string(),
                "--dbc".to_owned(),
                write("empty.dbc", b""),
            ],
            "message `SAS_STEERING` is not in",
        ),
        (
            vec![
                "--config".to_owned(),
                manifest("firmware-config/default.toml")
                    .display()
                    .to_string(),
                "--dbc".to_owned(),
                good_dbc,
            ],
            "",
        ),
    ];
    for (args, wanted) in cases {
        let out = Command::new(env!("CARGO_BIN_EXE_trailer-advisor"))
            .arg("check")
            .args(&args)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        println!(
            "check {}: exit {:?}: {}",
            args.join(" "),
            out.status.code(),
            stderr.lines().next().unwrap_or("")
        );
        if wanted.is_empty() {
            assert_eq!(out.status.code(), Some(0), "{stderr}");
        } else {
            assert_eq!(out.status.code(), Some(2), "{stderr}");
            assert!(
                stderr.starts_with("error: ") && stderr.contains(wanted),
                "{wanted:?} not in {stderr}"
            );
        }
    }
}

// ------------------------------------------------------- advisor numbers

#[test]
fn advisor_non_finite_and_huge_inputs_count_as_missing() {
    let config = config("default.toml");
    let mut advisor = config.advisor().unwrap();
    let good = CycleInputs {
        steering_wheel_rad: Some(0.2),
        speed_abs_mps: Some(1.0),
        direction: Some(Direction::Reverse),
        hitch_angle_rad: Some(0.1),
    };
    let mut t = 0;
    let mut cycle = |advisor: &mut Advisor, inputs: CycleInputs| {
        t += 20_000_000;
        advisor.cycle(t, inputs)
    };
    assert_ne!(cycle(&mut advisor, good).warning, WarningLevel::Unavailable);
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let a = cycle(
            &mut advisor,
            CycleInputs {
                hitch_angle_rad: Some(bad),
                ..good
            },
        );
        assert_eq!(
            (a.warning, a.inputs.hitch_angle_rad),
            (WarningLevel::Unavailable, None)
        );
        // Steering not finite: no prediction; the hitch angle is valid, so
        // the jackknife margin still sets the warning (not "unavailable").
        let a = cycle(
            &mut advisor,
            CycleInputs {
                steering_wheel_rad: Some(bad),
                ..good
            },
        );
        assert_eq!((a.prediction.is_none(), a.road_wheel_rad), (true, None));
        assert_ne!(a.warning, WarningLevel::Unavailable);
        assert!(a.jackknife_margin_rad.is_some_and(f64::is_finite));
        // Speed missing: previewed at the nominal speed, as standing still.
        let a = cycle(
            &mut advisor,
            CycleInputs {
                speed_abs_mps: Some(bad),
                ..good
            },
        );
        assert_eq!(a.speed_mps, None);
        assert_eq!(
            a.prediction.unwrap().preview_speed_mps,
            config.prediction.nominal_speed_mps
        );
    }
    // Faster than prediction.max_speed_mps (10 m/s): not a speed the
    // kinematic model holds at, so not used.
    for fast in [10.5, 1e300, f64::MAX] {
        let a = cycle(
            &mut advisor,
            CycleInputs {
                speed_abs_mps: Some(fast),
                ..good
            },
        );
        assert_eq!(a.speed_mps, None, "{fast}");
    }
    let pose = advisor.pose().0;
    assert!(pose.iter().all(|x| x.is_finite()), "{pose:?}");
    // The clock may jump anywhere.
    for time in [i64::MIN, i64::MAX, 0] {
        let a = advisor.cycle(time, good);
        assert_ne!(a.warning, WarningLevel::Unavailable);
    }
}

// ============================================================================
// The command line and files, through the real binary: arguments, sizes,
// missing files, read-only and full output directories. Exit status 2 for
// every refusal (clap's usage errors included), 0 otherwise.

/// A refusal as the table promises it: exit 2, nothing on stdout, no panic,
/// and the first stderr line exactly `first`.
fn refused_with(run: &bi::Run, first: &str) {
    assert_eq!(run.code, Some(2), "{first}: {}", run.stderr);
    assert_eq!(run.first_line(), first, "{}", run.stderr);
    assert!(run.stdout.is_empty(), "printed a result: {}", run.stdout);
    assert!(!run.stderr.contains("panicked"), "{}", run.stderr);
}

#[test]
fn cli_usage_errors_exit_2_naming_the_argument() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("frame.png");
    let png = bi::s(&png);
    let cases: &[(&[&str], &str)] = &[
        (
            &["frobnicate"],
            "error: unrecognized subcommand 'frobnicate'",
        ),
        (
            &["predict", "--hitch-deg", "0", "--steer-deg", "0", "--bogus"],
            "error: unexpected argument '--bogus' found",
        ),
        (
            &["predict", "--steer-deg", "0"],
            "error: the following required arguments were not provided:",
        ),
        (
            &["predict", "--steer-deg", "0", "--hitch-deg"],
            "error: a value is required for '--hitch-deg <HITCH_DEG>' but none was supplied",
        ),
        (
            &["predict", "--hitch-deg", "abc", "--steer-deg", "0"],
            "error: invalid value 'abc' for '--hitch-deg <HITCH_DEG>': invalid float literal",
        ),
        (
            &[
                "predict",
                "--hitch-deg",
                "1",
                "--hitch-deg",
                "2",
                "--steer-deg",
                "0",
            ],
            "error: the argument '--hitch-deg <HITCH_DEG>' cannot be used multiple times",
        ),
        (
            &[
                "render",
                "--hitch-deg",
                "0",
                "--hitch-lost",
                "--steer-deg",
                "0",
                "--out",
                png,
            ],
            "error: the argument '--hitch-deg <HITCH_DEG>' cannot be used with '--hitch-lost'",
        ),
        (
            &[
                "render",
                "--hitch-deg",
                "0",
                "--steer-deg",
                "0",
                "--width",
                "-5",
                "--out",
                png,
            ],
            "error: unexpected argument '-5' found",
        ),
        (
            &[
                "render",
                "--hitch-deg",
                "0",
                "--steer-deg",
                "0",
                "--pixel-format",
                "rgb555",
                "--out",
                png,
            ],
            "error: invalid value 'rgb555' for '--pixel-format <PIXEL_FORMAT>'",
        ),
        (
            &["replay", "--jobs", "x"],
            "error: invalid value 'x' for '--jobs <JOBS>': invalid digit found in string",
        ),
        (
            &["replay", "--frames-every", "99999999999999999999999"],
            "error: invalid value '99999999999999999999999' for '--frames-every <FRAMES_EVERY>': number too large to fit in target type",
        ),
        (
            &["sim", "drives/jackknife.toml", "study", "virtual-steer"],
            "error: the subcommand 'study' cannot be used with '[SCENARIO]'",
        ),
        (
            &["check"],
            "error: the following required arguments were not provided:",
        ),
    ];
    for (args, first) in cases {
        let run = bi::bin(args);
        println!(
            "{}: exit {:?}: {}",
            args.join(" "),
            run.code,
            run.first_line()
        );
        if first.contains("invalid value 'rgb555'") {
            // clap lists the possible values after the first sentence.
            assert_eq!(run.code, Some(2));
            assert!(run.first_line().starts_with(first), "{}", run.stderr);
        } else {
            refused_with(&run, first);
        }
        if first.contains("were not provided") {
            let missing = if args[0] == "check" {
                "--config"
            } else {
                "--hitch-deg"
            };
            assert!(
                run.stderr.lines().nth(1).unwrap().contains(missing),
                "{}",
                run.stderr
            );
        }
    }
    assert!(bi::entries(dir.path()).is_empty(), "render wrote a file");
    // No subcommand: the help, on stderr, exit 2.
    let run = bi::bin(&[]);
    assert_eq!(run.code, Some(2));
    assert!(
        run.stderr.contains("Usage: trailer-advisor <COMMAND>"),
        "{}",
        run.stderr
    );
    assert!(run.stdout.is_empty());
    // Asked for: exit 0 (2 is not simply what the binary always returns).
    for ok in ["--help", "--version"] {
        let run = bi::bin(&[ok]);
        assert_eq!(run.code, Some(0), "{ok}: {}", run.stderr);
        assert!(
            run.stdout.contains("trailer-advisor"),
            "{ok}: {}",
            run.stdout
        );
    }
}

#[test]
fn cli_numbers_nan_inf_and_out_of_range_exit_2_naming_the_flag_and_range() {
    // The ranges come from firmware-config/default.toml: hitch limit 75 deg,
    // road-wheel lock 33 deg, max speed 10 m/s; and from the display:
    // 240..=4096 pixels a side (a panel, as display.width).
    let text = std::fs::read_to_string(bi::manifest("firmware-config/default.toml")).unwrap();
    for line in [
        "mechanical_hitch_limit_deg = 75.0",
        "max_road_wheel_angle_deg = 33.0",
        "max_speed_mps = 10.0",
    ] {
        assert!(text.contains(line), "default.toml changed: {line}");
    }
    let hitch = "expected a number in -75..=75 deg (trailer.mechanical_hitch_limit_deg)";
    let steer = "expected a number in -33..=33 deg (vehicle.max_road_wheel_angle_deg)";
    let speed = "expected a number in -10..=10 m/s (prediction.max_speed_mps)";
    let predict = |extra: &[&str]| {
        let mut args = vec!["predict", "--hitch-deg", "0", "--steer-deg", "0"];
        args.extend_from_slice(extra);
        bi::bin(&args)
    };
    let cases: Vec<(Vec<&str>, String)> = vec![
        (
            vec!["--hitch-deg", "nan"],
            format!("error: --hitch-deg NaN: {hitch}"),
        ),
        (
            vec!["--hitch-deg", "-nan"],
            format!("error: --hitch-deg NaN: {hitch}"),
        ),
        (
            vec!["--hitch-deg", "inf"],
            format!("error: --hitch-deg inf: {hitch}"),
        ),
        (
            vec!["--hitch-deg", "75.5"],
            format!("error: --hitch-deg 75.5: {hitch}"),
        ),
        (
            vec!["--steer-deg", "-inf"],
            format!("error: --steer-deg -inf: {steer}"),
        ),
        (
            vec!["--steer-deg", "1e400"],
            format!("error: --steer-deg inf: {steer}"),
        ),
        (
            vec!["--speed", "1e9"],
            format!("error: --speed 1000000000: {speed}"),
        ),
        (
            vec!["--speed", "-10.01"],
            format!("error: --speed -10.01: {speed}"),
        ),
        (
            vec!["--horizon", "0"],
            "error: --horizon 0: expected a number in 0.01..=60 s".into(),
        ),
        (
            vec!["--virtual-steer-deg", "90"],
            "error: --virtual-steer-deg 90: expected a number in -89.9..=89.9 deg".into(),
        ),
        (
            vec!["--wheelbase-m", "nan"],
            "error: --wheelbase-m / --hitch-offset-m / --trailer-length-m give an invalid \
             geometry: firmware-config/default.toml: vehicle.wheelbase_m = NaN: expected a \
             number in 0.5..=12 m"
                .into(),
        ),
    ];
    for (extra, first) in &cases {
        // A later flag overrides nothing here: each case repeats no flag
        // but replaces the default 0 by giving its own.
        let mut args = vec!["predict"];
        if !extra.contains(&"--hitch-deg") {
            args.extend(["--hitch-deg", "0"]);
        }
        if !extra.contains(&"--steer-deg") {
            args.extend(["--steer-deg", "0"]);
        }
        args.extend(extra.iter().copied());
        let run = bi::bin(&args);
        println!("{}: {}", args.join(" "), run.first_line());
        refused_with(&run, first);
        assert_eq!(run.stderr.lines().count(), 1, "{}", run.stderr);
    }
    // In range: accepted (the ranges are inclusive).
    let run = predict(&["--speed", "-10"]);
    assert_eq!(run.code, Some(0), "{}", run.stderr);

    // render: the same checks, and no file appears.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("frame.png");
    let raw = dir.path().join("frame.raw");
    let render_cases: &[(&[&str], &str)] = &[
        (
            &["--width", "0"],
            "error: --width 0: expected a number in 240..=4096 pixels",
        ),
        (
            &["--height", "100000"],
            "error: --height 100000: expected a number in 240..=4096 pixels",
        ),
        (
            &["--rotation", "45"],
            "error: --rotation 45: expected 0, 90, 180 or 270",
        ),
        (
            &["--speed", "inf"],
            "error: --speed inf: expected a number in -10..=10 m/s (prediction.max_speed_mps)",
        ),
    ];
    for (extra, first) in render_cases {
        let mut args = vec!["render", "--hitch-deg", "0", "--steer-deg", "0"];
        args.extend_from_slice(extra);
        args.extend(["--out", bi::s(&out), "--raw", bi::s(&raw)]);
        let run = bi::bin(&args);
        println!("render {}: {}", extra.join(" "), run.first_line());
        refused_with(&run, first);
        assert!(
            bi::entries(dir.path()).is_empty(),
            "left {:?}",
            bi::entries(dir.path())
        );
    }
    let run = bi::bin(&[
        "render",
        "--hitch-deg",
        "nan",
        "--steer-deg",
        "0",
        "--out",
        bi::s(&out),
    ]);
    refused_with(&run, &format!("error: --hitch-deg NaN: {hitch}"));
    assert!(bi::entries(dir.path()).is_empty());

    // replay: --jobs.
    for jobs in ["0", "257"] {
        let out = dir.path().join("review");
        let run = bi::bin(&["replay", "--jobs", jobs, "--out", bi::s(&out)]);
        refused_with(&run, &format!("error: --jobs {jobs}: expected 1..=256"));
        assert!(!out.exists());
    }
}

#[test]
fn config_path_that_is_a_folder_a_device_or_missing_names_it() {
    let dir = tempfile::tempdir().unwrap();
    let folder = bi::s(dir.path());
    let missing = dir.path().join("none.toml");
    let missing = bi::s(&missing);
    let out = dir.path().join("out");
    let out_png = dir.path().join("out.png");
    let commands: Vec<Vec<&str>> = vec![
        vec!["predict", "--hitch-deg", "0", "--steer-deg", "0"],
        vec![
            "render",
            "--hitch-deg",
            "0",
            "--steer-deg",
            "0",
            "--out",
            bi::s(&out_png),
        ],
        vec!["check"],
        vec!["replay", "--out", bi::s(&out)],
        vec!["run", "--no-display", "--iface", "bad-input0"],
        vec!["run", "--iface", "bad-input0"],
    ];
    for command in &commands {
        for (config, first) in [
            (
                folder,
                format!("error: {folder}: cannot read: Is a directory (os error 21)"),
            ),
            (
                missing,
                format!("error: {missing}: cannot read: No such file or directory (os error 2)"),
            ),
            (
                "/dev/zero",
                "error: /dev/zero: more than 1048576 bytes: expected at most 1048576 bytes \
                 (1 MiB) for a configuration"
                    .to_owned(),
            ),
        ] {
            let mut args = command.clone();
            args.extend(["--config", config]);
            let run = bi::bin(&args);
            println!("{}: {}", args.join(" "), run.first_line());
            refused_with(&run, &first);
            assert_eq!(
                run.stderr.matches("os error").count(),
                usize::from(first.contains("os error"))
            );
        }
    }
    assert_eq!(bi::entries(dir.path()), Vec::<String>::new());
}

#[test]
fn huge_config_dbc_and_log_are_refused_from_their_size_unread() {
    let dir = tempfile::tempdir().unwrap();
    // Sparse: 100 MiB and 5 GiB of apparent size, no blocks.
    let sparse = |name: &str, len: u64| {
        let path = dir.path().join(name);
        std::fs::File::create(&path).unwrap().set_len(len).unwrap();
        path.display().to_string()
    };
    let config = sparse("huge.toml", 100 << 20);
    let dbc = sparse("huge.dbc", 100 << 20);
    let log = sparse("huge.log", 5 << 30);
    let default = bi::manifest("firmware-config/default.toml")
        .display()
        .to_string();
    let out = dir.path().join("review");
    let cases: Vec<(Vec<&str>, String)> = vec![
        (
            vec!["check", "--config", &config],
            format!(
                "error: {config}: 104857600 bytes: expected at most 1048576 bytes (1 MiB) for a configuration"
            ),
        ),
        (
            vec!["predict", "--config", &config, "--hitch-deg", "0", "--steer-deg", "0"],
            format!(
                "error: {config}: 104857600 bytes: expected at most 1048576 bytes (1 MiB) for a configuration"
            ),
        ),
        (
            vec!["check", "--config", &default, "--dbc", &dbc],
            format!(
                "error: {dbc}: 104857600 bytes: expected at most 33554432 bytes (32 MiB) for a DBC"
            ),
        ),
        (
            // A stream without a size: read up to the limit, not to its end.
            vec!["check", "--config", &default, "--dbc", "/dev/zero"],
            "error: /dev/zero: more than 33554432 bytes: expected at most 33554432 bytes (32 MiB) for a DBC"
                .to_owned(),
        ),
        (
            vec!["replay", "--dbc", &dbc, "--out", bi::s(&out)],
            format!(
                "error: {dbc}: 104857600 bytes: expected at most 33554432 bytes (32 MiB) for a DBC"
            ),
        ),
        (
            vec!["run", "--config", &default, "--dbc", &dbc, "--no-display", "--iface", "bad-input0"],
            format!(
                "error: {dbc}: 104857600 bytes: expected at most 33554432 bytes (32 MiB) for a DBC"
            ),
        ),
        (
            vec!["replay", &log, "--out", bi::s(&out)],
            format!(
                "error: {log}: 5368709120 bytes: expected at most 4294967296 bytes (4 GiB) for a \
                 candump log (split it); {} not written",
                out.display()
            ),
        ),
        (
            // `check --log` keeps the same limit (it read 5 GiB of one
            // line into memory before).
            vec!["check", "--config", &default, "--log", &log],
            format!(
                "error: {log}: 5368709120 bytes: expected at most 4294967296 bytes (4 GiB) for a \
                 candump log (split it)"
            ),
        ),
    ];
    for (args, first) in &cases {
        let mut command = Command::new(bi::BIN);
        command.args(args);
        let start = std::time::Instant::now();
        // Reading 100 MiB to parse it, or /dev/zero to its end, would take
        // far longer than refusing it.
        let run = bi::run_for(command, std::time::Duration::from_secs(20));
        println!(
            "{}: {} ({:.2} s)",
            args.join(" "),
            run.first_line(),
            start.elapsed().as_secs_f64()
        );
        refused_with(&run, first);
    }
    assert!(!out.exists());
}

#[test]
fn missing_dbc_and_log_name_the_file_once_and_other_logs_are_kept() {
    let dir = tempfile::tempdir().unwrap();
    let dbc = dir.path().join("none.dbc");
    let dbc = bi::s(&dbc);
    let log = dir.path().join("none.log");
    let log = bi::s(&log);
    let out = dir.path().join("review");
    let default = bi::manifest("firmware-config/default.toml")
        .display()
        .to_string();
    let no_dbc = format!("error: {dbc}: cannot read: No such file or directory (os error 2)");
    for args in [
        vec!["check", "--config", &default, "--dbc", dbc],
        vec!["replay", "--dbc", dbc, "--out", bi::s(&out)],
        vec![
            "run",
            "--config",
            &default,
            "--dbc",
            dbc,
            "--no-display",
            "--iface",
            "bad-input0",
        ],
    ] {
        let run = bi::bin(&args);
        println!("{}: {}", args.join(" "), run.first_line());
        refused_with(&run, &no_dbc);
        // Printed once, not again through `{:#}`'s source chain.
        assert_eq!(run.stderr.matches("os error").count(), 1, "{}", run.stderr);
    }
    let run = bi::bin(&["replay", log, "--out", bi::s(&out)]);
    refused_with(
        &run,
        &format!(
            "error: {log}: cannot read: No such file or directory (os error 2); {} not written",
            out.display()
        ),
    );
    assert_eq!(
        run.stderr.matches(log).count(),
        1,
        "the log named once: {}",
        run.stderr
    );
    assert!(!out.exists());

    // Two logs, one missing: the other's review is written whole, the
    // missing one's is not, exit 2.
    let run = bi::bin(&[
        "replay",
        "drives/jackknife.log",
        log,
        "--no-render",
        "--out",
        bi::s(&out),
    ]);
    assert_eq!(run.code, Some(2), "{}", run.stderr);
    assert_eq!(
        run.stderr.lines().collect::<Vec<_>>(),
        [
            format!(
                "error: {log}: cannot read: No such file or directory (os error 2); {} not written",
                out.join("none").display()
            ),
            "error: 1 of 2 logs failed".to_owned(),
        ]
    );
    // The folder of reviews has its manifest (README "Outputs").
    assert_eq!(bi::entries(&out), ["jackknife", "manifest.json"]);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("jackknife/summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["complete"], true);
    assert!(
        run.stdout.starts_with("drives/jackknife.log: "),
        "{}",
        run.stdout
    );
}

#[test]
fn read_only_output_folders_are_an_error_naming_them_and_nothing_is_left() {
    let ro = bi::ReadOnlyDir::new();
    let reason = ro.reason();
    let at = |name: &str| ro.path.join(name).display().to_string();

    let run = bi::bin(&["replay", "drives/jackknife.log", "--out", &at("review")]);
    refused_with(
        &run,
        &format!(
            "error: drives/jackknife.log: {}: {reason}; {} not written",
            at("review"),
            at("review")
        ),
    );
    // One log: its error is the only one (`N of M logs failed` is for several).
    assert_eq!(
        run.stderr
            .lines()
            .filter(|l| l.starts_with("error:"))
            .count(),
        1,
        "{}",
        run.stderr
    );

    for flag in ["--out", "--raw"] {
        let run = bi::bin(&[
            "render",
            "--hitch-deg",
            "0",
            "--steer-deg",
            "0",
            flag,
            &at("frame"),
        ]);
        refused_with(
            &run,
            &format!("error: {}: cannot write: {reason}", at("frame")),
        );
    }
    let run = bi::bin(&["sim", "study", "virtual-steer", "--out", &at("study")]);
    refused_with(
        &run,
        &format!(
            "error: {s}: cannot create output folder: {reason}; {s} not written",
            s = at("study")
        ),
    );
    // sim writes X.partial and renames it to X.log.
    let run = bi::bin(&["sim", "drives/jackknife.toml", "--out", &at("drive.log")]);
    refused_with(
        &run,
        &format!("error: {}: cannot write: {reason}", at("drive.log")),
    );

    assert_eq!(bi::entries(&ro.path), Vec::<String>::new());
}

#[test]
fn an_output_path_that_is_a_device_or_a_foreign_folder_is_never_replaced() {
    use std::os::unix::fs::FileTypeExt;
    let dir = tempfile::tempdir().unwrap();
    // Through links in the temporary folder: should a regression rename
    // over the target, it replaces the link, not the machine's /dev/full.
    let full = dir.path().join("full");
    std::os::unix::fs::symlink("/dev/full", &full).unwrap();
    let null = dir.path().join("null");
    std::os::unix::fs::symlink("/dev/null", &null).unwrap();
    let full_s = bi::s(&full);
    for flag in ["--out", "--raw"] {
        let run = bi::bin(&[
            "render",
            "--hitch-deg",
            "0",
            "--steer-deg",
            "0",
            flag,
            full_s,
        ]);
        refused_with(
            &run,
            &format!("error: {full_s}: cannot write: No space left on device (os error 28)"),
        );
        let run = bi::bin(&[
            "render",
            "--hitch-deg",
            "0",
            "--steer-deg",
            "0",
            flag,
            bi::s(&null),
        ]);
        assert_eq!(run.code, Some(0), "{}", run.stderr);
    }
    for link in [&full, &null] {
        assert!(
            std::fs::symlink_metadata(link)
                .unwrap()
                .file_type()
                .is_symlink()
        );
    }
    for device in ["/dev/full", "/dev/null"] {
        assert!(
            std::fs::metadata(device)
                .unwrap()
                .file_type()
                .is_char_device()
        );
    }
    assert_eq!(
        bi::entries(dir.path()),
        ["full", "null"],
        "a temporary file was left"
    );

    // replay writes a folder: a device, a file or a folder that holds no
    // review is refused before any work, and left as it was.
    let foreign = dir.path().join("src");
    std::fs::create_dir(&foreign).unwrap();
    std::fs::write(foreign.join("main.rs"), "fn main() {}\n").unwrap();
    let file = dir.path().join("notes.txt");
    std::fs::write(&file, "keep me\n").unwrap();
    for (target, why) in [
        (
            &full,
            "exists and is not a folder: give --out a folder path",
        ),
        (
            &file,
            "exists and is not a folder: give --out a folder path",
        ),
        (
            &foreign,
            "exists and is not a review folder (no manifest.json of ours listing its files): choose another --out or remove it",
        ),
    ] {
        let t = bi::s(target);
        let run = bi::bin(&["replay", "drives/jackknife.log", "--no-render", "--out", t]);
        refused_with(
            &run,
            &format!("error: drives/jackknife.log: {t}: {why}; {t} left as it was"),
        );
    }
    assert_eq!(
        std::fs::read_to_string(foreign.join("main.rs")).unwrap(),
        "fn main() {}\n"
    );
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "keep me\n");
    assert!(
        std::fs::metadata("/dev/full")
            .unwrap()
            .file_type()
            .is_char_device()
    );
    assert_eq!(
        bi::entries(dir.path()),
        ["full", "notes.txt", "null", "src"]
    );

    // A previous review is replaced whole.
    let review = dir.path().join("review");
    for _ in 0..2 {
        let run = bi::bin(&[
            "replay",
            "drives/jackknife.log",
            "--no-render",
            "--out",
            bi::s(&review),
        ]);
        assert_eq!(run.code, Some(0), "{}", run.stderr);
    }
    assert!(review.join("summary.json").is_file());
    assert_eq!(
        bi::entries(dir.path()),
        ["full", "notes.txt", "null", "review", "src"]
    );
}

#[test]
fn full_disk_outputs_fail_naming_the_file_and_leave_nothing_truncated() {
    let disk = bi::FullDisk::new();
    let reason = disk.reason();
    let at = |name: &str| disk.path.join(name).display().to_string();
    let review = at("review");

    // The review: whichever file hits the limit first is named, by its
    // final name; the staging folder is removed.
    for extra in [&[][..], &["--no-render"][..]] {
        let mut args = vec!["replay", "drives/jackknife.log", "--out", &review];
        args.extend_from_slice(extra);
        let run = disk.bin(&args);
        println!("replay {}: {}", extra.join(" "), run.first_line());
        assert_eq!(run.code, Some(2), "{}", run.stderr);
        let first = run.first_line();
        assert!(
            first.starts_with(&format!("error: drives/jackknife.log: {review}/")),
            "{first}"
        );
        assert!(
            first.ends_with(&format!("{reason}; {review} not written")),
            "{first}"
        );
        assert_eq!(bi::files_under(&disk.path), Vec::<String>::new());
        assert_eq!(bi::entries(&disk.path), Vec::<String>::new());
    }
    // Over a previous review: that one stays as it was.
    std::fs::create_dir(disk.path.join("review")).unwrap();
    std::fs::write(disk.path.join("review/summary.json"), "{\"old\": true}\n").unwrap();
    let run = disk.bin(&["replay", "drives/jackknife.log", "--out", &review]);
    assert_eq!(run.code, Some(2), "{}", run.stderr);
    assert_eq!(
        std::fs::read_to_string(disk.path.join("review/summary.json")).unwrap(),
        "{\"old\": true}\n"
    );
    assert_eq!(bi::files_under(&disk.path), ["review/summary.json"]);
    std::fs::remove_dir_all(disk.path.join("review")).unwrap();

    // Single files: 8 KiB left, less than any of them needs.
    disk.fill_leaving(8 << 10);
    let filler: Vec<String> = bi::files_under(&disk.path);
    for flag in ["--out", "--raw"] {
        let run = disk.bin(&[
            "render",
            "--hitch-deg",
            "0",
            "--steer-deg",
            "0",
            flag,
            &at("frame"),
        ]);
        refused_with(
            &run,
            &format!("error: {}: cannot write: {reason}", at("frame")),
        );
        assert_eq!(bi::files_under(&disk.path), filler);
    }
    // The study's plots are written whole or not at all (no 0-byte PNG).
    let run = disk.bin(&["sim", "study", "virtual-steer", "--out", &at("study")]);
    refused_with(
        &run,
        &format!(
            "error: {s}/fig6-hitch-behind.png: cannot write: {reason}; {s} not written",
            s = at("study")
        ),
    );
    assert_eq!(bi::files_under(&disk.path), filler);
}

#[test]
fn full_disk_sim_drive_leaves_no_partial_log() {
    let disk = bi::FullDisk::new();
    let log = disk.path.join("drive.log");
    let run = disk.bin(&["sim", "drives/jackknife.toml", "--out", bi::s(&log)]);
    refused_with(
        &run,
        &format!(
            "error: {}: cannot write: {}",
            disk.path.join("drive.log").display(),
            disk.reason()
        ),
    );
    assert_eq!(bi::files_under(&disk.path), Vec::<String>::new());
}

/// A renderer dumping every frame into `dir`.
fn dumping_renderer(dir: &Path) -> (Config, trailer_advisor::sink::Renderer) {
    let config = config("default.toml");
    let display = trailer_advisor::config::display::DisplayConfig {
        dump_dir: Some(dir.to_owned()),
        dump_every_n_frames: 1,
        dump_on_warning_change: false,
        ..config.display.clone()
    };
    let renderer = trailer_advisor::sink::Renderer::offscreen(&display).unwrap();
    (config, renderer)
}

fn dump_count(renderer: &trailer_advisor::sink::Renderer) -> (u64, u64, u64) {
    use std::sync::atomic::Ordering::Relaxed;
    let s = renderer.dump_stats().unwrap();
    (
        s.written.load(Relaxed),
        s.failed.load(Relaxed),
        s.dropped_busy.load(Relaxed),
    )
}

/// How many of `failures` are logged: the first and every 2^n-th.
fn logged_of(failures: u64) -> usize {
    (1..=failures).filter(|n| n.is_power_of_two()).count()
}

#[test]
fn dumps_into_a_read_only_folder_are_counted_logged_and_rendering_goes_on() {
    bi::capture_log();
    let ro = bi::ReadOnlyDir::new();
    let dumps = ro.path.join("dumps");
    // Before this work the renderer (so the daemon's display) did not start.
    let (config, mut renderer) = dumping_renderer(&dumps);
    let scene = config
        .still_scene(StillState::new(Some(10.0), 3.0, -1.0))
        .unwrap();
    for i in 1..=9u64 {
        renderer.render(&scene).unwrap();
        // One at a time: none is dropped for a busy thread.
        bi::wait_for("the dumper", || dump_count(&renderer).1 == i);
    }
    assert_eq!(renderer.frame_index(), 9);
    assert_eq!(dump_count(&renderer), (0, 9, 0));
    let stats = renderer.finish(false).unwrap();
    assert_eq!(stats.failed.load(std::sync::atomic::Ordering::Relaxed), 9);
    let needle = dumps.display().to_string();
    let start = bi::log_lines_with(&format!("dir={needle}"));
    assert_eq!(start.len(), 1, "{start:?}");
    assert!(
        start[0].contains("display.dump_dir cannot be created"),
        "{}",
        start[0]
    );
    let failed = bi::log_lines_with(&format!(
        "overlay dump failed: {needle}: cannot create the dump directory: {}",
        ro.reason()
    ));
    println!("{failed:#?}");
    // 9 failures: 1, 2, 4 and 8 are logged.
    assert_eq!(failed.len(), logged_of(9));
    assert_eq!(failed.len(), 4);
    for (line, n) in failed.iter().zip([1, 2, 4, 8]) {
        assert!(
            line.contains("WARN") && line.ends_with(&format!("failed={n}")),
            "{line}"
        );
    }
    assert_eq!(bi::entries(&ro.path), Vec::<String>::new());
}

#[test]
fn dumps_onto_a_full_disk_are_counted_logged_and_resume_when_there_is_room() {
    const NAME: &str = "dumps_onto_a_full_disk_are_counted_logged_and_resume_when_there_is_room";
    let disk = bi::FullDisk::new();
    if disk.rerun_in_child(NAME) {
        return;
    }
    bi::capture_log();
    let dumps = disk.path.join("dumps");
    let (config, mut renderer) = dumping_renderer(&dumps);
    let scene = config
        .still_scene(StillState::new(Some(10.0), 3.0, -1.0))
        .unwrap();
    let mut rgb = Vec::new();
    for i in 1..=7u64 {
        let frame = renderer.render(&scene).unwrap();
        rgb = frame.to_rgb8();
        bi::wait_for("the dumper", || {
            let (w, f, _) = dump_count(&renderer);
            w + f == i
        });
    }
    // How many fit: the tmpfs counts whole 4 KiB pages; under the file-size
    // limit none does (a dump is larger than 16 KiB).
    let png_len = trailer_advisor::sink::png::encode_rgb8(800, 480, &rgb)
        .unwrap()
        .len() as u64;
    assert!(png_len > 16 << 10, "{png_len}");
    let fit = match disk.how {
        bi::Full::Tmpfs => (bi::FullDisk::TMPFS_BYTES / 4096) / png_len.div_ceil(4096),
        bi::Full::FileSizeLimit => 0,
    };
    println!("PNG {png_len} bytes: {fit} fit");
    assert_eq!(dump_count(&renderer), (fit, 7 - fit, 0));
    // What is there is whole: the frame as drawn, no temporary file.
    let names = bi::entries(&dumps);
    assert_eq!(names.len() as u64, fit, "{names:?}");
    for name in &names {
        assert!(
            name.starts_with("overlay-") && name.ends_with("-periodic.png"),
            "{name}"
        );
        let file = std::fs::File::open(dumps.join(name)).unwrap();
        let mut reader = ::png::Decoder::new(std::io::BufReader::new(file))
            .read_info()
            .unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert!(
            buf[..info.buffer_size()] == rgb[..],
            "{name} is not the frame"
        );
    }
    let needle = format!("overlay dump failed: {}/overlay-", dumps.display());
    let failed = bi::log_lines_with(&needle);
    println!("{failed:#?}");
    assert_eq!(failed.len(), logged_of(7 - fit));
    for line in &failed {
        assert!(
            line.contains(&format!("cannot write: {}", disk.reason())),
            "{line}"
        );
    }
    if disk.how == bi::Full::Tmpfs {
        // Room again: the next dump is written.
        for name in &names {
            std::fs::remove_file(dumps.join(name)).unwrap();
        }
        renderer.render(&scene).unwrap();
        bi::wait_for("the dumper", || {
            dump_count(&renderer).0 + dump_count(&renderer).1 == 8
        });
        assert_eq!(dump_count(&renderer), (fit + 1, 7 - fit, 0));
        assert_eq!(bi::entries(&dumps).len(), 1);
    }
    assert_eq!(
        renderer.frame_index(),
        if disk.how == bi::Full::Tmpfs { 8 } else { 7 }
    );
    drop(renderer.finish(false));
}
