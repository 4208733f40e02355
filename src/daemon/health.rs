//! The daemon's health figures: CPU time and memory from /proc (the one
//! reader of `/proc/self/status`, the soak uses it too), the latency from a
//! frame's arrival to the advisory answering it, and the daemon's own CAN
//! frames: `daemon.health_message`, which carries them, and
//! `daemon.trailer_message`, which carries the trailer tracker's view.

use super::report::{Report, TrailerSummary};
use crate::bus::SendError;
use crate::can::{CanFrame, MessageEncoder, SignalId};
use crate::config::{Config, HEALTH_MESSAGE, OwnMessage, PipelineError, TRAILER_MESSAGE};
use crate::core::learn::LearnState;
use crate::core::monitor::SensorFault;
use std::path::Path;
use std::time::Duration;

/// The process's CPU time (ns) and memory (KiB), from /proc.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ProcessUsage {
    pub cpu_ns: Option<u64>,
    pub rss_kib: Option<u64>,
    pub peak_rss_kib: Option<u64>,
}

impl ProcessUsage {
    pub fn now() -> Self {
        let memory = MemoryUsage::now();
        Self {
            cpu_ns: process_cpu_ns().or_else(|| {
                std::fs::read_to_string("/proc/self/stat")
                    .ok()
                    .and_then(|s| cpu_ns_from_stat(&s))
            }),
            rss_kib: memory.rss_kib,
            peak_rss_kib: memory.peak_rss_kib,
        }
    }
}

/// The process's resident memory now and at its peak (`VmRSS`, `VmHWM` of
/// `/proc/self/status`), KiB; `None` where unreadable.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MemoryUsage {
    pub rss_kib: Option<u64>,
    pub peak_rss_kib: Option<u64>,
}

impl MemoryUsage {
    pub fn now() -> Self {
        Self::from_status(&std::fs::read_to_string("/proc/self/status").unwrap_or_default())
    }

    /// From the text of a `/proc/PID/status` file.
    pub fn from_status(status: &str) -> Self {
        let field = |name: &str| {
            status
                .lines()
                .find_map(|l| l.strip_prefix(name))
                .and_then(|rest| rest.trim().trim_end_matches("kB").trim().parse().ok())
        };
        Self {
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

/// The `p` quantile of sorted samples (0 when there are none).
pub(crate) fn percentile(sorted: &[u64], p: f64) -> u64 {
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
pub struct HealthEncoder {
    encoder: MessageEncoder,
    cpu: SignalId,
    rss: SignalId,
    latency: SignalId,
    rate: SignalId,
    online: SignalId,
}

/// The signal `name` of an encoder [`OwnMessage::encoder`] checked.
fn checked_signal(
    own: &OwnMessage,
    config: &Config,
    encoder: &MessageEncoder,
    name: &str,
) -> Result<SignalId, PipelineError> {
    encoder
        .signal(name)
        .ok_or_else(|| own.error(config, format!("{} lacks signal {name}", encoder.name)))
}

impl HealthEncoder {
    /// The encoder for `daemon.health_message` from the output DBC, `None`
    /// when the config names none.
    pub fn new(
        config: &Config,
        dbc_override: Option<&Path>,
    ) -> Result<Option<Self>, PipelineError> {
        let Some(encoder) = HEALTH_MESSAGE.encoder(config, dbc_override)? else {
            return Ok(None);
        };
        let find = |name: &str| checked_signal(&HEALTH_MESSAGE, config, &encoder, name);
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
    pub fn encode(&mut self, h: &Health) -> CanFrame {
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

/// `LearnState` as `ADVISOR_TRAILER` codes it (the DBC's `VAL_` table).
pub fn learn_state_code(state: LearnState) -> u8 {
    match state {
        LearnState::Prior => 0,
        LearnState::Learning => 1,
        LearnState::Learned => 2,
        LearnState::DiffersFromProfile => 3,
    }
}

/// A sensor fault as `ADVISOR_TRAILER` codes it (0: none).
pub fn sensor_fault_code(fault: Option<&SensorFault>) -> u8 {
    match fault {
        None => 0,
        Some(SensorFault::Stuck { .. }) => 1,
        Some(SensorFault::BiasStep { .. }) => 2,
        Some(SensorFault::WrongSign) => 3,
        Some(SensorFault::WrongScale { .. }) => 4,
        Some(SensorFault::OffEquilibrium { .. }) => 5,
    }
}

/// The `daemon.trailer_message` encoder and its schedule: a frame every
/// `GenMsgCycleTime` of the message, on the grid of the first one.
#[derive(Debug)]
pub struct TrailerEncoder {
    encoder: MessageEncoder,
    state: SignalId,
    in_use: SignalId,
    learning: SignalId,
    fault: SignalId,
    monitoring: SignalId,
    length: SignalId,
    hitch_offset: SignalId,
    sensor_offset: SignalId,
    length_sigma: SignalId,
    p50: SignalId,
    p95: SignalId,
    period_ns: i64,
    next_ns: Option<i64>,
    /// Failed sends since the last that went out.
    failures: u64,
}

impl TrailerEncoder {
    /// The encoder for `daemon.trailer_message` from the output DBC, `None`
    /// when the config names none.
    pub fn new(
        config: &Config,
        dbc_override: Option<&Path>,
    ) -> Result<Option<Self>, PipelineError> {
        let Some(encoder) = TRAILER_MESSAGE.encoder(config, dbc_override)? else {
            return Ok(None);
        };
        let find = |name: &str| checked_signal(&TRAILER_MESSAGE, config, &encoder, name);
        // `encoder` checked the cycle time is there.
        let period_ms = encoder.cycle_ms.unwrap_or(1000.0);
        Ok(Some(Self {
            state: find("LearnState")?,
            in_use: find("LearnedInUse")?,
            learning: find("LearningEnabled")?,
            fault: find("SensorFault")?,
            monitoring: find("MonitorEnabled")?,
            length: find("TrailerLength")?,
            hitch_offset: find("HitchOffset")?,
            sensor_offset: find("SensorOffset")?,
            length_sigma: find("TrailerLengthSigma")?,
            p50: find("PredErrorP50")?,
            p95: find("PredErrorP95")?,
            period_ns: ((period_ms * 1e6).round() as i64).max(1),
            next_ns: None,
            failures: 0,
            encoder,
        }))
    }

    /// The period, from the DBC's `GenMsgCycleTime`.
    pub fn period_ns(&self) -> i64 {
        self.period_ns
    }

    /// Whether a frame is due at `now_ns` (the first call's is), moving
    /// the schedule on past `now_ns` when it is.
    pub fn due(&mut self, now_ns: i64) -> bool {
        let next = *self.next_ns.get_or_insert(now_ns);
        if now_ns < next {
            return false;
        }
        let missed = now_ns.saturating_sub(next) / self.period_ns;
        self.next_ns =
            Some(next.saturating_add(missed.saturating_add(1).saturating_mul(self.period_ns)));
        true
    }

    /// What became of a send: the report of a failure worth a log line
    /// (the first and every 2^n-th in a row; one a second must not fill
    /// the journal while the controller is bus-off).
    pub fn sent(&mut self, result: Result<(), SendError>) -> Option<Report> {
        match result {
            Ok(()) | Err(SendError::Unsendable(_)) => {
                self.failures = 0;
                None
            }
            Err(e @ (SendError::Gone(_) | SendError::Failed(_))) => {
                self.failures += 1;
                self.failures
                    .is_power_of_two()
                    .then(|| Report::TrailerSendFailed {
                        error: e.to_string(),
                        count: self.failures,
                    })
            }
        }
    }

    /// The frame; values beyond a signal's range saturate at its limit,
    /// and the error percentiles are SNA until a prediction was scored.
    pub fn encode(&mut self, t: &TrailerSummary) -> CanFrame {
        let e = &mut self.encoder;
        let flag = |b: bool| if b { 1 } else { 0 };
        e.set_raw(self.state, i64::from(learn_state_code(t.learn_state)));
        e.set_raw(self.in_use, flag(t.learned_in_use));
        e.set_raw(self.learning, flag(t.learning));
        e.set_raw(
            self.fault,
            i64::from(sensor_fault_code(t.sensor_fault.as_ref())),
        );
        e.set_raw(self.monitoring, flag(t.monitoring));
        // `set` saturates at what the bits hold.
        let mut put = |id, v: f64| {
            let _ = e.set(id, v);
        };
        put(self.length, t.length_m);
        put(self.hitch_offset, t.hitch_offset_m);
        put(self.sensor_offset, t.sensor_offset_deg);
        put(self.length_sigma, t.length_sigma_m);
        for (id, value) in [(self.p50, t.error_p50_deg), (self.p95, t.error_p95_deg)] {
            if t.scored == 0 {
                // The DBC's SNA; without one, 0 (as the summary line has it).
                if e.set_sna(id).is_err() {
                    let _ = e.set(id, 0.0);
                }
            } else {
                set_short_of_sna(e, id, value);
            }
        }
        self.encoder.finish()
    }
}

/// Sets `value`, saturating one step short of the signal's SNA when that
/// is the top of its range: an error beyond the range reads as the
/// largest there is, not as none.
fn set_short_of_sna(e: &mut MessageEncoder, id: SignalId, value: f64) {
    let s = &e.signals[id.0];
    let (_, hi) = s.layout.raw_range();
    let top = if s.sna == Some(hi) { hi - 1 } else { hi };
    let largest = top as f64 * s.layout.factor + s.layout.offset;
    let _ = e.set(id, if value > largest { largest } else { value });
}

#[cfg(test)]
mod tests {
    use super::MemoryUsage;

    #[test]
    fn memory_comes_from_the_vm_lines_in_kib() {
        let status = "Name:\tta\nVmHWM:\t   20480 kB\nVmRSS:\t   12345 kB\nThreads:\t2\n";
        assert_eq!(
            MemoryUsage::from_status(status),
            MemoryUsage {
                rss_kib: Some(12_345),
                peak_rss_kib: Some(20_480)
            }
        );
        assert_eq!(
            MemoryUsage::from_status("Name:\tta\n"),
            MemoryUsage::default()
        );
    }
}
