//! Target `candump_line`: the candump parser on arbitrary bytes.
//!
//! Properties:
//! - [`parse_line`] and [`records`] never panic, on any bytes (NUL, binary,
//!   no newline at the end, very long lines);
//! - every error names its 1-based line and column;
//! - the streaming [`Reader`] and the in-memory [`records`] agree, record
//!   for record and error for error;
//! - what parses obeys the [`CanFrame`] invariants (length within the kind's
//!   maximum, `data[len..]` zero);
//! - what parses, written back with [`write_line`] and parsed again, is the
//!   same frame on the same interface at the same microsecond.

use trailer_advisor::can::{CanFrame, FrameKind};
use trailer_advisor::logs::candump::{
    LogRecord, ReadError, Reader, parse_line, records, write_line,
};

pub fn check(data: &[u8]) {
    // The whole input as one line, newlines and all.
    if let Ok(Some(record)) = parse_line(data) {
        frame_invariants(&record.frame);
    }
    let mut reader = Reader::new(data);
    for item in records(data) {
        let streamed = match reader.next_record() {
            Ok(Some(r)) => Ok(r),
            Ok(None) => panic!("Reader ended before records(): {item:?}"),
            Err(ReadError::Line(e)) => Err(e),
            Err(ReadError::Io(e)) => panic!("I/O error reading a slice: {e}"),
        };
        match (&item, &streamed) {
            (Ok(a), Ok(b)) => assert_eq!(a, b, "Reader and records() disagree"),
            (Err(a), Err(b)) => assert_eq!(a, b, "Reader and records() disagree"),
            _ => panic!("Reader and records() disagree: {item:?} vs {streamed:?}"),
        }
        match item {
            Ok(record) => {
                frame_invariants(&record.frame);
                round_trip(&record);
            }
            Err(e) => {
                assert!(e.line >= 1 && e.error.column >= 1, "{e:?}");
                let message = e.to_string();
                assert!(
                    message.starts_with(&format!("line {}, column {}", e.line, e.error.column)),
                    "{message}"
                );
            }
        }
    }
    match reader.next_record() {
        Ok(None) => {}
        other => panic!("Reader has more than records(): {other:?}"),
    }
}

/// What every [`CanFrame`] promises.
pub fn frame_invariants(frame: &CanFrame) {
    let max = match frame.kind {
        FrameKind::Fd { .. } => 64,
        FrameKind::Classical | FrameKind::Error | FrameKind::Remote => 8,
    };
    assert!(frame.len <= max, "{frame:?}: len over {max}");
    let used = match frame.kind {
        FrameKind::Remote => 0,
        _ => usize::from(frame.len),
    };
    assert!(
        frame.data[used..].iter().all(|&b| b == 0),
        "{frame:?}: bytes past the payload are not zero"
    );
    if frame.kind == FrameKind::Error {
        assert!(frame.extended && frame.len == 8, "{frame:?}");
    } else if frame.extended {
        assert!(frame.id <= 0x1FFF_FFFF, "{frame:?}");
    } else {
        assert!(frame.id <= 0x7FF, "{frame:?}");
    }
}

fn round_trip(record: &LogRecord<'_>) {
    // write_line takes the interface as text.
    let Ok(interface) = std::str::from_utf8(record.interface) else {
        return;
    };
    let mut out = Vec::new();
    if let Err(e) = write_line(&mut out, record.timestamp_ns, interface, &record.frame) {
        panic!("write_line into a Vec failed: {e}");
    }
    let Some((b'\n', line)) = out.split_last() else {
        panic!("write_line wrote no newline: {out:?}");
    };
    let back = match parse_line(line) {
        Ok(Some(back)) => back,
        other => panic!(
            "{record:?} written as {:?} reads back as {other:?}",
            String::from_utf8_lossy(line)
        ),
    };
    let context = String::from_utf8_lossy(line);
    assert_eq!(back.frame, record.frame, "{context}");
    assert_eq!(back.interface, record.interface, "{context}");
    // candump -L writes microseconds.
    assert_eq!(
        back.timestamp_ns,
        record.timestamp_ns / 1000 * 1000,
        "{context}: timestamp of {record:?}"
    );
    assert_eq!(back.direction, None, "{context}");
}
