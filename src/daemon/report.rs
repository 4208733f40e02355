//! The daemon's log lines: what the state reports ([`Report`]), written to
//! the journal by [`Report::log`]. The vcan harness and the deploy check
//! read these lines (the messages and the summary's `name=value` fields),
//! so their wording lives here, once.

use crate::can::decoder::{ERROR_CLASSES, MessageCounters};
use crate::core::learn::LearnState;
use crate::core::monitor::SensorFault;
use crate::core::trailer::TrailerTracker;
use std::path::PathBuf;
use tracing::{info, warn};

/// One thing worth a log line.
#[derive(Debug, Clone, PartialEq)]
pub enum Report {
    Starting {
        config: PathBuf,
        iface: String,
        cycle_hz: f64,
        sync_message: Option<String>,
    },
    BusOpen {
        iface: String,
    },
    OpenFailed {
        iface: String,
        error: String,
        retry_in_ms: u64,
    },
    ReadFailed {
        iface: String,
        error: String,
    },
    /// A send said the interface is gone, or a read failed: reopening.
    BusLost {
        iface: String,
    },
    /// The `count`-th failed advisory send (logged at powers of two).
    SendFailed {
        error: String,
        count: u64,
    },
    Unsendable {
        error: String,
    },
    HealthSendFailed {
        error: String,
    },
    /// The `count`-th failed `daemon.trailer_message` send in a row
    /// (logged at powers of two).
    TrailerSendFailed {
        error: String,
        count: u64,
    },
    /// A new configuration is in force; `began_ns` (the daemon's clock)
    /// is when the SIGHUP was taken up, so the line says how long it took.
    Reloaded {
        config: PathBuf,
        began_ns: i64,
    },
    ReloadRefused {
        error: String,
    },
    DisplayKeptOldRig {
        error: String,
    },
    DumpRequested,
    NoDisplayToDump,
    Stopping {
        signal: &'static str,
    },
    Stopped {
        cycles: u64,
        sent: u64,
    },
    Summary(Box<Summary>),
    /// The trailer profiles: the state directory, the trailer chosen, a
    /// profile read, refused or written.
    Profile(super::trailers::ProfileReport),
}

/// The periodic summary: rates and counts of one interval, the cycle and
/// latency percentiles, CPU and memory, and the messages with errors.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    pub frames_per_s: f64,
    pub ignored: u64,
    pub rejected: u64,
    pub error_frames: u64,
    pub cycles: u64,
    pub sent: u64,
    pub send_errors: u64,
    pub reopen_attempts: u64,
    pub cycle_p50_us: u64,
    pub cycle_p99_us: u64,
    pub latency_p50_us: u64,
    pub latency_p99_us: u64,
    pub latency_max_us: u64,
    pub latency_hist: String,
    pub cpu_percent: Option<f64>,
    pub rss_kib: u64,
    pub peak_rss_kib: u64,
    pub bus_online: bool,
    /// The messages whose frames were not all accepted, or that timed out.
    pub message_errors: Vec<(String, MessageCounters)>,
    /// Error frames by class ([`ERROR_CLASSES`] order).
    pub bus_error_frames: u64,
    pub bus_error_classes: [u64; ERROR_CLASSES.len()],
    /// The trailer tracker's view (`None` without one).
    pub trailer: Option<TrailerSummary>,
}

/// The trailer tracker's view, as the summary line and
/// `daemon.trailer_message` report it: the learning state and the values
/// in use, the sensor fault if any, and the prediction errors since start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrailerSummary {
    pub learn_state: LearnState,
    /// `learning.enabled`, `learning.monitor`.
    pub learning: bool,
    pub monitoring: bool,
    /// `L_T` in use and the estimate's σ of it.
    pub length_m: f64,
    pub length_sigma_m: f64,
    /// `L_H` in use.
    pub hitch_offset_m: f64,
    pub sensor_offset_deg: f64,
    pub learned_in_use: bool,
    pub sensor_fault: Option<SensorFault>,
    /// Predictions scored since start, and their absolute errors' p50/p95
    /// (0 while none is).
    pub scored: u64,
    pub error_p50_deg: f64,
    pub error_p95_deg: f64,
}

impl TrailerSummary {
    pub fn of(t: &TrailerTracker) -> Self {
        let e = t.estimate();
        let used = t.in_use();
        let scores = t.scores().all;
        let params = t.params();
        Self {
            learn_state: e.state,
            learning: params.learning,
            monitoring: params.monitoring,
            length_m: used.trailer_length_m,
            length_sigma_m: e.length_sigma_m(),
            hitch_offset_m: used.hitch_offset_m,
            sensor_offset_deg: used.sensor_offset_rad.to_degrees(),
            learned_in_use: used.learned,
            sensor_fault: t.fault(),
            scored: scores.scored,
            error_p50_deg: scores.p50_rad.to_degrees(),
            error_p95_deg: scores.p95_rad.to_degrees(),
        }
    }
}

impl Report {
    /// Writes the line; `now_ns` is the daemon's clock, for durations.
    pub fn log(&self, now_ns: i64) {
        match self {
            Self::Starting {
                config,
                iface,
                cycle_hz,
                sync_message,
            } => {
                info!(config = %config.display(), iface = %iface, cycle_hz, sync_message = sync_message.as_deref().unwrap_or("-"), "trailer-advisor starting");
            }
            Self::BusOpen { iface } => info!(iface = %iface, "CAN socket open"),
            Self::OpenFailed {
                iface,
                error,
                retry_in_ms,
            } => {
                warn!(iface = %iface, error = %error, retry_in_ms, "cannot open CAN socket; retrying");
            }
            Self::ReadFailed { iface, error } => {
                warn!(iface = %iface, error = %error, "CAN read failed; reopening");
            }
            Self::BusLost { iface } => {
                warn!(iface = %iface, "CAN interface gone or failing; reopening");
            }
            Self::SendFailed { error, count } => {
                warn!(error = %error, count, "cannot send TRAILER_ADVISORY");
            }
            Self::Unsendable { error } => {
                warn!(error = %error, "TRAILER_ADVISORY does not fit a SocketCAN frame");
            }
            Self::HealthSendFailed { error } => {
                warn!(error = %error, "cannot send the health message");
            }
            Self::TrailerSendFailed { error, count } => {
                warn!(error = %error, count, "cannot send the trailer message");
            }
            Self::Reloaded { config, began_ns } => {
                let took_us = u64::try_from(now_ns.saturating_sub(*began_ns) / 1000).unwrap_or(0);
                info!(config = %config.display(), took_us, "configuration reloaded");
            }
            Self::ReloadRefused { error } => {
                warn!(error = %error, "SIGHUP: new configuration refused; keeping the old one");
            }
            Self::DisplayKeptOldRig { error } => {
                warn!(error = %error, "SIGHUP: the display keeps drawing the old rig");
            }
            Self::DumpRequested => info!("SIGUSR1: PNG dump requested"),
            Self::NoDisplayToDump => warn!("SIGUSR1: no display configured, nothing to dump"),
            Self::Stopping { signal } => info!("{signal}: stopping"),
            Self::Stopped { cycles, sent } => info!(cycles, sent, "stopped"),
            Self::Summary(summary) => summary.log(),
            Self::Profile(report) => report.log(),
        }
    }
}

impl Summary {
    fn log(&self) {
        info!(
            frames_per_s = format!("{:.1}", self.frames_per_s),
            ignored = self.ignored,
            rejected = self.rejected,
            error_frames = self.error_frames,
            cycles = self.cycles,
            sent = self.sent,
            send_errors = self.send_errors,
            reopen_attempts = self.reopen_attempts,
            cycle_p50_us = self.cycle_p50_us,
            cycle_p99_us = self.cycle_p99_us,
            latency_p50_us = self.latency_p50_us,
            latency_p99_us = self.latency_p99_us,
            latency_max_us = self.latency_max_us,
            latency_hist = %self.latency_hist,
            cpu_percent = self
                .cpu_percent
                .map_or_else(|| "unknown".to_owned(), |c| format!("{c:.2}")),
            rss_kib = self.rss_kib,
            peak_rss_kib = self.peak_rss_kib,
            bus_online = self.bus_online,
            learn_state = self.trailer.as_ref().map_or("-", |t| t.learn_state.name()),
            trailer_length_m = self.trailer.as_ref().map_or_else(|| "-".to_owned(), |t| format!("{:.3}", t.length_m)),
            trailer_length_sigma_m = self.trailer.as_ref().map_or_else(|| "-".to_owned(), |t| format!("{:.3}", t.length_sigma_m)),
            trailer_hitch_offset_m = self.trailer.as_ref().map_or_else(|| "-".to_owned(), |t| format!("{:.3}", t.hitch_offset_m)),
            sensor_offset_deg = self.trailer.as_ref().map_or_else(|| "-".to_owned(), |t| format!("{:.3}", t.sensor_offset_deg)),
            learned_in_use = self.trailer.as_ref().is_some_and(|t| t.learned_in_use),
            sensor_fault = self.trailer.as_ref().and_then(|t| t.sensor_fault).map_or("none", |f| f.name()),
            predictions_scored = self.trailer.as_ref().map_or(0, |t| t.scored),
            pred_err_p50_deg = self.trailer.as_ref().map_or_else(|| "-".to_owned(), |t| format!("{:.3}", t.error_p50_deg)),
            pred_err_p95_deg = self.trailer.as_ref().map_or_else(|| "-".to_owned(), |t| format!("{:.3}", t.error_p95_deg)),
            "summary"
        );
        for (name, c) in &self.message_errors {
            info!(
                message = name.as_str(),
                frames = c.frames,
                accepted = c.accepted,
                crc = c.crc_mismatch,
                counter = c.counter_jump,
                sna = c.sna,
                out_of_range = c.out_of_range,
                implausible = c.implausible_rate,
                timeouts = c.timeouts,
                bad_frame = c.bad_frame,
                "message errors"
            );
        }
        if self.bus_error_frames > 0 {
            info!(error_frames = self.bus_error_frames, classes = ?self.bus_error_classes, "bus error frames by class");
        }
    }
}
