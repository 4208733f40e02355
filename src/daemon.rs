//! The `run` daemon: a thin tokio shell around [`Pipeline`].
//!
//! One task, one `select!`: frames from the SocketCAN socket go to the
//! decoder; a fixed-rate timer (monotonic clock) runs the advisory cycle and
//! sends `TRAILER_ADVISORY`; a render timer hands the latest advisory to the
//! display; signals reload (SIGHUP), dump a frame (SIGUSR1) and stop
//! (SIGTERM/SIGINT). The bus is allowed to vanish: an interface that goes
//! down or is deleted is reopened with back-off while the cycle goes on
//! reporting the inputs as timed out.

use crate::advisor::Advisory;
use crate::can::{CanFrame, IngestOutcome, TimedFrame};
use crate::config::Config;
use crate::pipeline::{CycleOutput, Pipeline};
use socketcan::{CanFilter, SocketOptions};
use std::path::PathBuf;
use std::time::{Duration, Instant, SystemTime};
use tokio::signal::unix::{SignalKind, signal};
use tokio::time::MissedTickBehavior;
use tracing::{info, warn};

/// What the daemon needs to start.
#[derive(Debug, Clone)]
pub struct RunOptions {
    pub config_path: PathBuf,
    pub iface: String,
    pub dbc_override: Option<PathBuf>,
}

/// Receives the latest advisory for drawing, at the display rate.
pub trait Display {
    /// Draw the advisory (the renderer keeps its own state).
    fn render(&mut self, latest: &Advisory, status: &[String]);
    /// Write the next frame as a PNG dump (SIGUSR1).
    fn request_dump(&mut self);
    /// Frames per second to call `render` at.
    fn fps(&self) -> f64;
}

/// Why the daemon could not start (once running, it does not stop for
/// bad input or a vanished bus).
#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    #[error(transparent)]
    Pipeline(#[from] crate::pipeline::PipelineError),
    #[error("cannot install signal handlers: {0}")]
    Signals(std::io::Error),
}

/// errno of a send on a socket whose interface was deleted (`ENXIO` from
/// CAN_RAW, `ENODEV` from the device lookup).
const ENXIO: i32 = 6;
const ENODEV: i32 = 19;

/// Counts for the periodic summary.
#[derive(Debug, Clone, Default)]
struct Stats {
    frames: u64,
    ignored: u64,
    rejected: u64,
    error_frames: u64,
    cycles: u64,
    sent: u64,
    send_errors: u64,
    reopen: u64,
    /// Cycle compute+send durations, for the latency percentiles.
    cycle_ns: Vec<u64>,
}

/// Kernel filters: the mapped ids only (plus error frames, enabled apart).
fn filters(pipeline: &Pipeline) -> Vec<CanFilter> {
    const EFF_FLAG: u32 = 0x8000_0000;
    const EFF_MASK: u32 = 0x1FFF_FFFF;
    const SFF_MASK: u32 = 0x7FF;
    pipeline
        .decoder
        .plan()
        .messages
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

fn open_socket(iface: &str, pipeline: &Pipeline) -> std::io::Result<socketcan::tokio::CanFdSocket> {
    let socket = socketcan::tokio::CanFdSocket::open(iface)?;
    socket.set_filters(&filters(pipeline))?;
    socket.set_error_filter_accept_all()?;
    socket.set_recv_timestamp(true)?;
    Ok(socket)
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

/// Status-line texts for what is missing or invalid.
pub fn status_messages(output: &CycleOutput) -> Vec<String> {
    use crate::can::{InvalidReason, Role};
    let mut messages = Vec::new();
    for (role, why) in output.inputs.invalid_roles() {
        let what = match role {
            Role::HitchAngle | Role::HitchStatus => "HITCH SENSOR",
            Role::SteeringWheelAngle | Role::SteeringWheelRate => "STEERING",
            Role::Direction => "GEAR",
            _ => "WHEEL SPEED",
        };
        let text = match why {
            InvalidReason::NeverReceived | InvalidReason::Timeout => match role {
                Role::HitchAngle | Role::HitchStatus => "HITCH SENSOR LOST".to_owned(),
                Role::SteeringWheelAngle | Role::SteeringWheelRate => {
                    "NO STEERING ANGLE".to_owned()
                }
                Role::Direction => "NO GEAR".to_owned(),
                _ => "NO WHEEL SPEED".to_owned(),
            },
            InvalidReason::CrcMismatch { .. } => format!("CRC ERRORS: {what}"),
            InvalidReason::CounterJump { .. } => format!("COUNTER ERRORS: {what}"),
            InvalidReason::Sna { .. } => format!("{what} NOT AVAILABLE"),
            InvalidReason::StatusNotOk { .. } => format!("{what} FAULT"),
            InvalidReason::OutOfRange { .. } => format!("{what} OUT OF RANGE"),
            InvalidReason::ImplausibleRate { .. } => format!("{what} IMPLAUSIBLE"),
            InvalidReason::BadFrame(_) => format!("BAD FRAMES: {what}"),
        };
        if !messages.contains(&text) {
            messages.push(text);
        }
    }
    messages
}

fn percentile(sorted: &[u64], p: f64) -> u64 {
    if sorted.is_empty() {
        return 0;
    }
    let index = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[index.min(sorted.len() - 1)]
}

/// Runs until `shutdown` resolves or SIGTERM/SIGINT arrives.
pub async fn run(
    options: RunOptions,
    mut display: Option<Box<dyn Display + Send>>,
    shutdown: impl std::future::Future<Output = ()>,
) -> Result<(), DaemonError> {
    let config = Config::load(&options.config_path)?;
    let mut pipeline = Pipeline::new(&config, options.dbc_override.as_deref())?;
    let mut summary_every = Duration::from_secs_f64(config.daemon.summary_interval_s);
    let mut sigterm = signal(SignalKind::terminate()).map_err(DaemonError::Signals)?;
    let mut sigint = signal(SignalKind::interrupt()).map_err(DaemonError::Signals)?;
    let mut sighup = signal(SignalKind::hangup()).map_err(DaemonError::Signals)?;
    let mut sigusr1 = signal(SignalKind::user_defined1()).map_err(DaemonError::Signals)?;
    tokio::pin!(shutdown);

    let start = Instant::now();
    let now_ns = move || start.elapsed().as_nanos() as i64;
    let mut cycle = tokio::time::interval(Duration::from_nanos(pipeline.cycle_ns() as u64));
    cycle.set_missed_tick_behavior(MissedTickBehavior::Skip);
    let fps = display.as_ref().map_or(1.0, |d| d.fps()).clamp(0.1, 240.0);
    let mut render = tokio::time::interval(Duration::from_secs_f64(1.0 / fps));
    render.set_missed_tick_behavior(MissedTickBehavior::Skip);
    let mut summary =
        tokio::time::interval_at(tokio::time::Instant::now() + summary_every, summary_every);
    let watchdog = sd_notify::watchdog_enabled();
    let mut last_watchdog = Instant::now();

    let mut socket = None;
    let mut backoff = Duration::from_millis(100);
    let mut retry_at = tokio::time::Instant::now();
    let mut stats = Stats::default();
    let mut latest: Option<(Advisory, Vec<String>)> = None;
    let mut ready_sent = false;
    info!(config = %options.config_path.display(), iface = %options.iface, cycle_hz = config.daemon.cycle_hz, "trailer-advisor starting");

    loop {
        if socket.is_none() && tokio::time::Instant::now() >= retry_at {
            match open_socket(&options.iface, &pipeline) {
                Ok(s) => {
                    info!(iface = %options.iface, "CAN socket open");
                    socket = Some(s);
                    backoff = Duration::from_millis(100);
                }
                Err(e) => {
                    warn!(iface = %options.iface, error = %e, retry_in_ms = backoff.as_millis() as u64, "cannot open CAN socket; retrying");
                    retry_at = tokio::time::Instant::now() + backoff;
                    backoff = (backoff * 2).min(Duration::from_secs(5));
                    stats.reopen += 1;
                }
            }
            if !ready_sent {
                // Ready once the first attempt is made: the advisory runs
                // (as "unavailable") even while the bus is absent.
                let _ = sd_notify::notify(&[sd_notify::NotifyState::Ready]);
                ready_sent = true;
            }
        }
        // Not `biased`: with a slow display (or a flood of frames) one
        // always-ready branch polled first would starve the others; tokio's
        // random order gives every ready branch its turn.
        tokio::select! {
            () = &mut shutdown => break,
            _ = sigterm.recv() => { info!("SIGTERM: stopping"); break; }
            _ = sigint.recv() => { info!("SIGINT: stopping"); break; }
            _ = sighup.recv() => {
                let _ = sd_notify::notify(&[sd_notify::NotifyState::Reloading]);
                match Config::load(&options.config_path).map_err(DaemonError::from).and_then(|c| {
                    pipeline.reconfigure(&c, options.dbc_override.as_deref())?;
                    Ok(c)
                }) {
                    Ok(c) => {
                        summary_every = Duration::from_secs_f64(c.daemon.summary_interval_s);
                        // The socket's filters follow the new plan on reopen.
                        socket = None;
                        retry_at = tokio::time::Instant::now();
                        info!(config = %options.config_path.display(), "configuration reloaded");
                    }
                    Err(e) => warn!(error = %e, "SIGHUP: new configuration refused; keeping the old one"),
                }
                let _ = sd_notify::notify(&[sd_notify::NotifyState::Ready]);
            }
            _ = sigusr1.recv() => {
                if let Some(d) = display.as_mut() {
                    d.request_dump();
                    info!("SIGUSR1: PNG dump requested");
                } else {
                    warn!("SIGUSR1: no display configured, nothing to dump");
                }
            }
            _ = cycle.tick() => {
                let began = Instant::now();
                let out = pipeline.cycle(now_ns());
                stats.cycles += 1;
                if let (Some(frame), Some(s)) = (&out.frame, socket.as_ref()) {
                    match socketcan::CanAnyFrame::try_from(frame) {
                        Ok(any) => match s.try_write_frame(&any) {
                            Ok(()) => stats.sent += 1,
                            Err(e) => {
                                stats.send_errors += 1;
                                if stats.send_errors.is_power_of_two() {
                                    warn!(error = %e, count = stats.send_errors, "cannot send TRAILER_ADVISORY");
                                }
                                // The interface was deleted: the socket stays bound to its
                                // old index and its read side never wakes with the error
                                // (tokio waits for readability only), so reopen by name.
                                if matches!(e.raw_os_error(), Some(ENODEV | ENXIO)) {
                                    warn!(iface = %options.iface, error = %e, "CAN interface gone; reopening");
                                    socket = None;
                                    retry_at = tokio::time::Instant::now() + backoff;
                                }
                            }
                        },
                        Err(e) => warn!(error = %e, "TRAILER_ADVISORY does not fit a SocketCAN frame"),
                    }
                }
                let status = status_messages(&out);
                latest = Some((out.advisory, status));
                if stats.cycle_ns.len() < 100_000 {
                    stats.cycle_ns.push(began.elapsed().as_nanos() as u64);
                }
                if let Some(period) = watchdog
                    && last_watchdog.elapsed() >= period / 2
                {
                    let _ = sd_notify::notify(&[sd_notify::NotifyState::Watchdog]);
                    last_watchdog = Instant::now();
                }
            }
            _ = render.tick(), if display.is_some() => {
                if let (Some(d), Some((advisory, status))) = (display.as_mut(), latest.as_ref()) {
                    d.render(advisory, status);
                }
            }
            _ = summary.tick() => {
                let mut lat = std::mem::take(&mut stats.cycle_ns);
                lat.sort_unstable();
                let secs = summary_every.as_secs_f64();
                info!(
                    frames_per_s = format!("{:.1}", stats.frames as f64 / secs),
                    ignored = stats.ignored,
                    rejected = stats.rejected,
                    error_frames = stats.error_frames,
                    cycles = stats.cycles,
                    sent = stats.sent,
                    send_errors = stats.send_errors,
                    reopen_attempts = stats.reopen,
                    cycle_p50_us = percentile(&lat, 0.5) / 1000,
                    cycle_p99_us = percentile(&lat, 0.99) / 1000,
                    bus_online = socket.is_some(),
                    "summary"
                );
                for (name, c) in pipeline.decoder.all_message_counters() {
                    if c.frames != c.accepted || c.timeouts > 0 {
                        info!(message = name, frames = c.frames, accepted = c.accepted, crc = c.crc_mismatch, counter = c.counter_jump, sna = c.sna, out_of_range = c.out_of_range, implausible = c.implausible_rate, timeouts = c.timeouts, bad_frame = c.bad_frame, "message errors");
                    }
                }
                let bus = pipeline.decoder.bus_counters();
                if bus.error_frames > 0 {
                    info!(error_frames = bus.error_frames, classes = ?bus.error_classes, "bus error frames by class");
                }
                pipeline.decoder.reset_counters();
                stats = Stats::default();
            }
            read = async {
                match socket.as_ref() {
                    Some(s) => s.read_frame_with_timestamp().await,
                    None => std::future::pending().await,
                }
            } => {
                match read {
                    Ok((frame, received)) => {
                        let frame = CanFrame::from(&frame);
                        stats.frames += 1;
                        // A frame that waited in the socket queue keeps the time it
                        // arrived, so the rate and timeout checks see the bus's
                        // spacing, as a replay of a candump log does.
                        let timed = TimedFrame {
                            timestamp_ns: monotonic_receive_ns(received, &now_ns),
                            frame,
                        };
                        match pipeline.ingest(&timed) {
                            IngestOutcome::Ignored(_) => stats.ignored += 1,
                            IngestOutcome::Rejected { .. } => stats.rejected += 1,
                            IngestOutcome::ErrorFrame { .. } => stats.error_frames += 1,
                            IngestOutcome::Decoded { .. } => {}
                        }
                    }
                    Err(e) => {
                        warn!(iface = %options.iface, error = %e, "CAN read failed; reopening");
                        socket = None;
                        retry_at = tokio::time::Instant::now() + backoff;
                    }
                }
            }
            () = tokio::time::sleep_until(retry_at), if socket.is_none() => {}
        }
    }
    let _ = sd_notify::notify(&[sd_notify::NotifyState::Stopping]);
    info!(cycles = stats.cycles, sent = stats.sent, "stopped");
    Ok(())
}
