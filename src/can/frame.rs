//! The frame every source yields: a live SocketCAN bus (through
//! [`crate::bus::socketcan`]), a candump log ([`crate::logs::candump`]) and the simulator.
//! Plain data with no socket types, so the decoder, the tests and the fuzzers
//! never need a bus.

/// SocketCAN's flag for error frames in the id word (`CAN_ERR_FLAG`).
pub const CAN_ERR_FLAG: u32 = 0x2000_0000;
/// Largest standard (11-bit) id.
pub const MAX_STANDARD_ID: u32 = 0x7FF;
/// Largest extended (29-bit) id.
pub const MAX_EXTENDED_ID: u32 = 0x1FFF_FFFF;

/// What kind of frame it is; the payload's meaning depends on it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FrameKind {
    /// Classical CAN 2.0 data frame, 0..=8 bytes.
    Classical,
    /// CAN FD data frame, 0..=64 bytes. `brs`: the data phase used the fast
    /// bit rate; `esi`: the sender was error passive.
    Fd { brs: bool, esi: bool },
    /// Remote transmission request: `len` is the requested length, no data.
    Remote,
    /// Error frame reported by the controller: `id` holds the error class
    /// bits (`CAN_ERR_*` without [`CAN_ERR_FLAG`]), `data` the details.
    Error,
}

/// One CAN frame. `data[len..]` is always zero, so frames compare and hash
/// by content.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct CanFrame {
    /// 11- or 29-bit identifier (for error frames: the error class bits).
    pub id: u32,
    /// 29-bit identifier format.
    pub extended: bool,
    pub kind: FrameKind,
    /// Payload length in bytes (requested length for remote frames).
    pub len: u8,
    pub data: [u8; 64],
}

/// Why a frame could not be built.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    #[error("id 0x{id:X} does not fit {bits} bits")]
    IdTooLarge { id: u32, bits: u8 },
    #[error("{len} data bytes: at most {max} for this frame kind")]
    TooLong { len: usize, max: usize },
}

impl CanFrame {
    /// A data frame: classical when `fd` is `None`, else CAN FD with the flags.
    pub fn new(
        id: u32,
        extended: bool,
        kind: FrameKind,
        payload: &[u8],
    ) -> Result<Self, FrameError> {
        let (max_id, bits) = if extended {
            (MAX_EXTENDED_ID, 29)
        } else {
            (MAX_STANDARD_ID, 11)
        };
        if kind != FrameKind::Error && id > max_id {
            return Err(FrameError::IdTooLarge { id, bits });
        }
        let max = match kind {
            FrameKind::Fd { .. } => 64,
            FrameKind::Classical | FrameKind::Error => 8,
            FrameKind::Remote => 0,
        };
        if payload.len() > max {
            return Err(FrameError::TooLong {
                len: payload.len(),
                max,
            });
        }
        let mut data = [0u8; 64];
        data[..payload.len()].copy_from_slice(payload);
        Ok(Self {
            id,
            extended,
            kind,
            // Bounded by `max` above.
            len: payload.len() as u8,
            data,
        })
    }

    /// A classical data frame.
    pub fn classical(id: u32, extended: bool, payload: &[u8]) -> Result<Self, FrameError> {
        Self::new(id, extended, FrameKind::Classical, payload)
    }

    /// A CAN FD data frame without BRS/ESI.
    pub fn fd(id: u32, extended: bool, payload: &[u8]) -> Result<Self, FrameError> {
        Self::new(
            id,
            extended,
            FrameKind::Fd {
                brs: false,
                esi: false,
            },
            payload,
        )
    }

    /// A remote request for `len` (0..=8) bytes.
    pub fn remote(id: u32, extended: bool, len: u8) -> Result<Self, FrameError> {
        let mut frame = Self::new(id, extended, FrameKind::Remote, &[])?;
        if len > 8 {
            return Err(FrameError::TooLong {
                len: usize::from(len),
                max: 8,
            });
        }
        frame.len = len;
        Ok(frame)
    }

    /// An error frame with class bits `error_class` (without [`CAN_ERR_FLAG`]).
    pub fn error(error_class: u32, details: &[u8; 8]) -> Self {
        let mut data = [0u8; 64];
        data[..8].copy_from_slice(details);
        Self {
            id: error_class & MAX_EXTENDED_ID,
            extended: true,
            kind: FrameKind::Error,
            len: 8,
            data,
        }
    }

    /// The payload (empty for remote frames).
    pub fn payload(&self) -> &[u8] {
        match self.kind {
            FrameKind::Remote => &[],
            _ => &self.data[..usize::from(self.len.min(64))],
        }
    }

    pub fn is_fd(&self) -> bool {
        matches!(self.kind, FrameKind::Fd { .. })
    }

    /// Lookup key combining id and format, as the decoder indexes messages
    /// (bit 31 set for extended ids, like DBC files write them).
    pub fn key(&self) -> u32 {
        message_key(self.id, self.extended)
    }
}

/// `id` with bit 31 set for extended ids: the DBC convention, and the key
/// the decoder uses.
pub const fn message_key(id: u32, extended: bool) -> u32 {
    if extended { id | 0x8000_0000 } else { id }
}

impl std::fmt::Debug for CanFrame {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "CanFrame {{ id: 0x{:X}{}, {:?}, len: {}, data: ",
            self.id,
            if self.extended { " (ext)" } else { "" },
            self.kind,
            self.len
        )?;
        for b in self.payload() {
            write!(f, "{b:02X}")?;
        }
        write!(f, " }}")
    }
}

/// A frame with the time it was received (or recorded, or simulated), in
/// nanoseconds of whatever clock the source uses; the decoder only compares
/// timestamps with each other and with the `now_ns` it is given.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct TimedFrame {
    pub timestamp_ns: i64,
    pub frame: CanFrame,
}
