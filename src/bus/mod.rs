//! The CAN bus as the daemon sees it: a [`Bus`] it opens with the ids it
//! wants, receives timestamped frames from and sends frames to, and a
//! [`Clock`] the frames are stamped on. [`SocketCanBus`] is the live one;
//! the tests and the live-budget benchmark bring their own. Nothing outside
//! this module touches socketcan types.

pub mod socketcan;

pub use self::socketcan::{SocketCanBus, SocketFrameError};

use crate::can::{CanFrame, TimedFrame};
use std::future::Future;

/// The daemon's monotonic clock: nanoseconds since it started. Frames are
/// stamped on it, the cycle runs on it, and the loop sleeps until its
/// deadlines on it.
pub trait Clock {
    fn now_ns(&self) -> i64;
    /// The tokio instant at which this clock reads `ns`, to sleep until.
    fn instant_at(&self, ns: i64) -> tokio::time::Instant;
}

/// The clock of tokio's timer: the monotonic clock on a live runtime, the
/// paused, auto-advancing clock in `#[tokio::test(start_paused = true)]`.
#[derive(Debug, Clone, Copy)]
pub struct TokioClock {
    origin: tokio::time::Instant,
}

impl TokioClock {
    /// A clock that reads 0 now.
    pub fn start() -> Self {
        Self {
            origin: tokio::time::Instant::now(),
        }
    }
}

impl Clock for TokioClock {
    fn now_ns(&self) -> i64 {
        i64::try_from(self.origin.elapsed().as_nanos()).unwrap_or(i64::MAX)
    }

    fn instant_at(&self, ns: i64) -> tokio::time::Instant {
        self.origin + std::time::Duration::from_nanos(u64::try_from(ns).unwrap_or(0))
    }
}

/// One id the daemon wants delivered (a kernel filter on SocketCAN).
/// Error frames are delivered whatever the filters.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BusFilter {
    pub id: u32,
    pub extended: bool,
}

/// Why a frame was not sent.
#[derive(Debug, thiserror::Error)]
pub enum SendError {
    /// The bus cannot carry this frame (an FD frame on a classical bus, a
    /// length the bus has no code for).
    #[error("{0}")]
    Unsendable(String),
    /// The interface is gone: the bus must be reopened by name.
    #[error("{0}")]
    Gone(std::io::Error),
    /// Any other failure (a full queue, a bus-off controller).
    #[error("{0}")]
    Failed(std::io::Error),
}

/// A CAN bus the daemon reads and writes. `recv` must be cancel-safe: the
/// daemon waits for it in a `select!` beside its timers and signals.
pub trait Bus {
    /// The interface name, for the log.
    fn name(&self) -> &str;
    /// Opens (or reopens, after [`Bus::close`]) the bus, delivering the ids
    /// in `accept` and error frames.
    fn open(&mut self, accept: &[BusFilter]) -> std::io::Result<()>;
    /// Closes the bus; the daemon opens it again later.
    fn close(&mut self);
    /// Waits for the next frame, stamped on the daemon's [`Clock`] with
    /// the time it arrived. Never ready while the bus is closed.
    fn recv(&mut self) -> impl Future<Output = std::io::Result<TimedFrame>>;
    /// The next frame already queued, without waiting (`None` when the
    /// queue is empty or the bus closed).
    fn try_recv(&mut self) -> std::io::Result<Option<TimedFrame>>;
    /// Sends one frame without waiting for room (a full queue is an error).
    fn send(&mut self, frame: &CanFrame) -> impl Future<Output = Result<(), SendError>>;
}
