//! A generic encoder for one DBC message: physical values in, a frame out,
//! with the alive counter advanced and the CRC filled. The daemon sends
//! `TRAILER_ADVISORY` with it; the simulator and the tests build input
//! frames with it.

use super::dbc::{DbcFile, is_sna_description, key_of, layout_of};
use super::e2e::{E2eKind, crc8};
use super::frame::{CanFrame, FrameKind};
use super::plan::{PlanError, PlanErrorKind};
use super::signal::SignalLayout;

/// Index of a signal in a [`MessageEncoder`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct SignalId(pub usize);

/// A value that cannot be encoded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EncodeError {
    #[error("{signal}: {value} is not a finite number and the signal has no SNA value")]
    NotFinite { signal: String, value: f64 },
    #[error("{signal}: {value} is outside what the signal can carry; sent as {sent}")]
    Saturated {
        signal: String,
        value: f64,
        sent: f64,
    },
    #[error("{signal}: has no SNA value in the DBC")]
    NoSna { signal: String },
}

/// One signal as the encoder sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct EncoderSignal {
    pub name: String,
    pub layout: SignalLayout,
    /// The raw value described as SNA / invalid in the DBC, if any.
    pub sna: Option<i64>,
}

/// E2E settings of an encoded message.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct E2eFill {
    pub kind: E2eKind,
    pub counter: Option<SignalId>,
    /// Counter wraps at this value (15 for profile 1's 0..14).
    pub counter_modulus: u16,
    pub crc_byte: Option<usize>,
    pub data_id: u16,
}

/// Builds frames of one message.
#[derive(Debug, Clone)]
pub struct MessageEncoder {
    pub name: String,
    pub id: u32,
    pub extended: bool,
    pub len: u8,
    pub fd: bool,
    pub cycle_ms: Option<f64>,
    pub signals: Vec<EncoderSignal>,
    e2e: E2eFill,
    payload: [u8; 64],
    next_counter: u16,
}

impl MessageEncoder {
    /// An encoder for `message` of `dbc`, with the given E2E (counter and
    /// CRC signal names, data id) or none.
    pub fn new(
        dbc: &DbcFile,
        message: &str,
        e2e: E2eKind,
        counter: Option<&str>,
        crc: Option<&str>,
        data_id: u16,
    ) -> Result<Self, PlanError> {
        let error = |kind, reason: String| PlanError {
            kind,
            location: dbc.path.display().to_string(),
            reason,
        };
        let m = dbc.message(message).ok_or_else(|| {
            error(
                PlanErrorKind::UnknownMessage,
                format!("message `{message}` is not in the DBC"),
            )
        })?;
        if m.size > 64 {
            return Err(error(
                PlanErrorKind::TooWide,
                format!("message {message} has {} bytes: at most 64", m.size),
            ));
        }
        let mut signals = Vec::with_capacity(m.signals.len());
        for s in &m.signals {
            let layout = layout_of(s, m.size as usize).map_err(|e| {
                error(
                    PlanErrorKind::TooWide,
                    format!("signal {message}.{}: {e}", s.name),
                )
            })?;
            let sna = dbc
                .value_descriptions(m, &s.name)
                .iter()
                .filter(|d| is_sna_description(&d.description))
                .map(|d| layout.raw_value(layout.bits_of(d.id)))
                // Prefer "SNA" itself when several values qualify.
                .min_by_key(|raw| {
                    let sna_named = dbc.value_descriptions(m, &s.name).iter().any(|d| {
                        layout.raw_value(layout.bits_of(d.id)) == *raw
                            && d.description.eq_ignore_ascii_case("sna")
                    });
                    !sna_named
                });
            signals.push(EncoderSignal {
                name: s.name.clone(),
                layout,
                sna,
            });
        }
        let find = |name: &str| {
            signals
                .iter()
                .position(|s| s.name == name)
                .map(SignalId)
                .ok_or_else(|| {
                    error(
                        PlanErrorKind::UnknownSignal,
                        format!("signal `{name}` is not in message {message}"),
                    )
                })
        };
        let counter = match counter {
            Some(name) if e2e.has_counter() => Some(find(name)?),
            _ => None,
        };
        let crc_byte = match crc {
            Some(name) if e2e.has_crc() => {
                let id = find(name)?;
                let layout = signals[id.0].layout;
                let (first, last) = layout.byte_span();
                if layout.length != 8 || first != last {
                    return Err(error(
                        PlanErrorKind::E2e,
                        format!("{name} must be one whole byte to hold a CRC-8"),
                    ));
                }
                Some(first)
            }
            _ => None,
        };
        let counter_modulus = counter.map_or(16, |c| {
            let s = &m.signals[c.0];
            let full = 1u32 << s.size.min(8);
            let max = match s.max {
                can_dbc::NumericValue::Uint(u) => u as f64,
                can_dbc::NumericValue::Int(i) => i as f64,
                can_dbc::NumericValue::Double(d) => d,
            };
            if max >= 1.0 && max.fract() == 0.0 && (max as u32) < full {
                max as u16 + 1
            } else {
                full as u16
            }
        });
        let key = key_of(m.id);
        Ok(Self {
            name: m.name.clone(),
            id: key & 0x1FFF_FFFF,
            extended: key & 0x8000_0000 != 0,
            len: m.size as u8,
            fd: dbc.is_fd(m),
            cycle_ms: dbc.cycle_time_ms(m),
            signals,
            e2e: E2eFill {
                kind: e2e,
                counter,
                counter_modulus,
                crc_byte,
                data_id,
            },
            payload: [0; 64],
            next_counter: 0,
        })
    }

    pub fn signal(&self, name: &str) -> Option<SignalId> {
        self.signals
            .iter()
            .position(|s| s.name == name)
            .map(SignalId)
    }

    pub fn e2e(&self) -> E2eFill {
        self.e2e
    }

    /// Sets a physical value: rounded to the nearest raw step, saturated at
    /// what the bits hold (reported as an error after writing the saturated
    /// value). NaN or infinity writes the SNA value, or fails without one.
    pub fn set(&mut self, signal: SignalId, value: f64) -> Result<(), EncodeError> {
        let s = &self.signals[signal.0];
        let Some(raw) = s.layout.raw_for(value) else {
            return match s.sna {
                Some(raw) => {
                    s.layout.insert(&mut self.payload, s.layout.bits_of(raw));
                    Ok(())
                }
                None => Err(EncodeError::NotFinite {
                    signal: s.name.clone(),
                    value,
                }),
            };
        };
        s.layout.insert(&mut self.payload, s.layout.bits_of(raw));
        let sent = raw as f64 * s.layout.factor + s.layout.offset;
        if (sent - value).abs() > s.layout.factor.abs() {
            return Err(EncodeError::Saturated {
                signal: s.name.clone(),
                value,
                sent,
            });
        }
        Ok(())
    }

    /// Sets the raw integer value (sign handled by the layout).
    pub fn set_raw(&mut self, signal: SignalId, raw: i64) {
        let s = &self.signals[signal.0];
        s.layout.insert(&mut self.payload, s.layout.bits_of(raw));
    }

    /// Writes the signal's SNA value.
    pub fn set_sna(&mut self, signal: SignalId) -> Result<(), EncodeError> {
        let s = &self.signals[signal.0];
        let raw = s.sna.ok_or_else(|| EncodeError::NoSna {
            signal: s.name.clone(),
        })?;
        s.layout.insert(&mut self.payload, s.layout.bits_of(raw));
        Ok(())
    }

    /// The counter value the next [`Self::finish`] writes.
    pub fn set_next_counter(&mut self, value: u16) {
        self.next_counter = value % self.e2e.counter_modulus.max(1);
    }

    /// The payload as set so far (counter and CRC not yet filled).
    pub fn payload(&self) -> &[u8] {
        &self.payload[..usize::from(self.len)]
    }

    /// The frame: counter written and advanced, CRC computed last. The
    /// signal values stay set for the next frame.
    pub fn finish(&mut self) -> CanFrame {
        if let Some(counter) = self.e2e.counter {
            self.set_raw(counter, i64::from(self.next_counter));
            self.next_counter = (self.next_counter + 1) % self.e2e.counter_modulus.max(1);
        }
        self.seal()
    }

    /// The frame without touching the counter (CRC filled), e.g. to send a
    /// deliberately repeated counter in tests.
    pub fn seal(&mut self) -> CanFrame {
        let len = usize::from(self.len);
        if let Some(byte) = self.e2e.crc_byte {
            self.payload[byte] = crc8(self.e2e.kind, self.e2e.data_id, &self.payload[..len], byte);
        }
        let mut data = [0u8; 64];
        data[..len].copy_from_slice(&self.payload[..len]);
        CanFrame {
            id: self.id,
            extended: self.extended,
            kind: if self.fd {
                FrameKind::Fd {
                    brs: true,
                    esi: false,
                }
            } else {
                FrameKind::Classical
            },
            len: self.len,
            data,
        }
    }

    /// Decodes a signal's physical value from a payload (for checks and
    /// tests; the daemon's decoder is [`super::decoder::Decoder`]).
    pub fn decode(&self, signal: SignalId, data: &[u8; 64]) -> f64 {
        let layout = &self.signals[signal.0].layout;
        layout.physical(layout.extract(data))
    }
}
