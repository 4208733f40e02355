//! The live bus: a CAN FD socket on a SocketCAN interface in tokio's
//! reactor ([`SocketCanBus`]), and the conversions between [`CanFrame`] and
//! the socketcan crate's frame types. Nothing else in the library touches
//! socketcan types.

use super::{Bus, BusFilter, Clock, SendError};
use crate::can::TimedFrame;
use crate::can::frame::{CanFrame, FrameKind, MAX_EXTENDED_ID};
use socketcan::frame::{CanAnyFrame, CanDataFrame, CanErrorFrame, CanFdFrame, CanRemoteFrame};
use socketcan::{
    CanFilter, EmbeddedFrame, ExtendedId, Frame, Id, Socket, SocketOptions, StandardId,
};
use std::future::Future;
use std::time::{Duration, SystemTime};
use tokio::io::unix::AsyncFd;

/// A SocketCAN interface, opened by name: a non-blocking CAN FD socket in
/// tokio's reactor, so the daemon can both wait for frames and read what is
/// queued without waiting. Frames keep the kernel's receive time
/// (`SO_TIMESTAMPNS`), moved onto the daemon's clock.
#[derive(Debug)]
pub struct SocketCanBus<C> {
    iface: String,
    clock: C,
    socket: Option<AsyncFd<socketcan::CanFdSocket>>,
}

impl<C: Clock> SocketCanBus<C> {
    /// The bus on `iface`, closed until [`Bus::open`].
    pub fn new(iface: impl Into<String>, clock: C) -> Self {
        Self {
            iface: iface.into(),
            clock,
            socket: None,
        }
    }

    fn stamp(&self, frame: &CanAnyFrame, received: SystemTime) -> TimedFrame {
        TimedFrame {
            timestamp_ns: monotonic_receive_ns(received, &|| self.clock.now_ns()),
            frame: CanFrame::from(frame),
        }
    }
}

impl<C: Clock> Bus for SocketCanBus<C> {
    fn name(&self) -> &str {
        &self.iface
    }

    fn open(&mut self, accept: &[BusFilter]) -> std::io::Result<()> {
        self.socket = None;
        self.socket = Some(open_socket(&self.iface, accept)?);
        Ok(())
    }

    fn close(&mut self) {
        self.socket = None;
    }

    async fn recv(&mut self) -> std::io::Result<TimedFrame> {
        let Some(socket) = self.socket.as_ref() else {
            return std::future::pending().await;
        };
        loop {
            let mut guard = socket.readable().await?;
            // `try_io` clears the readiness when the read would block, so
            // the next wait sleeps until the kernel queues a frame.
            if let Ok(read) = guard.try_io(|s| s.get_ref().read_frame_with_timestamp()) {
                let (frame, received) = read?;
                return Ok(self.stamp(&frame, received));
            }
        }
    }

    fn try_recv(&mut self) -> std::io::Result<Option<TimedFrame>> {
        let Some(socket) = self.socket.as_ref() else {
            return Ok(None);
        };
        match socket.get_ref().read_frame_with_timestamp() {
            Ok((frame, received)) => Ok(Some(self.stamp(&frame, received))),
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => Ok(None),
            Err(e) => Err(e),
        }
    }

    fn send(&mut self, frame: &CanFrame) -> impl Future<Output = Result<(), SendError>> {
        let sent = match (&self.socket, CanAnyFrame::try_from(frame)) {
            (_, Err(e)) => Err(SendError::Unsendable(e.to_string())),
            (None, Ok(_)) => Err(SendError::Failed(std::io::ErrorKind::NotConnected.into())),
            (Some(socket), Ok(any)) => socket.get_ref().write_frame(&any).map_err(|e| {
                // A deleted interface: the socket stays bound to its old
                // index and its read side never wakes with the error, so
                // only the send tells.
                if matches!(e.raw_os_error(), Some(libc::ENODEV | libc::ENXIO)) {
                    SendError::Gone(e)
                } else {
                    SendError::Failed(e)
                }
            }),
        };
        std::future::ready(sent)
    }
}

/// Kernel filters: the mapped ids only (error frames are enabled apart).
fn filters(accept: &[BusFilter]) -> Vec<CanFilter> {
    const EFF_FLAG: u32 = 0x8000_0000;
    const EFF_MASK: u32 = 0x1FFF_FFFF;
    const SFF_MASK: u32 = 0x7FF;
    accept
        .iter()
        .map(|m| {
            if m.extended {
                CanFilter::new(m.id | EFF_FLAG, EFF_MASK | EFF_FLAG)
            } else {
                CanFilter::new(m.id, SFF_MASK | EFF_FLAG)
            }
        })
        .collect()
}

fn open_socket(
    iface: &str,
    accept: &[BusFilter],
) -> std::io::Result<AsyncFd<socketcan::CanFdSocket>> {
    let socket = socketcan::CanFdSocket::open(iface)?;
    socket.set_nonblocking(true)?;
    socket.set_filters(&filters(accept))?;
    socket.set_error_filter_accept_all()?;
    socket.set_recv_timestamp(true)?;
    // `AsyncFd::new` is deprecated for types that could close or swap their
    // fd while registered; the AsyncFd owns this socket, so its fd stays
    // open and the same for the AsyncFd's whole life (what the `unsafe`
    // `register` asks the caller to promise). socketcan's own tokio socket
    // does the same, but gives no non-blocking read with a timestamp.
    #[allow(deprecated)]
    AsyncFd::new(socket)
}

/// The kernel's receive time of a frame (`SO_TIMESTAMPNS`, wall clock) on
/// the monotonic clock `now_ns` reads. The two clocks are read back to back,
/// and again when the thread was preempted in between, so the time is off by
/// microseconds rather than by a scheduling delay; ages beyond 1 s (a wall
/// clock step) are cut to 1 s.
fn monotonic_receive_ns(received: SystemTime, now_ns: &impl Fn() -> i64) -> i64 {
    let mut best: Option<(i64, i64)> = None;
    for _ in 0..3 {
        let before = now_ns();
        let wall = SystemTime::now();
        let after = now_ns();
        let age = wall
            .duration_since(received)
            .unwrap_or_default()
            .min(Duration::from_secs(1))
            .as_nanos() as i64;
        let spread = after - before;
        let time = before + spread / 2 - age;
        if best.is_none_or(|(s, _)| spread < s) {
            best = Some((spread, time));
        }
        if spread < 100_000 {
            break;
        }
    }
    best.map_or_else(now_ns, |(_, time)| time)
}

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
