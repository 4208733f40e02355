//! candump log files (`candump -l` / `-L`, replayed by `canplayer`): a
//! parser and a writer.
//!
//! A line is `(<seconds>.<fraction>) <interface> <frame>[ R|T]`, the frame
//! in can-utils' `lib.h` grammar:
//! - classical: `<id>#{R{len}|data}{_len8_dlc}`, 0..=8 data bytes written
//!   as hex pairs with optional `.` between bytes;
//! - CAN FD: `<id>##<flags nibble>{data}`, 0..=64 bytes (flags: BRS = 1,
//!   ESI = 2; FDF = 4 is accepted and implied);
//! - ids of 3 hex digits are standard, of 8 extended, or an error frame when
//!   bit 0x20000000 (`CAN_ERR_FLAG`) is set.
//!
//! Fractions of 6 (µs) or 9 (ns) digits are read, up to 9223372036 s (the
//! end of i64 nanoseconds, in 2262); fields may be separated by several
//! spaces (candump pads interface names), which hold no control bytes; a
//! trailing ` R` / ` T` (received / transmitted, `candump -x`) is kept. The optional `_<dlc>`
//! after 8 data bytes (a raw DLC of 9..15) is checked and dropped, as
//! [`CanFrame`] holds the payload length only.
//!
//! Parsing works on bytes with no allocation per line; errors carry the
//! line number, the column and what was expected there.

use crate::can::frame::{
    CAN_ERR_FLAG, CanFrame, FrameKind, MAX_EXTENDED_ID, MAX_STANDARD_ID, TimedFrame,
};
use std::io::{self, BufRead, Write};

/// ` R` / ` T` suffix of `candump -x` logs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Direction {
    Received,
    Transmitted,
}

/// One parsed line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LogRecord<'a> {
    /// Seconds and fraction as nanoseconds.
    pub timestamp_ns: i64,
    /// Interface name as written (`can0`).
    pub interface: &'a [u8],
    pub frame: CanFrame,
    pub direction: Option<Direction>,
}

impl LogRecord<'_> {
    pub fn timed(&self) -> TimedFrame {
        TimedFrame {
            timestamp_ns: self.timestamp_ns,
            frame: self.frame,
        }
    }

    /// The interface name, lossily as text.
    pub fn interface_name(&self) -> std::borrow::Cow<'_, str> {
        String::from_utf8_lossy(self.interface)
    }
}

/// What was wrong within one line: the 1-based column and what was
/// expected there.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("column {column}: expected {expected}")]
pub struct LineError {
    pub column: usize,
    pub expected: &'static str,
}

/// A line that could not be read, with its 1-based number.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("line {line}, {error}: {text:?}")]
pub struct LogError {
    pub line: usize,
    pub error: LineError,
    /// The line (cut at 120 bytes), for the message.
    pub text: String,
}

impl LogError {
    fn new(line: usize, bytes: &[u8], error: LineError) -> Self {
        let cut = &bytes[..bytes.len().min(120)];
        Self {
            line,
            error,
            text: String::from_utf8_lossy(cut).into_owned(),
        }
    }
}

const INVALID: u8 = 0xFF;

static HEX: [u8; 256] = {
    let mut table = [INVALID; 256];
    let mut i = 0;
    while i < 10 {
        table[b'0' as usize + i] = i as u8;
        i += 1;
    }
    let mut i = 0;
    while i < 6 {
        table[b'a' as usize + i] = 10 + i as u8;
        table[b'A' as usize + i] = 10 + i as u8;
        i += 1;
    }
    table
};

/// A cursor over one line.
struct Cursor<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Cursor<'a> {
    fn peek(&self) -> Option<u8> {
        self.bytes.get(self.at).copied()
    }

    fn fail<T>(&self, expected: &'static str) -> Result<T, LineError> {
        Err(LineError {
            column: self.at + 1,
            expected,
        })
    }

    fn expect(&mut self, byte: u8, expected: &'static str) -> Result<(), LineError> {
        if self.peek() == Some(byte) {
            self.at += 1;
            Ok(())
        } else {
            self.fail(expected)
        }
    }

    fn spaces(&mut self) -> usize {
        let start = self.at;
        while matches!(self.peek(), Some(b' ' | b'\t')) {
            self.at += 1;
        }
        self.at - start
    }

    fn decimal(
        &mut self,
        max_digits: usize,
        expected: &'static str,
    ) -> Result<(u64, usize), LineError> {
        let start = self.at;
        let mut value = 0u64;
        while let Some(d @ b'0'..=b'9') = self.peek() {
            if self.at - start == max_digits {
                return self.fail(expected);
            }
            value = value * 10 + u64::from(d - b'0');
            self.at += 1;
        }
        if self.at == start {
            return self.fail(expected);
        }
        Ok((value, self.at - start))
    }

    fn hex_digit(&mut self, expected: &'static str) -> Result<u8, LineError> {
        match self.peek().map(|b| HEX[usize::from(b)]) {
            Some(v) if v != INVALID => {
                self.at += 1;
                Ok(v)
            }
            _ => self.fail(expected),
        }
    }

    fn word(&mut self) -> &'a [u8] {
        let start = self.at;
        while !matches!(self.peek(), None | Some(b' ' | b'\t')) {
            self.at += 1;
        }
        &self.bytes[start..self.at]
    }
}

/// Parses one line (without its newline; a trailing `\r` is ignored).
/// `Ok(None)` for an empty or blank line.
pub fn parse_line(line: &[u8]) -> Result<Option<LogRecord<'_>>, LineError> {
    let mut end = line.len();
    while end > 0 && matches!(line[end - 1], b'\r' | b' ' | b'\t') {
        end -= 1;
    }
    let mut c = Cursor {
        bytes: &line[..end],
        at: 0,
    };
    c.spaces();
    if c.peek().is_none() {
        return Ok(None);
    }
    let timestamp_ns = timestamp(&mut c)?;
    if c.spaces() == 0 {
        return c.fail("a space after the timestamp");
    }
    let interface_at = c.at;
    let interface = c.word();
    if interface.is_empty() {
        return c.fail("an interface name");
    }
    // Interface names are printable (a NUL or other control byte is a
    // corrupt or binary file, not a name to carry into the replay).
    if let Some(i) = interface.iter().position(u8::is_ascii_control) {
        c.at = interface_at + i;
        return c.fail("an interface name without control characters");
    }
    if c.spaces() == 0 {
        return c.fail("a space after the interface name");
    }
    let frame = frame(&mut c)?;
    let direction = if c.spaces() > 0 {
        let d = match c.peek() {
            Some(b'R') => Direction::Received,
            Some(b'T') => Direction::Transmitted,
            _ => return c.fail("end of line or a direction R / T"),
        };
        c.at += 1;
        Some(d)
    } else {
        None
    };
    if c.peek().is_some() {
        return c.fail("end of line");
    }
    Ok(Some(LogRecord {
        timestamp_ns,
        interface,
        frame,
        direction,
    }))
}

fn timestamp(c: &mut Cursor<'_>) -> Result<i64, LineError> {
    c.expect(b'(', "'(' opening the timestamp")?;
    let seconds_at = c.at;
    let (seconds, _) = c.decimal(10, "seconds (at most 10 digits)")?;
    c.expect(b'.', "'.' between seconds and fraction")?;
    let (fraction, digits) = c.decimal(9, "6 or 9 fraction digits")?;
    let fraction_ns = match digits {
        6 => fraction * 1000,
        9 => fraction,
        _ => {
            c.at -= digits;
            return c.fail("6 or 9 fraction digits");
        }
    };
    c.expect(b')', "')' closing the timestamp")?;
    // 10 digits of seconds fit u64 nanoseconds but not all of them i64
    // (which ends in 2262): refuse those rather than wrap to negative.
    match i64::try_from(seconds * 1_000_000_000 + fraction_ns) {
        Ok(ns) => Ok(ns),
        Err(_) => {
            c.at = seconds_at;
            c.fail("a timestamp of at most 9223372036.854775 s (year 2262)")
        }
    }
}

fn frame(c: &mut Cursor<'_>) -> Result<CanFrame, LineError> {
    let id_start = c.at;
    let mut id: u32 = 0;
    while let Some(b) = c.peek() {
        let v = HEX[usize::from(b)];
        if v == INVALID || c.at - id_start == 8 {
            break;
        }
        id = (id << 4) | u32::from(v);
        c.at += 1;
    }
    let id_digits = c.at - id_start;
    if c.peek() != Some(b'#') || !(id_digits == 3 || id_digits == 8) {
        if id_digits == 3 || id_digits == 8 {
            return c.fail("'#' after the id");
        }
        c.at = id_start;
        return c.fail("a CAN id of 3 (standard) or 8 (extended) hex digits, then '#'");
    }
    let (extended, error) = if id_digits == 3 {
        if id > MAX_STANDARD_ID {
            c.at = id_start;
            return c.fail("a standard id of at most 7FF");
        }
        (false, false)
    } else if id & CAN_ERR_FLAG != 0 {
        (true, true)
    } else {
        if id > MAX_EXTENDED_ID {
            c.at = id_start;
            return c.fail("an extended id of at most 1FFFFFFF (or an error frame, bit 20000000)");
        }
        (true, false)
    };
    c.at += 1; // '#'
    let mut kind = if error {
        FrameKind::Error
    } else {
        FrameKind::Classical
    };
    let mut max_len = 8;
    match c.peek() {
        Some(b'#') if !error => {
            c.at += 1;
            let flags = c.hex_digit("a CAN FD flags nibble after '##'")?;
            kind = FrameKind::Fd {
                brs: flags & 1 != 0,
                esi: flags & 2 != 0,
            };
            max_len = 64;
        }
        Some(b'R' | b'r') if !error => {
            c.at += 1;
            let mut len = 0;
            if let Some(b'0'..=b'8') = c.peek() {
                len = c.hex_digit("a length digit")?;
            }
            if c.peek() == Some(b'_') {
                c.at += 1;
                raw_dlc(c)?;
            }
            let mut frame = CanFrame::new(id, extended, FrameKind::Remote, &[])
                .or_else(|_| c.fail("a valid id"))?;
            frame.len = len;
            return Ok(frame);
        }
        _ => {}
    }
    let mut data = [0u8; 64];
    let mut len = 0usize;
    loop {
        match c.peek() {
            Some(b'.') if len > 0 => {
                c.at += 1;
                continue;
            }
            Some(b) if HEX[usize::from(b)] != INVALID => {
                if len == max_len {
                    return c.fail(if max_len == 8 {
                        "at most 8 data bytes (classical CAN)"
                    } else {
                        "at most 64 data bytes (CAN FD)"
                    });
                }
                let high = c.hex_digit("a hex digit")?;
                let low = c.hex_digit("a second hex digit of the data byte")?;
                data[len] = (high << 4) | low;
                len += 1;
            }
            _ => break,
        }
    }
    if c.peek() == Some(b'_') && kind == FrameKind::Classical && len == 8 {
        c.at += 1;
        raw_dlc(c)?;
    }
    match c.peek() {
        None | Some(b' ' | b'\t') => {}
        Some(_) => return c.fail("hex data bytes, '.', or the end of the frame"),
    }
    let mut frame = CanFrame {
        id: if error { id & MAX_EXTENDED_ID } else { id },
        extended,
        kind,
        len: len as u8,
        data,
    };
    if error {
        // Error frames always carry 8 bytes.
        frame.len = 8;
    }
    Ok(frame)
}

fn raw_dlc(c: &mut Cursor<'_>) -> Result<u8, LineError> {
    match c.hex_digit("a raw DLC 9..F after '_'")? {
        v @ 9..=15 => Ok(v),
        _ => {
            c.at -= 1;
            c.fail("a raw DLC 9..F after '_'")
        }
    }
}

/// The UTF-8 byte-order mark some editors put at the start of a text file.
pub const UTF8_BOM: &[u8] = b"\xEF\xBB\xBF";

/// `log` without a leading UTF-8 byte-order mark: it belongs to the file,
/// not to its first line.
pub fn strip_bom(log: &[u8]) -> &[u8] {
    log.strip_prefix(UTF8_BOM).unwrap_or(log)
}

/// Iterates over the records of a whole log in memory, skipping blank
/// lines (and a leading byte-order mark); each item is a record or the
/// error of its line.
pub fn records(log: &[u8]) -> Records<'_> {
    Records {
        rest: strip_bom(log),
        line: 0,
    }
}

/// See [`records`].
#[derive(Debug, Clone)]
pub struct Records<'a> {
    rest: &'a [u8],
    line: usize,
}

impl<'a> Records<'a> {
    /// Number of the line last returned (1-based).
    pub fn line(&self) -> usize {
        self.line
    }
}

impl<'a> Iterator for Records<'a> {
    type Item = Result<LogRecord<'a>, LogError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if self.rest.is_empty() {
                return None;
            }
            let (line, rest) = match self.rest.iter().position(|&b| b == b'\n') {
                Some(i) => (&self.rest[..i], &self.rest[i + 1..]),
                None => (self.rest, &self.rest[self.rest.len()..]),
            };
            self.rest = rest;
            self.line += 1;
            match parse_line(line) {
                Ok(Some(record)) => return Some(Ok(record)),
                Ok(None) => continue,
                Err(e) => return Some(Err(LogError::new(self.line, line, e))),
            }
        }
    }
}

/// Reads a log from a stream, one line at a time into a reused buffer.
#[derive(Debug)]
pub struct Reader<R> {
    inner: R,
    buf: Vec<u8>,
    line: usize,
    bytes: u64,
}

impl<R: BufRead> Reader<R> {
    pub fn new(inner: R) -> Self {
        Self {
            inner,
            buf: Vec::with_capacity(256),
            line: 0,
            bytes: 0,
        }
    }

    /// The next record; `Ok(None)` at the end. Blank lines are skipped.
    pub fn next_record(&mut self) -> Result<Option<LogRecord<'_>>, ReadError> {
        loop {
            self.buf.clear();
            let n = self.inner.read_until(b'\n', &mut self.buf)?;
            if n == 0 {
                return Ok(None);
            }
            self.bytes += n as u64;
            self.line += 1;
            let text = if self.line == 1 {
                strip_bom(&self.buf)
            } else {
                &self.buf
            };
            if !text
                .iter()
                .all(|b| matches!(b, b' ' | b'\t' | b'\r' | b'\n'))
            {
                break;
            }
        }
        let line = self.buf.strip_suffix(b"\n").unwrap_or(&self.buf);
        let line = if self.line == 1 {
            strip_bom(line)
        } else {
            line
        };
        match parse_line(line) {
            Ok(Some(record)) => Ok(Some(record)),
            // Not reached: blank lines were skipped above.
            Ok(None) => Err(ReadError::Line(LogError::new(
                self.line,
                line,
                LineError {
                    column: 1,
                    expected: "a log line",
                },
            ))),
            Err(e) => Err(ReadError::Line(LogError::new(self.line, line, e))),
        }
    }

    /// Number of the line last read (1-based).
    pub fn line(&self) -> usize {
        self.line
    }

    /// Bytes read so far.
    pub fn bytes_read(&self) -> u64 {
        self.bytes
    }
}

/// A problem reading a log stream.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error(transparent)]
    Io(#[from] io::Error),
    #[error(transparent)]
    Line(LogError),
}

const HEX_UPPER: &[u8; 16] = b"0123456789ABCDEF";

/// Appends a frame in candump syntax (`123#DEADBEEF`, `123##1AABB`,
/// `12345678#R`, error frames with `CAN_ERR_FLAG`).
pub fn format_frame(frame: &CanFrame, out: &mut Vec<u8>) {
    let (id, digits) = match frame.kind {
        FrameKind::Error => (frame.id | CAN_ERR_FLAG, 8),
        _ if frame.extended => (frame.id, 8),
        _ => (frame.id, 3),
    };
    for shift in (0..digits).rev() {
        out.push(HEX_UPPER[((id >> (shift * 4)) & 0xF) as usize]);
    }
    out.push(b'#');
    match frame.kind {
        FrameKind::Remote => {
            out.push(b'R');
            if frame.len > 0 {
                out.push(HEX_UPPER[usize::from(frame.len.min(8))]);
            }
            return;
        }
        FrameKind::Fd { brs, esi } => {
            out.push(b'#');
            out.push(HEX_UPPER[usize::from(u8::from(brs) | (u8::from(esi) << 1))]);
        }
        FrameKind::Classical | FrameKind::Error => {}
    }
    for b in frame.payload() {
        out.push(HEX_UPPER[usize::from(b >> 4)]);
        out.push(HEX_UPPER[usize::from(b & 0xF)]);
    }
}

/// Writes one line as `candump -L` does and `canplayer` reads:
/// `(1436509052.249713) can0 123#DEADBEEF` (microseconds; negative
/// timestamps are written as 0).
pub fn write_line(
    out: &mut impl Write,
    timestamp_ns: i64,
    interface: &str,
    frame: &CanFrame,
) -> io::Result<()> {
    let mut line = Vec::with_capacity(64);
    let ns = timestamp_ns.max(0) as u64;
    write!(
        line,
        "({:010}.{:06}) {interface} ",
        ns / 1_000_000_000,
        (ns % 1_000_000_000) / 1000
    )?;
    format_frame(frame, &mut line);
    line.push(b'\n');
    out.write_all(&line)
}
