//! Target `decoder`: the reference vehicle's decoder (shipped
//! `firmware-config/default.toml` + `dbc/reference.dbc`) fed arbitrary
//! frames, interleaved with `snapshot` and `tick` at an arbitrary clock that
//! may jump anywhere in `i64`, including backwards.
//!
//! Frames come three ways, so the fuzzer reaches past the CRC and counter
//! checks: any [`CanFrame`] (every kind, any id, any length, even breaking
//! the struct's invariants: its fields are public), a frame on a mapped id
//! with fuzzed bytes, and a frame built by the [`MessageEncoder`] with
//! fuzzed signal values and a valid counter and CRC (optionally corrupted).
//!
//! Properties:
//! - nothing panics (no overflow on any clock, no index out of range);
//! - a valid reading has a finite value inside the role's accepted range,
//!   so no NaN or infinity reaches the advisor from the bus;
//! - the derived inputs (speed, steering, hitch angle) are finite when
//!   present;
//! - per message, every frame is counted exactly once (accepted, remote,
//!   bad frame, CRC mismatch or counter jump);
//! - the encoder writes what it was given: a value `set` accepted decodes
//!   back within one raw step.

use super::input::Input;
use std::path::Path;
use std::sync::OnceLock;
use trailer_advisor::can::decoder::MessageCounters;
use trailer_advisor::can::{
    CanFrame, DbcFile, Decoder, FrameKind, IngestOutcome, InputSnapshot, MessageEncoder, Role,
    SignalId, TimedFrame, Validity,
};
use trailer_advisor::config::Config;
use trailer_advisor::config::can::ConfigLocator;
use trailer_advisor::core::advisor::CycleInputs;

struct Setup {
    decoder: Decoder,
    encoders: Vec<MessageEncoder>,
}

fn setup() -> &'static Setup {
    static SETUP: OnceLock<Setup> = OnceLock::new();
    SETUP.get_or_init(|| {
        let config_path = Path::new("firmware-config/default.toml");
        let config = Config::from_toml(super::DEFAULT_TOML, config_path)
            .unwrap_or_else(|e| panic!("shipped config: {e}"));
        let dbc = DbcFile::parse(super::REFERENCE_DBC, Path::new("dbc/reference.dbc"))
            .unwrap_or_else(|e| panic!("shipped DBC: {e}"));
        let Some(can) = &config.can else {
            panic!("shipped config has no [can]")
        };
        let locator = ConfigLocator::from_text(config_path, super::DEFAULT_TOML);
        let plan =
            trailer_advisor::config::plan::compile(can, std::slice::from_ref(&dbc), &locator)
                .unwrap_or_else(|e| panic!("shipped plan: {e}"));
        let encoders = plan
            .messages
            .iter()
            .map(|m| {
                let counter = m.counter.as_ref().map(|c| c.signal.as_str());
                let crc = m.crc.as_ref().map(|c| c.signal.as_str());
                let data_id = m.crc.as_ref().map_or(0, |c| c.data_id);
                MessageEncoder::new(&dbc, &m.name, m.e2e, counter, crc, data_id)
                    .unwrap_or_else(|e| panic!("encoder for {}: {e}", m.name))
            })
            .collect();
        Setup {
            decoder: Decoder::new(plan),
            encoders,
        }
    })
}

pub fn check(data: &[u8]) {
    let setup = setup();
    let mut decoder = setup.decoder.clone();
    let mut encoders = setup.encoders.clone();
    let mut input = Input::new(data);
    let mut clock: i64 = 1_000_000_000;
    let mut ops = 0;
    while !input.is_empty() && ops < 4096 {
        ops += 1;
        match input.u8() % 10 {
            // The clock: mostly forward in small steps, sometimes anywhere.
            0 | 1 => clock = clock.wrapping_add(i64::from(input.u16()) * 100_000),
            2 => clock = clock.wrapping_sub(i64::from(input.u16()) * 100_000),
            3 => clock = input.i64(),
            4 => {
                let frame = any_frame(&mut input);
                ingest(&mut decoder, clock, frame);
            }
            5 => {
                let frame = mapped_frame(&mut input, &decoder);
                ingest(&mut decoder, clock, frame);
            }
            6 | 7 => {
                let frame = encoded_frame(&mut input, &mut encoders);
                ingest(&mut decoder, clock, frame);
            }
            8 => {
                let at = if input.bool() { clock } else { input.i64() };
                check_snapshot(&decoder, &decoder.snapshot(at));
            }
            _ => match input.u8() % 4 {
                0 => decoder.reset_counters(),
                _ => decoder.tick(clock),
            },
        }
    }
    check_snapshot(&decoder, &decoder.snapshot(clock));
    for (name, counters) in decoder.all_message_counters() {
        check_counters(name, &counters);
    }
}

fn ingest(decoder: &mut Decoder, clock: i64, frame: CanFrame) {
    let outcome = decoder.ingest(&TimedFrame {
        timestamp_ns: clock,
        frame,
    });
    let messages = decoder.plan().messages.len();
    match outcome {
        IngestOutcome::Decoded {
            message,
            invalid_roles,
        } => {
            assert!(message < messages);
            let plan = &decoder.plan().messages[message];
            for role in Role::ALL {
                if invalid_roles & (1 << role.index()) != 0 {
                    assert!(plan.roles.contains(&role), "{role} is not in {}", plan.name);
                }
            }
        }
        IngestOutcome::Rejected { message, .. } => assert!(message < messages),
        IngestOutcome::Ignored(_) => {}
        IngestOutcome::ErrorFrame { class_bits } => {
            assert_eq!(frame.kind, FrameKind::Error, "{class_bits:X}")
        }
    }
}

/// Any frame: by a constructor (invariants kept) or as a struct literal
/// (any length, garbage past it).
fn any_frame(input: &mut Input<'_>) -> CanFrame {
    let selector = input.u8();
    let kind = match selector % 5 {
        0 | 1 => FrameKind::Classical,
        2 => FrameKind::Fd {
            brs: input.bool(),
            esi: input.bool(),
        },
        3 => FrameKind::Remote,
        _ => FrameKind::Error,
    };
    let id = input.u32();
    let extended = input.bool();
    let len = input.u8();
    if selector & 0x80 != 0 {
        let mut data = [0u8; 64];
        let bytes = input.bytes(64);
        data[..bytes.len()].copy_from_slice(bytes);
        return CanFrame {
            id,
            extended,
            kind,
            len,
            data,
        };
    }
    let payload = input.bytes(usize::from(len % 65));
    let id = if extended {
        id & 0x1FFF_FFFF
    } else {
        id & 0x7FF
    };
    let built = match kind {
        FrameKind::Error => {
            let mut details = [0u8; 8];
            details[..payload.len().min(8)].copy_from_slice(&payload[..payload.len().min(8)]);
            Ok(CanFrame::error(id, &details))
        }
        FrameKind::Remote => CanFrame::remote(id, extended, len % 9),
        _ => CanFrame::new(id, extended, kind, payload),
    };
    // Too long for the kind: send it as CAN FD, which takes 64.
    built.unwrap_or_else(|_| CanFrame::fd(id, extended, payload).unwrap_or_else(|e| panic!("{e}")))
}

/// A frame on one of the plan's ids, with fuzzed bytes and length.
fn mapped_frame(input: &mut Input<'_>, decoder: &Decoder) -> CanFrame {
    let messages = &decoder.plan().messages;
    let m = &messages[usize::from(input.u8()) % messages.len()];
    let kind = match input.u8() % 4 {
        0 => FrameKind::Fd {
            brs: true,
            esi: false,
        },
        1 => FrameKind::Remote,
        _ => FrameKind::Classical,
    };
    let len = match kind {
        FrameKind::Fd { .. } => usize::from(input.u8() % 65),
        FrameKind::Remote => 0,
        // Mostly the DBC length, sometimes short.
        _ => {
            let l = input.u8();
            if l & 0x80 != 0 {
                usize::from(l % 9)
            } else {
                usize::from(m.len)
            }
        }
    };
    let payload = input.bytes(len);
    let mut data = [0u8; 64];
    data[..payload.len()].copy_from_slice(payload);
    CanFrame::new(m.id, m.extended, kind, &data[..len])
        .unwrap_or_else(|e| panic!("mapped frame {len} bytes: {e}"))
}

/// A frame from the encoder: fuzzed values, counter and CRC filled.
fn encoded_frame(input: &mut Input<'_>, encoders: &mut [MessageEncoder]) -> CanFrame {
    let index = usize::from(input.u8()) % encoders.len();
    let encoder = &mut encoders[index];
    for signal in 0..encoder.signals.len() {
        let id = SignalId(signal);
        match input.u8() % 4 {
            0 => {}
            1 => {
                let raw = input.i64();
                encoder.set_raw(id, raw);
            }
            _ => {
                let value = input.f64();
                set_and_check(encoder, id, value);
            }
        }
    }
    let mut frame = match input.u8() % 8 {
        0 => {
            let next = input.u16();
            encoder.set_next_counter(next);
            encoder.finish()
        }
        1 => encoder.seal(),
        _ => encoder.finish(),
    };
    if input.u8().is_multiple_of(8) {
        // A corrupted byte: the CRC must catch it (or the byte is the CRC).
        let at = usize::from(input.u8()) % usize::from(frame.len.max(1));
        frame.data[at] ^= input.u8() | 1;
    }
    frame
}

fn set_and_check(encoder: &mut MessageEncoder, id: SignalId, value: f64) {
    let result = encoder.set(id, value);
    if result.is_ok() && value.is_finite() {
        let mut data = [0u8; 64];
        data[..encoder.payload().len()].copy_from_slice(encoder.payload());
        let back = encoder.decode(id, &data);
        let layout = encoder.signals[id.0].layout;
        let step = layout.factor.abs();
        assert!(
            (back - value).abs() <= step * (1.0 + 1e-9) + value.abs() * 1e-12,
            "{}: set {value}, decodes as {back} (step {step})",
            encoder.signals[id.0].name
        );
    }
}

fn check_counters(name: &str, c: &MessageCounters) {
    assert_eq!(
        c.frames,
        c.accepted + c.remote + c.bad_frame + c.crc_mismatch + c.counter_jump,
        "{name}: frames not counted once each: {c:?}"
    );
}

pub fn check_snapshot(decoder: &Decoder, inputs: &InputSnapshot) {
    let plan = decoder.plan();
    for role in Role::ALL {
        let reading = inputs.get(role);
        let Some(role_plan) = plan.role(role) else {
            assert!(reading.is_none(), "{role} is not mapped but has a reading");
            continue;
        };
        let Some(reading) = reading else {
            panic!("{role} is mapped but has no reading");
        };
        if let Some(value) = reading.valid_value() {
            assert!(
                reading.timestamp_ns.is_some(),
                "{role}: valid without a time"
            );
            if matches!(role_plan.kind, trailer_advisor::can::plan::RoleKind::Value) {
                assert!(value.is_finite(), "{role}: valid but {value}");
                let (lo, hi) = role_plan.range;
                assert!(
                    (lo..=hi).contains(&value),
                    "{role}: valid {value} outside {lo}..={hi}"
                );
            }
        }
        if let Validity::Invalid(_) = reading.validity {
            assert!(inputs.valid(role).is_none());
        }
    }
    for (what, value) in [
        ("speed", inputs.speed_magnitude_mps()),
        ("steering", inputs.steering_wheel_angle_deg()),
        ("hitch", inputs.hitch_angle_deg()),
        (
            "signed speed",
            CycleInputs::from_snapshot(inputs, 0.05).signed_speed_mps(),
        ),
    ] {
        if let Some(v) = value {
            assert!(v.is_finite(), "{what} = {v}");
        }
    }
    if inputs.gear.is_some() {
        assert!(inputs.get(Role::Direction).is_some_and(|r| r.is_valid()));
    }
    for (role, _) in inputs.invalid_roles() {
        assert!(inputs.valid_mask() & (1 << role.index()) == 0);
    }
}
