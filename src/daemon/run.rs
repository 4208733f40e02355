//! The loop: one task, one `select!`, turning I/O into events for the
//! [`DaemonState`] and carrying out the actions it returns.

use super::health::ProcessUsage;
use super::notify::Notifier;
use super::report::Report;
use super::signals::SignalSource;
use super::state::{Action, DaemonState, Event, Setup};
use super::trailers::{ProfileOptions, StateDir, WriteOutcome};
use super::{DaemonError, RunOptions};
use crate::bus::{Bus, Clock};
use crate::config::Config;
use crate::profile::ProfileStore;
use crate::sink::screen::Display;
use std::collections::VecDeque;
use std::ops::ControlFlow;

/// Frames read at most per wake-up, so a flood cannot hold the loop.
pub const MAX_FRAMES_PER_READ: usize = 512;

/// The daemon's I/O: the bus, the clock it runs on, where its signals come
/// from, the service manager it reports to and the display it draws on.
pub struct Io<B, C, S, N> {
    pub bus: B,
    pub clock: C,
    pub signals: S,
    pub notifier: N,
    pub display: Option<Box<dyn Display + Send>>,
}

impl<B: Bus, C, S, N> std::fmt::Debug for Io<B, C, S, N> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Io")
            .field("bus", &self.bus.name())
            .field("display", &self.display.is_some())
            .finish_non_exhaustive()
    }
}

/// Runs the daemon on `config` until SIGTERM or SIGINT comes from
/// `io.signals`, with the config's trailer only (no profiles).
pub async fn run<B: Bus, C: Clock, S: SignalSource, N: Notifier>(
    config: Config,
    options: RunOptions,
    io: Io<B, C, S, N>,
) -> Result<(), DaemonError> {
    let setup = setup_of(options, &io);
    let state = DaemonState::new(config, setup)?;
    serve(state, None, io).await
}

/// [`run()`] with the trailer profiles: `profiles.state_dir` opened (made
/// if missing) as the store the learned profiles are kept in; a directory
/// that cannot be used is logged and the daemon runs without one.
pub async fn run_with_profiles<B: Bus, C: Clock, S: SignalSource, N: Notifier>(
    config: Config,
    options: RunOptions,
    profiles: ProfileOptions,
    io: Io<B, C, S, N>,
) -> Result<(), DaemonError> {
    let setup = setup_of(options, &io);
    let (store, dir) = match &profiles.state_dir {
        None => (None, StateDir::None),
        Some(path) => match ProfileStore::open(path) {
            Ok(store) => (Some(store), StateDir::Open(path.clone())),
            Err(e) => (
                None,
                StateDir::Failed {
                    error: e.to_string(),
                },
            ),
        },
    };
    let state = DaemonState::with_profiles(config, setup, profiles, dir)?;
    serve(state, store, io).await
}

fn setup_of<B: Bus, C, S, N: Notifier>(options: RunOptions, io: &Io<B, C, S, N>) -> Setup {
    Setup {
        config_path: options.config_path,
        dbc_override: options.dbc_override,
        bus_name: io.bus.name().to_owned(),
        display_fps: io.display.as_ref().map(|d| d.fps()),
        watchdog: io.notifier.watchdog_period(),
    }
}

async fn serve<B: Bus, C: Clock, S: SignalSource, N: Notifier>(
    state: DaemonState,
    store: Option<ProfileStore>,
    io: Io<B, C, S, N>,
) -> Result<(), DaemonError> {
    let mut shell = Shell {
        state,
        io,
        store,
        signals_open: true,
    };
    let usage = ProcessUsage::now();
    if shell.dispatch(Event::Started { usage }).await.is_continue() {
        while shell.wake().await.is_continue() {}
    }
    Ok(())
}

/// What woke the loop.
enum Wake {
    Signal(Option<super::signals::Signal>),
    Cycle,
    Summary,
    Frame(std::io::Result<crate::can::TimedFrame>),
    Reopen,
}

struct Shell<B, C, S, N> {
    state: DaemonState,
    io: Io<B, C, S, N>,
    /// The trailer profiles' state directory, when one is open.
    store: Option<ProfileStore>,
    /// The signal stream has not ended.
    signals_open: bool,
}

impl<B: Bus, C: Clock, S: SignalSource, N: Notifier> Shell<B, C, S, N> {
    /// One wake-up: waits for the first thing due, hands it to the state,
    /// and settles. `Break` when the daemon stops.
    async fn wake(&mut self) -> ControlFlow<()> {
        let now = self.io.clock.now_ns();
        let deadlines = self.state.deadlines(now);
        if deadlines.reopen_ns.is_some_and(|at| at <= now) {
            self.dispatch(Event::ReopenDue).await?;
            return self.dispatch(Event::Settle).await;
        }
        let clock = &self.io.clock;
        let cycle_at = clock.instant_at(deadlines.cycle_ns);
        let summary_at = clock.instant_at(deadlines.summary_ns);
        let reopen_at = deadlines.reopen_ns.map(|ns| clock.instant_at(ns));
        // With a sync message every frame may start a cycle, so the loop
        // wakes for each one. On the timer the frames wait in the bus's
        // queue (with their receive times) and the cycle reads them: one
        // wake-up per cycle instead of one per frame.
        let listen = self.state.bus_open() && self.state.synced();
        // Not `biased`: with a slow display (or a flood of frames) one
        // always-ready branch polled first would starve the others; tokio's
        // random order gives every ready branch its turn.
        let woke = tokio::select! {
            signal = self.io.signals.recv(), if self.signals_open => Wake::Signal(signal),
            () = tokio::time::sleep_until(cycle_at) => Wake::Cycle,
            () = tokio::time::sleep_until(summary_at) => Wake::Summary,
            received = self.io.bus.recv(), if listen => Wake::Frame(received),
            () = sleep_until_some(reopen_at) => Wake::Reopen,
        };
        match woke {
            Wake::Signal(Some(signal)) => self.dispatch(Event::Signal(signal)).await?,
            Wake::Signal(None) => self.signals_open = false,
            Wake::Cycle => {
                // Frames already queued belong to this cycle: read them first.
                self.drain(MAX_FRAMES_PER_READ).await?;
                self.dispatch(Event::CycleDue).await?;
            }
            Wake::Summary => {
                let usage = ProcessUsage::now();
                self.dispatch(Event::SummaryDue { usage }).await?;
            }
            Wake::Frame(Ok(frame)) => {
                self.dispatch(Event::Frame(frame)).await?;
                self.drain(MAX_FRAMES_PER_READ - 1).await?;
            }
            Wake::Frame(Err(e)) => {
                let error = e.to_string();
                self.dispatch(Event::ReadFailed { error }).await?;
            }
            // Reopened at the top of the next wake-up.
            Wake::Reopen => {}
        }
        self.dispatch(Event::Settle).await
    }

    /// Hands the frames already queued (at most `limit`) to the state.
    async fn drain(&mut self, limit: usize) -> ControlFlow<()> {
        for _ in 0..limit {
            match self.io.bus.try_recv() {
                Ok(Some(frame)) => self.dispatch(Event::Frame(frame)).await?,
                Ok(None) => break,
                Err(e) => {
                    let error = e.to_string();
                    return self.dispatch(Event::ReadFailed { error }).await;
                }
            }
        }
        ControlFlow::Continue(())
    }

    /// Hands one event to the state and carries out what it returns, and
    /// what the state returns for the results of those (a send's outcome,
    /// an open's, the configuration read), in order.
    async fn dispatch(&mut self, event: Event) -> ControlFlow<()> {
        let mut queue: VecDeque<Action> = self.state.handle(self.io.clock.now_ns(), event).into();
        while let Some(action) = queue.pop_front() {
            if let Some(answer) = self.execute(action).await? {
                let follow = self.state.handle(self.io.clock.now_ns(), answer);
                for action in follow.into_iter().rev() {
                    queue.push_front(action);
                }
            }
        }
        ControlFlow::Continue(())
    }

    /// Carries out one action; the event that answers it, if any.
    async fn execute(&mut self, action: Action) -> ControlFlow<(), Option<Event>> {
        let io = &mut self.io;
        let answer = match action {
            Action::Exit => return ControlFlow::Break(()),
            Action::OpenBus(filters) => Some(match io.bus.open(&filters) {
                Ok(()) => Event::BusOpened,
                Err(e) => Event::BusOpenFailed {
                    error: e.to_string(),
                },
            }),
            Action::CloseBus => {
                io.bus.close();
                None
            }
            Action::Send { frame, what } => Some(Event::Sent {
                what,
                result: io.bus.send(&frame).await,
            }),
            Action::Draw { advisory, status } => {
                if let Some(display) = io.display.as_mut() {
                    display.render(&advisory, &status);
                }
                None
            }
            Action::ReconfigureDisplay(config) => {
                if let Some(display) = io.display.as_mut()
                    && let Err(e) = display.reconfigure(&config)
                {
                    let error = e.to_string();
                    Report::DisplayKeptOldRig { error }.log(io.clock.now_ns());
                }
                None
            }
            Action::RequestDump => {
                if let Some(display) = io.display.as_mut() {
                    display.request_dump();
                }
                None
            }
            Action::LoadConfig(path) => {
                Some(Event::ConfigLoaded(Config::load(&path).map(Box::new)))
            }
            Action::Notify(notice) => {
                io.notifier.notify(notice);
                None
            }
            Action::Log(report) => {
                report.log(io.clock.now_ns());
                None
            }
            action @ (Action::ReadActive
            | Action::LoadProfile(_)
            | Action::SaveProfile { .. }
            | Action::SetActive(_)) => store_answer(self.store.as_mut(), action),
        };
        ControlFlow::Continue(answer)
    }
}

/// Carries out a profile action on the store (none open: no answer, and
/// the state asks for none without one).
fn store_answer(store: Option<&mut ProfileStore>, action: Action) -> Option<Event> {
    let store = store?;
    match action {
        Action::ReadActive => Some(Event::ActiveRead(store.active().map_err(|e| e.to_string()))),
        Action::LoadProfile(name) => Some(Event::ProfileLoaded {
            path: store.path_of(&name),
            result: store.load(&name).map_err(|e| e.to_string()),
            name,
        }),
        Action::SaveProfile {
            mut profile,
            reason,
        } => {
            profile.updated_unix_s = unix_now_s();
            Some(Event::ProfileWritten(WriteOutcome {
                result: store.save(&profile).map_err(|e| e.to_string()),
                profile: Some(profile),
                reason: Some(reason),
            }))
        }
        Action::SetActive(name) => Some(Event::ProfileWritten(WriteOutcome {
            result: store
                .set_active(&name)
                .map(|()| store.active_path())
                .map_err(|e| e.to_string()),
            profile: None,
            reason: None,
        })),
        _ => None,
    }
}

/// The wall clock, for a profile's `updated_unix_s` (the state keeps no
/// clock of its own; a clock before 1970 reads 0).
fn unix_now_s() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_secs()).unwrap_or(i64::MAX))
}

/// Sleeps until `at`; never wakes for `None`.
async fn sleep_until_some(at: Option<tokio::time::Instant>) {
    match at {
        Some(at) => tokio::time::sleep_until(at).await,
        None => std::future::pending().await,
    }
}
