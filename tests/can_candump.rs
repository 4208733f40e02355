//! candump log lines: every grammar variant of can-utils' lib.h, malformed
//! lines with their line numbers, 9-digit fractions, and the writer's lines
//! read back (property test).

// Helpers outside #[test] functions unwrap too: a failure is a test failure.
#![allow(clippy::unwrap_used)]

use proptest::prelude::*;
use trailer_advisor::can::{CanFrame, FrameKind};
use trailer_advisor::logs::candump::{
    Direction, ReadError, Reader, format_frame, parse_line, records, write_line,
};

fn one(line: &str) -> trailer_advisor::logs::candump::LogRecord<'_> {
    parse_line(line.as_bytes())
        .unwrap_or_else(|e| panic!("{line:?}: {e}"))
        .unwrap_or_else(|| panic!("{line:?}: blank"))
}

fn error(line: &str) -> (usize, &'static str) {
    match parse_line(line.as_bytes()) {
        Err(e) => (e.column, e.expected),
        Ok(r) => panic!("{line:?} accepted: {r:?}"),
    }
}

#[test]
fn classical_standard_and_extended() {
    let r = one("(1436509052.249713) can0 123#DEADBEEF");
    assert_eq!(r.timestamp_ns, 1_436_509_052_249_713_000);
    assert_eq!(r.interface, b"can0");
    assert_eq!(
        r.frame,
        CanFrame::classical(0x123, false, &[0xDE, 0xAD, 0xBE, 0xEF]).unwrap()
    );
    assert_eq!(r.direction, None);
    let r = one("(0.000001) vcan1 18FF2A42#0102030405060708");
    assert_eq!(r.timestamp_ns, 1000);
    assert_eq!(
        r.frame,
        CanFrame::classical(0x18FF_2A42, true, &[1, 2, 3, 4, 5, 6, 7, 8]).unwrap()
    );
    // An extended id below 0x800 stays extended (8 digits).
    assert!(one("(1.000000) can0 00000123#").frame.extended);
    // Empty payload, lower-case hex, dots between bytes.
    assert_eq!(one("(1.000000) can0 7FF#").frame.len, 0);
    assert_eq!(
        one("(1.000000) can0 1ab#de.ad.be.ef").frame,
        CanFrame::classical(0x1AB, false, &[0xDE, 0xAD, 0xBE, 0xEF]).unwrap()
    );
}

#[test]
fn nine_digit_fractions_padding_and_direction() {
    let r = one("(1733187989.936605123) can0 153#20");
    assert_eq!(r.timestamp_ns, 1_733_187_989_936_605_123);
    // candump pads interface names: two spaces, tabs, trailing CR.
    let r = one("(1733187989.936605)  can0  153#20 \r");
    assert_eq!(r.interface, b"can0");
    assert_eq!(r.frame.payload(), &[0x20]);
    assert_eq!(
        one("(1.000000) can0 153#20 R").direction,
        Some(Direction::Received)
    );
    assert_eq!(
        one("(1.000000) can0 153#20 T").direction,
        Some(Direction::Transmitted)
    );
    assert_eq!(parse_line(b"   ").unwrap(), None);
    assert_eq!(parse_line(b"").unwrap(), None);
}

#[test]
fn remote_fd_error_and_raw_dlc() {
    let r = one("(1.000000) can0 123#R");
    assert_eq!((r.frame.kind, r.frame.len), (FrameKind::Remote, 0));
    let r = one("(1.000000) can0 123#R3");
    assert_eq!((r.frame.kind, r.frame.len), (FrameKind::Remote, 3));
    assert_eq!(one("(1.000000) can0 123#R8_9").frame.len, 8);
    // CAN FD: flags nibble BRS=1, ESI=2; FDF (4) accepted.
    let r = one("(1.000000) can0 3C0##1112233445566778899AABBCCDDEEFF00");
    assert_eq!(
        r.frame.kind,
        FrameKind::Fd {
            brs: true,
            esi: false
        }
    );
    assert_eq!(r.frame.len, 16);
    assert_eq!(r.frame.data[15], 0x00);
    assert_eq!(r.frame.data[0], 0x11);
    assert_eq!(
        one("(1.000000) can0 3C0##3").frame.kind,
        FrameKind::Fd {
            brs: true,
            esi: true
        }
    );
    assert_eq!(
        one("(1.000000) can0 3C0##5AA").frame.kind,
        FrameKind::Fd {
            brs: true,
            esi: false
        }
    );
    let long = format!("(1.000000) can0 18FF2A42##0{}", "AB".repeat(64));
    let r = one(&long);
    assert_eq!((r.frame.len, r.frame.extended), (64, true));
    // Error frame: bit 0x20000000 in an 8-digit id; class bits kept.
    let r = one("(1.000000) can0 20000044#0010000000000000");
    assert_eq!(r.frame.kind, FrameKind::Error);
    assert_eq!(r.frame.id, 0x44);
    assert_eq!(r.frame.data[1], 0x10);
    // Raw DLC after 8 bytes.
    let r = one("(1.000000) can0 123#1122334455667788_C");
    assert_eq!(r.frame.len, 8);
}

#[test]
fn malformed_lines_name_the_column_and_what_was_expected() {
    assert_eq!(
        error("1436509052.249713 can0 123#00"),
        (1, "'(' opening the timestamp")
    );
    assert_eq!(
        error("(1436509052.2497) can0 123#00"),
        (13, "6 or 9 fraction digits")
    );
    assert_eq!(
        error("(1436509052.2497130) can0 123#00"),
        (13, "6 or 9 fraction digits")
    );
    assert_eq!(
        error("(1436509052.249713 can0 123#00"),
        (19, "')' closing the timestamp")
    );
    assert_eq!(
        error("(1.000000)can0 123#00"),
        (11, "a space after the timestamp")
    );
    assert_eq!(
        error("(1.000000) can0"),
        (16, "a space after the interface name")
    );
    assert_eq!(
        error("(1.000000) can0 12#00"),
        (
            17,
            "a CAN id of 3 (standard) or 8 (extended) hex digits, then '#'"
        )
    );
    assert_eq!(
        error("(1.000000) can0 800#00"),
        (17, "a standard id of at most 7FF")
    );
    assert_eq!(
        error("(1.000000) can0 123#0"),
        (22, "a second hex digit of the data byte")
    );
    assert_eq!(
        error("(1.000000) can0 123#001122334455667788"),
        (37, "at most 8 data bytes (classical CAN)")
    );
    assert_eq!(
        error(&format!("(1.000000) can0 123##0{}", "00".repeat(65))),
        (151, "at most 64 data bytes (CAN FD)")
    );
    assert_eq!(
        error("(1.000000) can0 123##"),
        (22, "a CAN FD flags nibble after '##'")
    );
    assert_eq!(
        error("(1.000000) can0 123#00ZZ"),
        (23, "hex data bytes, '.', or the end of the frame")
    );
    assert_eq!(
        error("(1.000000) can0 123#00 X"),
        (24, "end of line or a direction R / T")
    );
    assert_eq!(error("(1.000000) can0 123#00 R junk"), (25, "end of line"));
    assert_eq!(
        error("(1.000000) can0 123#1122334455667788_3"),
        (38, "a raw DLC 9..F after '_'")
    );
    assert_eq!(
        error("(12345678901.000000) can0 123#00"),
        (12, "seconds (at most 10 digits)")
    );
}

#[test]
fn logs_report_the_line_number() {
    let log = b"(1.000000) can0 123#00\n\n(1.010000) can0 123#01\n(1.02) can0 123#02\n(1.030000) can0 123#03";
    let items: Vec<_> = records(log).collect();
    assert_eq!(items.len(), 4);
    assert_eq!(items[1].as_ref().unwrap().frame.data[0], 1);
    let e = items[2].as_ref().unwrap_err();
    assert_eq!(e.line, 4);
    assert_eq!(e.error.expected, "6 or 9 fraction digits");
    assert!(
        e.to_string()
            .starts_with("line 4, column 4: expected 6 or 9 fraction digits"),
        "{e}"
    );
    assert_eq!(items[3].as_ref().unwrap().timestamp_ns, 1_030_000_000);

    let mut reader = Reader::new(&log[..]);
    let mut lines = Vec::new();
    loop {
        match reader.next_record() {
            Ok(Some(r)) => {
                let first = r.frame.data[0];
                lines.push((reader.line(), first));
            }
            Ok(None) => break,
            Err(ReadError::Line(e)) => lines.push((e.line, 0xEE)),
            Err(e) => panic!("{e}"),
        }
    }
    assert_eq!(lines, vec![(1, 0), (3, 1), (4, 0xEE), (5, 3)]);
}

#[test]
fn writer_lines_are_what_candump_prints() {
    let mut out = Vec::new();
    write_line(
        &mut out,
        1_436_509_052_249_713_999,
        "can0",
        &CanFrame::classical(0x123, false, &[0xDE, 0xAD]).unwrap(),
    )
    .unwrap();
    write_line(
        &mut out,
        5_000,
        "vcan0",
        &CanFrame::remote(0x1F, false, 2).unwrap(),
    )
    .unwrap();
    write_line(&mut out, 0, "can0", &CanFrame::error(0x44, &[0; 8])).unwrap();
    let fd = CanFrame::new(
        0x18FF_2A42,
        true,
        FrameKind::Fd {
            brs: true,
            esi: false,
        },
        &[1, 2],
    )
    .unwrap();
    write_line(&mut out, 0, "can0", &fd).unwrap();
    assert_eq!(
        String::from_utf8(out).unwrap(),
        "(1436509052.249713) can0 123#DEAD\n\
         (0000000000.000005) vcan0 01F#R2\n\
         (0000000000.000000) can0 20000044#0000000000000000\n\
         (0000000000.000000) can0 18FF2A42##10102\n"
    );
}

fn arb_frame() -> impl Strategy<Value = CanFrame> {
    (
        any::<u32>(),
        any::<bool>(),
        0u8..4,
        prop::collection::vec(any::<u8>(), 0..=64),
        any::<(bool, bool)>(),
    )
        .prop_map(|(id, extended, kind, data, (brs, esi))| match kind {
            0 => CanFrame::classical(
                id & if extended { 0x1FFF_FFFF } else { 0x7FF },
                extended,
                &data[..data.len().min(8)],
            )
            .unwrap(),
            1 => CanFrame::new(
                id & if extended { 0x1FFF_FFFF } else { 0x7FF },
                extended,
                FrameKind::Fd { brs, esi },
                &data,
            )
            .unwrap(),
            2 => CanFrame::remote(
                id & if extended { 0x1FFF_FFFF } else { 0x7FF },
                extended,
                (data.len() % 9) as u8,
            )
            .unwrap(),
            _ => {
                let mut d = [0u8; 8];
                d.copy_from_slice(&[data.clone(), vec![0; 8]].concat()[..8]);
                CanFrame::error(id & 0x1FFF_FFFF, &d)
            }
        })
}

proptest! {
    #[test]
    fn written_lines_parse_back(frame in arb_frame(), ns in 0i64..4_000_000_000_000_000_000) {
        let mut out = Vec::new();
        write_line(&mut out, ns, "can0", &frame).unwrap();
        let line = out.strip_suffix(b"\n").unwrap();
        let r = parse_line(line).unwrap().unwrap();
        prop_assert_eq!(r.frame, frame);
        prop_assert_eq!(r.timestamp_ns, ns / 1000 * 1000);
        let mut text = Vec::new();
        format_frame(&frame, &mut text);
        prop_assert!(line.ends_with(&text));
    }

    #[test]
    fn arbitrary_bytes_never_panic(line in prop::collection::vec(any::<u8>(), 0..200)) {
        let _ = parse_line(&line);
    }

    #[test]
    fn near_miss_lines_never_panic(frame in arb_frame(), cut in 0usize..200, junk in any::<u8>()) {
        let mut out = Vec::new();
        write_line(&mut out, 1, "can0", &frame).unwrap();
        let cut = cut.min(out.len());
        let mut line = out[..cut].to_vec();
        line.push(junk);
        let _ = parse_line(&line);
    }
}
