//! The daemon's timing on any host: `daemon::run` on tokio's paused clock,
//! with an in-memory bus, signals from a channel, a recording service
//! manager and the log captured with the paused clock's time of each line.
//! The expected times are derived here from the rules (back-off 100 ms
//! doubling to 5 s; a watchdog ping at the first 20 ms cycle half a period
//! after the last; a summary every `daemon.summary_interval_s`), not read
//! back from the code. The kernel's part (SocketCAN, the notify socket) is
//! the vcan harness's (tests/vcan.rs, under QEMU).
#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::cell::RefCell;
use std::hash::{Hash, Hasher};
use std::path::{Path, PathBuf};
use std::rc::Rc;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::mpsc::{UnboundedReceiver, UnboundedSender, unbounded_channel};
use trailer_advisor::bus::{Bus, BusFilter, Clock, SendError, TokioClock};
use trailer_advisor::can::{CanFrame, TimedFrame};
use trailer_advisor::config::{Config, ConfigError};
use trailer_advisor::core::advisor::Advisory;
use trailer_advisor::daemon::{
    self, Action, DaemonState, Event, Io, Notice, Notifier, RunOptions, Setup, Signal,
};
use trailer_advisor::sink::screen::{Display, LiveDisplay};

const MS: i64 = 1_000_000;
const ADVISORY_ID: u32 = 0x3C0;
const HEALTH_ID: u32 = 0x3C1;

fn manifest(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// The default config with an absolute DBC path and `edit` applied,
/// written to `dir/vehicle.toml` (again on each call: a reload's new file).
fn write_config(dir: &Path, edit: impl Fn(&str) -> String) -> PathBuf {
    let text = std::fs::read_to_string(manifest("firmware-config/default.toml")).unwrap();
    let dbc = manifest("dbc/reference.dbc");
    let text = text.replace(
        "dbc = \"../dbc/reference.dbc\"",
        &format!("dbc = {:?}", dbc.display().to_string()),
    );
    let path = dir.join("vehicle.toml");
    std::fs::write(&path, edit(&text)).unwrap();
    path
}

fn with_daemon(lines: &'static str) -> impl Fn(&str) -> String {
    move |t| format!("{t}\n[daemon]\n{lines}\n")
}

// ---------------------------------------------------------------- the fakes

/// What the in-memory bus saw, times in ms on the daemon's clock.
#[derive(Debug, Default)]
struct BusLog {
    /// Open attempts: time, and whether it succeeded.
    opens: Vec<(i64, bool)>,
    closes: Vec<i64>,
    sent: Vec<(i64, CanFrame)>,
    filters: Vec<BusFilter>,
}

/// A bus in memory: frames from a channel (stamped by the sender), opens
/// and sends failing as the test says.
struct FakeBus {
    clock: TokioClock,
    log: Rc<RefCell<BusLog>>,
    /// Whether an open at this time (ns) fails.
    refuse_open: Box<dyn Fn(i64) -> bool>,
    /// Whether a send at this time (ns) finds the interface gone.
    gone: Box<dyn Fn(i64) -> bool>,
    frames: UnboundedReceiver<TimedFrame>,
    open: bool,
}

impl FakeBus {
    fn new(clock: TokioClock) -> (Self, Rc<RefCell<BusLog>>, UnboundedSender<TimedFrame>) {
        let log = Rc::new(RefCell::new(BusLog::default()));
        let (tx, frames) = unbounded_channel();
        let bus = Self {
            clock,
            log: log.clone(),
            refuse_open: Box::new(|_| false),
            gone: Box::new(|_| false),
            frames,
            open: false,
        };
        (bus, log, tx)
    }
}

impl Bus for FakeBus {
    fn name(&self) -> &str {
        "fake0"
    }

    fn open(&mut self, accept: &[BusFilter]) -> std::io::Result<()> {
        let now = self.clock.now_ns();
        let refused = (self.refuse_open)(now);
        let mut log = self.log.borrow_mut();
        log.opens.push((now / MS, !refused));
        if refused {
            return Err(std::io::Error::from_raw_os_error(19));
        }
        log.filters = accept.to_vec();
        self.open = true;
        Ok(())
    }

    fn close(&mut self) {
        self.log.borrow_mut().closes.push(self.clock.now_ns() / MS);
        self.open = false;
    }

    async fn recv(&mut self) -> std::io::Result<TimedFrame> {
        if !self.open {
            return std::future::pending().await;
        }
        match self.frames.recv().await {
            Some(frame) => Ok(frame),
            None => std::future::pending().await,
        }
    }

    fn try_recv(&mut self) -> std::io::Result<Option<TimedFrame>> {
        Ok(if self.open {
            self.frames.try_recv().ok()
        } else {
            None
        })
    }

    async fn send(&mut self, frame: &CanFrame) -> Result<(), SendError> {
        let now = self.clock.now_ns();
        assert!(self.open, "a send at {} ms on a closed bus", now / MS);
        if (self.gone)(now) {
            return Err(SendError::Gone(std::io::Error::from_raw_os_error(6)));
        }
        self.log.borrow_mut().sent.push((now / MS, *frame));
        Ok(())
    }
}

/// The service manager: every notification with its time (ms).
#[derive(Clone)]
struct Notes {
    clock: TokioClock,
    watchdog: Option<Duration>,
    got: Rc<RefCell<Vec<(i64, Notice)>>>,
}

impl Notes {
    fn new(clock: TokioClock, watchdog: Option<Duration>) -> Self {
        Self {
            clock,
            watchdog,
            got: Rc::default(),
        }
    }

    fn times_of(&self, notice: Notice) -> Vec<i64> {
        self.got
            .borrow()
            .iter()
            .filter(|(_, n)| *n == notice)
            .map(|(t, _)| *t)
            .collect()
    }

    /// Everything but the watchdog's pings, in order.
    fn states(&self) -> Vec<(i64, Notice)> {
        self.got
            .borrow()
            .iter()
            .copied()
            .filter(|(_, n)| *n != Notice::Watchdog)
            .collect()
    }
}

impl Notifier for Notes {
    fn notify(&mut self, notice: Notice) {
        self.got
            .borrow_mut()
            .push((self.clock.now_ns() / MS, notice));
    }

    fn watchdog_period(&self) -> Option<Duration> {
        self.watchdog
    }
}

/// The log, each line with the paused clock's time (ms) when written.
#[derive(Clone)]
struct Journal {
    clock: TokioClock,
    lines: Arc<Mutex<Vec<(i64, String)>>>,
}

thread_local! {
    /// The journal of the test on this thread (each `#[tokio::test]` runs
    /// its current-thread runtime on its own thread).
    static THIS_THREAD: RefCell<Option<Journal>> = const { RefCell::new(None) };
}

/// One global subscriber for the whole test binary, writing each line to
/// the journal of the thread it comes from: with one subscriber, whether a
/// log line is wanted does not depend on which test reached it first.
struct ToThisThread;

struct JournalLine {
    journal: Option<Journal>,
    text: Vec<u8>,
}

impl std::io::Write for JournalLine {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.text.extend_from_slice(buf);
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Drop for JournalLine {
    fn drop(&mut self) {
        let text = String::from_utf8_lossy(&self.text).trim_end().to_owned();
        if let Some(journal) = &self.journal
            && !text.is_empty()
        {
            let t = journal.clock.now_ns() / MS;
            journal.lines.lock().unwrap().push((t, text));
        }
    }
}

impl<'a> tracing_subscriber::fmt::MakeWriter<'a> for ToThisThread {
    type Writer = JournalLine;

    fn make_writer(&'a self) -> JournalLine {
        JournalLine {
            journal: THIS_THREAD.with(|j| j.borrow().clone()),
            text: Vec::new(),
        }
    }
}

/// Stops capturing this thread's log when dropped.
struct Capturing;

impl Drop for Capturing {
    fn drop(&mut self) {
        THIS_THREAD.with(|j| j.borrow_mut().take());
    }
}

impl Journal {
    /// Captures this thread's log from now on.
    fn capture(clock: TokioClock) -> (Self, Capturing) {
        static GLOBAL: std::sync::Once = std::sync::Once::new();
        GLOBAL.call_once(|| {
            let subscriber = tracing_subscriber::fmt()
                .with_writer(ToThisThread)
                .with_ansi(false)
                .without_time()
                .with_max_level(tracing::Level::INFO)
                .finish();
            tracing::subscriber::set_global_default(subscriber).unwrap();
        });
        let journal = Self {
            clock,
            lines: Arc::default(),
        };
        THIS_THREAD.with(|j| *j.borrow_mut() = Some(journal.clone()));
        (journal, Capturing)
    }

    fn with(&self, text: &str) -> Vec<(i64, String)> {
        self.lines
            .lock()
            .unwrap()
            .iter()
            .filter(|(_, l)| l.contains(text))
            .cloned()
            .collect()
    }

    fn dump(&self) -> String {
        let lines = self.lines.lock().unwrap();
        lines
            .iter()
            .map(|(t, l)| format!("{t:>6} ms {l}"))
            .collect::<Vec<_>>()
            .join("\n")
    }
}

/// `name=value` of a summary line (quotes dropped), as the vcan harness
/// reads it.
fn field(line: &str, name: &str) -> String {
    line.split_whitespace()
        .find_map(|w| w.strip_prefix(&format!("{name}=")))
        .unwrap_or_else(|| panic!("no {name} in {line}"))
        .trim_matches('"')
        .to_owned()
}

fn num(line: &str, name: &str) -> f64 {
    field(line, name).parse().unwrap()
}

/// The daemon on the configuration at `path`, over `bus`, as a future to
/// join with the test's script, and the sender of its signals.
fn start(
    clock: TokioClock,
    path: &Path,
    bus: FakeBus,
    notifier: Notes,
    display: Option<Box<dyn Display + Send>>,
) -> (
    impl std::future::Future<Output = Result<(), daemon::DaemonError>>,
    UnboundedSender<Signal>,
) {
    let config = Config::load(path).unwrap();
    let (signals, signal_rx) = unbounded_channel();
    let io = Io {
        bus,
        clock,
        signals: signal_rx,
        notifier,
        display,
    };
    let options = RunOptions {
        config_path: path.to_owned(),
        dbc_override: None,
    };
    (daemon::run(config, options, io), signals)
}

/// Sleeps until `ms` on the daemon's clock.
async fn at(clock: &TokioClock, ms: i64) {
    tokio::time::sleep_until(clock.instant_at(ms * MS)).await;
}

// ---------------------------------------------------------------- the tests

/// The bus refuses to open for the first 12 s: the attempts come 100, 200,
/// 400, 800, 1600, 3200 ms apart, then every 5 s (the cap); READY is sent
/// after the first attempt, not when the bus comes. Once open, a send that
/// finds the interface gone (at 20 s) closes it and the reopen comes after
/// the first wait again (100 ms): an open resets the back-off.
#[tokio::test(start_paused = true)]
async fn reopen_back_off_doubles_from_100_ms_to_5_s_and_restarts_after_an_open() {
    let clock = TokioClock::start();
    let (journal, _guard) = Journal::capture(clock);
    let dir = tempfile::tempdir().unwrap();
    let path = write_config(dir.path(), str::to_owned);
    let (mut bus, bus_log, _frames) = FakeBus::new(clock);
    bus.refuse_open = Box::new(|t| t < 12_000 * MS);
    bus.gone = Box::new(|t| t == 20_000 * MS);
    let notes = Notes::new(clock, None);
    let (daemon, signals) = start(clock, &path, bus, notes.clone(), None);
    let script = async {
        at(&clock, 21_000).await;
        signals.send(Signal::Terminate).unwrap();
    };
    let (result, ()) = tokio::join!(daemon, script);
    result.unwrap();

    let log = bus_log.borrow();
    let attempts: Vec<i64> = log.opens.iter().map(|(t, _)| *t).collect();
    assert_eq!(
        attempts,
        [0, 100, 300, 700, 1500, 3100, 6300, 11300, 16300, 20100],
        "{}",
        journal.dump()
    );
    let gaps: Vec<i64> = attempts[..9].windows(2).map(|w| w[1] - w[0]).collect();
    assert_eq!(gaps, [100, 200, 400, 800, 1600, 3200, 5000, 5000]);
    assert_eq!(
        log.opens.iter().filter(|(_, ok)| *ok).count(),
        2,
        "{:?}",
        log.opens
    );
    assert_eq!(log.closes, [20_000]);
    // The refusals are logged with the wait that follows each.
    let waits: Vec<f64> = journal
        .with("cannot open CAN socket; retrying")
        .iter()
        .map(|(_, l)| num(l, "retry_in_ms"))
        .collect();
    assert_eq!(
        waits,
        [100.0, 200.0, 400.0, 800.0, 1600.0, 3200.0, 5000.0, 5000.0]
    );
    assert_eq!(journal.with("CAN interface gone or failing").len(), 1);
    assert_eq!(journal.with("CAN socket open").len(), 2);
    // Advisories only while open: from 16.3 s to 20 s (the one at 20 s found
    // the interface gone) and again from 20.1 s, one per 20 ms cycle.
    let sent: Vec<i64> = log.sent.iter().map(|(t, _)| *t).collect();
    // (A cycle at the same time as an open falls on either side of it.)
    assert!(
        sent.iter()
            .all(|&t| (16_300..20_000).contains(&t) || t >= 20_100),
        "{sent:?}"
    );
    let first_stretch = sent.iter().filter(|&&t| t < 20_000).count();
    assert!((184..=185).contains(&first_stretch), "{sent:?}");
    let second = sent.iter().filter(|&&t| t >= 20_100).count();
    assert!(
        (44..=46).contains(&second),
        "{second} advisories after the reopen"
    );
    assert!(log.sent.iter().all(|(_, f)| f.id == ADVISORY_ID));
    assert_eq!(
        notes.states(),
        [(0, Notice::Ready), (21_000, Notice::Stopping)]
    );
    assert_eq!(journal.with("SIGTERM: stopping").len(), 1);
    assert_eq!(journal.with(" stopped").len(), 1);
}

/// SIGHUP with a broken file (wheelbase 0.1 m) at 2.5 s: RELOADING then
/// READY, the refusal logged naming the key, the bus left open and the old
/// configuration in force (the summary stays at 1 s). SIGHUP with a good
/// file (summary every 2 s) at 5.5 s: RELOADING then READY, the reload
/// logged, the bus reopened at once for the new plan's filters, and the
/// summaries 2 s apart from the one already booked on.
#[tokio::test(start_paused = true)]
async fn sighup_refuses_a_broken_config_and_applies_a_good_one() {
    let clock = TokioClock::start();
    let (journal, _guard) = Journal::capture(clock);
    let dir = tempfile::tempdir().unwrap();
    let path = write_config(dir.path(), with_daemon("summary_interval_s = 1.0"));
    let (bus, bus_log, _frames) = FakeBus::new(clock);
    let notes = Notes::new(clock, None);
    let (daemon, signals) = start(clock, &path, bus, notes.clone(), None);
    let script = async {
        at(&clock, 2_500).await;
        write_config(dir.path(), |t| {
            let broken = t.replace("wheelbase_m = 2.80", "wheelbase_m = 0.1");
            assert_ne!(broken, t, "no wheelbase line to break");
            format!("{broken}\n[daemon]\nsummary_interval_s = 2.0\n")
        });
        signals.send(Signal::Hangup).unwrap();
        at(&clock, 5_500).await;
        write_config(dir.path(), with_daemon("summary_interval_s = 2.0"));
        signals.send(Signal::Hangup).unwrap();
        at(&clock, 10_500).await;
        signals.send(Signal::Interrupt).unwrap();
    };
    let (result, ()) = tokio::join!(daemon, script);
    result.unwrap();

    assert_eq!(
        notes.states(),
        [
            (0, Notice::Ready),
            (2_500, Notice::Reloading),
            (2_500, Notice::Ready),
            (5_500, Notice::Reloading),
            (5_500, Notice::Ready),
            (10_500, Notice::Stopping),
        ]
    );
    let refused = journal.with("new configuration refused");
    assert_eq!(refused.len(), 1, "{}", journal.dump());
    assert_eq!(refused[0].0, 2_500);
    assert!(refused[0].1.contains("wheelbase_m"), "{}", refused[0].1);
    let reloaded = journal.with("configuration reloaded");
    assert_eq!(reloaded.len(), 1, "{}", journal.dump());
    assert_eq!(reloaded[0].0, 5_500);
    let summaries: Vec<i64> = journal.with(" summary ").iter().map(|(t, _)| *t).collect();
    assert_eq!(
        summaries,
        [1_000, 2_000, 3_000, 4_000, 5_000, 6_000, 8_000, 10_000],
        "{}",
        journal.dump()
    );
    let log = bus_log.borrow();
    assert_eq!(log.opens, [(0, true), (5_500, true)]);
    assert_eq!(log.closes, [5_500]);
    assert_eq!(log.filters.len(), 3, "{:?}", log.filters);
    assert_eq!(journal.with("SIGINT: stopping").len(), 1);
}

/// The refused and the accepted reload on the state itself: the old
/// configuration stays whole after a refusal (of the file, or of its DBC),
/// the new one is in force after a good file, and READY closes both.
#[test]
fn a_refused_reload_keeps_the_old_configuration_whole() {
    let dir = tempfile::tempdir().unwrap();
    let path = write_config(dir.path(), str::to_owned);
    let config = Config::load(&path).unwrap();
    let setup = Setup {
        config_path: path.clone(),
        dbc_override: None,
        bus_name: "fake0".into(),
        display_fps: Some(30.0),
        watchdog: None,
    };
    let mut state = DaemonState::new(config, setup).unwrap();
    state.handle(
        0,
        Event::Started {
            usage: Default::default(),
        },
    );
    state.handle(0, Event::BusOpened);
    let hup = state.handle(1_000 * MS, Event::Signal(Signal::Hangup));
    assert!(
        matches!(&hup[..], [Action::Notify(Notice::Reloading), Action::LoadConfig(p)] if *p == path),
        "{hup:?}"
    );

    let refuse = |state: &mut DaemonState, loaded: Result<Box<Config>, ConfigError>| {
        let actions = state.handle(1_000 * MS, Event::ConfigLoaded(loaded));
        assert!(
            matches!(
                &actions[..],
                [
                    Action::Log(trailer_advisor::daemon::Report::ReloadRefused { .. }),
                    Action::Notify(Notice::Ready)
                ]
            ),
            "{actions:?}"
        );
        assert_eq!(state.config().vehicle.wheelbase_m, 2.80);
        assert_eq!(state.config().trailer.length_m, 2.5);
        assert!(state.bus_open());
    };
    write_config(dir.path(), |t| {
        t.replace("wheelbase_m = 2.80", "wheelbase_m = 0.1")
    });
    refuse(&mut state, Config::load(&path).map(Box::new));
    // A file that parses but names a DBC that is not there.
    write_config(dir.path(), |t| {
        t.replace("length_m = 2.5 ", "length_m = 4.0 ")
            .replace("reference.dbc", "missing.dbc")
    });
    let no_dbc = Config::load(&path);
    assert!(no_dbc.is_ok(), "the file itself is valid");
    refuse(&mut state, no_dbc.map(Box::new));

    write_config(dir.path(), |t| {
        t.replace("length_m = 2.5 ", "length_m = 4.0 ")
    });
    let actions = state.handle(
        1_000 * MS,
        Event::ConfigLoaded(Config::load(&path).map(Box::new)),
    );
    assert!(
        matches!(
            &actions[..],
            [
                Action::ReconfigureDisplay(c),
                Action::CloseBus,
                Action::Log(trailer_advisor::daemon::Report::Reloaded { began_ns: 1_000_000_000, .. }),
                Action::Notify(Notice::Ready)
            ] if c.trailer.length_m == 4.0
        ),
        "{actions:?}"
    );
    assert_eq!(state.config().trailer.length_m, 4.0);
    assert!(!state.bus_open());
    assert_eq!(state.deadlines(1_000 * MS).reopen_ns, Some(1_000 * MS));
}

/// Under a watchdog the cycle pings at the first 20 ms cycle at least half
/// a period after the last ping: with WatchdogSec 1 s, every 500 ms; with
/// 0.3 s, every 160 ms (150 ms rounded up to the cycle), and on, with the
/// bus absent (the advisory runs as "unavailable").
#[tokio::test(start_paused = true)]
async fn watchdog_pings_at_half_the_period_on_the_cycle() {
    for (period_ms, refuse_open, expected) in [
        (1_000, false, (1..=6).map(|k| k * 500).collect::<Vec<i64>>()),
        (300, true, (1..=18).map(|k| k * 160).collect::<Vec<i64>>()),
    ] {
        let clock = TokioClock::start();
        let dir = tempfile::tempdir().unwrap();
        let path = write_config(dir.path(), str::to_owned);
        let (mut bus, bus_log, _frames) = FakeBus::new(clock);
        bus.refuse_open = Box::new(move |_| refuse_open);
        let notes = Notes::new(clock, Some(Duration::from_millis(period_ms)));
        let (daemon, signals) = start(clock, &path, bus, notes.clone(), None);
        let script = async {
            at(&clock, 3_010).await;
            signals.send(Signal::Terminate).unwrap();
        };
        let (result, ()) = tokio::join!(daemon, script);
        result.unwrap();
        assert_eq!(
            notes.times_of(Notice::Watchdog),
            expected,
            "WatchdogSec {period_ms} ms"
        );
        assert_eq!(notes.times_of(Notice::Ready), [0]);
        let opened = bus_log.borrow().opens.iter().any(|(_, ok)| *ok);
        assert_eq!(opened, !refuse_open);
    }
}

/// `daemon.summary_interval_s = 1` with `health_message`: a summary line
/// every second counting that interval (50 cycles of 20 ms, each an
/// advisory sent; 100 frames/s of an unmapped id, all ignored), and an
/// ADVISOR_HEALTH frame beside each with the line's figures (bus online,
/// the peak RSS, no input frames). The counts start over each interval.
#[tokio::test(start_paused = true)]
async fn a_summary_and_a_health_frame_every_interval() {
    let clock = TokioClock::start();
    let (journal, _guard) = Journal::capture(clock);
    let dir = tempfile::tempdir().unwrap();
    let path = write_config(
        dir.path(),
        with_daemon("summary_interval_s = 1.0\nhealth_message = \"ADVISOR_HEALTH\""),
    );
    let (bus, bus_log, frames) = FakeBus::new(clock);
    let notes = Notes::new(clock, None);
    let (daemon, signals) = start(clock, &path, bus, notes.clone(), None);
    let unmapped = CanFrame::classical(0x123, false, &[0; 8]).unwrap();
    let script = async {
        // Every 10 ms from 5 ms on (between the cycles), stamped when sent.
        for k in 0..425 {
            at(&clock, 5 + 10 * k).await;
            let timestamp_ns = clock.now_ns();
            frames
                .send(TimedFrame {
                    timestamp_ns,
                    frame: unmapped,
                })
                .unwrap();
        }
        at(&clock, 4_250).await;
        signals.send(Signal::Terminate).unwrap();
    };
    let (result, ()) = tokio::join!(daemon, script);
    result.unwrap();

    let summaries = journal.with(" summary ");
    let times: Vec<i64> = summaries.iter().map(|(t, _)| *t).collect();
    assert_eq!(times, [1_000, 2_000, 3_000, 4_000], "{}", journal.dump());
    let mut cycles_total = 0.0;
    for (t, line) in &summaries {
        // The cycle at the summary's own time falls on either side.
        let cycles = num(line, "cycles");
        assert!((49.0..=51.0).contains(&cycles), "at {t} ms: {line}");
        assert_eq!(num(line, "sent"), cycles, "{line}");
        // The frames are read at the cycles: those of 985 and 995 ms with
        // the cycle at 1000 ms, before or after the summary.
        let ignored = num(line, "ignored");
        assert!((98.0..=102.0).contains(&ignored), "{line}");
        assert_eq!(num(line, "frames_per_s"), ignored, "{line}");
        assert_eq!(num(line, "rejected"), 0.0, "{line}");
        assert_eq!(num(line, "send_errors"), 0.0, "{line}");
        assert_eq!(num(line, "reopen_attempts"), 0.0, "{line}");
        assert_eq!(field(line, "bus_online"), "true", "{line}");
        // No input frame was answered: the histogram is empty.
        assert_eq!(
            field(line, "latency_hist").matches(":0").count(),
            11,
            "{line}"
        );
        cycles_total += cycles;
    }
    // Cycles at 0, 20, ..., 4000 ms: 200 before the last summary, or 201
    // when the one at 4000 ms came first.
    assert!((200.0..=201.0).contains(&cycles_total), "{cycles_total}");

    let dbc = trailer_advisor::can::DbcFile::load(&manifest("dbc/reference.dbc")).unwrap();
    let health = trailer_advisor::can::MessageEncoder::new(
        &dbc,
        "ADVISOR_HEALTH",
        trailer_advisor::can::E2eKind::Crc8SaeJ1850,
        Some("HealthCounter"),
        Some("HealthCrc"),
        0x0202,
    )
    .unwrap();
    let log = bus_log.borrow();
    let healths: Vec<&(i64, CanFrame)> =
        log.sent.iter().filter(|(_, f)| f.id == HEALTH_ID).collect();
    assert_eq!(healths.iter().map(|(t, _)| *t).collect::<Vec<_>>(), times);
    for ((_, frame), (_, line)) in healths.iter().zip(&summaries) {
        let get = |name: &str| health.decode(health.signal(name).unwrap(), &frame.data);
        assert_eq!(get("BusOnline"), 1.0);
        assert_eq!(get("InputFrameRate"), 0.0);
        let peak_mib = num(line, "peak_rss_kib") / 1024.0;
        assert!(
            (get("PeakRss") - peak_mib).abs() <= 0.2,
            "{} against {line}",
            get("PeakRss")
        );
    }
    let advisories = log.sent.iter().filter(|(_, f)| f.id == ADVISORY_ID).count();
    assert_eq!(advisories, 4_250 / 20 + 1);
}

// ------------------------------------------------------- the display on SIGHUP

/// The daemon's display: the live one drawing in memory, with a hash of
/// each frame drawn and its time.
struct Recorder {
    display: LiveDisplay,
    clock: TokioClock,
    frames: Vec<(i64, u64)>,
}

#[derive(Clone)]
struct SharedDisplay(Arc<Mutex<Recorder>>);

impl Display for SharedDisplay {
    fn render(&mut self, latest: &Advisory, status: &[String]) {
        let mut r = self.0.lock().unwrap();
        r.display.render(latest, status);
        let mut hasher = std::collections::hash_map::DefaultHasher::new();
        r.display.frame().bytes().hash(&mut hasher);
        let t = r.clock.now_ns() / MS;
        r.frames.push((t, hasher.finish()));
    }

    fn request_dump(&mut self) {
        self.0.lock().unwrap().display.request_dump();
    }

    fn fps(&self) -> f64 {
        self.0.lock().unwrap().display.fps()
    }

    fn reconfigure(&mut self, config: &Config) -> Result<(), ConfigError> {
        self.0.lock().unwrap().display.reconfigure(config)
    }
}

/// Frames drawn by a daemon on an idle bus that gets SIGHUP at 1.5 s with
/// the file rewritten by `edit`.
async fn frames_around_a_reload(edit: impl Fn(&str) -> String) -> Vec<(i64, u64)> {
    let clock = TokioClock::start();
    let dir = tempfile::tempdir().unwrap();
    let path = write_config(dir.path(), str::to_owned);
    let recorder = SharedDisplay(Arc::new(Mutex::new(Recorder {
        display: LiveDisplay::offscreen(&Config::load(&path).unwrap()).unwrap(),
        clock,
        frames: Vec::new(),
    })));
    let (bus, _bus_log, _frames) = FakeBus::new(clock);
    let (daemon, signals) = start(
        clock,
        &path,
        bus,
        Notes::new(clock, None),
        Some(Box::new(recorder.clone())),
    );
    let script = async {
        at(&clock, 1_500).await;
        write_config(dir.path(), &edit);
        signals.send(Signal::Hangup).unwrap();
        at(&clock, 1_990).await;
        signals.send(Signal::Terminate).unwrap();
    };
    let (result, ()) = tokio::join!(daemon, script);
    result.unwrap();
    recorder.0.lock().unwrap().frames.clone()
}

/// A reload that makes the trailer 4 m instead of 2.5 m changes the frame
/// drawn (its jackknife angle, so the hitch view's zones), though the bus
/// is silent and the advisory the same: the display draws the new rig. A
/// reload of the same file leaves the frame as it was.
#[tokio::test(start_paused = true)]
async fn a_reload_that_changes_the_trailer_changes_the_frame() {
    let same = frames_around_a_reload(str::to_owned).await;
    let longer = frames_around_a_reload(|t| {
        let edited = t.replace("length_m = 2.5 ", "length_m = 4.0 ");
        assert_ne!(edited, t, "no trailer length line");
        edited
    })
    .await;
    // 30 fps from 50 Hz cycles: 3 cycles in 5 drawn, 60 frames in 2 s.
    assert!((59..=61).contains(&same.len()), "{} frames", same.len());
    assert_eq!(
        same.iter().map(|(t, _)| *t).collect::<Vec<_>>(),
        longer.iter().map(|(t, _)| *t).collect::<Vec<_>>()
    );
    let before = |frames: &[(i64, u64)]| -> Vec<u64> {
        frames
            .iter()
            .filter(|(t, _)| *t < 1_500)
            .map(|(_, h)| *h)
            .collect()
    };
    let after = |frames: &[(i64, u64)]| -> Vec<u64> {
        frames
            .iter()
            .filter(|(t, _)| *t > 1_500)
            .map(|(_, h)| *h)
            .collect()
    };
    assert_eq!(
        before(&same),
        before(&longer),
        "the runs differ before the reload"
    );
    let idle = *before(&same).last().unwrap();
    assert!(
        after(&same).iter().all(|&h| h == idle),
        "the same file changed the frame"
    );
    let drawn = after(&longer);
    assert!(!drawn.is_empty());
    assert!(
        drawn.iter().all(|&h| h != idle),
        "the 4 m trailer is not drawn after the reload: the frame is the 2.5 m one's"
    );
}
