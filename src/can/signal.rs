//! Where a DBC signal's bits sit in a payload, and how raw values map to
//! physical ones. Compiled once from the DBC; extraction and insertion are
//! a load, a shift and a mask, with no allocation.
//!
//! Bit numbering follows the DBC convention that cantools and Vector use:
//! bit `b` is bit `b % 8` (0 = least significant) of byte `b / 8`.
//! - Intel (`@1`, little endian): the start bit is the signal's least
//!   significant bit; higher bits continue upwards through the bytes.
//! - Motorola (`@0`, big endian): the start bit is the signal's *most*
//!   significant bit; lower bits continue downwards within the byte
//!   (bit 7 to 0), then into bit 7 of the next byte.

/// Byte order of a signal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
pub enum ByteOrder {
    /// `@1`
    Intel,
    /// `@0`
    Motorola,
}

impl std::fmt::Display for ByteOrder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            ByteOrder::Intel => "intel",
            ByteOrder::Motorola => "motorola",
        })
    }
}

/// The geometry and scaling of one signal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SignalLayout {
    /// DBC start bit (LSB for Intel, MSB for Motorola).
    pub start_bit: u16,
    /// Length in bits, 1..=64.
    pub length: u8,
    pub byte_order: ByteOrder,
    pub signed: bool,
    pub factor: f64,
    pub offset: f64,
    /// Precomputed access: first byte of the 16-byte window read.
    window_byte: u8,
    /// Shift that brings the signal's LSB to bit 0 of the window word.
    shift: u8,
    mask: u64,
}

/// A signal that does not fit its message.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LayoutError {
    #[error("length {0} bits: expected 1..=64")]
    BadLength(u64),
    #[error("bits {first}..={last} reach past the message's {message_bits} bits")]
    TooWide {
        first: u64,
        last: u64,
        message_bits: u64,
    },
}

impl SignalLayout {
    /// Compiles a layout, checking it fits `message_len` bytes.
    pub fn new(
        start_bit: u64,
        length: u64,
        byte_order: ByteOrder,
        signed: bool,
        factor: f64,
        offset: f64,
        message_len: usize,
    ) -> Result<Self, LayoutError> {
        if length == 0 || length > 64 {
            return Err(LayoutError::BadLength(length));
        }
        let message_bits = (message_len as u64).saturating_mul(8);
        // Positions in "linear" numbering: Intel counts LSB-first from bit 0
        // of byte 0; Motorola counts MSB-first from bit 7 of byte 0.
        // Saturating: the start bit is whatever the DBC file says, up to
        // u64::MAX, and is refused as too wide just below.
        let (first_linear, last_linear) = match byte_order {
            ByteOrder::Intel => (start_bit, start_bit.saturating_add(length - 1)),
            ByteOrder::Motorola => {
                let msb = (start_bit / 8) * 8 + (7 - start_bit % 8);
                (msb, msb.saturating_add(length - 1))
            }
        };
        if last_linear >= message_bits || start_bit >= message_bits.max(1) {
            let (first, last) = match byte_order {
                ByteOrder::Intel => (first_linear, last_linear),
                ByteOrder::Motorola => (start_bit, motorola_bit(last_linear)),
            };
            return Err(LayoutError::TooWide {
                first,
                last,
                message_bits,
            });
        }
        // Read 16 bytes from `window_byte`; clamp so the window stays
        // inside the 64-byte buffer. A 64-bit signal spans at most 9 bytes.
        let window_byte = (first_linear / 8).min(48);
        let rel_first = first_linear - window_byte * 8;
        let shift = match byte_order {
            // Little-endian word: bit i of the word is linear bit i.
            ByteOrder::Intel => rel_first,
            // Big-endian word: linear bit p is word bit 127 - p; the
            // signal's LSB is linear bit rel_first + length - 1.
            ByteOrder::Motorola => 128 - (rel_first + length),
        };
        Ok(Self {
            start_bit: start_bit as u16,
            length: length as u8,
            byte_order,
            signed,
            factor,
            offset,
            window_byte: window_byte as u8,
            shift: shift as u8,
            mask: if length == 64 {
                u64::MAX
            } else {
                (1u64 << length) - 1
            },
        })
    }

    fn window(&self, data: &[u8; 64]) -> u128 {
        let at = usize::from(self.window_byte);
        let mut bytes = [0u8; 16];
        bytes.copy_from_slice(&data[at..at + 16]);
        match self.byte_order {
            ByteOrder::Intel => u128::from_le_bytes(bytes),
            ByteOrder::Motorola => u128::from_be_bytes(bytes),
        }
    }

    /// The raw bits, unsigned, right-aligned.
    #[inline]
    pub fn extract(&self, data: &[u8; 64]) -> u64 {
        ((self.window(data) >> self.shift) as u64) & self.mask
    }

    /// The raw value as a signed integer (sign-extended when `signed`).
    #[inline]
    pub fn raw_value(&self, bits: u64) -> i64 {
        if self.signed && self.length < 64 {
            let unused = 64 - u32::from(self.length);
            ((bits << unused) as i64) >> unused
        } else {
            bits as i64
        }
    }

    /// Raw bits (as read) to the signed-or-unsigned integer value, then to
    /// physical: `raw * factor + offset`.
    #[inline]
    pub fn physical(&self, bits: u64) -> f64 {
        let raw = if self.signed || self.length < 64 {
            self.raw_value(bits) as f64
        } else {
            bits as f64
        };
        raw * self.factor + self.offset
    }

    /// The integer value as it would be written in a DBC (`VAL_` lines
    /// use this), back to raw bits for this width.
    pub fn bits_of(&self, value: i64) -> u64 {
        (value as u64) & self.mask
    }

    /// Smallest and largest integer value the bits can hold.
    pub fn raw_range(&self) -> (i64, i64) {
        if self.signed {
            let half = 1i128 << (self.length - 1);
            ((-half) as i64, (half - 1) as i64)
        } else if self.length == 64 {
            (0, i64::MAX)
        } else {
            (0, self.mask as i64)
        }
    }

    /// Writes raw bits into the payload, leaving other bits alone.
    pub fn insert(&self, data: &mut [u8; 64], bits: u64) {
        let at = usize::from(self.window_byte);
        let mask = u128::from(self.mask) << self.shift;
        let value = (u128::from(bits & self.mask)) << self.shift;
        let word = (self.window(data) & !mask) | value;
        let bytes = match self.byte_order {
            ByteOrder::Intel => word.to_le_bytes(),
            ByteOrder::Motorola => word.to_be_bytes(),
        };
        data[at..at + 16].copy_from_slice(&bytes);
    }

    /// Physical to the nearest raw integer, saturating at what the bits hold.
    /// `None` for NaN or infinity.
    pub fn raw_for(&self, physical: f64) -> Option<i64> {
        if !physical.is_finite() || self.factor == 0.0 {
            return None;
        }
        let raw = ((physical - self.offset) / self.factor).round();
        let (lo, hi) = self.raw_range();
        Some(if raw <= lo as f64 {
            lo
        } else if raw >= hi as f64 {
            hi
        } else {
            raw as i64
        })
    }

    /// The bit positions the signal occupies, as `byte * 8 + bit`, for
    /// overlap checks.
    pub fn occupied_bits(&self) -> impl Iterator<Item = u16> + '_ {
        let len = u16::from(self.length);
        (0..len).map(move |i| match self.byte_order {
            ByteOrder::Intel => self.start_bit + i,
            ByteOrder::Motorola => {
                let msb = (self.start_bit / 8) * 8 + (7 - self.start_bit % 8);
                motorola_bit(u64::from(msb + i)) as u16
            }
        })
    }

    /// Bytes the signal touches (first, last), for byte-aligned checks.
    pub fn byte_span(&self) -> (usize, usize) {
        let (lo, hi) = self
            .occupied_bits()
            .fold((u16::MAX, 0), |(lo, hi), b| (lo.min(b), hi.max(b)));
        (usize::from(lo / 8), usize::from(hi / 8))
    }
}

/// Linear MSB-first position back to DBC bit numbering.
fn motorola_bit(linear: u64) -> u64 {
    (linear / 8) * 8 + (7 - linear % 8)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn payload(bytes: &[u8]) -> [u8; 64] {
        let mut d = [0u8; 64];
        d[..bytes.len()].copy_from_slice(bytes);
        d
    }

    #[test]
    fn intel_unaligned() {
        // 12 bits from bit 4: byte0 high nibble = low 4 bits, byte1 = high 8.
        let s = SignalLayout::new(4, 12, ByteOrder::Intel, false, 1.0, 0.0, 8).unwrap();
        assert_eq!(s.extract(&payload(&[0xA0, 0xBC])), 0xBCA);
    }

    #[test]
    fn motorola_crosses_bytes() {
        // Start (MSB) at bit 3 of byte 0, 8 bits: byte0 bits 3..0 then
        // byte1 bits 7..4.
        let s = SignalLayout::new(3, 8, ByteOrder::Motorola, false, 1.0, 0.0, 8).unwrap();
        assert_eq!(s.extract(&payload(&[0x0A, 0xB0])), 0xAB);
        let mut d = [0u8; 64];
        s.insert(&mut d, 0x5C);
        assert_eq!(&d[..2], &[0x05, 0xC0]);
    }

    #[test]
    fn signed_and_scaled() {
        let s = SignalLayout::new(0, 16, ByteOrder::Intel, true, 0.1, 0.0, 8).unwrap();
        // 0xFF9C = -100 -> -10.0
        assert!((s.physical(s.extract(&payload(&[0x9C, 0xFF]))) + 10.0).abs() < 1e-12);
        assert_eq!(s.raw_range(), (-32768, 32767));
    }

    #[test]
    fn too_wide_is_refused() {
        assert!(SignalLayout::new(60, 8, ByteOrder::Intel, false, 1.0, 0.0, 8).is_err());
        // Motorola MSB at bit 7 of byte 7, 16 bits: needs byte 8.
        assert!(SignalLayout::new(63, 16, ByteOrder::Motorola, false, 1.0, 0.0, 8).is_err());
        assert!(SignalLayout::new(63, 8, ByteOrder::Motorola, false, 1.0, 0.0, 8).is_ok());
        assert!(SignalLayout::new(504, 8, ByteOrder::Intel, false, 1.0, 0.0, 64).is_ok());
        let s = SignalLayout::new(448, 64, ByteOrder::Intel, false, 1.0, 0.0, 64).unwrap();
        let mut d = [0u8; 64];
        s.insert(&mut d, 0x0102_0304_0506_0708);
        assert_eq!(s.extract(&d), 0x0102_0304_0506_0708);
        assert_eq!(d[56], 0x08);
    }
}
