//! The signals the daemon answers, as a stream the loop waits on: the
//! process's own (SIGHUP, SIGUSR1, SIGTERM, SIGINT) live, a channel in the
//! tests.

use std::future::Future;
use tokio::signal::unix::{SignalKind, signal};

/// A signal the daemon acts on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Signal {
    /// SIGHUP: reload the configuration.
    Hangup,
    /// SIGUSR1: dump the next frame as a PNG.
    User1,
    /// SIGTERM: stop.
    Terminate,
    /// SIGINT: stop.
    Interrupt,
}

impl Signal {
    pub fn name(self) -> &'static str {
        match self {
            Self::Hangup => "SIGHUP",
            Self::User1 => "SIGUSR1",
            Self::Terminate => "SIGTERM",
            Self::Interrupt => "SIGINT",
        }
    }
}

/// Where the daemon's signals come from. `recv` must be cancel-safe (the
/// loop waits for it in a `select!`); `None` means no more will come.
pub trait SignalSource {
    fn recv(&mut self) -> impl Future<Output = Option<Signal>>;
}

/// The process's signals, with tokio's handlers installed.
#[derive(Debug)]
pub struct UnixSignals {
    hangup: tokio::signal::unix::Signal,
    user1: tokio::signal::unix::Signal,
    terminate: tokio::signal::unix::Signal,
    interrupt: tokio::signal::unix::Signal,
}

impl UnixSignals {
    /// Installs the handlers (inside a tokio runtime).
    pub fn install() -> std::io::Result<Self> {
        Ok(Self {
            hangup: signal(SignalKind::hangup())?,
            user1: signal(SignalKind::user_defined1())?,
            terminate: signal(SignalKind::terminate())?,
            interrupt: signal(SignalKind::interrupt())?,
        })
    }
}

impl SignalSource for UnixSignals {
    async fn recv(&mut self) -> Option<Signal> {
        tokio::select! {
            Some(()) = self.hangup.recv() => Some(Signal::Hangup),
            Some(()) = self.user1.recv() => Some(Signal::User1),
            Some(()) = self.terminate.recv() => Some(Signal::Terminate),
            Some(()) = self.interrupt.recv() => Some(Signal::Interrupt),
            else => None,
        }
    }
}

impl SignalSource for tokio::sync::mpsc::UnboundedReceiver<Signal> {
    async fn recv(&mut self) -> Option<Signal> {
        tokio::sync::mpsc::UnboundedReceiver::recv(self).await
    }
}

impl SignalSource for tokio::sync::mpsc::Receiver<Signal> {
    async fn recv(&mut self) -> Option<Signal> {
        tokio::sync::mpsc::Receiver::recv(self).await
    }
}
