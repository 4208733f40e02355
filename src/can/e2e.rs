//! End-to-end protection, AUTOSAR E2E profile 1 style: a CRC-8 over the
//! message's 16-bit data id and the payload, and an alive counter.
//!
//! The CRC covers the data id's low byte, then its high byte, then every
//! payload byte except the one holding the CRC, in order. Two polynomials
//! are offered: CRC-8/SAE-J1850 (0x1D, init 0xFF, xorout 0xFF, check 0x4B)
//! and CRC8H2F (CRC-8/AUTOSAR: 0x2F, init 0xFF, xorout 0xFF, check 0xDF).

use crc::{CRC_8_AUTOSAR, CRC_8_SAE_J1850, Crc};

/// Which check a message carries (config `e2e = ...`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum E2eKind {
    /// Nothing to check.
    None,
    /// Alive counter only.
    Counter,
    /// Alive counter and CRC-8/SAE-J1850.
    #[serde(rename = "crc8_sae_j1850")]
    Crc8SaeJ1850,
    /// Alive counter and CRC8H2F.
    #[serde(rename = "crc8h2f")]
    Crc8H2f,
}

impl E2eKind {
    pub fn has_counter(self) -> bool {
        !matches!(self, E2eKind::None)
    }

    pub fn has_crc(self) -> bool {
        matches!(self, E2eKind::Crc8SaeJ1850 | E2eKind::Crc8H2f)
    }

    pub fn name(self) -> &'static str {
        match self {
            E2eKind::None => "none",
            E2eKind::Counter => "counter",
            E2eKind::Crc8SaeJ1850 => "crc8_sae_j1850",
            E2eKind::Crc8H2f => "crc8h2f",
        }
    }
}

static SAE_J1850: Crc<u8> = Crc::<u8>::new(&CRC_8_SAE_J1850);
static H2F: Crc<u8> = Crc::<u8>::new(&CRC_8_AUTOSAR);

/// The CRC of `payload` with the byte at `crc_byte` left out, for `data_id`.
/// `kind` without a CRC gives 0.
pub fn crc8(kind: E2eKind, data_id: u16, payload: &[u8], crc_byte: usize) -> u8 {
    let algorithm = match kind {
        E2eKind::Crc8SaeJ1850 => &SAE_J1850,
        E2eKind::Crc8H2f => &H2F,
        E2eKind::None | E2eKind::Counter => return 0,
    };
    let mut digest = algorithm.digest();
    digest.update(&data_id.to_le_bytes());
    let split = crc_byte.min(payload.len());
    digest.update(&payload[..split]);
    if split < payload.len() {
        digest.update(&payload[split + 1..]);
    }
    digest.finalize()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn catalogue_check_values() {
        // The check value is the CRC of "123456789"; with data id bytes
        // prepended we test the id handling separately below.
        assert_eq!(SAE_J1850.checksum(b"123456789"), 0x4B);
        assert_eq!(H2F.checksum(b"123456789"), 0xDF);
    }

    #[test]
    fn data_id_low_byte_first_and_crc_byte_skipped() {
        // Data id 0x3231 = bytes "12", then payload "X3456789" with byte 0
        // skipped: the same bytes as the check string.
        let payload = b"X3456789";
        assert_eq!(crc8(E2eKind::Crc8SaeJ1850, 0x3231, payload, 0), 0x4B);
        assert_eq!(crc8(E2eKind::Crc8H2f, 0x3231, payload, 0), 0xDF);
        assert_eq!(crc8(E2eKind::Counter, 0x3231, payload, 0), 0);
    }
}
