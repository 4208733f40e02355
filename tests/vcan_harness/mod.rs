//! The vcan tests' harness: the real release binary, can-utils and test
//! threads on a SocketCAN interface, and the advisory frames they leave on
//! it, decoded with the DBC layout of `TRAILER_ADVISORY`.
//!
//! Everything that can fail prints context when the test panics: a
//! [`Daemon`] shows its stderr, a [`Candump`] the tail of its log. Times are
//! the test process's monotonic clock (`Instant`) for what the test sends and
//! receives itself, and candump's kernel timestamps for what it records.
// Helpers outside #[test] functions unwrap too: a failure is a test failure.
#![allow(clippy::unwrap_used, clippy::expect_used)]
#![allow(dead_code)]

use crate::can_support::{J1850, e2e_byte0};
use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;
use socketcan::{CanAnyFrame, CanFdSocket, CanFilter, Socket, SocketOptions};
use std::fmt::Write as _;
use std::io::ErrorKind;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime};
use trailer_advisor::can::{CanFrame, MessageEncoder, SignalId};
use trailer_advisor::config::Config;
use trailer_advisor::logs::candump;

/// `TRAILER_ADVISORY`'s id (dbc/reference.dbc).
pub const ADVISORY_ID: u32 = 0x3C0;
/// The advisory cycle (GenMsgCycleTime 20 ms, `daemon.cycle_hz` 50).
pub const CYCLE: Duration = Duration::from_millis(20);
/// The input messages' cycle (GenMsgCycleTime 10 ms).
pub const INPUT_CYCLE: Duration = Duration::from_millis(10);

/// `InputsValid` bits (the `Role` discriminants).
pub mod bit {
    pub const STEERING_ANGLE: u16 = 1 << 0;
    pub const STEERING_RATE: u16 = 1 << 1;
    pub const WHEELS: u16 = 0b1111 << 2;
    pub const VEHICLE_SPEED: u16 = 1 << 6;
    pub const DIRECTION: u16 = 1 << 7;
    pub const HITCH_ANGLE: u16 = 1 << 8;
    pub const HITCH_STATUS: u16 = 1 << 9;
    pub const STEERING: u16 = STEERING_ANGLE | STEERING_RATE;
    pub const HITCH: u16 = HITCH_ANGLE | HITCH_STATUS;
    /// Every role default.toml maps (it has wheel speeds, not a vehicle
    /// speed signal).
    pub const ALL_MAPPED: u16 = STEERING | WHEELS | DIRECTION | HITCH;
}

pub fn manifest(relative: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(relative)
}

/// The binary under test: `TA_BIN`, else the release build.
pub fn bin() -> PathBuf {
    let path = std::env::var_os("TA_BIN")
        .map(PathBuf::from)
        .unwrap_or_else(|| manifest("target/release/trailer-advisor"));
    assert!(
        path.is_file(),
        "{}: no trailer-advisor binary (cargo build --release, or set TA_BIN)",
        path.display()
    );
    path
}

pub fn default_config_path() -> PathBuf {
    manifest("firmware-config/default.toml")
}

pub fn load_config(path: &Path) -> Config {
    Config::load(path).unwrap_or_else(|e| panic!("{e}"))
}

/// Runs `ip ARGS`, failing the test if it fails.
pub fn ip(args: &[&str]) {
    let out = Command::new("ip")
        .args(args)
        .output()
        .expect("cannot run ip");
    assert!(
        out.status.success(),
        "ip {}: {}{}",
        args.join(" "),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

fn iface_exists(name: &str) -> bool {
    Path::new("/sys/class/net").join(name).exists()
}

/// Makes `name` a vcan interface that is up (creates it when missing; the
/// VM makes vcan0..vcan3, the tests add the rest as root).
pub fn vcan(name: &str) -> String {
    if !iface_exists(name) {
        ip(&["link", "add", "dev", name, "type", "vcan"]);
    }
    ip(&["link", "set", name, "up"]);
    name.to_owned()
}

/// A directory in the guest's /tmp (fast tmpfs, not the 9p project share).
pub fn scratch() -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix("ta-vcan-")
        .tempdir()
        .expect("cannot make a scratch directory")
}

/// `text` without ANSI colour escapes (tracing colours its output).
pub fn strip_ansi(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut chars = text.chars();
    while let Some(c) = chars.next() {
        if c == '\u{1b}' {
            for c in chars.by_ref() {
                if c.is_ascii_alphabetic() {
                    break;
                }
            }
        } else {
            out.push(c);
        }
    }
    out
}

fn tail(text: &str, lines: usize) -> String {
    let all: Vec<&str> = text.lines().collect();
    all[all.len().saturating_sub(lines)..].join("\n")
}

pub fn send_signal(pid: u32, signal: Signal) {
    kill(Pid::from_raw(pid as i32), signal).unwrap_or_else(|e| panic!("kill -{signal} {pid}: {e}"));
}

/// Waits for `child` to exit, polling every millisecond.
pub fn wait_exit(child: &mut Child, timeout: Duration) -> Option<ExitStatus> {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(status) = child.try_wait().expect("waitpid") {
            return Some(status);
        }
        if Instant::now() >= deadline {
            return None;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// `trailer-advisor run` on an interface, stderr kept in a file.
#[derive(Debug)]
pub struct Daemon {
    pub child: Child,
    pub iface: String,
    stderr_path: PathBuf,
    _dir: tempfile::TempDir,
    /// Set once it has exited (status taken).
    exited: Option<ExitStatus>,
}

impl Daemon {
    pub fn start(iface: &str, config: &Path) -> Self {
        Self::start_as(None, iface, config)
    }

    /// As `user` through `as-user` (uid 1000 in group video inside the VM),
    /// or as the test's own user.
    pub fn start_as(user: Option<&str>, iface: &str, config: &Path) -> Self {
        Self::start_with(user, iface, config, false)
    }

    /// [`Self::start_as`], drawing on the config's display when `display`.
    pub fn start_with(user: Option<&str>, iface: &str, config: &Path, display: bool) -> Self {
        let dir = scratch();
        let stderr_path = dir.path().join("daemon.stderr");
        let stderr = std::fs::File::create(&stderr_path).unwrap();
        let mut command = match user {
            Some(user) => {
                let mut c = Command::new(as_user());
                c.arg(user).arg(bin());
                c
            }
            None => Command::new(bin()),
        };
        command
            .arg("run")
            .arg("--config")
            .arg(config)
            .arg("--iface")
            .arg(iface);
        if !display {
            // Most tests judge the CAN side; the overlay is tested apart.
            command.arg("--no-display");
        }
        command
            .env("RUST_LOG", "info")
            .env("NO_COLOR", "1")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(stderr);
        let child = command.spawn().expect("cannot start trailer-advisor run");
        Self {
            child,
            iface: iface.to_owned(),
            stderr_path,
            _dir: dir,
            exited: None,
        }
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Its stderr so far (the tracing log), without colour escapes.
    pub fn log(&self) -> String {
        strip_ansi(&std::fs::read_to_string(&self.stderr_path).unwrap_or_default())
    }

    /// Fails the test if it has exited.
    pub fn assert_running(&mut self, when: &str) {
        if let Some(status) = self.child.try_wait().expect("waitpid") {
            self.exited = Some(status);
            panic!("{when}: the daemon exited ({status})");
        }
    }

    pub fn signal(&self, signal: Signal) {
        send_signal(self.pid(), signal);
    }

    /// `/proc/PID/status` field `name` (e.g. `VmRSS`), first word.
    pub fn status_field(&self, name: &str) -> String {
        let status = std::fs::read_to_string(format!("/proc/{}/status", self.pid()))
            .expect("no /proc/PID/status: the daemon is gone");
        status
            .lines()
            .find_map(|l| l.strip_prefix(&format!("{name}:")))
            .map(|v| v.trim().to_owned())
            .unwrap_or_else(|| panic!("/proc/{}/status has no {name}", self.pid()))
    }

    /// Resident set size in KiB.
    pub fn rss_kib(&self) -> u64 {
        let value = self.status_field("VmRSS");
        value
            .split_whitespace()
            .next()
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("VmRSS: {value}"))
    }

    /// SIGTERM, then the exit status and how long it took.
    pub fn terminate(&mut self, timeout: Duration) -> (Option<ExitStatus>, Duration) {
        let sent = Instant::now();
        self.signal(Signal::SIGTERM);
        let status = wait_exit(&mut self.child, timeout);
        self.exited = status;
        (status, sent.elapsed())
    }
}

/// Copies `file` into `$TA_VCAN_KEEP` (when set) as `name`, to look at
/// after the run (e.g. a folder under the project, shared with the host).
fn keep(file: &Path, name: &str) {
    if let Some(dir) = std::env::var_os("TA_VCAN_KEEP") {
        let dir = PathBuf::from(dir);
        let _ = std::fs::create_dir_all(&dir);
        let _ = std::fs::copy(file, dir.join(name));
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        keep(
            &self.stderr_path,
            &format!("{}-{}.daemon.log", self.iface, self.pid()),
        );
        if std::thread::panicking() {
            eprintln!(
                "---- daemon on {} (pid {}), last 60 lines of stderr ----\n{}\n----",
                self.iface,
                self.pid(),
                tail(&self.log(), 60)
            );
        }
        if self.exited.is_none() && matches!(self.child.try_wait(), Ok(None)) {
            let _ = kill(Pid::from_raw(self.child.id() as i32), Signal::SIGKILL);
            let _ = self.child.wait();
        }
    }
}

/// `as-user` (in the guest's /usr/bin; on a native host, scripts/vm/bin).
fn as_user() -> PathBuf {
    for dir in std::env::var("PATH").unwrap_or_default().split(':') {
        let candidate = Path::new(dir).join("as-user");
        if candidate.is_file() {
            return candidate;
        }
    }
    manifest("scripts/vm/bin/as-user")
}

/// One frame candump recorded.
#[derive(Debug, Clone, Copy)]
pub struct LoggedFrame {
    pub timestamp_ns: i64,
    pub frame: CanFrame,
}

/// `candump -L IFACE` into a file.
#[derive(Debug)]
pub struct Candump {
    child: Child,
    pub path: PathBuf,
    _dir: tempfile::TempDir,
    stopped: bool,
}

impl Candump {
    /// Starts candump and waits until it has recorded a first advisory (so
    /// it is listening, and the daemon is sending).
    pub fn start(iface: &str) -> Self {
        let dir = scratch();
        let path = dir.path().join("candump.log");
        let out = std::fs::File::create(&path).unwrap();
        // -r: a 4 MiB receive buffer (root forces it), so a stalled candump
        // under TCG drops no frame; the recording is the reference.
        let child = Command::new("candump")
            .args(["-L", "-r", "4194304"])
            .arg(iface)
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(Stdio::inherit())
            .spawn()
            .expect("cannot start candump (can-utils)");
        let dump = Self {
            child,
            path,
            _dir: dir,
            stopped: false,
        };
        let deadline = Instant::now() + Duration::from_secs(10);
        while !dump.text().contains(" 3C0##") {
            assert!(
                Instant::now() < deadline,
                "candump on {iface}: no TRAILER_ADVISORY within 10 s"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        dump
    }

    pub fn text(&self) -> String {
        std::fs::read_to_string(&self.path).unwrap_or_default()
    }

    /// Stops candump (SIGTERM: it flushes and exits) and parses its log.
    pub fn stop(&mut self) -> Vec<LoggedFrame> {
        if !self.stopped {
            send_signal(self.child.id(), Signal::SIGTERM);
            let _ = wait_exit(&mut self.child, Duration::from_secs(5));
            self.stopped = true;
        }
        parse_log(&self.text(), &self.path.display().to_string())
    }
}

impl Drop for Candump {
    fn drop(&mut self) {
        keep(&self.path, &format!("{}.candump.log", self.child.id()));
        if std::thread::panicking() {
            eprintln!(
                "---- candump {} (last 30 lines) ----\n{}\n----",
                self.path.display(),
                tail(&self.text(), 30)
            );
        }
        if !self.stopped {
            let _ = kill(Pid::from_raw(self.child.id() as i32), Signal::SIGKILL);
            let _ = self.child.wait();
        }
    }
}

/// Every frame of a candump log (`-L` / `-l` format).
pub fn parse_log(text: &str, name: &str) -> Vec<LoggedFrame> {
    let mut frames = Vec::new();
    for (i, line) in text.lines().enumerate() {
        match candump::parse_line(line.as_bytes()) {
            Ok(Some(r)) => frames.push(LoggedFrame {
                timestamp_ns: r.timestamp_ns,
                frame: r.frame,
            }),
            Ok(None) => {}
            Err(e) => panic!("{name}:{}: {e}: {line:?}", i + 1),
        }
    }
    frames
}

/// One decoded `TRAILER_ADVISORY`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Advisory {
    pub warning: u8,
    /// `None`: SNA.
    pub hitch_deg: Option<f64>,
    pub heading_change_deg: Option<f64>,
    pub inputs_valid: u16,
    pub counter: u8,
    /// Byte 0 equals an independent bit-by-bit CRC-8/SAE-J1850 over the
    /// data id and bytes 1..15.
    pub crc_ok: bool,
}

impl std::fmt::Display for Advisory {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let deg = |v: Option<f64>| v.map_or_else(|| "SNA".to_owned(), |v| format!("{v:.2}"));
        write!(
            f,
            "warn {} hitch {} heading {} valid {:#05x} ctr {}{}",
            self.warning,
            deg(self.hitch_deg),
            deg(self.heading_change_deg),
            self.inputs_valid,
            self.counter,
            if self.crc_ok { "" } else { " BAD-CRC" }
        )
    }
}

/// The `TRAILER_ADVISORY` layout from the config's `[can.output]` and its
/// DBC (bit positions, factors, SNA values), to decode what the daemon
/// sends. Values are compared with the replay or the inputs sent, never
/// with this decoder's own output.
#[derive(Debug, Clone)]
pub struct AdvisoryLayout {
    encoder: MessageEncoder,
    warning: SignalId,
    hitch: SignalId,
    heading: SignalId,
    inputs_valid: SignalId,
    counter: SignalId,
    data_id: u16,
}

impl AdvisoryLayout {
    pub fn of(config: &Config) -> Self {
        let encoder = config
            .output_encoder(None)
            .unwrap_or_else(|e| panic!("{e}"))
            .expect("the config has no [can.output]");
        let find = |name: &str| encoder.signal(name).unwrap_or_else(|| panic!("no {name}"));
        Self {
            warning: find("WarningLevel"),
            hitch: find("HitchAngle"),
            heading: find("PredTrailerHeadingChange"),
            inputs_valid: find("InputsValid"),
            counter: find("AdvisoryCounter"),
            data_id: encoder.e2e().data_id,
            encoder,
        }
    }

    pub fn id(&self) -> u32 {
        self.encoder.id
    }

    fn raw(&self, signal: SignalId, data: &[u8; 64]) -> i64 {
        let layout = &self.encoder.signals[signal.0].layout;
        layout.raw_value(layout.extract(data))
    }

    fn physical(&self, signal: SignalId, data: &[u8; 64]) -> Option<f64> {
        let s = &self.encoder.signals[signal.0];
        let raw = s.layout.raw_value(s.layout.extract(data));
        (Some(raw) != s.sna).then(|| self.encoder.decode(signal, data))
    }

    /// `None` for any other frame.
    pub fn decode(&self, frame: &CanFrame) -> Option<Advisory> {
        if frame.id != self.encoder.id || frame.extended || !frame.is_fd() {
            return None;
        }
        assert_eq!(frame.len, self.encoder.len, "TRAILER_ADVISORY length");
        let data = &frame.data;
        Some(Advisory {
            warning: self.raw(self.warning, data) as u8,
            hitch_deg: self.physical(self.hitch, data),
            heading_change_deg: self.physical(self.heading, data),
            inputs_valid: self.raw(self.inputs_valid, data) as u16,
            counter: self.raw(self.counter, data) as u8,
            crc_ok: data[0] == e2e_byte0(J1850, self.data_id, frame.payload()),
        })
    }
}

/// The first input frame's timestamp (any id but the advisory's).
pub fn first_input_ns(layout: &AdvisoryLayout, frames: &[LoggedFrame]) -> i64 {
    frames
        .iter()
        .find(|f| f.frame.id != layout.id())
        .map(|f| f.timestamp_ns)
        .expect("no input frame in the log")
}

/// The advisories among `frames`, times in seconds after `t0_ns`.
pub fn advisories_of(layout: &AdvisoryLayout, frames: &[LoggedFrame], t0_ns: i64) -> Vec<Timed> {
    frames
        .iter()
        .filter_map(|f| {
            layout.decode(&f.frame).map(|a| Timed {
                t_s: (f.timestamp_ns - t0_ns) as f64 * 1e-9,
                advisory: a,
            })
        })
        .collect()
}

/// `trailer-advisor replay LOG --config CONFIG`: its `advisory.log`
/// decoded, times in seconds after `t0_ns` (the log's clock).
pub fn replay(log: &Path, config: &Path, layout: &AdvisoryLayout, t0_ns: i64) -> Vec<Timed> {
    let dir = scratch();
    let review = dir.path().join("review");
    let out = Command::new(bin())
        .arg("replay")
        .arg(log)
        .arg("--config")
        .arg(config)
        .arg("--out")
        .arg(&review)
        .stdin(Stdio::null())
        .output()
        .expect("cannot run trailer-advisor replay");
    assert!(
        out.status.success(),
        "replay {}: {}\n{}",
        log.display(),
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let advisory_log = review.join("advisory.log");
    let text = std::fs::read_to_string(&advisory_log).unwrap();
    advisories_of(
        layout,
        &parse_log(&text, &advisory_log.display().to_string()),
        t0_ns,
    )
}

/// Writes `frames` as a candump log (`can0`, as the shipped drives are).
pub fn write_log(frames: &[&LoggedFrame], path: &Path) {
    let mut text = Vec::new();
    for f in frames {
        candump::write_line(&mut text, f.timestamp_ns, "can0", &f.frame).unwrap();
    }
    std::fs::write(path, text).unwrap();
}

/// Whether an advisory at bus time `t_ns` would change its timeout (or
/// never-received) verdict depending on whether the daemon had read the
/// last `lag` of frames: some message's newest frame older than
/// `t_ns - lag` is more than `timeout` old at `t_ns`, or there is none, and
/// a newer one arrived since. The daemon runs a due
/// cycle before it reads frames queued meanwhile (its `select!` is biased
/// to the cycle), so after a scheduling delay it can judge such a message
/// timed out where a replay, which ingests every frame before the cycle's
/// time, does not.
pub fn read_lag_ambiguous(
    inputs: &[&LoggedFrame],
    t_ns: i64,
    lag: Duration,
    timeout: Duration,
) -> bool {
    let (lag, timeout) = (lag.as_nanos() as i64, timeout.as_nanos() as i64);
    let mut keys: Vec<u32> = inputs.iter().map(|f| f.frame.key()).collect();
    keys.sort_unstable();
    keys.dedup();
    keys.into_iter().any(|key| {
        let of_key = inputs.iter().filter(|f| f.frame.key() == key);
        let older = of_key
            .clone()
            .filter(|f| f.timestamp_ns <= t_ns - lag)
            .map(|f| f.timestamp_ns)
            .max();
        let newer = of_key
            .clone()
            .any(|f| f.timestamp_ns > t_ns - lag && f.timestamp_ns <= t_ns);
        newer && older.is_none_or(|o| t_ns - o > timeout)
    })
}

/// Whether some input frame in the `within` before bus time `t_ns` came
/// less than `gap` after the previous frame of its id: a burst, where the
/// rate-of-change verdict turns on microseconds (candump logs them, the
/// daemon maps the kernel's wall-clock stamps to its monotonic clock) and a
/// cycle can fall between the frames of one burst.
pub fn burst_before(inputs: &[&LoggedFrame], t_ns: i64, within: Duration, gap: Duration) -> bool {
    let (within, gap) = (within.as_nanos() as i64, gap.as_nanos() as i64);
    let mut last: std::collections::HashMap<u32, i64> = Default::default();
    for f in inputs {
        if f.timestamp_ns > t_ns {
            break;
        }
        if let Some(previous) = last.insert(f.frame.key(), f.timestamp_ns)
            && f.timestamp_ns > t_ns - within
            && f.timestamp_ns - previous < gap
        {
            return true;
        }
    }
    false
}

/// How faithfully a player put a log on the bus.
#[derive(Debug, Default)]
pub struct Playback {
    /// Bus frames matched to a log frame (same id and payload, in order).
    pub matched: usize,
    /// Log frames not seen on the bus.
    pub missing: usize,
    /// Per bus input frame, in bus order.
    pub frames: Vec<PlayedFrame>,
    /// Largest |bus time - logged time| over the matched frames (ms).
    pub max_lag_ms: f64,
    /// Bus clock minus log clock (ns): the median over the matched frames.
    pub offset_ns: i64,
}

/// One input frame as the player put it on the bus.
#[derive(Debug, Clone, Copy)]
pub struct PlayedFrame {
    pub bus_ns: i64,
    /// Its logged time on the bus clock ([`Playback::offset_ns`]); the bus
    /// time when unmatched.
    pub log_ns: i64,
    /// Matched in order to the next log frame.
    pub matched: bool,
    /// Bus time minus logged time on the bus clock (ms).
    pub lag_ms: f64,
    /// More than 5 ms closer to the previous frame of its id than in the
    /// log: the player catching up after a stall (a shorter gap raises the
    /// rate of change the decoder computes).
    pub bunched: bool,
}

impl Playback {
    /// Whether the advisory at bus time `t_ns` saw the log's inputs with the
    /// log's timing: no frame bunched or unmatched in the 40 ms before it (a
    /// bunched frame can trip a rate check until the next frame of its id
    /// and the next cycle), and every frame in the 150 ms before it (the
    /// timeout and a cycle) within 20 ms of its logged time. "In" counts
    /// both the bus time and the logged time, so a frame still missing at
    /// `t_ns` because the player was late counts too.
    pub fn on_time(&self, t_ns: i64) -> bool {
        let recent = |ms: i64| {
            let from = t_ns - ms * 1_000_000;
            self.frames.iter().filter(move |f| {
                (f.bus_ns <= t_ns && f.bus_ns > from) || (f.log_ns <= t_ns && f.log_ns > from)
            })
        };
        recent(150).next().is_some()
            && recent(40).all(|f| f.matched && !f.bunched)
            && recent(150).all(|f| f.matched && f.lag_ms.abs() <= 20.0)
    }
}

/// Matches the input frames on the bus with the log's, in order. Bus and
/// log times are aligned by the median of (bus time - logged time) over the
/// matched frames, so a player that stalled right after its first frame
/// does not shift the whole drive.
pub fn playback(bus: &[&LoggedFrame], log: &[LoggedFrame]) -> Playback {
    let mut p = Playback::default();
    if bus.is_empty() || log.is_empty() {
        return p;
    }
    let mut next = 0usize;
    // Per id: the previous frame's bus and logged times.
    let mut last_of_id: std::collections::HashMap<u32, (i64, i64)> = Default::default();
    for b in bus {
        let found = log[next.min(log.len())..]
            .iter()
            .take(12)
            .position(|l| l.frame.id == b.frame.id && l.frame.payload() == b.frame.payload());
        let logged_ns = found.map(|skip| log[next + skip].timestamp_ns);
        let previous = last_of_id.insert(
            b.frame.key(),
            (b.timestamp_ns, logged_ns.unwrap_or(i64::MIN)),
        );
        let mut played = PlayedFrame {
            bus_ns: b.timestamp_ns,
            log_ns: b.timestamp_ns,
            matched: false,
            lag_ms: f64::NAN,
            // Closer to the previous frame of its id than the log has it, by
            // more than 5 ms (or under 5 ms when it is not in the log).
            bunched: previous.is_some_and(|(bus_ns, log_ns)| {
                let bus_gap = b.timestamp_ns - bus_ns;
                match logged_ns {
                    Some(l) if log_ns != i64::MIN => bus_gap < (l - log_ns) - 5_000_000,
                    _ => bus_gap < 5_000_000,
                }
            }),
        };
        if let Some(skip) = found {
            let l = &log[next + skip];
            p.missing += skip;
            p.matched += 1;
            next += skip + 1;
            played.matched = skip == 0;
            // Raw for now: the log's own time; aligned below.
            played.log_ns = l.timestamp_ns;
        }
        p.frames.push(played);
    }
    p.missing += log.len() - next.min(log.len());
    let mut offsets: Vec<i64> = p
        .frames
        .iter()
        .filter(|f| f.matched)
        .map(|f| f.bus_ns - f.log_ns)
        .collect();
    offsets.sort_unstable();
    p.offset_ns = offsets.get(offsets.len() / 2).copied().unwrap_or(0);
    for f in p.frames.iter_mut().filter(|f| f.matched) {
        f.log_ns += p.offset_ns;
        f.lag_ms = (f.bus_ns - f.log_ns) as f64 * 1e-6;
        p.max_lag_ms = p.max_lag_ms.max(f.lag_ms.abs());
    }
    p
}

/// An advisory at a time (s, relative to the first input frame).
#[derive(Debug, Clone, Copy)]
pub struct Timed {
    pub t_s: f64,
    pub advisory: Advisory,
}

/// The alive counter runs 0..=14 and steps by one per frame: a gap means
/// a lost (or an unsent) advisory.
pub fn counter_gaps(rows: &[Advisory]) -> usize {
    rows.windows(2)
        .filter(|w| w[1].counter != (w[0].counter + 1) % 15)
        .count()
}

/// A live advisory that no replay row in its window matches.
#[derive(Debug, Clone)]
pub struct Disagreement {
    /// Live time (s).
    pub t_s: f64,
    /// It equals a replay row from 40 to 150 ms before its window: computed
    /// from inputs read late (the daemon's biased `select!` runs due cycles
    /// before it reads queued frames, so when cycles take a whole period
    /// under TCG its reads starve while the advisories keep their pace).
    pub stale: bool,
    pub text: String,
}

/// What [`compare_with_replay`] found.
#[derive(Debug, Default)]
pub struct Comparison {
    pub compared: usize,
    pub skipped: usize,
    /// Every disagreement.
    pub failures: Vec<Disagreement>,
    /// Per compared advisory, |dt| to the nearest replay row with the same
    /// warning, validity bits and hitch angle (raw steps), when there is one.
    pub exact_offsets_ms: Vec<f64>,
}

/// Checks every live advisory against the replay rows within `window_s`
/// of its time:
/// - `WarningLevel` equals the level of one of those rows;
/// - each `InputsValid` bit has the value it has in one of those rows;
/// - `HitchAngle` and `PredTrailerHeadingChange` are SNA only if some row
///   is SNA, and otherwise lie within the range the rows' values span, plus
///   `quantum` (rounding to the 0.01 deg step) on each side.
///
/// Live advisories outside the replay's time span, or before the first
/// input frame (time 0), are skipped, not compared.
pub fn compare_with_replay(
    live: &[Timed],
    replay: &[Timed],
    window_s: f64,
    quantum: f64,
) -> Comparison {
    let mut c = Comparison::default();
    let (Some(first), Some(last)) = (replay.first(), replay.last()) else {
        panic!("the replay has no advisory rows");
    };
    for l in live {
        // Before the first input frame there is nothing to compare.
        if l.t_s < first.t_s.max(0.0) || l.t_s > last.t_s {
            c.skipped += 1;
            continue;
        }
        let window: Vec<&Timed> = replay
            .iter()
            .filter(|r| (r.t_s - l.t_s).abs() <= window_s)
            .collect();
        if window.is_empty() {
            c.skipped += 1;
            continue;
        }
        c.compared += 1;
        let a = &l.advisory;
        let mut why = Vec::new();
        if !window.iter().any(|r| r.advisory.warning == a.warning) {
            why.push("WarningLevel");
        }
        for b in 0..10 {
            let mine = a.inputs_valid & (1 << b);
            if !window
                .iter()
                .any(|r| r.advisory.inputs_valid & (1 << b) == mine)
            {
                why.push("InputsValid");
                break;
            }
        }
        let in_span = |value: Option<f64>, of: &dyn Fn(&Advisory) -> Option<f64>| {
            let values: Vec<Option<f64>> = window.iter().map(|r| of(&r.advisory)).collect();
            match value {
                None => values.iter().any(Option::is_none),
                Some(v) => {
                    let some: Vec<f64> = values.iter().flatten().copied().collect();
                    let lo = some.iter().copied().fold(f64::INFINITY, f64::min);
                    let hi = some.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                    !some.is_empty() && v >= lo - quantum && v <= hi + quantum
                }
            }
        };
        if !in_span(a.hitch_deg, &|r| r.hitch_deg) {
            why.push("HitchAngle");
        }
        if !in_span(a.heading_change_deg, &|r| r.heading_change_deg) {
            why.push("PredTrailerHeadingChange");
        }
        if let Some(exact) = window
            .iter()
            .filter(|r| {
                r.advisory.warning == a.warning
                    && r.advisory.inputs_valid == a.inputs_valid
                    && r.advisory.hitch_deg.map(|h| (h * 100.0).round())
                        == a.hitch_deg.map(|h| (h * 100.0).round())
            })
            .map(|r| (r.t_s - l.t_s).abs() * 1e3)
            .min_by(f64::total_cmp)
        {
            c.exact_offsets_ms.push(exact);
        }
        if !why.is_empty() {
            let mut text = format!(
                "live t={:.3} s [{}] differs in {}; replay rows within ±{:.0} ms:",
                l.t_s,
                a,
                why.join(", "),
                window_s * 1e3
            );
            // Rows in time order, a run of identical ones shown once.
            let mut previous: Option<Advisory> = None;
            for r in &window {
                let same = previous.is_some_and(|p| {
                    Advisory { counter: 0, ..p }
                        == Advisory {
                            counter: 0,
                            ..r.advisory
                        }
                });
                if !same {
                    let _ = write!(text, "\n    t={:.3} [{}]", r.t_s, r.advisory);
                }
                previous = Some(r.advisory);
            }
            let same = |r: &Advisory| {
                let close = |x: Option<f64>, y: Option<f64>| match (x, y) {
                    (Some(x), Some(y)) => (x - y).abs() <= quantum,
                    (None, None) => true,
                    _ => false,
                };
                r.warning == a.warning
                    && r.inputs_valid == a.inputs_valid
                    && close(r.hitch_deg, a.hitch_deg)
                    && close(r.heading_change_deg, a.heading_change_deg)
            };
            let stale = replay
                .iter()
                .any(|r| r.t_s >= l.t_s - 0.150 && r.t_s < l.t_s - window_s && same(&r.advisory));
            c.failures.push(Disagreement {
                t_s: l.t_s,
                stale,
                text,
            });
        }
    }
    c
}

/// Percentile `p` (0..=1) of `values` (NaN-free).
pub fn percentile(values: &[f64], p: f64) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

/// An advisory as the test received it.
#[derive(Debug, Clone, Copy)]
pub struct Received {
    pub at: Instant,
    pub advisory: Advisory,
}

/// A thread reading `TRAILER_ADVISORY` from an interface (kernel filter on
/// its id) with a blocking socketcan `CanFdSocket`, dating each frame by its
/// kernel receive time on the test's clock. It reopens the socket when the interface goes down or
/// away, so it sees the advisories resume.
#[derive(Debug)]
pub struct AdvisoryReader {
    received: Arc<Mutex<Vec<Received>>>,
    stop: Arc<AtomicBool>,
    reopened: Arc<AtomicU64>,
    handle: Option<JoinHandle<()>>,
}

fn open_filtered(iface: &str, id: u32) -> std::io::Result<CanFdSocket> {
    const EFF_FLAG: u32 = 0x8000_0000;
    let socket = CanFdSocket::open(iface)?;
    socket.set_filters(&[CanFilter::new(id, 0x7FF | EFF_FLAG)])?;
    socket.set_read_timeout(Duration::from_millis(50))?;
    socket.set_recv_timestamp(true)?;
    Ok(socket)
}

impl AdvisoryReader {
    pub fn start(iface: &str, layout: &AdvisoryLayout) -> Self {
        let received = Arc::new(Mutex::new(Vec::new()));
        let stop = Arc::new(AtomicBool::new(false));
        let reopened = Arc::new(AtomicU64::new(0));
        let first = open_filtered(iface, layout.id())
            .unwrap_or_else(|e| panic!("{iface}: cannot open a CAN socket: {e}"));
        let handle = {
            let (received, stop, reopened) = (received.clone(), stop.clone(), reopened.clone());
            let (iface, layout) = (iface.to_owned(), layout.clone());
            std::thread::spawn(move || {
                let mut socket = Some(first);
                while !stop.load(Ordering::Relaxed) {
                    let Some(s) = socket.as_ref() else {
                        std::thread::sleep(Duration::from_millis(10));
                        socket = open_filtered(&iface, layout.id()).ok();
                        if socket.is_some() {
                            reopened.fetch_add(1, Ordering::Relaxed);
                        }
                        continue;
                    };
                    match s.read_frame_with_timestamp() {
                        Ok((frame, kernel_time)) => {
                            // The kernel's receive time, so a reader thread
                            // starved for a while still dates frames right.
                            let age = SystemTime::now()
                                .duration_since(kernel_time)
                                .unwrap_or_default();
                            let now = Instant::now();
                            let at = now.checked_sub(age).unwrap_or(now);
                            if let Some(advisory) = layout.decode(&CanFrame::from(&frame)) {
                                received.lock().unwrap().push(Received { at, advisory });
                            }
                        }
                        Err(e)
                            if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
                        // ENETDOWN, ENODEV: the interface went down or away.
                        Err(_) => socket = None,
                    }
                }
            })
        };
        Self {
            received,
            stop,
            reopened,
            handle: Some(handle),
        }
    }

    pub fn all(&self) -> Vec<Received> {
        self.received.lock().unwrap().clone()
    }

    /// Received at or after `t`.
    pub fn since(&self, t: Instant) -> Vec<Received> {
        self.all().into_iter().filter(|r| r.at >= t).collect()
    }

    pub fn between(&self, a: Instant, b: Instant) -> Vec<Received> {
        self.all()
            .into_iter()
            .filter(|r| r.at >= a && r.at < b)
            .collect()
    }

    /// The first advisory received at or after `after` that satisfies
    /// `predicate`, waiting up to `timeout` for it.
    pub fn wait_for(
        &self,
        after: Instant,
        timeout: Duration,
        predicate: impl Fn(&Advisory) -> bool,
    ) -> Option<Received> {
        let deadline = Instant::now().max(after) + timeout;
        loop {
            // From the end: the list only grows, and is in time order but
            // for kernel timestamps a little out of it.
            let found = self
                .received
                .lock()
                .unwrap()
                .iter()
                .rev()
                .take_while(|r| r.at + Duration::from_secs(1) >= after)
                .filter(|r| r.at >= after && predicate(&r.advisory))
                .min_by_key(|r| r.at)
                .copied();
            if found.is_some() {
                return found;
            }
            if Instant::now() >= deadline {
                return None;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// The last `n` advisories, one per line, for failure messages.
    pub fn tail(&self, n: usize, since: Instant) -> String {
        let all = self.all();
        all[all.len().saturating_sub(n)..]
            .iter()
            .map(|r| {
                let t = if r.at >= since {
                    (r.at - since).as_secs_f64()
                } else {
                    -(since - r.at).as_secs_f64()
                };
                format!("  {t:+8.3} s  {}", r.advisory)
            })
            .collect::<Vec<_>>()
            .join("\n")
    }
}

impl Drop for AdvisoryReader {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// What the steering message carries on purpose.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SteeringFault {
    None,
    /// CRC byte corrupted (counter still in sequence).
    BadCrc,
    /// Counter advanced by 4 instead of 1 per frame (CRC correct).
    CounterJump,
}

/// The physical inputs [`InputSender`] puts on the bus every 10 ms.
#[derive(Debug, Clone, Copy)]
pub struct BusInputs {
    pub steering_wheel_deg: f64,
    /// Each of the four wheels, m/s.
    pub wheel_speed_mps: f64,
    /// GearPosition raw value: 0 park, 1 reverse, 2 neutral, 3 drive.
    pub gear: i64,
    pub hitch_deg: f64,
    /// HitchAngleStatus raw value (0 OK).
    pub hitch_status: i64,
    /// False: the hitch sensor is silent (no HITCH_ANGLE frames).
    pub send_hitch: bool,
    pub steering_fault: SteeringFault,
}

impl Default for BusInputs {
    /// Standing still in park, straight steering, hitch at 10 deg.
    fn default() -> Self {
        Self {
            steering_wheel_deg: 0.0,
            wheel_speed_mps: 0.0,
            gear: 0,
            hitch_deg: 10.0,
            hitch_status: 0,
            send_hitch: true,
            steering_fault: SteeringFault::None,
        }
    }
}

/// Which input message a sent frame was.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputMessage {
    Steering,
    Wheels,
    Hitch,
}

/// One frame the sender wrote.
#[derive(Debug, Clone, Copy)]
pub struct Sent {
    pub at: Instant,
    pub message: InputMessage,
    /// Carried the steering fault in force.
    pub faulty: bool,
}

/// Encoders for the three input messages, with the E2E settings of the
/// config's `[can.messages]` (counter, CRC kind, data id).
#[derive(Debug, Clone)]
pub struct InputEncoders {
    pub steering: MessageEncoder,
    pub wheels: MessageEncoder,
    pub hitch: MessageEncoder,
}

impl InputEncoders {
    pub fn of(config: &Config) -> Self {
        let encoder = |name: &str| {
            config
                .message_encoder(name, None)
                .unwrap_or_else(|e| panic!("{e}"))
        };
        Self {
            steering: encoder("SAS_STEERING"),
            wheels: encoder("WHEEL_SPEEDS"),
            hitch: encoder("HITCH_ANGLE"),
        }
    }
}

fn set(encoder: &mut MessageEncoder, name: &str, value: f64) {
    let id = encoder.signal(name).unwrap_or_else(|| panic!("no {name}"));
    encoder
        .set(id, value)
        .unwrap_or_else(|e| panic!("{name} = {value}: {e}"));
}

fn set_raw(encoder: &mut MessageEncoder, name: &str, raw: i64) {
    let id = encoder.signal(name).unwrap_or_else(|| panic!("no {name}"));
    encoder.set_raw(id, raw);
}

/// Writes one frame, riding out a full queue and a missing interface (the
/// interface tests take it away on purpose). True when it went out.
pub fn write(socket: &mut Option<CanFdSocket>, iface: &str, frame: &CanFrame) -> bool {
    if socket.is_none() {
        *socket = CanFdSocket::open(iface).ok();
    }
    let Some(s) = socket.as_ref() else {
        return false;
    };
    let any = CanAnyFrame::try_from(frame).expect("frame fits SocketCAN");
    match s.write_frame(&any) {
        Ok(()) => true,
        Err(e) if e.raw_os_error() == Some(nix::libc::ENOBUFS) => false,
        Err(e) if e.raw_os_error() == Some(nix::libc::ENETDOWN) => false,
        Err(_) => {
            *socket = None;
            false
        }
    }
}

/// A thread playing the reference vehicle's three input messages at their
/// 10 ms cycle, with correct counters and CRCs unless a fault is set.
#[derive(Debug)]
pub struct InputSender {
    inputs: Arc<Mutex<BusInputs>>,
    sent: Arc<Mutex<Vec<Sent>>>,
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<()>>,
}

impl InputSender {
    pub fn start(iface: &str, config: &Config, initial: BusInputs) -> Self {
        let inputs = Arc::new(Mutex::new(initial));
        let sent = Arc::new(Mutex::new(Vec::new()));
        let stop = Arc::new(AtomicBool::new(false));
        let mut enc = InputEncoders::of(config);
        let handle = {
            let (inputs, sent, stop) = (inputs.clone(), sent.clone(), stop.clone());
            let iface = iface.to_owned();
            std::thread::spawn(move || {
                let mut socket = CanFdSocket::open(&iface).ok();
                let mut steering_counter: u16 = 0;
                let mut next = Instant::now();
                while !stop.load(Ordering::Relaxed) {
                    let now = Instant::now();
                    if next > now {
                        std::thread::sleep(next - now);
                    } else if now - next > 5 * INPUT_CYCLE {
                        next = now; // stalled (TCG): resume the grid, no burst
                    }
                    next += INPUT_CYCLE;
                    let s = *inputs.lock().unwrap();

                    let e = &mut enc.steering;
                    set(e, "SteeringWheelAngle", s.steering_wheel_deg);
                    set(e, "SteeringWheelRate", 0.0);
                    steering_counter = match s.steering_fault {
                        SteeringFault::CounterJump => (steering_counter + 4) % 15,
                        _ => (steering_counter + 1) % 15,
                    };
                    e.set_next_counter(steering_counter);
                    let mut frame = e.finish();
                    if s.steering_fault == SteeringFault::BadCrc {
                        frame.data[0] ^= 0x5A;
                    }
                    let mut log = Vec::with_capacity(3);
                    if write(&mut socket, &iface, &frame) {
                        log.push(Sent {
                            at: Instant::now(),
                            message: InputMessage::Steering,
                            faulty: s.steering_fault != SteeringFault::None,
                        });
                    }

                    let e = &mut enc.wheels;
                    for w in [
                        "WheelSpeedFL",
                        "WheelSpeedFR",
                        "WheelSpeedRL",
                        "WheelSpeedRR",
                    ] {
                        set(e, w, s.wheel_speed_mps);
                    }
                    set_raw(e, "GearPosition", s.gear);
                    let frame = e.finish();
                    if write(&mut socket, &iface, &frame) {
                        log.push(Sent {
                            at: Instant::now(),
                            message: InputMessage::Wheels,
                            faulty: false,
                        });
                    }

                    if s.send_hitch {
                        let e = &mut enc.hitch;
                        set(e, "HitchAngle", s.hitch_deg);
                        set_raw(e, "HitchAngleStatus", s.hitch_status);
                        set(e, "HitchAngleRate", 0.0);
                        let frame = e.finish();
                        if write(&mut socket, &iface, &frame) {
                            log.push(Sent {
                                at: Instant::now(),
                                message: InputMessage::Hitch,
                                faulty: false,
                            });
                        }
                    }
                    sent.lock().unwrap().extend(log);
                }
            })
        };
        Self {
            inputs,
            sent,
            stop,
            handle: Some(handle),
        }
    }

    /// Changes the inputs; returns when the change was made (the next frame
    /// carries it).
    pub fn set(&self, change: impl FnOnce(&mut BusInputs)) -> Instant {
        let mut inputs = self.inputs.lock().unwrap();
        change(&mut inputs);
        Instant::now()
    }

    pub fn sent(&self) -> Vec<Sent> {
        self.sent.lock().unwrap().clone()
    }

    /// The last frame of `message` written before `t`.
    pub fn last_before(&self, message: InputMessage, t: Instant) -> Option<Instant> {
        self.sent()
            .iter()
            .rev()
            .find(|s| s.message == message && s.at < t)
            .map(|s| s.at)
    }

    /// The first frame of `message` written at or after `t` for which
    /// `clean` holds (`faulty` as argument), waiting up to 2 s for it.
    pub fn wait_sent(
        &self,
        message: InputMessage,
        t: Instant,
        clean: impl Fn(bool) -> bool,
    ) -> Instant {
        let deadline = Instant::now() + Duration::from_secs(2);
        loop {
            let found = self
                .sent
                .lock()
                .unwrap()
                .iter()
                .rev()
                .take_while(|s| s.at >= t)
                .filter(|s| s.message == message && clean(s.faulty))
                .last()
                .map(|s| s.at);
            if let Some(at) = found {
                return at;
            }
            assert!(
                Instant::now() < deadline,
                "the sender wrote no {message:?} frame within 2 s"
            );
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Whether each of `messages` was written at least every `max_gap` over
    /// the `window` before `at`: the sender itself did not stall (under TCG
    /// the test's own thread can miss its 10 ms cycle long enough for a real
    /// timeout on the bus).
    pub fn kept_up(
        &self,
        messages: &[InputMessage],
        at: Instant,
        window: Duration,
        max_gap: Duration,
    ) -> bool {
        let sent = self.sent.lock().unwrap();
        let from = at.checked_sub(window).unwrap_or(at);
        messages.iter().all(|m| {
            let mut previous: Option<Instant> = None;
            for s in sent.iter().filter(|s| s.message == *m && s.at <= at) {
                if s.at >= from && previous.is_some_and(|p| s.at - p > max_gap) {
                    return false;
                }
                previous = Some(s.at);
            }
            // Started before the window, and not silent at its end.
            sent.iter().any(|s| s.message == *m && s.at <= from)
                && previous.is_some_and(|p| at.saturating_duration_since(p) <= max_gap)
        })
    }

    /// The longest gap between consecutive frames of `message` written
    /// between `from` and `to`, and how many there were (for messages).
    pub fn gaps(&self, message: InputMessage, from: Instant, to: Instant) -> (Duration, usize) {
        let sent = self.sent.lock().unwrap();
        let times: Vec<Instant> = sent
            .iter()
            .filter(|s| s.message == message && s.at >= from && s.at <= to)
            .map(|s| s.at)
            .collect();
        let longest = times
            .windows(2)
            .map(|w| w[1] - w[0])
            .max()
            .unwrap_or_default();
        (longest, times.len())
    }

    pub fn stop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

impl Drop for InputSender {
    fn drop(&mut self) {
        self.stop();
    }
}

/// Milliseconds, for messages.
pub fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

impl Daemon {
    /// [`Daemon::start`] (no display) with `args` after `run --config C
    /// --iface I` (e.g. `--state-dir DIR`), and without the environment's
    /// `STATE_DIRECTORY`.
    pub fn start_with_args(iface: &str, config: &Path, args: &[&std::ffi::OsStr]) -> Self {
        let dir = scratch();
        let stderr_path = dir.path().join("daemon.stderr");
        let stderr = std::fs::File::create(&stderr_path).unwrap();
        let child = Command::new(bin())
            .arg("run")
            .arg("--config")
            .arg(config)
            .arg("--iface")
            .arg(iface)
            .arg("--no-display")
            .args(args)
            .env("RUST_LOG", "info")
            .env("NO_COLOR", "1")
            .env_remove("STATE_DIRECTORY")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(stderr)
            .spawn()
            .expect("cannot start trailer-advisor run");
        Self {
            child,
            iface: iface.to_owned(),
            stderr_path,
            _dir: dir,
            exited: None,
        }
    }
}
