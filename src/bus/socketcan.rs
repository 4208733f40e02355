//! Conversions between [`CanFrame`] and the socketcan crate's frame types,
//! for the daemon's socket shell. Nothing else in the library touches
//! socketcan types.

use crate::can::frame::{CanFrame, FrameKind, MAX_EXTENDED_ID};
use socketcan::frame::{CanAnyFrame, CanDataFrame, CanErrorFrame, CanFdFrame, CanRemoteFrame};
use socketcan::{EmbeddedFrame, ExtendedId, Frame, Id, StandardId};

/// A frame socketcan cannot represent.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SocketFrameError {
    #[error("id 0x{0:X} is not a valid CAN id")]
    BadId(u32),
    #[error("{kind} frame cannot carry {len} bytes")]
    BadLength { kind: &'static str, len: u8 },
    #[error("a CAN FD frame cannot be sent as a classical CAN frame")]
    FdOnClassical,
}

fn socket_id(frame: &CanFrame) -> Result<Id, SocketFrameError> {
    if frame.extended {
        ExtendedId::new(frame.id).map(Id::Extended)
    } else {
        u16::try_from(frame.id)
            .ok()
            .and_then(StandardId::new)
            .map(Id::Standard)
    }
    .ok_or(SocketFrameError::BadId(frame.id))
}

fn from_parts(id: u32, extended: bool, kind: FrameKind, payload: &[u8]) -> CanFrame {
    let mut data = [0u8; 64];
    let len = payload.len().min(64);
    data[..len].copy_from_slice(&payload[..len]);
    CanFrame {
        id,
        extended,
        kind,
        len: len as u8,
        data,
    }
}

impl From<&CanAnyFrame> for CanFrame {
    fn from(frame: &CanAnyFrame) -> Self {
        match frame {
            CanAnyFrame::Normal(f) => {
                from_parts(f.raw_id(), f.is_extended(), FrameKind::Classical, f.data())
            }
            CanAnyFrame::Remote(f) => {
                let mut out = from_parts(f.raw_id(), f.is_extended(), FrameKind::Remote, &[]);
                out.len = f.dlc().min(8) as u8;
                out
            }
            CanAnyFrame::Error(f) => {
                let mut details = [0u8; 8];
                let n = f.data().len().min(8);
                details[..n].copy_from_slice(&f.data()[..n]);
                CanFrame::error(f.error_bits() & MAX_EXTENDED_ID, &details)
            }
            CanAnyFrame::Fd(f) => from_parts(
                f.raw_id(),
                f.is_extended(),
                FrameKind::Fd {
                    brs: f.is_brs(),
                    esi: f.is_esi(),
                },
                f.data(),
            ),
        }
    }
}

impl From<CanAnyFrame> for CanFrame {
    fn from(frame: CanAnyFrame) -> Self {
        Self::from(&frame)
    }
}

impl From<&socketcan::CanFrame> for CanFrame {
    fn from(frame: &socketcan::CanFrame) -> Self {
        let any: CanAnyFrame = (*frame).into();
        Self::from(&any)
    }
}

impl From<&CanFdFrame> for CanFrame {
    fn from(frame: &CanFdFrame) -> Self {
        Self::from(&CanAnyFrame::Fd(*frame))
    }
}

impl TryFrom<&CanFrame> for CanAnyFrame {
    type Error = SocketFrameError;

    fn try_from(frame: &CanFrame) -> Result<Self, SocketFrameError> {
        match frame.kind {
            FrameKind::Error => CanErrorFrame::new_error(frame.id, &frame.data[..8])
                .map(CanAnyFrame::Error)
                .map_err(|_| SocketFrameError::BadLength {
                    kind: "error",
                    len: frame.len,
                }),
            FrameKind::Classical => CanDataFrame::new(socket_id(frame)?, frame.payload())
                .map(CanAnyFrame::Normal)
                .ok_or(SocketFrameError::BadLength {
                    kind: "classical",
                    len: frame.len,
                }),
            FrameKind::Remote => {
                CanRemoteFrame::new_remote(socket_id(frame)?, usize::from(frame.len))
                    .map(CanAnyFrame::Remote)
                    .ok_or(SocketFrameError::BadLength {
                        kind: "remote",
                        len: frame.len,
                    })
            }
            FrameKind::Fd { brs, esi } => {
                if !CanFdFrame::is_valid_data_len(usize::from(frame.len)) {
                    return Err(SocketFrameError::BadLength {
                        kind: "CAN FD",
                        len: frame.len,
                    });
                }
                let mut fd = CanFdFrame::new(socket_id(frame)?, frame.payload()).ok_or(
                    SocketFrameError::BadLength {
                        kind: "CAN FD",
                        len: frame.len,
                    },
                )?;
                fd.set_brs(brs);
                fd.set_esi(esi);
                Ok(CanAnyFrame::Fd(fd))
            }
        }
    }
}

impl TryFrom<&CanFrame> for socketcan::CanFrame {
    type Error = SocketFrameError;

    fn try_from(frame: &CanFrame) -> Result<Self, SocketFrameError> {
        match CanAnyFrame::try_from(frame)? {
            CanAnyFrame::Normal(f) => Ok(f.into()),
            CanAnyFrame::Remote(f) => Ok(f.into()),
            CanAnyFrame::Error(f) => Ok(f.into()),
            CanAnyFrame::Fd(_) => Err(SocketFrameError::FdOnClassical),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_every_kind() {
        let frames = [
            CanFrame::classical(0x123, false, &[1, 2, 3]).unwrap(),
            CanFrame::classical(0x18FF2A42, true, &[9; 8]).unwrap(),
            CanFrame::remote(0x7FF, false, 4).unwrap(),
            CanFrame::new(
                0x3C0,
                false,
                FrameKind::Fd {
                    brs: true,
                    esi: false,
                },
                &[0xAB; 16],
            )
            .unwrap(),
            CanFrame::error(0x4, &[0, 8, 0, 0, 0, 0, 0, 0]),
        ];
        for frame in frames {
            let any = CanAnyFrame::try_from(&frame).unwrap();
            assert_eq!(CanFrame::from(&any), frame, "{any:?}");
        }
    }

    #[test]
    fn refuses_what_the_bus_cannot_carry() {
        let odd_fd = CanFrame::fd(0x100, false, &[0; 13]).unwrap();
        assert!(CanAnyFrame::try_from(&odd_fd).is_err());
        let fd = CanFrame::fd(0x100, false, &[0; 12]).unwrap();
        assert_eq!(
            socketcan::CanFrame::try_from(&fd),
            Err(SocketFrameError::FdOnClassical)
        );
    }
}
