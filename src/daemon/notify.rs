//! What the daemon tells its service manager: ready, reloading, alive,
//! stopping. systemd's notify socket live (`NOTIFY_SOCKET`,
//! `WATCHDOG_USEC`), a recorder in the tests.

/// A notification to the service manager.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Notice {
    /// `READY=1`: started, or done reloading.
    Ready,
    /// `RELOADING=1`: a SIGHUP is being handled.
    Reloading,
    /// `WATCHDOG=1`: the cycle is running.
    Watchdog,
    /// `STOPPING=1`.
    Stopping,
}

impl Notice {
    /// The line sent on the notify socket.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Ready => "READY=1",
            Self::Reloading => "RELOADING=1",
            Self::Watchdog => "WATCHDOG=1",
            Self::Stopping => "STOPPING=1",
        }
    }
}

/// The service manager the daemon reports to.
pub trait Notifier {
    fn notify(&mut self, notice: Notice);
    /// The watchdog period the manager expects pings within (`None`: no
    /// watchdog). The daemon pings every half period.
    fn watchdog_period(&self) -> Option<std::time::Duration>;
}

/// systemd, through `NOTIFY_SOCKET` (nothing happens without one).
#[derive(Debug, Clone, Copy, Default)]
pub struct Systemd;

impl Notifier for Systemd {
    fn notify(&mut self, notice: Notice) {
        let state = match notice {
            Notice::Ready => sd_notify::NotifyState::Ready,
            Notice::Reloading => sd_notify::NotifyState::Reloading,
            Notice::Watchdog => sd_notify::NotifyState::Watchdog,
            Notice::Stopping => sd_notify::NotifyState::Stopping,
        };
        // Not under a service manager, or it went away: nothing to tell.
        let _ = sd_notify::notify(&[state]);
    }

    /// `WATCHDOG_USEC`, when `WATCHDOG_PID` (if set) is this process.
    fn watchdog_period(&self) -> Option<std::time::Duration> {
        sd_notify::watchdog_enabled()
    }
}
