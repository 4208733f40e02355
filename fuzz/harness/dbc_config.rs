//! Target `dbc_config`: DBC text and config TOML from arbitrary bytes, and
//! the decoding plan compiled when both load.
//!
//! The first byte picks what the rest is: both files (split at the first
//! NUL byte), a DBC beside the shipped config, a config beside the shipped
//! DBC, or edits to the shipped DBC or config (`[offset u16][spec u8]
//! [bytes]...`, each replacing a few bytes). All but the first keep one side
//! valid so that mutations reach plan compilation; the edits do it with
//! inputs of a few bytes, which keeps the committed corpus small.
//!
//! Properties:
//! - [`DbcFile::parse`], [`Config::from_toml`] and [`DecodePlan::compile`]
//!   never panic;
//! - every error message names its file;
//! - a config that loads validates again and builds an advisor;
//! - a plan that compiles is usable: messages sorted by key and at most 64
//!   bytes, each role's bits inside its message, non-negative timeouts; a
//!   decoder on it takes frames of every mapped message and snapshots;
//!   `describe` prints it; the output message's encoder builds frames.

use super::input::Input;
use std::borrow::Cow;
use std::path::Path;
use trailer_advisor::can::dbc::layout_of;
use trailer_advisor::can::{
    CanFrame, DbcFile, Decoder, FrameKind, MessageEncoder, SignalId, TimedFrame,
};
use trailer_advisor::config::Config;
use trailer_advisor::config::can::ConfigLocator;

const DBC_PATH: &str = "fuzz.dbc";
const TOML_PATH: &str = "fuzz.toml";

pub fn check(data: &[u8]) {
    let mut input = Input::new(data);
    let mode = input.u8() % 5;
    let (dbc_text, toml_text): (Cow<'_, str>, Cow<'_, str>) = match mode {
        0 => {
            let rest = input.rest();
            let split = rest.iter().position(|&b| b == 0).unwrap_or(rest.len());
            let (dbc, toml) = rest.split_at(split);
            let toml = toml.get(1..).unwrap_or_default();
            (String::from_utf8_lossy(dbc), String::from_utf8_lossy(toml))
        }
        1 => (
            String::from_utf8_lossy(input.rest()),
            Cow::Borrowed(super::DEFAULT_TOML),
        ),
        2 => (
            Cow::Borrowed(super::REFERENCE_DBC),
            String::from_utf8_lossy(input.rest()),
        ),
        3 => (
            Cow::Owned(edited(super::REFERENCE_DBC, &mut input)),
            Cow::Borrowed(super::DEFAULT_TOML),
        ),
        _ => (
            Cow::Borrowed(super::REFERENCE_DBC),
            Cow::Owned(edited(super::DEFAULT_TOML, &mut input)),
        ),
    };
    let dbc = dbc(&dbc_text);
    let config = config(&toml_text);
    if let (Some(dbc), Some(config)) = (dbc, config) {
        plan(&dbc, &config, &toml_text);
    }
}

/// `text` with the input's edits applied: each replaces up to 7 bytes at
/// an offset with up to 15 new ones.
fn edited(text: &str, input: &mut Input<'_>) -> String {
    let mut bytes = text.as_bytes().to_vec();
    while !input.is_empty() {
        let at = usize::from(input.u16()) % (bytes.len() + 1);
        let spec = input.u8();
        let cut = usize::from(spec & 7).min(bytes.len() - at);
        let new = input.bytes(usize::from(spec >> 4));
        bytes.splice(at..at + cut, new.iter().copied());
    }
    String::from_utf8_lossy(&bytes).into_owned()
}

fn dbc(text: &str) -> Option<DbcFile> {
    let dbc = match DbcFile::parse(text, Path::new(DBC_PATH)) {
        Ok(dbc) => dbc,
        Err(e) => {
            let message = e.to_string();
            assert!(message.starts_with(DBC_PATH), "{message}");
            return None;
        }
    };
    // Every accessor on every message and signal, as the plan uses them.
    for m in &dbc.dbc.messages {
        let _ = dbc.message_line(m);
        let _ = dbc.cycle_time_ms(m);
        let _ = dbc.is_fd(m);
        if m.size > 64 {
            continue;
        }
        for s in &m.signals {
            let _ = dbc.signal_line(m, &s.name);
            let _ = dbc.value_descriptions(m, &s.name);
            let _ = dbc.is_float(m, &s.name);
            if let Ok(layout) = layout_of(s, m.size as usize) {
                let last = layout.occupied_bits().max();
                assert!(
                    last.is_none_or(|b| u64::from(b) < m.size * 8),
                    "{}.{}: bit {last:?} outside {} bytes",
                    m.name,
                    s.name,
                    m.size
                );
            }
        }
    }
    Some(dbc)
}

fn config(text: &str) -> Option<Config> {
    let config = match Config::from_toml(text, Path::new(TOML_PATH)) {
        Ok(config) => config,
        Err(e) => {
            let message = e.to_string();
            assert!(message.starts_with(TOML_PATH), "{message}");
            return None;
        }
    };
    if let Err(e) = config.validate() {
        panic!("a loaded config fails validation again: {e}");
    }
    if let Err(e) = config.advisor() {
        panic!("a validated config builds no advisor: {e}");
    }
    Some(config)
}

fn plan(dbc: &DbcFile, config: &Config, toml_text: &str) {
    let Some(can) = &config.can else {
        return;
    };
    let locator = ConfigLocator::from_text(Path::new(TOML_PATH), toml_text);
    let plan =
        match trailer_advisor::config::plan::compile(can, std::slice::from_ref(dbc), &locator) {
            Ok(plan) => plan,
            Err(errors) => {
                assert!(!errors.0.is_empty(), "compile failed with no error");
                for e in &errors.0 {
                    let message = e.to_string();
                    assert!(!e.reason.is_empty(), "{e:?}");
                    assert!(
                        e.location.is_empty()
                            || e.location.starts_with(TOML_PATH)
                            || e.location.starts_with(DBC_PATH),
                        "{message}"
                    );
                }
                return;
            }
        };
    assert!(
        plan.messages.windows(2).all(|w| w[0].key < w[1].key),
        "messages not sorted"
    );
    for m in &plan.messages {
        assert!(m.len <= 64 && m.timeout_ns >= 0, "{m:?}");
    }
    for r in &plan.roles {
        let m = &plan.messages[r.message];
        assert!(m.roles.contains(&r.role));
        for bit in r.layout.occupied_bits() {
            assert!(
                usize::from(bit) < usize::from(m.len) * 8,
                "{}: bit {bit}",
                r.signal
            );
        }
    }
    let _ = plan.describe();
    let mut decoder = Decoder::new(plan.clone());
    for (i, m) in plan.messages.iter().enumerate() {
        for fill in [0x00, 0xFF, 0x55] {
            let payload = [fill; 64];
            let kind = if m.fd {
                FrameKind::Fd {
                    brs: true,
                    esi: false,
                }
            } else {
                FrameKind::Classical
            };
            let frame = CanFrame::new(m.id, m.extended, kind, &payload[..usize::from(m.len)])
                .unwrap_or_else(|e| panic!("{}: {e}", m.name));
            let at = i64::try_from(i).unwrap_or(0) * 1_000_000;
            decoder.ingest(&TimedFrame {
                timestamp_ns: at,
                frame,
            });
        }
    }
    super::decoder::check_snapshot(&decoder, &decoder.snapshot(0));
    if let Some(output) = &can.output {
        let encoder = MessageEncoder::new(
            dbc,
            output.message.get_ref(),
            output.e2e,
            output.counter.as_ref().map(|s| s.get_ref().as_str()),
            output.crc.as_ref().map(|s| s.get_ref().as_str()),
            output.data_id.unwrap_or(0),
        );
        if let Ok(mut encoder) = encoder {
            for i in 0..encoder.signals.len() {
                let _ = encoder.set(SignalId(i), 0.0);
            }
            let frame = encoder.finish();
            super::candump_line::frame_invariants(&frame);
        }
    }
}
