//! The soak test: hours of simulated driving at full bus load with
//! random faults, through exactly the calls the daemon makes
//! ([`Pipeline::ingest`] for every frame, [`Pipeline::cycle_on_timer`] on
//! the pipeline's `daemon.cycle_hz` grid, the overlay drawn when the
//! daemon's [`FramePacer`] says so), on the simulated clock and as fast as
//! the CPU goes.
//!
//! Everything is made in-process from one seed: the drive (`soak/drive.rs`:
//! forward and reverse moves; reversing follows a virtual trailer steer
//! angle through eq. 10 \[IV\] and stops before the jackknife angle), the bus
//! (`soak/traffic.rs`: the mapped messages from [`crate::sim::bus::BusEncoder`],
//! the DBC's unmapped messages and other ECUs' frames filling the bus) and
//! the faults (`soak/schedule.rs`). Each cycle is checked (`soak/check.rs`) against
//! what the *schedule* and the *simulator's truth* say, never against the
//! decoder's own view: which inputs must read valid or invalid, the
//! warning, the decoded values within the bus resolution, and the
//! `TRAILER_ADVISORY` frame decoded back against the advisory. The overlay
//! is drawn into an in-memory 800x480 framebuffer at a low rate, RSS is
//! sampled every simulated minute, and panics are caught and counted.
//!
//! The bus: classical CAN at [`BITRATE_BPS`], every frame costed at its
//! worst-case bit-stuffed length (Davis et al. 2007: `8n + 47 +
//! floor((34 + 8n - 1) / 4)` bit times for an 11-bit id, `8n + 67 +
//! floor((54 + 8n - 1) / 4)` for a 29-bit one, interframe space included),
//! `TRAILER_ADVISORY` as CAN FD with a data phase [`FD_DATA_RATIO`] times
//! faster. Each message goes out at its own period; the DBC's unmapped
//! messages are spread over the intervals of theirs so that none holds
//! more than the bus carries (those that would overfill one are left out,
//! and a bus that the mapped messages alone overfill is refused). Each
//! interval is then filled to the last bit time: with the reference DBC
//! about 3 500 frames/s, 300 of them the mapped inputs. Frames are stamped with the end of their
//! transmission, in arbitration order, as SocketCAN stamps what it
//! receives.

mod check;
mod drive;
mod schedule;
mod traffic;

pub use check::{Checker, Compared, Mismatches};
pub use drive::{DriveStats, SentTruth, TruthView};
pub use schedule::{Expectation, FaultSchedule, MessageTiming, ScheduledFault, Timing};
pub use traffic::{BITRATE_BPS, FD_DATA_RATIO, FrameCounts, Layout, frame_bits};

use crate::config::Config;
use crate::core::pipeline::{CycleOutput, Pipeline};
use crate::core::steering::SteeringTable;
use crate::daemon::pacer::FramePacer;
use crate::sim::scenario::FaultKind;
use crate::sink::screen::{Display, LiveDisplay};
use drive::Driver;
use schedule::Messages;
use std::time::Instant;
use traffic::{Tag, Traffic};

/// RSS growth is judged after this many simulated minutes.
pub const RSS_WARMUP_MIN: usize = 5;
/// "Flat": RSS grows by less than this after the warm-up.
pub const RSS_GROWTH_BOUND_KIB: u64 = 1024;
/// The run stops after this many panics (a systematic one would repeat
/// every interval).
const MAX_PANICS: u64 = 10;
/// Mismatches described in the report (all are counted).
const MAX_EXAMPLES: usize = 20;
const MINUTE_NS: i64 = 60_000_000_000;

/// How to soak.
#[derive(Debug, Clone, PartialEq)]
pub struct SoakOptions {
    /// Simulated hours.
    pub hours: f64,
    pub seed: u64,
    /// Overlay frames per simulated second (0: none).
    pub render_fps: f64,
    /// Added to the true hitch angle the checker compares with: nonzero
    /// only to show that the comparison can fail.
    pub check_offset_deg: f64,
}

impl Default for SoakOptions {
    fn default() -> Self {
        Self {
            hours: 1.0,
            seed: 1,
            render_fps: 1.0,
            check_offset_deg: 0.0,
        }
    }
}

/// Why a soak could not start.
#[derive(Debug, thiserror::Error)]
pub enum SoakError {
    #[error(transparent)]
    Pipeline(#[from] crate::config::PipelineError),
    #[error(transparent)]
    Bus(#[from] crate::sim::bus::BusError),
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    #[error(transparent)]
    Render(#[from] crate::sink::screen::LiveDisplayError),
    #[error("{0}")]
    Setup(String),
}

/// What the soak injects.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SoakFault {
    /// The hitch sensor's frames stop ([`FaultKind::HitchDropout`]).
    HitchDropout,
    /// The hitch sensor reports "fault" ([`FaultKind::HitchFaultStatus`]).
    HitchFaultStatus,
    SteeringCrcError,
    WheelSpeedCrcError,
    /// The steering counter skips values ([`FaultKind::SteeringCounterJump`]).
    SteeringCounterJump,
    WheelSpeedLoss,
    /// A mapped message's frames replaced by random bytes (with a CRC that
    /// does not match: garbage the E2E check must catch).
    GarbagePayload,
    /// A mapped message's frames cut short of the DBC length.
    ShortFrames,
    /// Error frames from the controller, interleaved with the traffic.
    ErrorFrames,
}

impl SoakFault {
    pub const ALL: [SoakFault; 9] = [
        SoakFault::HitchDropout,
        SoakFault::HitchFaultStatus,
        SoakFault::SteeringCrcError,
        SoakFault::WheelSpeedCrcError,
        SoakFault::SteeringCounterJump,
        SoakFault::WheelSpeedLoss,
        SoakFault::GarbagePayload,
        SoakFault::ShortFrames,
        SoakFault::ErrorFrames,
    ];

    pub fn name(self) -> &'static str {
        match self {
            SoakFault::HitchDropout => "hitch_dropout",
            SoakFault::HitchFaultStatus => "hitch_fault_status",
            SoakFault::SteeringCrcError => "steering_crc_error",
            SoakFault::WheelSpeedCrcError => "wheel_speed_crc_error",
            SoakFault::SteeringCounterJump => "steering_counter_jump",
            SoakFault::WheelSpeedLoss => "wheel_speed_loss",
            SoakFault::GarbagePayload => "garbage_payload",
            SoakFault::ShortFrames => "short_frames",
            SoakFault::ErrorFrames => "error_frames",
        }
    }

    /// The simulator's own fault, where the bus encoder makes it.
    fn bus_kind(self) -> Option<FaultKind> {
        match self {
            SoakFault::HitchDropout => Some(FaultKind::HitchDropout),
            SoakFault::HitchFaultStatus => Some(FaultKind::HitchFaultStatus),
            SoakFault::SteeringCrcError => Some(FaultKind::SteeringCrcError),
            SoakFault::WheelSpeedCrcError => Some(FaultKind::WheelSpeedCrcError),
            SoakFault::SteeringCounterJump => Some(FaultKind::SteeringCounterJump),
            SoakFault::WheelSpeedLoss => Some(FaultKind::WheelSpeedLoss),
            SoakFault::GarbagePayload | SoakFault::ShortFrames | SoakFault::ErrorFrames => None,
        }
    }
}

/// RSS figures, KiB.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct RssReport {
    /// VmRSS at the start and after every simulated minute.
    pub samples_kib: Vec<u64>,
    pub first_kib: u64,
    pub last_kib: u64,
    pub max_kib: u64,
    /// VmHWM at the end.
    pub peak_kib: u64,
    pub warmup_minutes: usize,
    /// Largest sample after the warm-up minus the sample ending it (`None`
    /// for a run too short to tell).
    pub growth_kib: Option<i64>,
    pub bound_kib: u64,
}

impl RssReport {
    pub fn flat(&self) -> Option<bool> {
        self.growth_kib.map(|g| g < self.bound_kib as i64)
    }
}

/// One fault kind's share of the run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct FaultCount {
    pub kind: SoakFault,
    pub injected: u64,
    /// Faults long enough that some cycle had to show them.
    pub observable: u64,
    /// Sample intervals (10 ms) with the fault active.
    pub intervals: u64,
}

/// The bus as simulated.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct BusReport {
    pub bitrate_bps: u64,
    pub fd_data_ratio: u32,
    pub stuffing: &'static str,
    pub frames_per_s: f64,
    /// Bit times used over bit times available.
    pub load: f64,
    /// How the DBC's messages were fitted onto the bus.
    pub layout: Layout,
}

/// Everything a soak measured.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SoakReport {
    pub seed: u64,
    pub hours: f64,
    pub simulated_s: f64,
    pub config: String,
    pub bus: BusReport,
    pub frames: FrameCounts,
    pub drive: DriveStats,
    pub cycles: u64,
    pub expected_cycles: u64,
    pub renders: u64,
    pub render_fps: f64,
    pub render_size: [u32; 2],
    pub render_errors: u64,
    pub faults: Vec<FaultCount>,
    pub compared: Compared,
    pub mismatches: Mismatches,
    pub mismatch_total: u64,
    pub mismatch_examples: Vec<String>,
    pub panics: u64,
    pub panic_messages: Vec<String>,
    pub rss: RssReport,
    pub wall_s: f64,
    /// Simulated time over wall time.
    pub speedup: f64,
    pub failures: Vec<String>,
    pub ok: bool,
}

impl SoakReport {
    /// One screen of text.
    pub fn summary(&self) -> String {
        let mib = |kib: u64| kib as f64 / 1024.0;
        let mut s = String::new();
        s.push_str(&format!(
            "soak: {:.2} h simulated (seed {}), {} in {:.1} s wall: {:.0}x real time\n",
            self.hours, self.seed, self.config, self.wall_s, self.speedup
        ));
        s.push_str(&format!(
            "bus: {} kbit/s, {} stuffing, TRAILER_ADVISORY as CAN FD ({}x data phase): {:.0} frames/s, load {:.1} %\n",
            self.bus.bitrate_bps / 1000,
            self.bus.stuffing,
            self.bus.fd_data_ratio,
            self.bus.frames_per_s,
            self.bus.load * 100.0
        ));
        let l = &self.bus.layout;
        s.push_str(&format!(
            "bus layout: mapped messages and TRAILER_ADVISORY at most {:.1} % of an interval; {} unmapped DBC messages at their periods{}\n",
            100.0 * f64::from(l.mapped_peak_bits) / f64::from(l.budget_bits.max(1)),
            l.dbc_messages,
            if l.dbc_messages_left_out > 0 {
                format!(
                    ", {} left out (more than one {} kbit/s bus carries)",
                    l.dbc_messages_left_out,
                    self.bus.bitrate_bps / 1000
                )
            } else {
                String::new()
            }
        ));
        let f = &self.frames;
        s.push_str(&format!(
            "frames: {} ({} mapped, {} filler, {} error frames, {} garbage, {} short)\n",
            f.total, f.mapped, f.filler, f.error_frames, f.garbage, f.short
        ));
        let d = &self.drive;
        s.push_str(&format!(
            "drive: {:.1} km forward, {:.1} km in {} reverse moves ({:.0} % of the time), max |hitch| {:.1} deg\n",
            d.forward_m / 1000.0,
            d.reverse_m / 1000.0,
            d.reverse_moves,
            100.0 * d.reverse_s / (d.forward_s + d.reverse_s + d.stopped_s).max(1e-9),
            d.max_abs_hitch_deg
        ));
        s.push_str(&format!(
            "cycles: {} (expected {}); overlay: {} frames {}x{} at {} fps, {} errors\n",
            self.cycles,
            self.expected_cycles,
            self.renders,
            self.render_size[0],
            self.render_size[1],
            self.render_fps,
            self.render_errors
        ));
        s.push_str("faults injected (of which long enough that a cycle must show them):");
        for (i, c) in self.faults.iter().enumerate() {
            s.push_str(if i % 3 == 0 { "\n  " } else { ", " });
            s.push_str(&if c.kind == SoakFault::ErrorFrames {
                format!(
                    "{} {} ({} frames)",
                    c.kind.name(),
                    c.injected,
                    self.frames.error_frames
                )
            } else {
                format!("{} {} ({})", c.kind.name(), c.injected, c.observable)
            });
        }
        s.push('\n');
        let c = &self.compared;
        s.push_str(&format!(
            "checked: {} cycles ({} with inputs that had to be invalid; warning none/caution/imminent/unavailable {:?}),\n  compared hitch {}, steering {}, speed {}, direction {}, frames {}\n",
            c.cycles,
            c.must_invalid_cycles,
            c.warning_cycles,
            c.hitch_angle,
            c.steering_wheel_angle,
            c.speed,
            c.direction,
            c.frames
        ));
        let m = &self.mismatches;
        s.push_str(&format!(
            "mismatches: {} (inputs_valid {}, warning {}, advisory {}, hitch {}, steering {}, speed {}, direction {}, frame {}, decoder counters {})\n",
            self.mismatch_total,
            m.inputs_valid,
            m.warning,
            m.advisory,
            m.hitch_angle,
            m.steering_wheel_angle,
            m.speed,
            m.direction,
            m.frame,
            m.decoder_counters
        ));
        for e in self.mismatch_examples.iter().take(5) {
            s.push_str(&format!("  {e}\n"));
        }
        s.push_str(&format!("panics: {}\n", self.panics));
        for p in &self.panic_messages {
            s.push_str(&format!("  {p}\n"));
        }
        let r = &self.rss;
        s.push_str(&format!(
            "RSS: first {:.1} MiB, last {:.1} MiB, max {:.1} MiB (peak {:.1}); growth after {} min: {}\n",
            mib(r.first_kib),
            mib(r.last_kib),
            mib(r.max_kib),
            mib(r.peak_kib),
            r.warmup_minutes,
            match r.growth_kib {
                Some(g) => format!("{g} KiB (bound {} KiB)", r.bound_kib),
                None => "run too short to tell".into(),
            }
        ));
        s.push_str(&if self.ok {
            "result: PASS\n".to_owned()
        } else {
            format!("result: FAIL: {}\n", self.failures.join("; "))
        });
        s
    }
}

/// `VmRSS` and `VmHWM` of this process, KiB (0 where unreadable).
fn rss_kib() -> (u64, u64) {
    let m = crate::daemon::MemoryUsage::now();
    (m.rss_kib.unwrap_or(0), m.peak_rss_kib.unwrap_or(0))
}

/// The overlay at the soak's rate, into memory only: the daemon's display
/// (scene builder, renderer) drawn when the daemon's frame pacer says.
#[derive(Debug)]
struct SoakDisplay {
    display: LiveDisplay,
    /// When to draw: the daemon's frame pacer at `render_fps`.
    pacer: FramePacer,
    frames: u64,
}

impl SoakDisplay {
    fn render(&mut self, out: &CycleOutput) {
        if !self.pacer.due(out.advisory.time_ns) {
            return;
        }
        let status = crate::overlay::status::status_messages(out);
        self.display.render(&out.advisory, &status);
        self.frames += 1;
    }
}

/// The state of a run, advanced one sample interval at a time.
#[derive(Debug)]
struct Run {
    pipeline: Pipeline,
    traffic: Traffic,
    driver: Driver,
    schedule: FaultSchedule,
    checker: Checker,
    display: Option<SoakDisplay>,
    display_size: [u32; 2],
    table: SteeringTable,
    messages: Messages,
    timing: Timing,
    expected_cycles: u64,
    cycles: u64,
    sample_ns: i64,
    /// What the last intact frame of each plan message carried.
    last_sent: [Option<SentTruth>; 8],
    active: Vec<Option<ScheduledFault>>,
    fault_intervals: [u64; SoakFault::ALL.len()],
    ingested: u64,
    /// Keep the last cycle (the unit tests check fabricated variants of it).
    capture: bool,
    last_cycle: Option<(Expectation, CycleOutput, TruthView)>,
}

impl Run {
    fn new(config: &Config, options: &SoakOptions) -> Result<Self, SoakError> {
        let pipeline = config.pipeline(None)?;
        let plan = pipeline.decoder.plan().clone();
        let messages = Messages::of(&plan)?;
        let traffic = Traffic::new(config, &plan, pipeline.cycle_ns(), options.seed)?;
        let timing = Timing {
            sample_ns: traffic.bus.base_period_ns(),
            cycle_ns: pipeline.cycle_ns(),
            max_bad_counters: plan.max_bad_counters,
        };
        if timing.sample_ns <= 0 || timing.cycle_ns % timing.sample_ns != 0 {
            return Err(SoakError::Setup(format!(
                "the cycle ({} ns) must be a multiple of the input period ({} ns)",
                timing.cycle_ns, timing.sample_ns
            )));
        }
        let expected_cycles =
            (options.hours * 3600.0 * 1e9 / timing.cycle_ns as f64).round() as u64;
        let end_ns = expected_cycles as i64 * timing.cycle_ns;
        let schedule = FaultSchedule::generate(&plan, &timing, end_ns, options.seed)?;
        let checker = Checker::new(config, &plan, options.check_offset_deg)?;
        let mut display_config = config.display.clone();
        display_config.width = 800;
        display_config.height = 480;
        display_config.rotation_deg = 0;
        display_config.dump_dir = None;
        let display = if options.render_fps > 0.0 {
            let mut drawn = config.clone();
            drawn.display = display_config.clone();
            Some(SoakDisplay {
                display: LiveDisplay::offscreen(&drawn)?,
                pacer: FramePacer::new(options.render_fps),
                frames: 0,
            })
        } else {
            None
        };
        Ok(Self {
            pipeline,
            traffic,
            driver: Driver::new(config, options.seed),
            schedule,
            checker,
            display,
            display_size: [display_config.width, display_config.height],
            table: config.steering_table()?,
            messages,
            timing,
            expected_cycles,
            cycles: 0,
            sample_ns: 0,
            last_sent: [None; 8],
            active: Vec::with_capacity(4),
            fault_intervals: [0; SoakFault::ALL.len()],
            ingested: 0,
            capture: false,
            last_cycle: None,
        })
    }

    fn done(&self) -> bool {
        self.cycles >= self.expected_cycles
    }

    /// One sample interval: the truth, its frames in bus order, and the
    /// cycles that fall due between them (a frame stamped at or before a
    /// cycle's time is read before it, as [`Pipeline::feed`] orders them).
    fn interval(&mut self) {
        let p = self.timing.sample_ns;
        let truth = self.driver.sample(self.sample_ns, p as f64 * 1e-9);
        self.traffic
            .set_gear_hint(self.driver.last_moving_speed_mps);
        self.schedule.active_at(self.sample_ns, &mut self.active);
        for f in self.active.iter().flatten() {
            if let Some(i) = SoakFault::ALL.iter().position(|k| *k == f.kind) {
                self.fault_intervals[i] += 1;
            }
        }
        let advisory_due = self.sample_ns % self.timing.cycle_ns == 0;
        self.traffic
            .interval(self.sample_ns, p, &truth, &self.active, advisory_due);
        let sent = SentTruth::of(&truth, &self.table);
        for i in 0..self.traffic.frames.len() {
            let frame = self.traffic.frames[i];
            // The daemon's timer schedule: cycles on the pipeline's grid
            // from t = 0, each before the frames stamped after it.
            loop {
                let due = self.pipeline.next_timer_ns(0);
                if self.done() || due >= frame.timestamp_ns {
                    break;
                }
                self.cycle(due);
            }
            self.pipeline.ingest(&frame);
            self.ingested += 1;
            if let Tag::Mapped { message } = self.traffic.tags[i]
                && let Some(slot) = self.last_sent.get_mut(message)
            {
                *slot = Some(sent);
            }
        }
        self.sample_ns += p;
    }

    fn cycle(&mut self, now: i64) {
        let out = self.pipeline.cycle_on_timer(now);
        self.cycles += 1;
        let expect = self.schedule.expect_at(now);
        let m = self.messages;
        let truth = TruthView {
            hitch: self.last_sent[m.hitch],
            steering: self.last_sent[m.steering],
            wheels: self.last_sent[m.wheels],
            gear: m.direction.and_then(|d| self.last_sent[d]),
        };
        self.checker.check(&expect, &out, &truth);
        if let Some(d) = &mut self.display {
            d.render(&out);
        }
        if self.capture {
            self.last_cycle = Some((expect, out, truth));
        }
    }

    /// The decoder's counts against what was sent.
    fn check_counters(&mut self) {
        let bus = self.pipeline.decoder.bus_counters();
        let counts = self.traffic.counts;
        let mut wrong = Vec::new();
        if bus.frames != self.ingested {
            wrong.push(format!("frames {} of {} sent", bus.frames, self.ingested));
        }
        if bus.error_frames != counts.error_frames {
            wrong.push(format!(
                "error frames {} of {} sent",
                bus.error_frames, counts.error_frames
            ));
        }
        if bus.unknown_id != counts.filler {
            wrong.push(format!(
                "unknown ids {} of {} filler frames",
                bus.unknown_id, counts.filler
            ));
        }
        for (i, (name, c)) in self.pipeline.decoder.all_message_counters().enumerate() {
            let sent = counts.per_message.get(i).copied().unwrap_or(0);
            if c.frames != sent {
                wrong.push(format!("{name}: {} frames of {sent} sent", c.frames));
            }
        }
        self.checker.mismatches.decoder_counters += wrong.len() as u64;
        let now = self.pipeline.next_timer_ns(0);
        for w in wrong {
            self.checker.note(now, || format!("decoder counters: {w}"));
        }
    }

    /// Runs to the end, catching and counting panics; returns them.
    fn drive_to_end(&mut self, rss: &mut Vec<u64>) -> (u64, Vec<String>) {
        let mut panics = 0u64;
        let mut messages = Vec::new();
        while !self.done() {
            let step = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| self.interval()));
            if let Err(payload) = step {
                panics += 1;
                if messages.len() < 5 {
                    messages.push(format!(
                        "t={:.3} s: {}",
                        self.sample_ns as f64 * 1e-9,
                        panic_text(payload.as_ref())
                    ));
                }
                if panics >= MAX_PANICS {
                    break;
                }
                // Go on with the next interval, as a restarted daemon would.
                self.sample_ns += self.timing.sample_ns;
            }
            if self.sample_ns % MINUTE_NS == 0 {
                rss.push(rss_kib().0);
            }
        }
        if self.sample_ns % MINUTE_NS != 0 {
            rss.push(rss_kib().0);
        }
        (panics, messages)
    }
}

fn panic_text(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| (*s).to_owned())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "non-text panic".into())
}

/// Runs a soak with `config` (its `[can]` section is the bus).
pub fn run(config: &Config, options: &SoakOptions) -> Result<SoakReport, SoakError> {
    let wall = Instant::now();
    let mut run = Run::new(config, options)?;
    let mut samples_kib = Vec::with_capacity((options.hours * 60.0) as usize + 2);
    samples_kib.push(rss_kib().0);
    let (panics, panic_messages) = run.drive_to_end(&mut samples_kib);
    run.check_counters();
    let wall_s = wall.elapsed().as_secs_f64();
    let timing = run.timing;

    let rss = RssReport {
        first_kib: samples_kib.first().copied().unwrap_or(0),
        last_kib: samples_kib.last().copied().unwrap_or(0),
        max_kib: samples_kib.iter().copied().max().unwrap_or(0),
        peak_kib: rss_kib().1,
        warmup_minutes: RSS_WARMUP_MIN,
        growth_kib: samples_kib
            .get(RSS_WARMUP_MIN)
            .filter(|_| samples_kib.len() > RSS_WARMUP_MIN + 1)
            .map(|&base| {
                let after = samples_kib[RSS_WARMUP_MIN..].iter().copied().max();
                after.unwrap_or(base) as i64 - base as i64
            }),
        bound_kib: RSS_GROWTH_BOUND_KIB,
        samples_kib,
    };

    let simulated_s = run.cycles as f64 * timing.cycle_ns as f64 * 1e-9;
    let mut faults: Vec<FaultCount> = SoakFault::ALL
        .iter()
        .zip(run.fault_intervals)
        .map(|(&kind, intervals)| FaultCount {
            kind,
            injected: 0,
            observable: 0,
            intervals,
        })
        .collect();
    for f in run.schedule.faults() {
        if let Some(c) = faults.iter_mut().find(|c| c.kind == f.kind) {
            c.injected += 1;
            // A cycle lies in the window where the fault must show.
            let first_cycle = f.invalid_from_ns.div_euclid(timing.cycle_ns) * timing.cycle_ns;
            let first_cycle = if first_cycle < f.invalid_from_ns {
                first_cycle + timing.cycle_ns
            } else {
                first_cycle
            };
            if f.roles != 0 && first_cycle < f.end_ns {
                c.observable += 1;
            }
        }
    }
    let counts = run.traffic.counts;
    let (renders, render_errors) = run.display.as_ref().map_or((0, 0), |d| {
        (d.frames - d.display.errors(), d.display.errors())
    });
    let mismatches = run.checker.mismatches;
    let mut failures = Vec::new();
    if panics > 0 {
        failures.push(format!("{panics} panics"));
    }
    if run.cycles != run.expected_cycles {
        failures.push(format!(
            "{} cycles, expected {}",
            run.cycles, run.expected_cycles
        ));
    }
    if mismatches.total() > 0 {
        failures.push(format!("{} consistency mismatches", mismatches.total()));
    }
    if rss.flat() == Some(false) {
        failures.push(format!(
            "RSS grew {} KiB after the warm-up (bound {} KiB)",
            rss.growth_kib.unwrap_or(0),
            rss.bound_kib
        ));
    }
    if render_errors > 0 {
        failures.push(format!("{render_errors} overlay frames failed"));
    }
    let per_s = |n: u64| n as f64 / simulated_s.max(1e-9);
    let load = per_s(counts.bits) / BITRATE_BPS as f64;
    if load > 1.0 + 1e-9 {
        failures.push(format!(
            "bus load {:.1} %: more than the bus carries",
            load * 100.0
        ));
    }
    Ok(SoakReport {
        seed: options.seed,
        hours: options.hours,
        simulated_s,
        config: config.source.display().to_string(),
        bus: BusReport {
            bitrate_bps: BITRATE_BPS,
            fd_data_ratio: FD_DATA_RATIO,
            stuffing: "worst-case",
            frames_per_s: per_s(counts.total),
            load,
            layout: run.traffic.layout,
        },
        frames: counts,
        drive: run.driver.stats,
        cycles: run.cycles,
        expected_cycles: run.expected_cycles,
        renders,
        render_fps: options.render_fps,
        render_size: run.display_size,
        render_errors,
        faults,
        compared: run.checker.compared,
        mismatches,
        mismatch_total: mismatches.total(),
        mismatch_examples: run.checker.examples.clone(),
        panics,
        panic_messages,
        rss,
        wall_s,
        speedup: simulated_s / wall_s.max(1e-9),
        ok: failures.is_empty(),
        failures,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can::{CanFrame, Role};
    use crate::core::model::{Controls, RigState};
    use crate::sim::scenario::TruthSample;

    fn config() -> Config {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("firmware-config")
            .join("default.toml");
        Config::load(&path).unwrap()
    }

    /// The reference config's InputsValid bits (DBC comment of
    /// TRAILER_ADVISORY.InputsValid): everything but bit 6, vehicle speed.
    const MAPPED: u16 = 0b11_1011_1111;
    const HITCH_BITS: u16 = 1 << 8 | 1 << 9;

    /// A run one simulated second in (faults start after 2 s), and its last
    /// cycle, in which every input is valid.
    fn one_second_in() -> (Run, Expectation, CycleOutput, TruthView) {
        let options = SoakOptions {
            hours: 0.01,
            render_fps: 0.0,
            ..SoakOptions::default()
        };
        let mut run = Run::new(&config(), &options).unwrap();
        run.capture = true;
        while run.sample_ns < 1_000_000_000 {
            run.interval();
        }
        let (expect, out, truth) = run.last_cycle.take().unwrap();
        assert_eq!(out.inputs.valid_mask(), MAPPED);
        assert_eq!(expect.must_valid, MAPPED);
        (run, expect, out, truth)
    }

    fn fresh_checker() -> Checker {
        let config = config();
        let pipeline = config.pipeline(None).unwrap();
        Checker::new(&config, pipeline.decoder.plan(), 0.0).unwrap()
    }

    #[test]
    fn a_genuine_second_passes_every_check() {
        let (run, expect, out, truth) = one_second_in();
        assert_eq!(run.cycles, 50);
        assert_eq!(run.checker.mismatches, Mismatches::default());
        assert_eq!(run.checker.compared.hitch_angle, 49);
        assert_eq!(fresh_checker().check(&expect, &out, &truth), 0);
    }

    #[test]
    fn a_hitch_angle_off_by_two_bus_steps_is_caught_twice() {
        let (_, expect, mut out, truth) = one_second_in();
        let hitch = out.advisory.inputs.hitch_angle_rad.unwrap();
        out.advisory.inputs.hitch_angle_rad = Some(hitch + 0.02f64.to_radians());
        let mut checker = fresh_checker();
        assert_eq!(checker.check(&expect, &out, &truth), 2);
        // Against the truth, and the frame no longer carries the advisory.
        assert_eq!(checker.mismatches.hitch_angle, 1);
        assert_eq!(checker.mismatches.frame, 1);
    }

    #[test]
    fn a_hitch_bit_missing_from_the_frame_is_caught() {
        let (_, expect, mut out, truth) = one_second_in();
        // InputsValid: start bit 96, Intel, so bit 8 of it is bit 0 of byte 13.
        let frame = out.frame.as_mut().unwrap();
        assert_eq!(u16::from_le_bytes([frame.data[12], frame.data[13]]), MAPPED);
        frame.data[13] &= !1;
        let mut checker = fresh_checker();
        checker.check(&expect, &out, &truth);
        assert_eq!(checker.mismatches.inputs_valid, 1);
        // The advisory still has the hitch angle the frame says is invalid.
        assert_eq!(checker.mismatches.advisory, 1);
        // InputsValid against the decoder's mask, and the CRC.
        assert_eq!(checker.mismatches.frame, 1);
        assert!(checker.examples.iter().any(|e| e.contains("crc raw")));
    }

    #[test]
    fn a_scheduled_fault_the_output_does_not_show_is_caught() {
        let (_, _, out, truth) = one_second_in();
        let dropout = Expectation {
            must_valid: MAPPED & !HITCH_BITS,
            must_invalid: HITCH_BITS | !MAPPED,
        };
        let mut checker = fresh_checker();
        assert_eq!(checker.check(&dropout, &out, &truth), 2);
        assert_eq!(checker.mismatches.inputs_valid, 1);
        assert_eq!(checker.mismatches.warning, 1);
    }

    #[test]
    fn a_repeated_advisory_counter_is_caught() {
        let (_, expect, out, truth) = one_second_in();
        let mut checker = fresh_checker();
        assert_eq!(checker.check(&expect, &out, &truth), 0);
        assert_eq!(checker.check(&expect, &out, &truth), 1);
        assert_eq!(checker.mismatches.frame, 1);
        assert!(checker.examples[0].contains("counter raw"));
    }

    #[test]
    fn fault_windows_follow_the_timeout_and_the_counter_rules() {
        let t = Timing {
            sample_ns: 10_000_000,
            cycle_ns: 20_000_000,
            max_bad_counters: 5,
        };
        let ms = 1_000_000;
        let hitch = (1 << Role::HitchAngle.index()) | (1 << Role::HitchStatus.index());
        let steering = 0b11;
        // 100 ms timeout: 10 cycles of a 10 ms message.
        let every_10_ms = MessageTiming {
            period_ns: 10 * ms,
            timeout_ns: 100 * ms,
        };
        let dropout = ScheduledFault::new(
            SoakFault::HitchDropout,
            Some(2),
            (10_000 * ms + ms / 2, 10_500 * ms + ms / 2),
            hitch,
            every_10_ms,
            &t,
        );
        let jump = ScheduledFault::new(
            SoakFault::SteeringCounterJump,
            Some(0),
            (20_000 * ms + ms / 2, 20_300 * ms + ms / 2),
            steering,
            every_10_ms,
            &t,
        );
        let mut schedule = FaultSchedule::new(vec![vec![dropout], vec![jump]], MAPPED, &t);
        let valid = |e: Expectation, bits: u16| e.must_valid & bits == bits;
        let invalid = |e: Expectation, bits: u16| e.must_invalid & bits == bits;
        let either =
            |e: Expectation, bits: u16| e.must_valid & bits == 0 && e.must_invalid & bits == 0;
        for (t_ms, check, bits, what) in [
            (
                0,
                invalid as fn(Expectation, u16) -> bool,
                u16::MAX,
                "nothing received yet",
            ),
            (20, valid, MAPPED, "first frames read"),
            // Last frame before the dropout at most 10 ms before its start.
            (10_080, valid, hitch, "the timeout has not run out"),
            (10_100, either, hitch, "the timeout may have run out"),
            (10_120, either, hitch, "the timeout may have run out"),
            (10_140, invalid, hitch, "timeout + cycle after the start"),
            (10_500, invalid, hitch, "still in the dropout"),
            // The first frame after it: sample 10 510, on the bus by 10 520.
            (
                10_520,
                either,
                hitch,
                "the first frame after it may be read",
            ),
            (10_540, valid, hitch, "the first frame after it is read"),
            (10_540, valid, steering, "steering untouched"),
            (20_000, valid, steering, "before the jumps"),
            (
                20_020,
                either,
                steering,
                "the first jump may match by chance",
            ),
            (20_040, invalid, steering, "the second jump is read"),
            (20_300, invalid, steering, "still jumping"),
            // Up to 5 clean frames refused after the burst.
            (20_360, either, steering, "recovering"),
            (20_380, valid, steering, "recovered"),
            (20_380, valid, hitch, "hitch untouched"),
        ] {
            let e = schedule.expect_at(t_ms * ms);
            assert!(check(e, bits), "{t_ms} ms: {what}: {e:?}");
            assert_eq!(
                e.must_invalid & !MAPPED,
                !MAPPED,
                "{t_ms} ms: unmapped bits"
            );
        }
    }

    #[test]
    fn frames_cost_their_worst_case_stuffed_length() {
        // Davis et al. 2007: (55 + 10 s) bit times with an 11-bit id,
        // (80 + 10 s) with a 29-bit one, s data bytes.
        let standard = |n: usize| CanFrame::classical(0x123, false, &[0xFF; 8][..n]).unwrap();
        let extended = |n: usize| CanFrame::classical(0x0123_4567, true, &[0; 8][..n]).unwrap();
        for n in [0, 1, 4, 8] {
            assert_eq!(frame_bits(&standard(n)), 55 + 10 * n as u32);
            assert_eq!(frame_bits(&extended(n)), 80 + 10 * n as u32);
        }
        assert_eq!(frame_bits(&CanFrame::error(0x88, &[0; 8])), 23);
    }

    #[test]
    fn an_interval_is_filled_to_the_last_bit_time_in_bus_order() {
        let config = config();
        let pipeline = config.pipeline(None).unwrap();
        let plan = pipeline.decoder.plan().clone();
        let mut traffic = Traffic::new(&config, &plan, pipeline.cycle_ns(), 9).unwrap();
        let truth = TruthSample {
            time_s: 1.0,
            state: RigState::at_origin(0.1),
            controls: Controls {
                speed_mps: -1.0,
                road_wheel_angle_rad: 0.05,
            },
            commanded_road_wheel_rad: 0.05,
            geometry: config.geometry(),
            collided: false,
        };
        let t0 = 1_000_000_000;
        let interval = 10_000_000;
        traffic.interval(t0, interval, &truth, &[None, None, None, None], true);
        let frames = &traffic.frames;
        assert!(
            frames
                .windows(2)
                .all(|w| w[0].timestamp_ns < w[1].timestamp_ns)
        );
        assert!(
            frames
                .iter()
                .all(|f| f.timestamp_ns > t0 && f.timestamp_ns <= t0 + interval)
        );
        let mapped: Vec<u32> = frames
            .iter()
            .map(|f| f.frame.key())
            .filter(|k| plan.messages.iter().any(|m| m.key == *k))
            .collect();
        assert_eq!(mapped.len(), 3);
        // 500 kbit/s: 5000 bit times per 10 ms, less than the shortest
        // frame (55) left idle.
        let bits: u32 =
            frames.iter().map(|f| frame_bits(&f.frame)).sum::<u32>() + traffic.advisory_bits;
        assert!(bits <= 5000 && bits > 5000 - 55, "{bits} bit times");
        // The last frame ends with the last bit time used.
        let last = frames.last().unwrap().timestamp_ns;
        assert_eq!(last, t0 + i64::from(bits) * 2000);
    }
}
