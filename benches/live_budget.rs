//! The live resource budget (targets: <= 2 % of one core, peak RSS <= 20 MB):
//! the daemon itself (`daemon::run`, its state and its loop, on one tokio
//! current-thread runtime as `run` uses) at its real pace for
//! `TA_BUDGET_SECONDS` (default 20) of wall time: four input messages at
//! 100 Hz (the reference car's steering, wheel speeds and hitch angle from
//! the bundled drive, plus BRAKE_DATA, which the decoder ignores), the 50 Hz
//! advisory cycle with its TRAILER_ADVISORY frame, and 30 fps rendering at
//! 800x480 RGB565 by the daemon's display (after a cycle, tiles that
//! changed). This host has neither CAN nor a framebuffer, so the I/O is the
//! nearest the kernel offers: a child process (its CPU not counted) sends
//! the frames as datagrams on a Unix socket at their real pace, which the
//! daemon reads through a [`Bus`] of its own here ([`DatagramBus`]) at each
//! cycle as it reads its CAN socket queue, TRAILER_ADVISORY goes back the
//! same way, and each frame's changed rows are written with `pwrite` to a
//! file as the display writes them to /dev/fb0. CPU time and memory from
//! /proc, as the daemon's summary line reads them. Before it, a 50 Hz timer
//! loop doing nothing gives the floor: what a timer wake-up costs on this
//! machine.

use std::os::unix::fs::FileExt;
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use trailer_advisor::bus::{Bus, BusFilter, Clock, SendError, TokioClock};
use trailer_advisor::can::{CanFrame, FrameKind, MessageEncoder, SignalId, TimedFrame};
use trailer_advisor::config::{Config, ConfigError};
use trailer_advisor::core::advisor::Advisory;
use trailer_advisor::daemon::{
    self, Io, Notice, Notifier, ProcessUsage, RunOptions, Signal, cpu_percent,
};
use trailer_advisor::sink::screen::{Display, LiveDisplay};

fn main() {
    let seconds: u64 = std::env::var("TA_BUDGET_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let Ok(config) = Config::load(&root.join("firmware-config/default.toml")) else {
        eprintln!("live budget: cannot load firmware-config/default.toml");
        std::process::exit(1);
    };
    let Ok(log) = std::fs::read(root.join("drives/park-fig11.log")) else {
        eprintln!("live budget: cannot read drives/park-fig11.log");
        std::process::exit(1);
    };
    // The drive's frames in 10 ms groups, each with a BRAKE_DATA frame.
    let frames: Vec<TimedFrame> = trailer_advisor::logs::candump::records(&log)
        .filter_map(Result::ok)
        .map(|r| r.timed())
        .collect();
    let Some(t0) = frames.first().map(|f| f.timestamp_ns) else {
        eprintln!("live budget: the drive is empty");
        std::process::exit(1);
    };
    let mut groups: Vec<Vec<CanFrame>> = Vec::new();
    for f in &frames {
        let slot = ((f.timestamp_ns - t0) / 10_000_000) as usize;
        if groups.len() <= slot {
            groups.resize_with(slot + 1, Vec::new);
        }
        groups[slot].push(f.frame);
    }
    let brake = CanFrame {
        id: 0xD0,
        extended: false,
        kind: FrameKind::Classical,
        len: 8,
        data: [0; 64],
    };
    for g in &mut groups {
        g.push(brake);
    }

    if let Some(dir) = std::env::var_os(BUS_ENV) {
        let epoch_ns = std::env::var(EPOCH_ENV)
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or_else(unix_ns);
        bus_child(&PathBuf::from(dir), &groups, seconds, epoch_ns);
        return;
    }
    let dir = std::env::temp_dir().join(format!("ta-live-budget-{}", std::process::id()));
    let (Ok(()), Ok(exe)) = (std::fs::create_dir_all(&dir), std::env::current_exe()) else {
        eprintln!("live budget: cannot make {}", dir.display());
        std::process::exit(1);
    };
    let (Ok(rx), Ok(device)) = (
        UnixDatagram::bind(dir.join("daemon.sock")),
        std::fs::File::create(dir.join("fb0")),
    ) else {
        eprintln!(
            "live budget: cannot bind {}/daemon.sock or make fb0",
            dir.display()
        );
        std::process::exit(1);
    };
    if rx.set_nonblocking(true).is_err() {
        std::process::exit(1);
    }

    // As `run` builds it: timers and the I/O reactor.
    let Ok(rt) = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
    else {
        eprintln!("live budget: cannot start tokio");
        std::process::exit(1);
    };
    // The floor: the same 50 Hz timer loop doing nothing, in this process,
    // just before. Each wake-up of a timer costs the machine what it costs
    // (in a nested VM, exits for the timer and the halt); what the daemon
    // adds is the difference.
    let floor = rt.block_on(async {
        let mut cycle = tokio::time::interval(Duration::from_millis(20));
        let mut windows = Vec::new();
        let begin = Instant::now();
        let mut window = (ProcessUsage::now(), Instant::now());
        while begin.elapsed() < Duration::from_secs(seconds.div_ceil(2)) {
            cycle.tick().await;
            if window.1.elapsed() >= Duration::from_secs(1) {
                let now = (ProcessUsage::now(), Instant::now());
                if let Some(c) = cpu_percent(&window.0, &now.0, window.1.elapsed()) {
                    windows.push(c);
                }
                window = now;
            }
        }
        windows
    });
    let (Ok(display), Ok(meter)) = (
        LiveDisplay::offscreen(&config),
        Meter::new(&config, Duration::from_secs(1)),
    ) else {
        eprintln!("live budget: cannot build the display or the advisory decoder");
        std::process::exit(1);
    };
    let meter = Arc::new(Mutex::new(meter));
    let options = RunOptions {
        config_path: root.join("firmware-config/default.toml"),
        dbc_override: None,
    };
    let (stop, signals) = tokio::sync::mpsc::unbounded_channel();
    let (mut child, result) = rt.block_on(async {
        // The bus starts after the floor, so no backlog waits for the loop.
        // Both sides share one clock, the daemon's: it starts here, and the
        // bus stamps each frame with the time since then when it sends it,
        // as the kernel stamps a frame when it arrives (the wall clock
        // carries the origin across the processes; over a minute it does
        // not drift).
        let clock = TokioClock::start();
        let epoch_ns = unix_ns();
        let Ok(child) = std::process::Command::new(&exe)
            .env(BUS_ENV, &dir)
            .env(EPOCH_ENV, epoch_ns.to_string())
            .env("TA_BUDGET_SECONDS", seconds.to_string())
            .spawn()
        else {
            eprintln!("live budget: cannot start the bus process");
            std::process::exit(1);
        };
        let Ok(bus) = DatagramBus::new(rx, dir.join("bus.sock"), meter.clone()) else {
            eprintln!("live budget: cannot register the daemon's socket");
            std::process::exit(1);
        };
        let io = Io {
            bus,
            clock,
            signals,
            notifier: NoManager,
            display: Some(Box::new(FileDisplay {
                display,
                device,
                meter: meter.clone(),
            })),
        };
        // A second to settle (first frame, camera, allocations), then
        // measure for `seconds`, then SIGTERM.
        let end = async {
            let end = Duration::from_secs(1 + seconds);
            tokio::time::sleep_until(clock.instant_at(end.as_nanos() as i64)).await;
            let _ = stop.send(Signal::Terminate);
        };
        let (result, ()) = tokio::join!(daemon::run(config.clone(), options, io), end);
        (child, result)
    });
    if let Err(e) = result {
        eprintln!("live budget: the daemon did not start: {e}");
        std::process::exit(1);
    }
    let run = match Arc::try_unwrap(meter).map(Mutex::into_inner) {
        Ok(Ok(meter)) => meter.finish(),
        _ => {
            eprintln!("live budget: the meter is still shared");
            std::process::exit(1);
        }
    };
    let _ = child.kill();
    let _ = child.wait();
    let _ = std::fs::remove_dir_all(&dir);
    let secs = run.wall.as_secs_f64().max(1e-9);
    let per_s = |d: Duration| d.as_secs_f64() * 1e3 / secs;
    println!(
        "in the loop, per second of wall time: reading frames {:.2} ms, cycles {:.2} ms, rendering \
         and presenting {:.2} ms (per frame {:.0} us, {:.0} of {} rows presented)",
        per_s(run.t_in),
        per_s(run.t_cycle),
        per_s(run.t_render),
        run.t_render.as_secs_f64() * 1e6 / run.rendered.max(1) as f64,
        run.rows_presented as f64 / run.rendered.max(1) as f64,
        config.display.height
    );
    let quantile = |windows: &[f64], q: f64| {
        let mut sorted = windows.to_vec();
        sorted.sort_by(f64::total_cmp);
        sorted
            .get(((sorted.len() as f64 - 1.0) * q).round() as usize)
            .copied()
    };
    let windows = &run.windows;
    let show = |c: Option<f64>| c.map_or_else(|| "unknown".to_owned(), |c| format!("{c:.2} %"));
    // Time the hypervisor gave to others while this machine wanted to run
    // (all its CPUs, USER_HZ ticks): when it is high, CPU time counted here
    // includes waiting for the host.
    let ticks_per_s = 100.0;
    println!(
        "per-second windows ({}): median {}, min {}, max {}; machine steal {:.1} % of a core",
        windows.len(),
        show(quantile(windows, 0.5)),
        show(quantile(windows, 0.0)),
        show(quantile(windows, 1.0)),
        run.steal_ticks as f64 / ticks_per_s / secs * 100.0
    );
    println!(
        "live budget over {secs:.1} s: {:.0} input frames/s, {:.1} cycles/s, {:.1} frames/s rendered 800x480; \
         CPU {} of one core (median of 1 s windows {}); peak RSS {} KiB",
        run.frames as f64 / secs,
        run.cycles as f64 / secs,
        run.rendered as f64 / secs,
        show(run.cpu),
        show(quantile(windows, 0.5)),
        ProcessUsage::now().peak_rss_kib.unwrap_or(0)
    );
    println!(
        "floor: the same 50 Hz loop doing nothing, {} windows: median {}, min {}, max {}",
        floor.len(),
        show(quantile(&floor, 0.5)),
        show(quantile(&floor, 0.0)),
        show(quantile(&floor, 1.0)),
    );
    // A bus that fell behind (or a clock off) would leave the inputs timed
    // out and the loop on its cheap path: then the figure is not the budget.
    let valid_share = run.valid_cycles as f64 / run.cycles.max(1) as f64;
    println!(
        "cycles with every input valid: {} of {} ({:.1} %)",
        run.valid_cycles,
        run.cycles,
        valid_share * 100.0
    );
    if valid_share < 0.95 {
        eprintln!(
            "live budget: only {:.1} % of the cycles had every input valid (expected >= 95 %): \
             the bus did not keep pace, so the figure above is not the live budget",
            valid_share * 100.0
        );
        std::process::exit(1);
    }
}

/// What one run measured.
#[derive(Debug, Default)]
struct Run {
    frames: u64,
    cycles: u64,
    /// Cycles with every mapped input valid: the bus kept pace.
    valid_cycles: u64,
    rendered: u64,
    rows_presented: u64,
    t_in: Duration,
    t_cycle: Duration,
    t_render: Duration,
    /// CPU per one-second window, percent of one core.
    windows: Vec<f64>,
    wall: Duration,
    cpu: Option<f64>,
    steal_ticks: u64,
}

/// The bench's instruments: fed by the bus at each cycle (its drain of the
/// queue, its advisory) and by the display at each frame.
#[derive(Debug)]
struct Meter {
    run: Run,
    start: Instant,
    /// Measuring starts this long after `start`.
    warm: Duration,
    /// The current one-second window's first reading.
    window: Option<(ProcessUsage, Instant)>,
    /// The first reading after the warm-up, with the machine's steal time.
    first: Option<(ProcessUsage, Instant, u64)>,
    /// TRAILER_ADVISORY's encoder, to read its InputsValid, and the value
    /// that field has when every mapped input is valid.
    advisory: MessageEncoder,
    inputs_valid: SignalId,
    all_valid: u16,
    drain_began: Option<Instant>,
    cycle_began: Option<Instant>,
}

impl Meter {
    fn new(config: &Config, warm: Duration) -> Result<Self, String> {
        let plan = config.decode_plan(None).map_err(|e| e.to_string())?;
        let all_valid = plan
            .roles
            .iter()
            .fold(0u16, |mask, r| mask | (1 << r.role.index()));
        let advisory = config
            .output_encoder(None)
            .map_err(|e| e.to_string())?
            .ok_or("the config has no [can.output]")?;
        let inputs_valid = advisory
            .signal("InputsValid")
            .ok_or("TRAILER_ADVISORY lacks InputsValid")?;
        Ok(Self {
            run: Run::default(),
            start: Instant::now(),
            warm,
            window: None,
            first: None,
            advisory,
            inputs_valid,
            all_valid,
            drain_began: None,
            cycle_began: None,
        })
    }

    /// At the start of each cycle: after the warm-up, the counts start over
    /// and /proc is read once a second, not every cycle (reading it costs
    /// about what a cycle does).
    fn cycle_starts(&mut self) {
        if self.start.elapsed() < self.warm {
            return;
        }
        match &self.window {
            None => {
                let now = (ProcessUsage::now(), Instant::now());
                self.first = Some((now.0, now.1, machine_steal_ticks()));
                self.run = Run::default();
                self.window = Some(now);
            }
            Some((usage, at)) if at.elapsed() >= Duration::from_secs(1) => {
                let now = (ProcessUsage::now(), Instant::now());
                if let Some(c) = cpu_percent(usage, &now.0, now.1 - *at) {
                    self.run.windows.push(c);
                }
                self.window = Some(now);
            }
            _ => {}
        }
    }

    /// A TRAILER_ADVISORY handed to the bus: the end of a cycle.
    fn advisory_sent(&mut self, frame: &CanFrame) {
        if let Some(began) = self.cycle_began.take() {
            self.run.t_cycle += began.elapsed();
        }
        self.run.cycles += 1;
        let valid = self.advisory.decode(self.inputs_valid, &frame.data);
        if valid.round() as u16 == self.all_valid {
            self.run.valid_cycles += 1;
        }
    }

    fn finish(mut self) -> Run {
        if let Some((usage, at, steal)) = self.first {
            self.run.wall = at.elapsed();
            self.run.cpu = cpu_percent(&usage, &ProcessUsage::now(), self.run.wall);
            self.run.steal_ticks = machine_steal_ticks().saturating_sub(steal);
        }
        self.run
    }
}

/// The daemon's bus here: the frames the bus process sends as datagrams,
/// read without waiting at each cycle from the non-blocking socket (as the
/// daemon reads its CAN socket's queue), and TRAILER_ADVISORY sent back.
#[derive(Debug)]
struct DatagramBus {
    socket: UnixDatagram,
    /// The same socket in tokio's reactor, to wait on (with a sync message).
    waiter: tokio::net::UnixDatagram,
    peer: PathBuf,
    open: bool,
    meter: Arc<Mutex<Meter>>,
}

impl DatagramBus {
    fn new(socket: UnixDatagram, peer: PathBuf, meter: Arc<Mutex<Meter>>) -> std::io::Result<Self> {
        let waiter = tokio::net::UnixDatagram::from_std(socket.try_clone()?)?;
        Ok(Self {
            socket,
            waiter,
            peer,
            open: false,
            meter,
        })
    }

    fn meter(&self) -> std::sync::MutexGuard<'_, Meter> {
        self.meter
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }
}

impl Bus for DatagramBus {
    fn name(&self) -> &str {
        "daemon.sock"
    }

    fn open(&mut self, _accept: &[BusFilter]) -> std::io::Result<()> {
        self.open = true;
        Ok(())
    }

    fn close(&mut self) {
        self.open = false;
    }

    async fn recv(&mut self) -> std::io::Result<TimedFrame> {
        if !self.open {
            return std::future::pending().await;
        }
        let mut record = [0u8; RECORD_BYTES];
        loop {
            let n = self.waiter.recv(&mut record).await?;
            if let Some(timed) = decode_record(&record[..n]) {
                self.meter().run.frames += 1;
                return Ok(timed);
            }
        }
    }

    fn try_recv(&mut self) -> std::io::Result<Option<TimedFrame>> {
        if !self.open {
            return Ok(None);
        }
        let mut meter = self.meter();
        if meter.drain_began.is_none() {
            meter.cycle_starts();
            meter.drain_began = Some(Instant::now());
        }
        let mut record = [0u8; RECORD_BYTES];
        loop {
            match self.socket.recv(&mut record) {
                Ok(n) => {
                    if let Some(timed) = decode_record(&record[..n]) {
                        meter.run.frames += 1;
                        return Ok(Some(timed));
                    }
                }
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    if let Some(began) = meter.drain_began.take() {
                        meter.run.t_in += began.elapsed();
                    }
                    meter.cycle_began = Some(Instant::now());
                    return Ok(None);
                }
                Err(e) => return Err(e),
            }
        }
    }

    async fn send(&mut self, frame: &CanFrame) -> Result<(), SendError> {
        self.meter().advisory_sent(frame);
        let timed = TimedFrame {
            timestamp_ns: 0,
            frame: *frame,
        };
        self.socket
            .send_to(&encode_record(&timed), &self.peer)
            .map(drop)
            .map_err(SendError::Failed)
    }
}

/// The daemon's display, each frame's changed rows written to a file with
/// `pwrite`, as the framebuffer sink writes them to /dev/fb0.
struct FileDisplay {
    display: LiveDisplay,
    device: std::fs::File,
    meter: Arc<Mutex<Meter>>,
}

impl Display for FileDisplay {
    fn render(&mut self, latest: &Advisory, status: &[String]) {
        let began = Instant::now();
        self.display.render(latest, status);
        let frame = self.display.frame();
        let stride = frame.stride();
        let mut rows_presented = 0;
        for rows in self.display.presented_rows() {
            rows_presented += u64::from(rows.end - rows.start);
            let (a, b) = (rows.start as usize * stride, rows.end as usize * stride);
            let _ = self.device.write_all_at(&frame.bytes()[a..b], a as u64);
        }
        let mut meter = self
            .meter
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        meter.run.rows_presented += rows_presented;
        meter.run.rendered += 1;
        meter.run.t_render += began.elapsed();
    }

    fn request_dump(&mut self) {
        self.display.request_dump();
    }

    fn fps(&self) -> f64 {
        self.display.fps()
    }

    fn reconfigure(&mut self, config: &Config) -> Result<(), ConfigError> {
        self.display.reconfigure(config)
    }
}

/// No service manager.
struct NoManager;

impl Notifier for NoManager {
    fn notify(&mut self, _notice: Notice) {}

    fn watchdog_period(&self) -> Option<Duration> {
        None
    }
}

/// The machine's steal time so far (`/proc/stat`, all CPUs, USER_HZ ticks).
fn machine_steal_ticks() -> u64 {
    std::fs::read_to_string("/proc/stat")
        .ok()
        .and_then(|s| {
            s.lines()
                .next()
                .and_then(|l| l.split_whitespace().nth(8))
                .and_then(|v| v.parse().ok())
        })
        .unwrap_or(0)
}

/// Names the folder of the sockets, for the bus process.
const BUS_ENV: &str = "TA_BUDGET_BUS";
/// The daemon's start, nanoseconds since the Unix epoch, for the bus process.
const EPOCH_ENV: &str = "TA_BUDGET_EPOCH_NS";

fn unix_ns() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as i64)
}

/// One frame on the socket: timestamp, id, extended, FD,
/// length, 64 data bytes.
const RECORD_BYTES: usize = 8 + 4 + 3 + 64;

fn encode_record(timed: &TimedFrame) -> [u8; RECORD_BYTES] {
    let f = &timed.frame;
    let mut r = [0u8; RECORD_BYTES];
    r[..8].copy_from_slice(&timed.timestamp_ns.to_le_bytes());
    r[8..12].copy_from_slice(&f.id.to_le_bytes());
    r[12] = u8::from(f.extended);
    r[13] = u8::from(matches!(f.kind, FrameKind::Fd { .. }));
    r[14] = f.len;
    r[15..].copy_from_slice(&f.data);
    r
}

fn decode_record(r: &[u8]) -> Option<TimedFrame> {
    let r: &[u8; RECORD_BYTES] = r.try_into().ok()?;
    let mut data = [0u8; 64];
    data.copy_from_slice(&r[15..]);
    Some(TimedFrame {
        timestamp_ns: i64::from_le_bytes(r[..8].try_into().ok()?),
        frame: CanFrame {
            id: u32::from_le_bytes(r[8..12].try_into().ok()?),
            extended: r[12] != 0,
            kind: if r[13] != 0 {
                FrameKind::Fd {
                    brs: false,
                    esi: false,
                }
            } else {
                FrameKind::Classical
            },
            len: r[14],
            data,
        },
    })
}

/// The bus: sends each 10 ms group of frames at its time, each stamped as
/// the kernel would, on the daemon's clock (nanoseconds since `epoch_ns`,
/// the daemon's start on the wall clock) when it is sent, and reads what
/// the daemon sends back, until the daemon is gone.
fn bus_child(dir: &Path, groups: &[Vec<CanFrame>], seconds: u64, epoch_ns: i64) {
    let (Ok(socket), daemon) = (
        UnixDatagram::bind(dir.join("bus.sock")),
        dir.join("daemon.sock"),
    ) else {
        return;
    };
    if socket.set_nonblocking(true).is_err() {
        return;
    }
    let start = Instant::now();
    let mut sink = [0u8; RECORD_BYTES];
    for group in 0usize.. {
        let due = start + Duration::from_millis(10 * group as u64);
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        let timestamp_ns = unix_ns() - epoch_ns;
        for frame in &groups[group % groups.len()] {
            let timed = TimedFrame {
                timestamp_ns,
                frame: *frame,
            };
            // A full queue drops the frame, as a CAN socket's does; the
            // daemon gone ends the bus.
            if let Err(e) = socket.send_to(&encode_record(&timed), &daemon)
                && e.kind() != std::io::ErrorKind::WouldBlock
            {
                return;
            }
        }
        while socket.recv(&mut sink).is_ok() {}
        if start.elapsed() > Duration::from_secs(2 * seconds + 30) {
            return;
        }
    }
}
