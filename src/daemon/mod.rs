//! The `run` daemon: a thin tokio loop around [`DaemonState`].
//!
//! The loop ([`run()`]) waits in one `select!` for a signal, the cycle and
//! summary deadlines, a frame (when a sync message starts cycles) and the
//! bus's reopen time; it turns what happened into [`Event`]s for the state
//! and carries out the [`Action`]s the state returns: frames to send, a
//! frame to draw, notifications for systemd, log lines, the bus to open or
//! close. The state ([`state`]) decides everything and does no I/O, so the
//! back-off, the reload and the watchdog are tested on a paused clock with
//! an in-memory [`Bus`](crate::bus::Bus). The bus is allowed to vanish: an
//! interface that goes down or is deleted is reopened with back-off while
//! the cycle goes on reporting the inputs as timed out. With a state
//! directory ([`run_with_profiles`], what `run` uses) the trailer's
//! profile is read at the start and the learned one written back
//! ([`trailers`]); the store is the loop's, reached through actions.

pub mod health;
pub mod notify;
pub mod pacer;
pub mod report;
mod run;
pub mod signals;
pub mod state;
pub mod trailers;

pub use health::{
    Health, HealthEncoder, LATENCY_EDGES_US, LatencyStats, MemoryUsage, ProcessUsage,
    TrailerEncoder, cpu_ns_from_stat, cpu_percent, learn_state_code, process_cpu_ns,
    sensor_fault_code,
};
pub use notify::{Notice, Notifier, Systemd};
pub use pacer::FramePacer;
pub use report::{Report, Summary, TrailerSummary};
pub use run::{Io, MAX_FRAMES_PER_READ, run, run_with_profiles};
pub use signals::{Signal, SignalSource, UnixSignals};
pub use state::{Action, DaemonState, Deadlines, Event, Outgoing, Setup};
pub use trailers::{ProfileOptions, ProfileReport, StateDir, Trailers, WriteOutcome};

use std::path::PathBuf;

/// What the daemon needs besides its configuration and its I/O.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// The configuration file, read again on SIGHUP.
    pub config_path: PathBuf,
    /// A DBC overriding the config's `can.dbc`.
    pub dbc_override: Option<PathBuf>,
}

/// Why the daemon could not start, or a reload was refused (once running,
/// it does not stop for bad input or a vanished bus).
#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    #[error(transparent)]
    Pipeline(#[from] crate::config::PipelineError),
}
