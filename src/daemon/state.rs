//! The daemon as a state machine. The loop ([`super::run()`]) turns I/O into
//! [`Event`]s, each stamped with the daemon's clock, and carries out the
//! [`Action`]s [`DaemonState::handle`] returns; [`DaemonState::deadlines`]
//! says when it must wake next. Everything the daemon decides lives here —
//! the cycle, the bus's reopen back-off, the reload, the watchdog, the
//! summary and the health frame — with no I/O and no clock of its own, so
//! it runs the same on a paused test clock as on the live bus.

use super::DaemonError;
use super::health::{
    Health, HealthEncoder, LatencyStats, ProcessUsage, TrailerEncoder, cpu_percent, percentile,
};
use super::notify::Notice;
use super::pacer::FramePacer;
use super::report::{Report, Summary, TrailerSummary};
use super::signals::Signal;
use super::trailers::{ProfileOptions, StateDir, Trailers, WriteOutcome};
use crate::bus::{BusFilter, SendError};
use crate::can::{CanFrame, IngestOutcome, TimedFrame};
use crate::config::{Config, ConfigError};
use crate::core::advisor::Advisory;
use crate::core::pipeline::{CycleOutput, Pipeline};
use crate::overlay::status::status_messages;
use crate::profile::{Profile, TrailerName, WriteReason};
use std::path::PathBuf;
use std::time::Duration;

/// The first wait before reopening a bus that failed to open; each failure
/// doubles it up to [`REOPEN_MAX`], an open puts it back.
pub const REOPEN_FIRST: Duration = Duration::from_millis(100);
pub const REOPEN_MAX: Duration = Duration::from_secs(5);

/// Cycle durations kept per summary interval, for the percentiles.
const MAX_CYCLE_SAMPLES: usize = 100_000;

/// What the state needs besides the configuration: where the config came
/// from (for SIGHUP), and what the loop has around it.
#[derive(Debug, Clone)]
pub struct Setup {
    pub config_path: PathBuf,
    /// A DBC overriding the config's `can.dbc` (`run --dbc`).
    pub dbc_override: Option<PathBuf>,
    /// The bus's interface name, for the log.
    pub bus_name: String,
    /// The display's frame rate; `None` without a display.
    pub display_fps: Option<f64>,
    /// The service manager's watchdog period (pinged every half period).
    pub watchdog: Option<Duration>,
}

/// Something that happened, as the loop saw it.
#[derive(Debug)]
pub enum Event {
    /// The loop starts; `usage` is the first CPU and memory reading.
    Started {
        usage: ProcessUsage,
    },
    /// The reopen deadline passed with the bus closed.
    ReopenDue,
    BusOpened,
    BusOpenFailed {
        error: String,
    },
    /// A frame read from the bus, stamped with its arrival.
    Frame(TimedFrame),
    ReadFailed {
        error: String,
    },
    /// The cycle deadline passed (the frames queued before it are in).
    CycleDue,
    /// What became of a [`Action::Send`].
    Sent {
        what: Outgoing,
        result: Result<(), SendError>,
    },
    /// The summary deadline passed; `usage` is read now.
    SummaryDue {
        usage: ProcessUsage,
    },
    Signal(Signal),
    /// The configuration file read after a SIGHUP ([`Action::LoadConfig`]).
    ConfigLoaded(Result<Box<Config>, ConfigError>),
    /// The state directory's `active` file read ([`Action::ReadActive`]).
    ActiveRead(Result<Option<TrailerName>, String>),
    /// A trailer's profile read ([`Action::LoadProfile`]): `None` when it
    /// has none; the error names the file and the reason.
    ProfileLoaded {
        name: TrailerName,
        path: PathBuf,
        result: Result<Option<Profile>, String>,
    },
    /// What became of an [`Action::SaveProfile`] or [`Action::SetActive`].
    ProfileWritten(WriteOutcome),
    /// The loop is done with this wake-up and about to wait again.
    Settle,
}

/// What a frame sent is, for what its send result means.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outgoing {
    /// `TRAILER_ADVISORY`.
    Advisory,
    /// `daemon.health_message`.
    Health,
    /// `daemon.trailer_message`.
    Trailer,
}

/// What the loop must do, in order.
#[derive(Debug)]
pub enum Action {
    /// Open the bus delivering these ids; answer with [`Event::BusOpened`]
    /// or [`Event::BusOpenFailed`].
    OpenBus(Vec<BusFilter>),
    CloseBus,
    /// Send a frame; answer with [`Event::Sent`].
    Send {
        frame: CanFrame,
        what: Outgoing,
    },
    Draw {
        advisory: Box<Advisory>,
        status: Vec<String>,
    },
    /// Build the display's scenes for this configuration (a reload).
    ReconfigureDisplay(Box<Config>),
    /// Dump the next frame drawn (SIGUSR1).
    RequestDump,
    /// Read this configuration file; answer with [`Event::ConfigLoaded`].
    LoadConfig(PathBuf),
    Notify(Notice),
    Log(Report),
    /// Read the state directory's `active` file; answer with
    /// [`Event::ActiveRead`].
    ReadActive,
    /// Read a trailer's profile; answer with [`Event::ProfileLoaded`].
    LoadProfile(TrailerName),
    /// Write a trailer's profile (the loop stamps the wall-clock time);
    /// answer with [`Event::ProfileWritten`].
    SaveProfile {
        profile: Box<Profile>,
        reason: WriteReason,
    },
    /// Record the trailer in use in `active`; answer with
    /// [`Event::ProfileWritten`].
    SetActive(TrailerName),
    /// Stop the daemon.
    Exit,
}

/// When the loop must wake, on the daemon's clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Deadlines {
    pub cycle_ns: i64,
    pub summary_ns: i64,
    /// `Some` while the bus is closed.
    pub reopen_ns: Option<i64>,
}

impl Deadlines {
    pub fn next_ns(&self) -> i64 {
        self.cycle_ns
            .min(self.summary_ns)
            .min(self.reopen_ns.unwrap_or(i64::MAX))
    }
}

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
    /// Timer cycles' compute+send durations, for the percentiles.
    cycle_ns: Vec<u64>,
}

/// The bus as the state knows it.
#[derive(Debug, Clone)]
struct Link {
    open: bool,
    backoff: Duration,
    reopen_at_ns: Option<i64>,
    /// A read failed or a send found the interface gone in this wake-up:
    /// reopen when it settles.
    lost: bool,
}

/// The summary's schedule and the CPU reading it started from.
#[derive(Debug, Clone)]
struct SummaryClock {
    every_s: f64,
    next_ns: i64,
    usage_before: ProcessUsage,
    usage_at_ns: i64,
}

/// The daemon's state outside the bus: the pipeline, the schedule of its
/// timers, the counts for the summary and what the display needs.
#[derive(Debug)]
pub struct DaemonState {
    config: Config,
    setup: Setup,
    pipeline: Pipeline,
    health: Option<HealthEncoder>,
    trailer_message: Option<TrailerEncoder>,
    stats: Stats,
    latency: LatencyStats,
    link: Link,
    ready_sent: bool,
    summary: SummaryClock,
    watchdog_last_ns: i64,
    pacer: FramePacer,
    /// The newest cycle's advisory, not drawn yet.
    drawable: Option<(Advisory, Vec<String>)>,
    /// Receive time of the newest mapped input frame not yet answered by
    /// an advisory sent.
    pending_input_ns: Option<i64>,
    /// When the timer cycle of this wake-up began.
    timer_cycle_began_ns: Option<i64>,
    reload_began_ns: i64,
    /// The trailer profiles (`None`: the config's trailer only, nothing
    /// read or kept).
    trailers: Option<Trailers>,
}

fn every_ns(seconds: f64) -> i64 {
    ((seconds * 1e9).round() as i64).max(1)
}

impl DaemonState {
    /// The state for a loaded configuration: its pipeline (the rig placed
    /// upright, where the top view starts) and its health encoder.
    pub fn new(config: Config, setup: Setup) -> Result<Self, DaemonError> {
        let dbc = setup.dbc_override.as_deref();
        let mut pipeline = config.pipeline(dbc)?;
        pipeline.place_upright();
        let health = HealthEncoder::new(&config, dbc)?;
        let trailer_message = TrailerEncoder::new(&config, dbc)?;
        Ok(Self {
            pacer: FramePacer::new(setup.display_fps.unwrap_or(1.0)),
            summary: SummaryClock {
                every_s: config.daemon.summary_interval_s,
                next_ns: i64::MAX,
                usage_before: ProcessUsage::default(),
                usage_at_ns: 0,
            },
            config,
            setup,
            pipeline,
            health,
            trailer_message,
            stats: Stats::default(),
            latency: LatencyStats::default(),
            link: Link {
                open: false,
                backoff: REOPEN_FIRST,
                reopen_at_ns: None,
                lost: false,
            },
            ready_sent: false,
            watchdog_last_ns: 0,
            drawable: None,
            pending_input_ns: None,
            timer_cycle_began_ns: None,
            reload_began_ns: 0,
            trailers: None,
        })
    }

    /// [`Self::new`] with the trailer profiles: the trailer chosen and its
    /// profile read at the start (before the bus is opened), the learned
    /// profile written back to `dir`.
    pub fn with_profiles(
        config: Config,
        setup: Setup,
        options: ProfileOptions,
        dir: StateDir,
    ) -> Result<Self, DaemonError> {
        let mut state = Self::new(config, setup)?;
        state.trailers = Some(Trailers::new(&state.config, options, dir));
        Ok(state)
    }

    /// The trailer profiles' part (`None` without them).
    pub fn trailers(&self) -> Option<&Trailers> {
        self.trailers.as_ref()
    }

    /// The pipeline (its tracker holds what is being learned).
    pub fn pipeline(&self) -> &Pipeline {
        &self.pipeline
    }

    /// The configuration in force.
    pub fn config(&self) -> &Config {
        &self.config
    }

    pub fn bus_open(&self) -> bool {
        self.link.open
    }

    /// Whether frames of the sync message start cycles, so the loop must
    /// wake for every frame (on the timer the frames wait in the bus's
    /// queue and the cycle reads them).
    pub fn synced(&self) -> bool {
        self.pipeline.synced()
    }

    /// When the loop must wake next (the first cycle is due at `now_ns`).
    pub fn deadlines(&mut self, now_ns: i64) -> Deadlines {
        Deadlines {
            cycle_ns: self.pipeline.next_timer_ns(now_ns),
            summary_ns: self.summary.next_ns,
            reopen_ns: self.link.reopen_at_ns.filter(|_| !self.link.open),
        }
    }

    /// Takes one event at `now_ns` and says what to do about it.
    pub fn handle(&mut self, now_ns: i64, event: Event) -> Vec<Action> {
        match event {
            Event::Started { usage } => self.start(now_ns, usage),
            Event::ReopenDue => self.reopen(now_ns),
            Event::BusOpened => self.bus_opened(),
            Event::BusOpenFailed { error } => self.open_failed(now_ns, error),
            Event::Frame(frame) => self.frame(now_ns, &frame),
            Event::ReadFailed { error } => {
                self.link.lost = true;
                vec![Action::Log(Report::ReadFailed {
                    iface: self.setup.bus_name.clone(),
                    error,
                })]
            }
            Event::CycleDue => {
                self.timer_cycle_began_ns = Some(now_ns);
                let out = self.pipeline.cycle_on_timer(now_ns);
                self.finish_cycle(now_ns, out)
            }
            Event::Sent { what, result } => self.sent(now_ns, what, result),
            Event::SummaryDue { usage } => self.summarise(now_ns, usage),
            Event::Signal(signal) => self.signal(now_ns, signal),
            Event::ConfigLoaded(loaded) => self.reload(now_ns, loaded),
            Event::ActiveRead(result) => match self.trailers.as_mut() {
                Some(t) => t.active_read(&self.config, result),
                None => Vec::new(),
            },
            Event::ProfileLoaded { name, path, result } => match self.trailers.as_mut() {
                Some(t) => t.profile_loaded(&self.config, &mut self.pipeline, &name, path, result),
                None => Vec::new(),
            },
            Event::ProfileWritten(outcome) => match self.trailers.as_mut() {
                Some(t) => t.written(outcome),
                None => Vec::new(),
            },
            Event::Settle => self.settle(now_ns),
        }
    }

    fn start(&mut self, now_ns: i64, usage: ProcessUsage) -> Vec<Action> {
        self.summary.next_ns = now_ns.saturating_add(every_ns(self.summary.every_s));
        self.summary.usage_before = usage;
        self.summary.usage_at_ns = now_ns;
        self.watchdog_last_ns = now_ns;
        let d = &self.config.daemon;
        let mut actions = vec![Action::Log(Report::Starting {
            config: self.setup.config_path.clone(),
            iface: self.setup.bus_name.clone(),
            cycle_hz: d.cycle_hz,
            sync_message: d.sync_message.clone(),
        })];
        if let Some(t) = self.trailers.as_mut() {
            actions.extend(t.start());
        }
        actions.push(Action::OpenBus(self.filters()));
        actions
    }

    /// The bus filters: the mapped messages' ids.
    fn filters(&self) -> Vec<BusFilter> {
        self.pipeline
            .decoder
            .plan()
            .messages
            .iter()
            .map(|m| BusFilter {
                id: m.id,
                extended: m.extended,
            })
            .collect()
    }

    fn reopen(&mut self, now_ns: i64) -> Vec<Action> {
        match self.link.reopen_at_ns {
            Some(at) if !self.link.open && at <= now_ns => {
                self.link.reopen_at_ns = None;
                vec![Action::OpenBus(self.filters())]
            }
            _ => Vec::new(),
        }
    }

    /// READY once the first open was tried: the advisory runs (as
    /// "unavailable") even while the bus is absent.
    fn ready_once(&mut self, actions: &mut Vec<Action>) {
        if !self.ready_sent {
            self.ready_sent = true;
            actions.push(Action::Notify(Notice::Ready));
        }
    }

    fn bus_opened(&mut self) -> Vec<Action> {
        self.link.open = true;
        self.link.backoff = REOPEN_FIRST;
        self.link.reopen_at_ns = None;
        let mut actions = vec![Action::Log(Report::BusOpen {
            iface: self.setup.bus_name.clone(),
        })];
        self.ready_once(&mut actions);
        actions
    }

    fn open_failed(&mut self, now_ns: i64, error: String) -> Vec<Action> {
        let wait = self.link.backoff;
        self.link.open = false;
        self.link.reopen_at_ns = Some(now_ns.saturating_add(wait.as_nanos() as i64));
        self.link.backoff = (wait * 2).min(REOPEN_MAX);
        self.stats.reopen += 1;
        let mut actions = vec![Action::Log(Report::OpenFailed {
            iface: self.setup.bus_name.clone(),
            error,
            retry_in_ms: wait.as_millis() as u64,
        })];
        self.ready_once(&mut actions);
        actions
    }

    fn frame(&mut self, now_ns: i64, timed: &TimedFrame) -> Vec<Action> {
        self.stats.frames += 1;
        // A frame that waited in the bus's queue keeps the time it arrived,
        // so the rate and timeout checks see the bus's spacing, as a
        // replay of a candump log does.
        match self.pipeline.ingest(timed) {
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
        match self.pipeline.cycle_on_frame(timed) {
            Some(out) => self.finish_cycle(now_ns, out),
            None => Vec::new(),
        }
    }

    /// Sends the cycle's frame, keeps the advisory for the display and
    /// pings the watchdog.
    fn finish_cycle(&mut self, now_ns: i64, out: CycleOutput) -> Vec<Action> {
        self.stats.cycles += 1;
        let mut actions = Vec::new();
        if let (Some(frame), true) = (out.frame, self.link.open) {
            actions.push(Action::Send {
                frame,
                what: Outgoing::Advisory,
            });
        }
        // The trailer message, when due, after the advisory.
        if let (Some(encoder), Some(tracker), true) = (
            self.trailer_message.as_mut(),
            self.pipeline.trailer.as_ref(),
            self.link.open,
        ) && encoder.due(now_ns)
        {
            actions.push(Action::Send {
                frame: encoder.encode(&TrailerSummary::of(tracker)),
                what: Outgoing::Trailer,
            });
        }
        let status = status_messages(&out);
        if let Some(t) = self.trailers.as_mut() {
            actions.extend(t.cycle(now_ns, &self.config, &mut self.pipeline, &out));
        }
        self.drawable = Some((out.advisory, status));
        if let Some(period) = self.setup.watchdog
            && now_ns.saturating_sub(self.watchdog_last_ns) >= (period / 2).as_nanos() as i64
        {
            self.watchdog_last_ns = now_ns;
            actions.push(Action::Notify(Notice::Watchdog));
        }
        actions
    }

    fn sent(&mut self, now_ns: i64, what: Outgoing, result: Result<(), SendError>) -> Vec<Action> {
        let report = match (what, result) {
            (Outgoing::Advisory, Ok(())) => {
                self.stats.sent += 1;
                if let Some(input) = self.pending_input_ns.take() {
                    self.latency
                        .record(now_ns.saturating_sub(input).max(0) as u64);
                }
                None
            }
            (Outgoing::Advisory, Err(SendError::Unsendable(error))) => {
                Some(Report::Unsendable { error })
            }
            (Outgoing::Advisory, Err(e @ (SendError::Gone(_) | SendError::Failed(_)))) => {
                self.stats.send_errors += 1;
                self.link.lost |= matches!(e, SendError::Gone(_));
                // The first and then every 2^n-th: a bus-off controller
                // must not flood the journal at 50 Hz.
                self.stats
                    .send_errors
                    .is_power_of_two()
                    .then(|| Report::SendFailed {
                        error: e.to_string(),
                        count: self.stats.send_errors,
                    })
            }
            (Outgoing::Health, Ok(()) | Err(SendError::Unsendable(_))) => None,
            (Outgoing::Health, Err(e)) => Some(Report::HealthSendFailed {
                error: e.to_string(),
            }),
            (Outgoing::Trailer, result) => {
                self.trailer_message.as_mut().and_then(|t| t.sent(result))
            }
        };
        report.map(Action::Log).into_iter().collect()
    }

    /// The summary line and the health frame, then the counts start over.
    fn summarise(&mut self, now_ns: i64, usage: ProcessUsage) -> Vec<Action> {
        self.summary.next_ns = self
            .summary
            .next_ns
            .saturating_add(every_ns(self.summary.every_s));
        let wall_ns = now_ns.saturating_sub(self.summary.usage_at_ns).max(0) as u64;
        let cpu = cpu_percent(
            &self.summary.usage_before,
            &usage,
            Duration::from_nanos(wall_ns),
        );
        self.summary.usage_before = usage;
        self.summary.usage_at_ns = now_ns;
        let secs = self.summary.every_s;
        let (l50, l99, lmax) = self.latency.percentiles();
        let summary = self.summary_report(cpu, &usage, (l50, l99, lmax));
        let mut actions = vec![Action::Log(Report::Summary(Box::new(summary)))];
        if let (Some(encoder), true) = (self.health.as_mut(), self.link.open) {
            let frame = encoder.encode(&Health {
                cpu_percent: cpu,
                peak_rss_kib: usage.peak_rss_kib,
                latency_p99_ns: l99,
                input_frames_per_s: self.stats.accepted as f64 / secs,
                bus_online: true,
            });
            actions.push(Action::Send {
                frame,
                what: Outgoing::Health,
            });
        }
        self.pipeline.decoder.reset_counters();
        self.stats = Stats::default();
        self.latency = LatencyStats::default();
        actions
    }

    fn summary_report(
        &mut self,
        cpu: Option<f64>,
        usage: &ProcessUsage,
        (l50, l99, lmax): (u64, u64, u64),
    ) -> Summary {
        let mut cycle_ns = std::mem::take(&mut self.stats.cycle_ns);
        cycle_ns.sort_unstable();
        let s = &self.stats;
        let decoder = &self.pipeline.decoder;
        let bus = decoder.bus_counters();
        Summary {
            frames_per_s: s.frames as f64 / self.summary.every_s,
            ignored: s.ignored,
            rejected: s.rejected,
            error_frames: s.error_frames,
            cycles: s.cycles,
            sent: s.sent,
            send_errors: s.send_errors,
            reopen_attempts: s.reopen,
            cycle_p50_us: percentile(&cycle_ns, 0.5) / 1000,
            cycle_p99_us: percentile(&cycle_ns, 0.99) / 1000,
            latency_p50_us: l50 / 1000,
            latency_p99_us: l99 / 1000,
            latency_max_us: lmax / 1000,
            latency_hist: self.latency.histogram(),
            cpu_percent: cpu,
            rss_kib: usage.rss_kib.unwrap_or(0),
            peak_rss_kib: usage.peak_rss_kib.unwrap_or(0),
            bus_online: self.link.open,
            message_errors: decoder
                .all_message_counters()
                .filter(|(_, c)| c.frames != c.accepted || c.timeouts > 0)
                .map(|(name, c)| (name.to_owned(), c))
                .collect(),
            bus_error_frames: bus.error_frames,
            bus_error_classes: bus.error_classes,
            trailer: self.pipeline.trailer.as_ref().map(TrailerSummary::of),
        }
    }

    fn signal(&mut self, now_ns: i64, signal: Signal) -> Vec<Action> {
        match signal {
            Signal::Hangup => {
                self.reload_began_ns = now_ns;
                vec![
                    Action::Notify(Notice::Reloading),
                    Action::LoadConfig(self.setup.config_path.clone()),
                ]
            }
            Signal::User1 if self.setup.display_fps.is_some() => {
                vec![Action::RequestDump, Action::Log(Report::DumpRequested)]
            }
            Signal::User1 => vec![Action::Log(Report::NoDisplayToDump)],
            Signal::Terminate | Signal::Interrupt => {
                let mut actions = vec![
                    Action::Log(Report::Stopping {
                        signal: signal.name(),
                    }),
                    Action::Notify(Notice::Stopping),
                ];
                // What was learned since the last write, before the exit.
                if let Some(t) = self.trailers.as_mut() {
                    actions.extend(t.finish(now_ns));
                }
                actions.push(Action::Log(Report::Stopped {
                    cycles: self.stats.cycles,
                    sent: self.stats.sent,
                }));
                actions.push(Action::Exit);
                actions
            }
        }
    }

    /// Applies a configuration read after SIGHUP, or keeps the old one when
    /// the new one (or its DBC) is refused; READY either way.
    fn reload(&mut self, now_ns: i64, loaded: Result<Box<Config>, ConfigError>) -> Vec<Action> {
        let dbc = self.setup.dbc_override.as_deref();
        // Everything is built before anything is replaced, so a refusal
        // leaves the old configuration running whole.
        let candidate = loaded.map_err(DaemonError::from).and_then(|config| {
            let health = HealthEncoder::new(&config, dbc)?;
            let trailer_message = TrailerEncoder::new(&config, dbc)?;
            let mut params = config.pipeline_params(dbc)?;
            // The trailer's profile stays the prior: the tracker is kept
            // when the config's trailer did not change.
            if let Some(t) = &self.trailers {
                params.trailer = Some(t.trailer_params(&config));
            }
            Ok((config, health, trailer_message, params))
        });
        let mut actions = Vec::new();
        match candidate {
            Ok((config, health, trailer_message, params)) => {
                self.pipeline.reconfigure(params);
                self.health = health;
                self.trailer_message = trailer_message;
                self.summary.every_s = config.daemon.summary_interval_s;
                if self.setup.display_fps.is_some() {
                    actions.push(Action::ReconfigureDisplay(config.clone()));
                }
                self.config = *config;
                if let Some(t) = self.trailers.as_mut() {
                    actions.extend(t.reconfigure(now_ns, &self.config, &mut self.pipeline));
                }
                // The bus's filters follow the new plan: reopen at once.
                if self.link.open {
                    actions.push(Action::CloseBus);
                    self.link.open = false;
                }
                self.link.reopen_at_ns = Some(now_ns);
                actions.push(Action::Log(Report::Reloaded {
                    config: self.setup.config_path.clone(),
                    began_ns: self.reload_began_ns,
                }));
            }
            Err(e) => actions.push(Action::Log(Report::ReloadRefused {
                error: e.to_string(),
            })),
        }
        actions.push(Action::Notify(Notice::Ready));
        actions
    }

    /// The end of a wake-up: the timer cycle's duration, the frame to draw
    /// if one is due, and the reopen of a bus found lost.
    fn settle(&mut self, now_ns: i64) -> Vec<Action> {
        if let Some(began) = self.timer_cycle_began_ns.take()
            && self.stats.cycle_ns.len() < MAX_CYCLE_SAMPLES
        {
            self.stats
                .cycle_ns
                .push(now_ns.saturating_sub(began).max(0) as u64);
        }
        let mut actions = Vec::new();
        // A cycle ran in this wake-up: draw its advisory if a frame is due.
        if let Some((advisory, status)) = self.drawable.take()
            && self.setup.display_fps.is_some()
            && self.pacer.due(now_ns)
        {
            actions.push(Action::Draw {
                advisory: Box::new(advisory),
                status,
            });
        }
        if std::mem::take(&mut self.link.lost) && self.link.open {
            self.link.open = false;
            self.link.reopen_at_ns =
                Some(now_ns.saturating_add(self.link.backoff.as_nanos() as i64));
            actions.push(Action::Log(Report::BusLost {
                iface: self.setup.bus_name.clone(),
            }));
            actions.push(Action::CloseBus);
        }
        actions
    }
}
