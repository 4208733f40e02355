//! Loading a DBC file with can-dbc, and remembering where each message and
//! signal is written so that errors can name the line.
//!
//! opendbc's Hyundai file has bare `CM_ <id> "..."` comments that cantools
//! rejects. can-dbc 10 accepts them; should a parse fail all the same, the
//! loader retries with such lines blanked (keeping line numbers) before
//! giving up.

use super::signal::{ByteOrder, LayoutError, SignalLayout};
use can_dbc::{AttributeValue, AttributeValueType, Dbc, Message, MessageId, Signal};
use pest::error::{ErrorVariant, LineColLocation};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// A DBC problem: the file, the line when known, and what went wrong.
#[derive(Debug, thiserror::Error)]
pub enum DbcError {
    // `error`, not `source`: the message already holds it (see ConfigError).
    #[error("{}: cannot read: {error}", path.display())]
    Read {
        path: PathBuf,
        error: std::io::Error,
    },
    /// Larger than [`crate::files::MAX_DBC_BYTES`], refused unread.
    #[error(transparent)]
    TooLarge(crate::files::ReadError),
    #[error("{}:{}: {message}", path.display(), line.map_or("?".to_owned(), |l| l.to_string()))]
    Parse {
        path: PathBuf,
        line: Option<usize>,
        message: String,
    },
}

/// A parsed DBC with its source positions.
#[derive(Debug, Clone)]
pub struct DbcFile {
    pub path: PathBuf,
    pub dbc: Dbc,
    /// Line (1-based) of each `BO_`, by message key (bit 31 = extended).
    message_lines: HashMap<u32, usize>,
    /// Line of each ` SG_`, by message key and signal name.
    signal_lines: HashMap<(u32, String), usize>,
    /// Lines blanked by the bare-`CM_` pre-filter (empty when not needed).
    pub filtered_lines: Vec<usize>,
}

/// A message id as the decoder keys it: DBC raw id with bit 31 for extended.
pub fn key_of(id: MessageId) -> u32 {
    id.raw()
}

impl DbcFile {
    /// Reads and parses a file of at most [`crate::files::MAX_DBC_BYTES`].
    pub fn load(path: &Path) -> Result<Self, DbcError> {
        use crate::files::{MAX_DBC_BYTES, ReadError, read_capped};
        let bytes = read_capped(path, MAX_DBC_BYTES, "a DBC").map_err(|e| match e {
            ReadError::Io { path, error } => DbcError::Read { path, error },
            too_large @ ReadError::TooLarge { .. } => DbcError::TooLarge(too_large),
        })?;
        // DBC files are often Windows-1252; decode bytes that are not UTF-8
        // from it rather than refusing the file.
        let text = match String::from_utf8(bytes) {
            Ok(text) => text,
            Err(e) => can_dbc::decode_cp1252(e.as_bytes())
                .map(|c| c.into_owned())
                .ok_or_else(|| DbcError::Parse {
                    path: path.to_owned(),
                    line: None,
                    message: "neither UTF-8 nor Windows-1252 text".into(),
                })?,
        };
        Self::parse(&text, path)
    }

    /// Parses text; `path` is used in messages.
    pub fn parse(text: &str, path: &Path) -> Result<Self, DbcError> {
        let (dbc, filtered_lines) = match Dbc::try_from(text) {
            Ok(dbc) => (dbc, Vec::new()),
            Err(first) => {
                let (filtered, blanked) = blank_bare_message_comments(text);
                if blanked.is_empty() {
                    return Err(parse_error(path, &first));
                }
                match Dbc::try_from(filtered.as_str()) {
                    Ok(dbc) => (dbc, blanked),
                    Err(_) => return Err(parse_error(path, &first)),
                }
            }
        };
        let (message_lines, signal_lines) = index_lines(text);
        check_unambiguous(text, path)?;
        Ok(Self {
            path: path.to_owned(),
            dbc,
            message_lines,
            signal_lines,
            filtered_lines,
        })
    }

    pub fn message(&self, name: &str) -> Option<&Message> {
        self.dbc.messages.iter().find(|m| m.name == name)
    }

    pub fn message_line(&self, message: &Message) -> Option<usize> {
        self.message_lines.get(&key_of(message.id)).copied()
    }

    pub fn signal_line(&self, message: &Message, signal: &str) -> Option<usize> {
        self.signal_lines
            .get(&(key_of(message.id), signal.to_owned()))
            .copied()
    }

    /// `path:line` for messages.
    pub fn at(&self, line: Option<usize>) -> String {
        match line {
            Some(line) => format!("{}:{line}", self.path.display()),
            None => self.path.display().to_string(),
        }
    }

    /// `GenMsgCycleTime` in ms, when set and non-zero.
    pub fn cycle_time_ms(&self, message: &Message) -> Option<f64> {
        match self
            .dbc
            .resolved_message_attribute(message.id, "GenMsgCycleTime")?
        {
            AttributeValue::Uint(v) => Some(*v as f64),
            AttributeValue::Int(v) => Some(*v as f64),
            AttributeValue::Double(v) => Some(*v),
            AttributeValue::String(s) => s.trim().parse().ok(),
        }
        .filter(|ms| *ms > 0.0)
    }

    /// Whether the DBC marks the message as CAN FD (`VFrameFormat`
    /// `StandardCAN_FD` / `ExtendedCAN_FD`), or it is longer than 8 bytes.
    pub fn is_fd(&self, message: &Message) -> bool {
        if message.size > 8 {
            return true;
        }
        let Some(value) = self
            .dbc
            .resolved_message_attribute(message.id, "VFrameFormat")
        else {
            return false;
        };
        let name = match value {
            AttributeValue::String(s) => Some(s.clone()),
            AttributeValue::Uint(i) => self.enum_name("VFrameFormat", *i as usize),
            AttributeValue::Int(i) => self.enum_name("VFrameFormat", *i as usize),
            AttributeValue::Double(_) => None,
        };
        name.is_some_and(|n| n.ends_with("_FD"))
    }

    fn enum_name(&self, attribute: &str, index: usize) -> Option<String> {
        self.dbc.attribute_definitions.iter().find_map(|d| match d {
            can_dbc::AttributeDefinition::Message(name, AttributeValueType::Enum(values))
                if name == attribute =>
            {
                values.get(index).cloned()
            }
            _ => None,
        })
    }

    /// `VAL_` descriptions of a signal.
    pub fn value_descriptions(
        &self,
        message: &Message,
        signal: &str,
    ) -> &[can_dbc::ValDescription] {
        self.dbc
            .value_descriptions_for_signal(message.id, signal)
            .unwrap_or(&[])
    }

    /// Whether the signal is an IEEE float (`SIG_VALTYPE_`), which the
    /// decoder does not handle.
    pub fn is_float(&self, message: &Message, signal: &str) -> bool {
        self.dbc
            .extended_value_type_for_signal(message.id, signal)
            .is_some_and(|t| *t != can_dbc::SignalExtendedValueType::SignedOrUnsignedInteger)
    }
}

/// The layout of a parsed signal in its message.
pub fn layout_of(signal: &Signal, message_len: usize) -> Result<SignalLayout, LayoutError> {
    SignalLayout::new(
        signal.start_bit,
        signal.size,
        match signal.byte_order {
            can_dbc::ByteOrder::LittleEndian => ByteOrder::Intel,
            can_dbc::ByteOrder::BigEndian => ByteOrder::Motorola,
        },
        signal.value_type == can_dbc::ValueType::Signed,
        signal.factor,
        signal.offset,
        message_len,
    )
}

/// Whether a `VAL_` description names a "no value" state. Matches what DBC
/// authors write for it: SNA, signal not available, invalid, init, fault,
/// error, no data, unknown.
pub fn is_sna_description(description: &str) -> bool {
    let d: String = description
        .chars()
        .filter(char::is_ascii_alphanumeric)
        .collect::<String>()
        .to_ascii_lowercase();
    const WORDS: [&str; 9] = [
        "sna",
        "notavailable",
        "unavailable",
        "invalid",
        "fault",
        "error",
        "nodata",
        "unknown",
        "notdefined",
    ];
    // "NoError", "NoFault" describe the healthy state.
    if d.starts_with("no") && (d.contains("error") || d.contains("fault")) {
        return false;
    }
    WORDS.iter().any(|w| d.contains(w))
}

fn numeric(v: &can_dbc::NumericValue) -> f64 {
    match v {
        can_dbc::NumericValue::Uint(u) => *u as f64,
        can_dbc::NumericValue::Int(i) => *i as f64,
        can_dbc::NumericValue::Double(d) => *d,
    }
}

/// The signal's `[min|max]` as written.
pub fn dbc_min_max(signal: &Signal) -> (f64, f64) {
    (numeric(&signal.min), numeric(&signal.max))
}

/// The signal's `[min|max]`, or `None` when the DBC leaves it open (0|0).
pub fn dbc_range(signal: &Signal) -> Option<(f64, f64)> {
    let (lo, hi) = (numeric(&signal.min), numeric(&signal.max));
    (lo < hi).then_some((lo, hi))
}

fn parse_error(path: &Path, error: &can_dbc::DbcError) -> DbcError {
    let (line, message) = match error {
        can_dbc::DbcError::Pest(e) => {
            let (line, column) = match e.line_col {
                LineColLocation::Pos(at) | LineColLocation::Span(at, _) => at,
            };
            (
                Some(line),
                format!(
                    "cannot parse DBC: column {column}: expected {}",
                    pest_expected(e)
                ),
            )
        }
        other => (None, format!("cannot parse DBC: {other}")),
    };
    DbcError::Parse {
        path: path.to_owned(),
        line,
        message,
    }
}

fn pest_expected<R: pest::RuleType>(e: &pest::error::Error<R>) -> String {
    match &e.variant {
        // `file` is the grammar's whole-file rule: expecting it at a line
        // means the line starts no statement at all (e.g. binary data).
        ErrorVariant::ParsingError { positives, .. }
            if !positives.is_empty()
                && positives.len() <= 4
                && !positives.iter().all(|r| format!("{r:?}") == "file") =>
        {
            let names: Vec<String> = positives.iter().map(|r| format!("{r:?}")).collect();
            format!("one of {}", names.join(", "))
        }
        ErrorVariant::ParsingError { .. } => {
            "a DBC statement (BO_, SG_, CM_, BA_, VAL_, ...)".to_owned()
        }
        ErrorVariant::CustomError { message } => message.clone(),
    }
}

/// Blanks `CM_ <id> "..."` comments (message comments without `BO_`),
/// including their continuation lines, keeping the line count.
pub fn blank_bare_message_comments(text: &str) -> (String, Vec<usize>) {
    let mut out = String::with_capacity(text.len());
    let mut blanked = Vec::new();
    let mut in_comment = false;
    for (i, line) in text.split_inclusive('\n').enumerate() {
        let body = line.trim_end_matches(['\n', '\r']);
        let starts = is_bare_message_comment(body);
        if starts || in_comment {
            blanked.push(i + 1);
            // The statement ends with `";` (possibly lines later).
            in_comment = !body.trim_end().ends_with("\";");
            out.push_str(&line[body.len()..]);
        } else {
            out.push_str(line);
        }
    }
    (out, blanked)
}

/// `CM_ 145 "..."`: `CM_`, spaces, digits, spaces, a quote.
pub fn is_bare_message_comment(line: &str) -> bool {
    let Some(rest) = line.trim_start().strip_prefix("CM_") else {
        return false;
    };
    let rest = rest.trim_start();
    let digits = rest.bytes().take_while(u8::is_ascii_digit).count();
    digits > 0 && rest[digits..].trim_start().starts_with('"')
}

/// Refuses what two readers could take two ways: two messages with one id
/// or one name (this loader would use the first, cantools the last). (A
/// `[min|max]` with max below min, which real DBCs carry on signals nobody
/// maps, is refused where a config maps the signal.)
fn check_unambiguous(text: &str, path: &Path) -> Result<(), DbcError> {
    let refuse = |line: Option<usize>, message: String| DbcError::Parse {
        path: path.to_owned(),
        line,
        message,
    };
    let lines = message_statements(text);
    let mut by_key: HashMap<u32, (&str, usize)> = HashMap::new();
    let mut by_name: HashMap<&str, (u32, usize)> = HashMap::new();
    for &(key, name, line) in &lines {
        if let Some(&(first, first_line)) = by_key.get(&key) {
            return Err(refuse(
                Some(line),
                format!(
                    "message {name} has id {} like message {first} at line {first_line}; expected one message per id",
                    id_text(key)
                ),
            ));
        }
        if let Some(&(first_key, first_line)) = by_name.get(name) {
            return Err(refuse(
                Some(line),
                format!(
                    "message {name} (id {}) has the name of the message at line {first_line} (id {}); expected one message per name",
                    id_text(key),
                    id_text(first_key)
                ),
            ));
        }
        by_key.insert(key, (name, line));
        by_name.insert(name, (key, line));
    }
    Ok(())
}

/// `0x110`, or `0x18FF2A42 (extended)` for a 29-bit id.
fn id_text(key: u32) -> String {
    if key & 0x8000_0000 != 0 {
        format!("0x{:X} (extended)", key & 0x1FFF_FFFF)
    } else {
        format!("0x{key:X}")
    }
}

/// Every `BO_ <id> <name>:` statement: key, name and line.
fn message_statements(text: &str) -> Vec<(u32, &str, usize)> {
    text.lines()
        .enumerate()
        .filter_map(|(i, line)| {
            let mut words = line.split_whitespace();
            if words.next() != Some("BO_") {
                return None;
            }
            let key = words.next()?.parse::<u32>().ok()?;
            let name = words.next()?.trim_end_matches(':');
            Some((key, name, i + 1))
        })
        .collect()
}

type LineMaps = (HashMap<u32, usize>, HashMap<(u32, String), usize>);

fn index_lines(text: &str) -> LineMaps {
    let mut messages = HashMap::new();
    let mut signals = HashMap::new();
    let mut current: Option<u32> = None;
    for (i, line) in text.lines().enumerate() {
        let trimmed = line.trim_start();
        let mut words = trimmed.split_whitespace();
        match words.next() {
            Some("BO_") => {
                current = words.next().and_then(|id| id.parse::<u32>().ok());
                if let Some(key) = current {
                    messages.entry(key).or_insert(i + 1);
                }
            }
            Some("SG_") => {
                if let (Some(key), Some(name)) = (current, words.next()) {
                    signals.entry((key, name.to_owned())).or_insert(i + 1);
                }
            }
            Some(_) => current = None,
            None => {}
        }
    }
    (messages, signals)
}

#[cfg(test)]
mod tests {
    use super::*;

    const WITH_BARE_COMMENTS: &str = "VERSION \"\"\n\nNS_ :\n\nBS_:\n\nBU_: A\n\n\
BO_ 145 ACCEL: 8 A\n SG_ Pedal : 0|8@1+ (1,0) [0|255] \"\" A\n\n\
CM_ 145 \"Accelerator pedal,\nsecond line of the comment.\";\n\
CM_ SG_ 145 Pedal \"a signal comment\";\n";

    #[test]
    fn bare_message_comments_are_accepted() {
        let dbc = DbcFile::parse(WITH_BARE_COMMENTS, Path::new("bare.dbc")).unwrap();
        let m = dbc.message("ACCEL").unwrap();
        assert_eq!(dbc.message_line(m), Some(9));
        assert_eq!(dbc.signal_line(m, "Pedal"), Some(10));
        // can-dbc 10 reads them itself; the pre-filter is not needed.
        assert!(dbc.filtered_lines.is_empty());
    }

    #[test]
    fn the_pre_filter_blanks_bare_comments_and_their_continuations() {
        let (text, blanked) = blank_bare_message_comments(WITH_BARE_COMMENTS);
        assert_eq!(blanked, vec![12, 13]);
        assert_eq!(text.lines().count(), WITH_BARE_COMMENTS.lines().count());
        assert!(!text.contains("Accelerator"));
        assert!(text.contains("CM_ SG_ 145 Pedal"));
        assert!(is_bare_message_comment("CM_ 145 \"x\";"));
        assert!(!is_bare_message_comment("CM_ BO_ 145 \"x\";"));
    }

    #[test]
    fn parse_errors_name_file_and_line() {
        let broken = WITH_BARE_COMMENTS.replace("BO_ 145 ACCEL: 8 A", "BO_ 145 ACCEL 8 A");
        let e = DbcFile::parse(&broken, Path::new("broken.dbc")).unwrap_err();
        assert!(
            e.to_string().starts_with("broken.dbc:9: cannot parse DBC"),
            "{e}"
        );
    }

    #[test]
    fn sna_descriptions() {
        for yes in [
            "SNA",
            "Signal not available",
            "Invalid",
            "Faulty",
            "NoDataExists",
            "Unknown_Position",
            "Error",
        ] {
            assert!(is_sna_description(yes), "{yes}");
        }
        for no in ["OK", "Reverse", "NoError", "No_Fault", "Park"] {
            assert!(!is_sna_description(no), "{no}");
        }
    }
}
