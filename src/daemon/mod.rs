//! The `run` daemon: a thin tokio shell around [`Pipeline`].
//!
//! One task, one `select!`: frames from the SocketCAN socket go to the
//! decoder; a fixed-rate timer (monotonic clock) runs the advisory cycle and
//! sends `TRAILER_ADVISORY`; right after a cycle, when a frame is due
//! ([`FramePacer`]), the display draws the advisory just made; signals
//! reload (SIGHUP), dump a frame (SIGUSR1) and stop (SIGTERM/SIGINT). The bus is allowed to vanish: an interface that goes
//! down or is deleted is reopened with back-off while the cycle goes on
//! reporting the inputs as timed out.

use crate::can::{CanFrame, IngestOutcome, TimedFrame};
use crate::config::Config;
use crate::core::advisor::Advisory;
use crate::core::pipeline::{CycleOutput, Pipeline};
use crate::overlay::status::status_messages;
use crate::sink::screen::Display;
use socketcan::{CanFilter, Socket, SocketOptions};
use std::path::PathBuf;
use std::time::{Duration, Instant, SystemTime};
use tokio::io::unix::AsyncFd;
use tokio::signal::unix::{SignalKind, signal};
use tracing::{info, warn};

/// What the daemon needs to start.
#[derive(Debug, Clone)]
pub struct RunOptions {
    pub config_path: PathBuf,
    pub iface: String,
    pub dbc_override: Option<PathBuf>,
}

/// When to draw: right after a cycle, at most `fps` frames a second. A
/// frame then costs no wake-up of its own (on a small ECU, and more so in a
/// VM, the wake-up costs about what a cycle does) and shows the advisory
/// that cycle made. With cycles at 50 Hz and 30 fps, three cycles in five
/// are drawn; with cycles slower than `fps`, every cycle is (the picture
/// changes only when an advisory does).
#[derive(Debug, Clone)]
pub struct FramePacer {
    period_ns: i64,
    next_ns: Option<i64>,
}

impl FramePacer {
    pub fn new(fps: f64) -> Self {
        Self {
            period_ns: (1e9 / fps.clamp(0.1, 240.0)).round() as i64,
            next_ns: None,
        }
    }

    /// Whether a frame is due at `now_ns`; if so, books the next one a
    /// period on (from now, after a stall). A quarter period early counts
    /// as due, so cycle timing jitter does not skip frames.
    pub fn due(&mut self, now_ns: i64) -> bool {
        let early = self.period_ns / 4;
        match self.next_ns {
            Some(next) if now_ns.saturating_add(early) < next => false,
            Some(next) if now_ns < next.saturating_add(self.period_ns) => {
                self.next_ns = Some(next.saturating_add(self.period_ns));
                true
            }
            _ => {
                self.next_ns = Some(now_ns.saturating_add(self.period_ns));
                true
            }
        }
    }
}

/// Why the daemon could not start (once running, it does not stop for
/// bad input or a vanished bus).
#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    #[error(transparent)]
    Pipeline(#[from] crate::core::pipeline::PipelineError),
    #[error("cannot install signal handlers: {0}")]
    Signals(std::io::Error),
    #[error("{}: daemon.health_message: {reason}", config.display())]
    Health { config: PathBuf, reason: String },
}

/// errno of a send on a socket whose interface was deleted (`ENXIO` from
/// CAN_RAW, `ENODEV` from the device lookup).
const ENXIO: i32 = 6;
const ENODEV: i32 = 19;

/// Counts for the periodic summary.
#[derive(Debug, Clone, Default)]
struct Stats {
    frames: u64,
    accepted: u64,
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

fn open_socket(iface: &str, pipeline: &Pipeline) -> std::io::Result<Bus> {
    let socket = socketcan::CanFdSocket::open(iface)?;
    socket.set_nonblocking(true)?;
    socket.set_filters(&filters(pipeline))?;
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

fn percentile(sorted: &[u64], p: f64) -> u64 {
    if sorted.is_empty() {
        return 0;
    }
    let index = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[index.min(sorted.len() - 1)]
}

/// Upper edges (µs) of the latency histogram's bins; one more bin holds
/// everything above the last edge.
pub const LATENCY_EDGES_US: [u64; 10] =
    [25, 50, 100, 200, 500, 1_000, 2_000, 5_000, 10_000, 20_000];

/// Time from the newest input frame's kernel receive time to the
/// `TRAILER_ADVISORY` handed to the socket, over one summary interval.
#[derive(Debug, Clone, Default)]
pub struct LatencyStats {
    /// Samples in ns (bounded; the histogram counts every one).
    samples: Vec<u64>,
    bins: [u64; LATENCY_EDGES_US.len() + 1],
}

impl LatencyStats {
    const MAX_SAMPLES: usize = 100_000;

    pub fn record(&mut self, ns: u64) {
        if self.samples.len() < Self::MAX_SAMPLES {
            self.samples.push(ns);
        }
        let us = ns / 1000;
        let bin = LATENCY_EDGES_US
            .iter()
            .position(|&edge| us < edge)
            .unwrap_or(LATENCY_EDGES_US.len());
        self.bins[bin] += 1;
    }

    pub fn count(&self) -> u64 {
        self.bins.iter().sum()
    }

    /// (p50, p99, max) in ns.
    pub fn percentiles(&self) -> (u64, u64, u64) {
        let mut sorted = self.samples.clone();
        sorted.sort_unstable();
        (
            percentile(&sorted, 0.5),
            percentile(&sorted, 0.99),
            sorted.last().copied().unwrap_or(0),
        )
    }

    /// `<25us:3,<50us:120,…,>=20000us:0`, the bins in order.
    pub fn histogram(&self) -> String {
        let mut parts: Vec<String> = LATENCY_EDGES_US
            .iter()
            .zip(&self.bins)
            .map(|(edge, n)| format!("<{edge}us:{n}"))
            .collect();
        parts.push(format!(
            ">={}us:{}",
            LATENCY_EDGES_US[LATENCY_EDGES_US.len() - 1],
            self.bins[LATENCY_EDGES_US.len()]
        ));
        parts.join(",")
    }
}

/// The process's CPU time (ns) and memory (KiB), from /proc.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ProcessUsage {
    pub cpu_ns: Option<u64>,
    pub rss_kib: Option<u64>,
    pub peak_rss_kib: Option<u64>,
}

impl ProcessUsage {
    pub fn now() -> Self {
        let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
        let field = |name: &str| {
            status
                .lines()
                .find_map(|l| l.strip_prefix(name))
                .and_then(|rest| rest.trim().trim_end_matches("kB").trim().parse().ok())
        };
        Self {
            cpu_ns: process_cpu_ns().or_else(|| {
                std::fs::read_to_string("/proc/self/stat")
                    .ok()
                    .and_then(|s| cpu_ns_from_stat(&s))
            }),
            rss_kib: field("VmRSS:"),
            peak_rss_kib: field("VmHWM:"),
        }
    }
}

/// The process's CPU time in ns, exactly: the scheduler's run time of all
/// its threads, those that have ended too (`CLOCK_PROCESS_CPUTIME_ID`). The
/// tick-sampled utime/stime of `/proc/self/stat` is biased for a process
/// that wakes on timers (it tends to be running when the tick comes), so
/// this is read first.
pub fn process_cpu_ns() -> Option<u64> {
    let t = nix::time::clock_gettime(nix::time::ClockId::CLOCK_PROCESS_CPUTIME_ID).ok()?;
    let (s, ns) = (
        u64::try_from(t.tv_sec()).ok()?,
        u64::try_from(t.tv_nsec()).ok()?,
    );
    s.checked_mul(1_000_000_000)?.checked_add(ns)
}

/// utime + stime of a `/proc/PID/stat` line, in ns (`USER_HZ` is 100 on
/// every Linux ABI). The command name may hold spaces and parentheses, so
/// fields are counted after its last ')'.
pub fn cpu_ns_from_stat(stat: &str) -> Option<u64> {
    let rest = &stat[stat.rfind(')')? + 1..];
    let mut fields = rest.split_ascii_whitespace();
    // After the name: state (3rd field of the line) … utime is the 14th.
    let utime: u64 = fields.nth(11)?.parse().ok()?;
    let stime: u64 = fields.next()?.parse().ok()?;
    Some((utime + stime) * 10_000_000)
}

/// CPU load in percent of one core between two readings.
pub fn cpu_percent(before: &ProcessUsage, after: &ProcessUsage, wall: Duration) -> Option<f64> {
    let used = after.cpu_ns?.checked_sub(before.cpu_ns?)?;
    (wall.as_nanos() > 0).then(|| used as f64 / wall.as_nanos() as f64 * 100.0)
}

/// The health figures of one summary interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Health {
    pub cpu_percent: Option<f64>,
    pub peak_rss_kib: Option<u64>,
    pub latency_p99_ns: u64,
    pub input_frames_per_s: f64,
    pub bus_online: bool,
}

/// The `daemon.health_message` encoder.
#[derive(Debug)]
struct HealthEncoder {
    encoder: crate::can::MessageEncoder,
    cpu: crate::can::SignalId,
    rss: crate::can::SignalId,
    latency: crate::can::SignalId,
    rate: crate::can::SignalId,
    online: crate::can::SignalId,
}

impl HealthEncoder {
    const SIGNALS: [&'static str; 5] = [
        "CpuLoad",
        "PeakRss",
        "LatencyP99",
        "InputFrameRate",
        "BusOnline",
    ];

    fn new(
        config: &Config,
        dbc_override: Option<&std::path::Path>,
    ) -> Result<Option<Self>, DaemonError> {
        let Some(name) = &config.daemon.health_message else {
            return Ok(None);
        };
        let fail = |reason: String| DaemonError::Health {
            config: config.source.clone(),
            reason,
        };
        let dbc_path = crate::can::output_dbc_path(config, dbc_override)
            .map_err(|e| fail(e.to_string()))?
            .ok_or_else(|| fail("needs a [can] section with a dbc".into()))?;
        let dbc = crate::can::DbcFile::load(&dbc_path).map_err(|e| fail(e.to_string()))?;
        let encoder = crate::can::MessageEncoder::new(
            &dbc,
            name,
            crate::can::E2eKind::Crc8SaeJ1850,
            Some("HealthCounter"),
            Some("HealthCrc"),
            0x0202,
        )
        .map_err(|e| fail(e.reason))?;
        let find = |signal: &str| {
            encoder.signal(signal).ok_or_else(|| {
                fail(format!(
                    "{name} lacks signal {signal} (expected {})",
                    Self::SIGNALS.join(", ")
                ))
            })
        };
        Ok(Some(Self {
            cpu: find("CpuLoad")?,
            rss: find("PeakRss")?,
            latency: find("LatencyP99")?,
            rate: find("InputFrameRate")?,
            online: find("BusOnline")?,
            encoder,
        }))
    }

    /// The frame; figures beyond a signal's range saturate at its limit,
    /// an unknown one is sent as 0.
    fn encode(&mut self, h: &Health) -> CanFrame {
        let e = &mut self.encoder;
        // `set` saturates at what the bits hold.
        let mut put = |id, v: f64| {
            let _ = e.set(id, v);
        };
        put(self.cpu, h.cpu_percent.unwrap_or(0.0));
        put(self.rss, h.peak_rss_kib.map_or(0.0, |k| k as f64 / 1024.0));
        put(self.latency, h.latency_p99_ns as f64 / 1000.0);
        put(self.rate, h.input_frames_per_s);
        put(self.online, if h.bus_online { 1.0 } else { 0.0 });
        self.encoder.finish()
    }
}

/// The bus: a non-blocking CAN FD socket in tokio's reactor, so the daemon
/// can both wait for frames and read what is queued without waiting.
type Bus = AsyncFd<socketcan::CanFdSocket>;

/// Frames read at most per wake-up, so a flood cannot hold the loop.
const MAX_FRAMES_PER_READ: usize = 512;

/// The daemon's state outside the socket: the pipeline and what the summary
/// and the display need.
struct Live {
    pipeline: Pipeline,
    stats: Stats,
    latency: LatencyStats,
    latest: Option<(Advisory, Vec<String>)>,
    /// A cycle ran since the display last looked: `latest` is new.
    cycled: bool,
    /// Kernel receive time of the newest mapped input frame not yet
    /// answered by a cycle.
    pending_input_ns: Option<i64>,
    watchdog: Option<Duration>,
    last_watchdog: Instant,
}

impl Live {
    /// Reads up to [`MAX_FRAMES_PER_READ`] queued frames. `Ok(true)` when
    /// the queue is empty. Returns whether the interface is gone on send.
    fn drain(
        &mut self,
        bus: &socketcan::CanFdSocket,
        now_ns: &impl Fn() -> i64,
    ) -> std::io::Result<(bool, bool)> {
        let mut gone = false;
        for _ in 0..MAX_FRAMES_PER_READ {
            match bus.read_frame_with_timestamp() {
                Ok((frame, received)) => {
                    gone |= self.ingest(Some(bus), &frame, received, now_ns);
                }
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => return Ok((true, gone)),
                Err(e) => return Err(e),
            }
        }
        Ok((false, gone))
    }

    fn ingest(
        &mut self,
        bus: Option<&socketcan::CanFdSocket>,
        frame: &socketcan::CanAnyFrame,
        received: SystemTime,
        now_ns: &impl Fn() -> i64,
    ) -> bool {
        let frame = CanFrame::from(frame);
        self.stats.frames += 1;
        // A frame that waited in the socket queue keeps the time it
        // arrived, so the rate and timeout checks see the bus's spacing,
        // as a replay of a candump log does.
        let timed = TimedFrame {
            timestamp_ns: monotonic_receive_ns(received, now_ns),
            frame,
        };
        match self.pipeline.ingest(&timed) {
            IngestOutcome::Ignored(_) => self.stats.ignored += 1,
            IngestOutcome::Rejected { .. } => {
                self.stats.rejected += 1;
                self.pending_input_ns = Some(timed.timestamp_ns);
            }
            IngestOutcome::ErrorFrame { .. } => self.stats.error_frames += 1,
            IngestOutcome::Decoded { .. } => {
                self.stats.accepted += 1;
                self.pending_input_ns = Some(timed.timestamp_ns);
            }
        }
        match self.pipeline.cycle_on_frame(&timed) {
            Some(out) => self.finish_cycle(bus, out, now_ns),
            None => false,
        }
    }

    /// Sends the cycle's frame, keeps the advisory for the display and
    /// pings the watchdog. Returns whether the interface is gone.
    fn finish_cycle(
        &mut self,
        bus: Option<&socketcan::CanFdSocket>,
        out: CycleOutput,
        now_ns: &impl Fn() -> i64,
    ) -> bool {
        self.stats.cycles += 1;
        let mut gone = false;
        if let (Some(frame), Some(s)) = (&out.frame, bus) {
            match socketcan::CanAnyFrame::try_from(frame) {
                Ok(any) => match s.write_frame(&any) {
                    Ok(()) => {
                        self.stats.sent += 1;
                        if let Some(input) = self.pending_input_ns.take() {
                            self.latency
                                .record(now_ns().saturating_sub(input).max(0) as u64);
                        }
                    }
                    Err(e) => {
                        self.stats.send_errors += 1;
                        if self.stats.send_errors.is_power_of_two() {
                            warn!(error = %e, count = self.stats.send_errors, "cannot send TRAILER_ADVISORY");
                        }
                        // The interface was deleted: the socket stays bound to
                        // its old index and its read side never wakes with the
                        // error, so reopen by name.
                        gone = matches!(e.raw_os_error(), Some(ENODEV | ENXIO));
                    }
                },
                Err(e) => warn!(error = %e, "TRAILER_ADVISORY does not fit a SocketCAN frame"),
            }
        }
        let status = status_messages(&out);
        self.latest = Some((out.advisory, status));
        self.cycled = true;
        if let Some(period) = self.watchdog
            && self.last_watchdog.elapsed() >= period / 2
        {
            let _ = sd_notify::notify(&[sd_notify::NotifyState::Watchdog]);
            self.last_watchdog = Instant::now();
        }
        gone
    }
}

/// Runs until `shutdown` resolves or SIGTERM/SIGINT arrives.
pub async fn run(
    options: RunOptions,
    mut display: Option<Box<dyn Display + Send>>,
    shutdown: impl std::future::Future<Output = ()>,
) -> Result<(), DaemonError> {
    let config = Config::load(&options.config_path)?;
    let mut pipeline = Pipeline::new(&config, options.dbc_override.as_deref())?;
    // The top view starts with the vehicle pointing up the screen, as
    // `render` draws a state.
    pipeline.place_upright();
    let mut health_encoder = HealthEncoder::new(&config, options.dbc_override.as_deref())?;
    let mut summary_every = Duration::from_secs_f64(config.daemon.summary_interval_s);
    let mut sigterm = signal(SignalKind::terminate()).map_err(DaemonError::Signals)?;
    let mut sigint = signal(SignalKind::interrupt()).map_err(DaemonError::Signals)?;
    let mut sighup = signal(SignalKind::hangup()).map_err(DaemonError::Signals)?;
    let mut sigusr1 = signal(SignalKind::user_defined1()).map_err(DaemonError::Signals)?;
    tokio::pin!(shutdown);

    let start = Instant::now();
    let tokio_start = tokio::time::Instant::now();
    let now_ns = move || start.elapsed().as_nanos() as i64;
    let at = move |ns: i64| tokio_start + Duration::from_nanos(ns.max(0) as u64);
    let mut pacer = FramePacer::new(display.as_ref().map_or(1.0, |d| d.fps()));
    let mut summary =
        tokio::time::interval_at(tokio::time::Instant::now() + summary_every, summary_every);
    let mut usage_before = ProcessUsage::now();
    let mut usage_at = Instant::now();

    let mut socket: Option<Bus> = None;
    let mut backoff = Duration::from_millis(100);
    let mut retry_at = tokio::time::Instant::now();
    let mut ready_sent = false;
    let mut live = Live {
        pipeline,
        stats: Stats::default(),
        latency: LatencyStats::default(),
        latest: None,
        cycled: false,
        pending_input_ns: None,
        watchdog: sd_notify::watchdog_enabled(),
        last_watchdog: Instant::now(),
    };
    info!(config = %options.config_path.display(), iface = %options.iface, cycle_hz = config.daemon.cycle_hz, sync_message = config.daemon.sync_message.as_deref().unwrap_or("-"), "trailer-advisor starting");

    loop {
        if socket.is_none() && tokio::time::Instant::now() >= retry_at {
            match open_socket(&options.iface, &live.pipeline) {
                Ok(s) => {
                    info!(iface = %options.iface, "CAN socket open");
                    socket = Some(s);
                    backoff = Duration::from_millis(100);
                }
                Err(e) => {
                    warn!(iface = %options.iface, error = %e, retry_in_ms = backoff.as_millis() as u64, "cannot open CAN socket; retrying");
                    retry_at = tokio::time::Instant::now() + backoff;
                    backoff = (backoff * 2).min(Duration::from_secs(5));
                    live.stats.reopen += 1;
                }
            }
            if !ready_sent {
                // Ready once the first attempt is made: the advisory runs
                // (as "unavailable") even while the bus is absent.
                let _ = sd_notify::notify(&[sd_notify::NotifyState::Ready]);
                ready_sent = true;
            }
        }
        let cycle_at = at(live.pipeline.next_timer_ns(now_ns()));
        let synced = live.pipeline.synced();
        // Not `biased`: with a slow display (or a flood of frames) one
        // always-ready branch polled first would starve the others; tokio's
        // random order gives every ready branch its turn.
        let mut lost_bus = false;
        tokio::select! {
            () = &mut shutdown => break,
            _ = sigterm.recv() => { info!("SIGTERM: stopping"); break; }
            _ = sigint.recv() => { info!("SIGINT: stopping"); break; }
            _ = sighup.recv() => {
                let _ = sd_notify::notify(&[sd_notify::NotifyState::Reloading]);
                let began = Instant::now();
                match Config::load(&options.config_path).map_err(DaemonError::from).and_then(|c| {
                    let health = HealthEncoder::new(&c, options.dbc_override.as_deref())?;
                    live.pipeline.reconfigure(&c, options.dbc_override.as_deref())?;
                    Ok((c, health))
                }) {
                    Ok((c, health)) => {
                        summary_every = Duration::from_secs_f64(c.daemon.summary_interval_s);
                        health_encoder = health;
                        // The socket's filters follow the new plan on reopen.
                        socket = None;
                        retry_at = tokio::time::Instant::now();
                        info!(config = %options.config_path.display(), took_us = began.elapsed().as_micros() as u64, "configuration reloaded");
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
            () = tokio::time::sleep_until(cycle_at) => {
                // Frames already queued belong to this cycle: read them first.
                if let Some(bus) = socket.as_ref() {
                    match live.drain(bus.get_ref(), &now_ns) {
                        Ok((_, gone)) => lost_bus |= gone,
                        Err(e) => {
                            warn!(iface = %options.iface, error = %e, "CAN read failed; reopening");
                            lost_bus = true;
                        }
                    }
                }
                let began = Instant::now();
                let out = live.pipeline.cycle_on_timer(now_ns());
                lost_bus |= live.finish_cycle(socket.as_ref().map(|b| b.get_ref()), out, &now_ns);
                if live.stats.cycle_ns.len() < 100_000 {
                    live.stats.cycle_ns.push(began.elapsed().as_nanos() as u64);
                }
            }
            _ = summary.tick() => {
                let mut lat = std::mem::take(&mut live.stats.cycle_ns);
                lat.sort_unstable();
                let secs = summary_every.as_secs_f64();
                let usage = ProcessUsage::now();
                let cpu = cpu_percent(&usage_before, &usage, usage_at.elapsed());
                usage_before = usage;
                usage_at = Instant::now();
                let (l50, l99, lmax) = live.latency.percentiles();
                let stats = &live.stats;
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
                    latency_p50_us = l50 / 1000,
                    latency_p99_us = l99 / 1000,
                    latency_max_us = lmax / 1000,
                    latency_hist = %live.latency.histogram(),
                    cpu_percent = cpu.map_or_else(|| "unknown".to_owned(), |c| format!("{c:.2}")),
                    rss_kib = usage.rss_kib.unwrap_or(0),
                    peak_rss_kib = usage.peak_rss_kib.unwrap_or(0),
                    bus_online = socket.is_some(),
                    "summary"
                );
                if let (Some(enc), Some(bus)) = (health_encoder.as_mut(), socket.as_ref()) {
                    let health = Health {
                        cpu_percent: cpu,
                        peak_rss_kib: usage.peak_rss_kib,
                        latency_p99_ns: l99,
                        input_frames_per_s: stats.accepted as f64 / secs,
                        bus_online: true,
                    };
                    if let Ok(any) = socketcan::CanAnyFrame::try_from(&enc.encode(&health))
                        && let Err(e) = bus.get_ref().write_frame(&any)
                    {
                        warn!(error = %e, "cannot send the health message");
                    }
                }
                for (name, c) in live.pipeline.decoder.all_message_counters() {
                    if c.frames != c.accepted || c.timeouts > 0 {
                        info!(message = name, frames = c.frames, accepted = c.accepted, crc = c.crc_mismatch, counter = c.counter_jump, sna = c.sna, out_of_range = c.out_of_range, implausible = c.implausible_rate, timeouts = c.timeouts, bad_frame = c.bad_frame, "message errors");
                    }
                }
                let bus = live.pipeline.decoder.bus_counters();
                if bus.error_frames > 0 {
                    info!(error_frames = bus.error_frames, classes = ?bus.error_classes, "bus error frames by class");
                }
                live.pipeline.decoder.reset_counters();
                live.stats = Stats::default();
                live.latency = LatencyStats::default();
            }
            // With a sync message every frame may start a cycle, so the
            // loop wakes for each one. On the timer the frames wait in the
            // socket queue (with their kernel receive times) and the cycle
            // reads them: one wake-up per cycle instead of one per frame.
            ready = async {
                match socket.as_ref() {
                    Some(s) => s.readable().await,
                    None => std::future::pending().await,
                }
            }, if synced => {
                match ready {
                    Ok(mut guard) => match live.drain(guard.get_inner(), &now_ns) {
                        Ok((empty, gone)) => {
                            if empty {
                                guard.clear_ready();
                            }
                            lost_bus |= gone;
                        }
                        Err(e) => {
                            warn!(iface = %options.iface, error = %e, "CAN read failed; reopening");
                            lost_bus = true;
                        }
                    },
                    Err(e) => {
                        warn!(iface = %options.iface, error = %e, "CAN socket failed; reopening");
                        lost_bus = true;
                    }
                }
            }
            () = tokio::time::sleep_until(retry_at), if socket.is_none() => {}
        }
        // A cycle ran in this wake-up: draw it if a frame is due.
        if std::mem::take(&mut live.cycled)
            && let (Some(d), Some((advisory, status))) = (display.as_mut(), live.latest.as_ref())
            && pacer.due(now_ns())
        {
            d.render(advisory, status);
        }
        if lost_bus && socket.is_some() {
            warn!(iface = %options.iface, "CAN interface gone or failing; reopening");
            socket = None;
            retry_at = tokio::time::Instant::now() + backoff;
        }
    }
    let _ = sd_notify::notify(&[sd_notify::NotifyState::Stopping]);
    info!(
        cycles = live.stats.cycles,
        sent = live.stats.sent,
        "stopped"
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::FramePacer;

    /// Cycle times from `hz` for `seconds`, each `late_ns` after its tick
    /// (a timer wakes at or after its deadline).
    fn frames_drawn(
        cycle_hz: i64,
        fps: f64,
        seconds: i64,
        late_ns: impl Fn(i64) -> i64,
    ) -> Vec<i64> {
        let mut pacer = FramePacer::new(fps);
        let period = 1_000_000_000 / cycle_hz;
        (0..seconds * cycle_hz)
            .map(|k| k * period + late_ns(k))
            .filter(|&t| pacer.due(t))
            .collect()
    }

    #[test]
    fn thirty_frames_a_second_from_fifty_cycles() {
        // Late by 0 to 3 ms, pseudo-randomly.
        let drawn = frames_drawn(50, 30.0, 10, |k| (k * 7919 % 31) * 100_000);
        assert!(
            (299..=301).contains(&drawn.len()),
            "{} frames in 10 s",
            drawn.len()
        );
        // Never two frames in one 20 ms cycle, never more than two cycles
        // (40 ms plus the lateness) between frames.
        for w in drawn.windows(2) {
            let gap = w[1] - w[0];
            assert!((15_000_000..=45_000_000).contains(&gap), "gap {gap} ns");
        }
    }

    #[test]
    fn every_cycle_when_cycles_are_slower_than_the_display() {
        assert_eq!(frames_drawn(10, 30.0, 5, |_| 0).len(), 50);
        assert_eq!(frames_drawn(30, 30.0, 5, |_| 0).len(), 150);
    }

    #[test]
    fn a_stall_restarts_the_schedule_instead_of_catching_up() {
        let mut pacer = FramePacer::new(30.0);
        assert!(pacer.due(0));
        // Half a second without cycles, then cycles every 20 ms again: one
        // frame at once, then no burst of the ones missed.
        assert!(pacer.due(500_000_000));
        assert!(!pacer.due(520_000_000));
        assert!(pacer.due(540_000_000));
    }
}
