//! The soak test (issue 7): hours of simulated driving at full bus load with
//! random faults, through exactly the calls the daemon makes
//! ([`Pipeline::ingest`] for every frame, [`Pipeline::cycle`] at
//! `daemon.cycle_hz`), on the simulated clock and as fast as the CPU goes.
//!
//! Everything is made in-process from one seed: the drive (forward and
//! reverse moves; reversing follows a virtual trailer steer angle through
//! eq. 10 [IV], which keeps the hitch angle in range), the bus (the mapped
//! messages from [`BusEncoder`], the DBC's unmapped messages and other ECUs'
//! frames filling the bus) and the fault schedule. Each cycle is checked
//! against what the *schedule* and the *simulator's truth* say, never
//! against the decoder's own view: which inputs must read valid or invalid,
//! the warning, the decoded values within the bus resolution, and the
//! `TRAILER_ADVISORY` frame decoded back against the advisory. The overlay
//! is drawn into an in-memory framebuffer at a low rate, RSS is sampled
//! every simulated minute, and panics are caught and counted.
//!
//! The bus: classical CAN at [`BITRATE_BPS`], every frame costed at its
//! worst-case bit-stuffed length (Davis et al. 2007: `8n + 47 +
//! floor((34 + 8n - 1) / 4)` bit times for an 11-bit id, `8n + 67 +
//! floor((54 + 8n - 1) / 4)` for a 29-bit one, interframe space included),
//! `TRAILER_ADVISORY` as CAN FD with a data phase [`FD_DATA_RATIO`] times
//! faster. Each 10 ms is filled to the last bit time: at 8-byte frames that
//! is about 3 650 frames/s, of which 300 are the mapped inputs. Frames are
//! stamped with the end of their transmission, in arbitration order, as
//! SocketCAN stamps what it receives.

use crate::advisor::Direction;
use crate::advisory::WarningLevel;
use crate::can::e2e::crc8;
use crate::can::frame::message_key;
use crate::can::{
    CanFrame, DbcFile, DecodePlan, FrameKind, MessageEncoder, Role, SignalId, TimedFrame,
};
use crate::config::Config;
use crate::model::{Geometry, Inputs, RigState};
use crate::overlay::live::SceneBuilder;
use crate::overlay::renderer::Renderer;
use crate::pipeline::{CycleOutput, Pipeline};
use crate::sim::bus::BusEncoder;
use crate::sim::scenario::{Fault, FaultKind, Noise, Scenario, Segment, StartPose, TruthSample};
use crate::steering::SteeringTable;
use std::path::PathBuf;
use std::time::Instant;

/// Nominal (arbitration-phase) bit rate of the simulated bus.
pub const BITRATE_BPS: u64 = 500_000;
/// CAN FD data phase against the nominal rate (2 Mbit/s over 500 kbit/s).
pub const FD_DATA_RATIO: u32 = 4;
const NS_PER_BIT: i64 = 1_000_000_000 / BITRATE_BPS as i64;
/// An error frame: 6-bit flag, up to 6 bits of other nodes' flags, 8-bit
/// delimiter, 3-bit intermission.
const ERROR_FRAME_BITS: u32 = 23;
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
    Pipeline(#[from] crate::pipeline::PipelineError),
    #[error(transparent)]
    Bus(#[from] crate::sim::bus::BusError),
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    #[error(transparent)]
    Render(#[from] crate::overlay::renderer::RenderError),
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

/// A deterministic generator (splitmix64 seeding, xorshift64* steps): the
/// same seed gives the same hour, with no dependency.
#[derive(Debug, Clone)]
struct Rng(u64);

impl Rng {
    fn new(seed: u64, stream: u64) -> Self {
        let mut z = seed ^ stream.wrapping_mul(0xD1B5_4A32_D192_ED03);
        z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        Self((z ^ (z >> 31)) | 1)
    }

    fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    /// Uniform in `[0, 1)`.
    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// Uniform in `lo..hi` (integers; `hi > lo`).
    fn range_i64(&mut self, lo: i64, hi: i64) -> i64 {
        lo + (self.next_u64() % (hi - lo).max(1) as u64) as i64
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n.max(1) as u64) as usize
    }

    fn sign(&mut self) -> f64 {
        if self.next_u64() & 1 == 0 { 1.0 } else { -1.0 }
    }
}

// ---------------------------------------------------------------- bus model

/// Worst-case bit times of a frame on the wire, interframe space included.
pub fn frame_bits(frame: &CanFrame) -> u32 {
    let n = match frame.kind {
        FrameKind::Remote => 0,
        _ => u32::from(frame.len.min(64)),
    };
    match frame.kind {
        FrameKind::Error => ERROR_FRAME_BITS,
        FrameKind::Classical | FrameKind::Remote => classical_bits(n, frame.extended),
        FrameKind::Fd { .. } => fd_bits(n, frame.extended),
    }
}

fn classical_bits(n: u32, extended: bool) -> u32 {
    let g = if extended { 54 } else { 34 };
    g + 8 * n + 13 + (g + 8 * n - 1) / 4
}

/// A CAN FD frame in nominal bit times: arbitration (SOF to BRS, stuffed)
/// and the tail (CRC delimiter, ACK, EOF, IFS) at the nominal rate, the
/// data phase (ESI, DLC, data, stuff count, CRC with its fixed stuff bits,
/// dynamic stuffing) [`FD_DATA_RATIO`] times faster.
fn fd_bits(n: u32, extended: bool) -> u32 {
    let arbitration = if extended { 36 } else { 17 };
    let arbitration = arbitration + (arbitration - 1) / 4;
    let crc = if n <= 16 { 17 } else { 21 };
    let data = 5 + 8 * n + 4 + crc + (4 + crc).div_ceil(4) + (5 + 8 * n - 1) / 4;
    arbitration + data.div_ceil(FD_DATA_RATIO) + 13
}

/// Arbitration order: the 11 base bits first, a standard frame before an
/// extended one with the same base, then the 18 extension bits.
fn priority(frame: &CanFrame) -> u64 {
    if frame.extended {
        (u64::from(frame.id >> 18) << 20) | (1 << 19) | u64::from(frame.id & 0x3_FFFF)
    } else {
        u64::from(frame.id) << 20
    }
}

/// What a frame on the simulated bus is, for the bookkeeping.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Tag {
    /// A mapped message as its sender made it (values are the truth, though
    /// a fault may have corrupted its CRC or counter).
    Mapped { message: usize },
    /// A mapped message's id with a garbage or short payload.
    Damaged { message: usize },
    Filler,
    Error,
}

/// An unmapped message or another ECU's frame.
#[derive(Debug, Clone, Copy)]
struct FillerId {
    id: u32,
    extended: bool,
    len: u8,
    fd: bool,
    /// Sent every period (DBC messages); `None`: fills the rest.
    period_ns: Option<i64>,
}

/// Makes the frames of each sample interval.
#[derive(Debug)]
struct Traffic {
    bus: BusEncoder,
    /// A scenario holding only the faults active now, for [`BusEncoder`]:
    /// it looks faults up by scanning the list.
    window: Scenario,
    plan: DecodePlan,
    periodic: Vec<FillerId>,
    pool: Vec<FillerId>,
    pool_next: usize,
    /// The standard id that takes the last bit times of an interval.
    top_off: FillerId,
    /// Bits of `TRAILER_ADVISORY` every cycle (0: no output).
    advisory_bits: u32,
    advisory_priority: u64,
    rng: Rng,
    encoded: Vec<TimedFrame>,
    queued: Vec<(u64, Option<CanFrame>, Tag)>,
    frames: Vec<TimedFrame>,
    tags: Vec<Tag>,
    error_positions: Vec<u32>,
    counts: FrameCounts,
}

/// Frames made, by what they are.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct FrameCounts {
    pub total: u64,
    /// Mapped messages as their senders made them.
    pub mapped: u64,
    pub garbage: u64,
    pub short: u64,
    /// Unmapped DBC messages and other ECUs.
    pub filler: u64,
    pub error_frames: u64,
    /// Bit times used, `TRAILER_ADVISORY` included.
    pub bits: u64,
    /// Mapped-id frames (any payload) per plan message.
    pub per_message: [u64; 8],
}

impl Traffic {
    fn new(config: &Config, plan: &DecodePlan, seed: u64) -> Result<Self, SoakError> {
        let bus = BusEncoder::new(config, &Noise::default())?;
        let window = Scenario {
            config: PathBuf::new(),
            description: "soak window".into(),
            start: StartPose {
                x_m: 0.0,
                y_m: 0.0,
                heading_deg: 0.0,
                hitch_deg: 0.0,
            },
            slot: None,
            segments: vec![idle_segment(0.0)],
            faults: Vec::new(),
            noise: Noise::default(),
            steer_rate_deg_s: 40.0,
            source: PathBuf::new(),
        };
        let output = crate::can::output_encoder(config, None)
            .map_err(|e| SoakError::Setup(e.to_string()))?;
        let output_key = output.as_ref().map(|o| message_key(o.id, o.extended));
        let (advisory_bits, advisory_priority) = output.as_ref().map_or((0, 0), |o| {
            let frame = CanFrame {
                id: o.id,
                extended: o.extended,
                kind: if o.fd {
                    FrameKind::Fd {
                        brs: true,
                        esi: false,
                    }
                } else {
                    FrameKind::Classical
                },
                len: o.len,
                data: [0; 64],
            };
            (frame_bits(&frame), priority(&frame))
        });
        let mapped: Vec<u32> = plan.messages.iter().map(|m| m.key).collect();
        let mut periodic = Vec::new();
        let mut taken: Vec<u32> = mapped.clone();
        taken.extend(output_key);
        for path in &plan.dbc_paths {
            let dbc = DbcFile::load(path).map_err(|e| SoakError::Setup(e.to_string()))?;
            for m in &dbc.dbc.messages {
                let key = crate::can::dbc::key_of(m.id);
                if taken.contains(&key) {
                    continue;
                }
                taken.push(key);
                let period_ms = dbc.cycle_time_ms(m).unwrap_or(100.0);
                periodic.push(FillerId {
                    id: key & 0x1FFF_FFFF,
                    extended: key & 0x8000_0000 != 0,
                    len: m.size.min(64) as u8,
                    fd: dbc.is_fd(m),
                    period_ns: Some((period_ms * 1e6).round().max(1e6) as i64),
                });
            }
        }
        // Other ECUs' traffic, on ids no DBC describes: 16 standard and 8
        // J1939-style extended ids.
        let mut pool = Vec::new();
        for (id, extended) in (0..16)
            .map(|i| (0x400 + 0x10 * i, false))
            .chain((0..8).map(|i| (0x18FE_F100 + i, true)))
        {
            if !taken.contains(&message_key(id, extended)) {
                pool.push(FillerId {
                    id,
                    extended,
                    len: 8,
                    fd: false,
                    period_ns: None,
                });
            }
        }
        let Some(top_off) = pool.iter().find(|f| !f.extended).copied() else {
            return Err(SoakError::Setup("no free ids for filler traffic".into()));
        };
        Ok(Self {
            bus,
            window,
            plan: plan.clone(),
            periodic,
            pool,
            pool_next: 0,
            top_off,
            advisory_bits,
            advisory_priority,
            rng: Rng::new(seed, 3),
            encoded: Vec::with_capacity(8),
            queued: Vec::with_capacity(16),
            frames: Vec::with_capacity(64),
            tags: Vec::with_capacity(64),
            error_positions: Vec::with_capacity(8),
            counts: FrameCounts::default(),
        })
    }

    fn random_payload(&mut self, len: u8) -> [u8; 64] {
        let mut data = [0u8; 64];
        for chunk in data[..usize::from(len)].chunks_mut(8) {
            let bytes = self.rng.next_u64().to_le_bytes();
            chunk.copy_from_slice(&bytes[..chunk.len()]);
        }
        data
    }

    fn filler_frame(&mut self, f: FillerId) -> CanFrame {
        CanFrame {
            id: f.id,
            extended: f.extended,
            kind: if f.fd {
                FrameKind::Fd {
                    brs: true,
                    esi: false,
                }
            } else {
                FrameKind::Classical
            },
            len: f.len,
            data: self.random_payload(f.len),
        }
    }

    /// Random bytes on a mapped id whose CRC is made not to match.
    fn garbage(&mut self, message: usize, like: &CanFrame) -> CanFrame {
        let mut frame = *like;
        frame.data = self.random_payload(frame.len);
        let plan = &self.plan.messages[message];
        if let Some(crc) = &plan.crc {
            let len = usize::from(frame.len);
            let computed = crc8(plan.e2e, crc.data_id, &frame.data[..len], crc.byte);
            if frame.data[crc.byte] == computed {
                frame.data[crc.byte] ^= 0xA5;
            }
        }
        frame
    }

    /// The frame cut to fewer bytes than the DBC length.
    fn shorten(&mut self, message: usize, like: &CanFrame) -> CanFrame {
        let mut frame = *like;
        let dbc_len = self.plan.messages[message].len;
        frame.len = self.rng.below(usize::from(dbc_len)) as u8;
        frame.data[usize::from(frame.len)..].fill(0);
        frame
    }

    /// The frames of the interval starting at `t_ns` (sample `truth`),
    /// into `self.frames` / `self.tags`.
    fn interval(
        &mut self,
        t_ns: i64,
        interval_ns: i64,
        truth: &TruthSample,
        active: &[Option<ScheduledFault>],
        advisory_due: bool,
    ) {
        self.window.faults.clear();
        let mut damage = [None::<SoakFault>; 8];
        let mut error_burst = false;
        for f in active.iter().flatten() {
            if let Some(kind) = f.kind.bus_kind() {
                self.window.faults.push(Fault {
                    kind,
                    start_s: f.start_ns as f64 * 1e-9,
                    duration_s: (f.end_ns - f.start_ns) as f64 * 1e-9,
                });
            }
            match (f.kind, f.message) {
                (SoakFault::GarbagePayload | SoakFault::ShortFrames, Some(m)) if m < 8 => {
                    damage[m] = Some(f.kind);
                }
                (SoakFault::ErrorFrames, _) => error_burst = true,
                _ => {}
            }
        }
        // Standing still keeps the gear of the last move (reverse between
        // reversing moves), as the bus encoder reads it off the segments.
        self.encoded.clear();
        self.bus.frames_at(truth, &self.window, 0, &mut self.encoded);

        self.queued.clear();
        for i in 0..self.encoded.len() {
            let frame = self.encoded[i].frame;
            let Some(message) = self.plan.messages.iter().position(|m| m.key == frame.key())
            else {
                continue;
            };
            let (frame, tag) = match damage.get(message).copied().flatten() {
                Some(SoakFault::GarbagePayload) => {
                    self.counts.garbage += 1;
                    (self.garbage(message, &frame), Tag::Damaged { message })
                }
                Some(_) => {
                    self.counts.short += 1;
                    (self.shorten(message, &frame), Tag::Damaged { message })
                }
                None => {
                    self.counts.mapped += 1;
                    (frame, Tag::Mapped { message })
                }
            };
            if let Some(n) = self.counts.per_message.get_mut(message) {
                *n += 1;
            }
            self.queued.push((priority(&frame), Some(frame), tag));
        }
        for i in 0..self.periodic.len() {
            let f = self.periodic[i];
            if f.period_ns.is_some_and(|p| t_ns % p == 0) {
                let frame = self.filler_frame(f);
                self.queued.push((priority(&frame), Some(frame), Tag::Filler));
            }
        }
        if advisory_due && self.advisory_bits > 0 {
            // The daemon's own frame: it takes its bit times, it is not read back.
            self.queued.push((self.advisory_priority, None, Tag::Filler));
        }
        self.queued.sort_by_key(|q| q.0);

        let budget = (interval_ns / NS_PER_BIT) as u32;
        let mut cursor = 0u32;
        self.frames.clear();
        self.tags.clear();
        for i in 0..self.queued.len() {
            let (_, frame, tag) = self.queued[i];
            let Some(frame) = frame else {
                cursor += self.advisory_bits;
                self.counts.bits += u64::from(self.advisory_bits);
                continue;
            };
            cursor += frame_bits(&frame);
            self.push(t_ns, cursor, frame, tag);
        }
        self.error_positions.clear();
        if error_burst && cursor < budget {
            for _ in 0..1 + self.rng.below(4) {
                let at = cursor + self.rng.below((budget - cursor) as usize) as u32;
                self.error_positions.push(at);
            }
            self.error_positions.sort_unstable();
        }
        let mut errors = 0;
        loop {
            if let Some(&at) = self.error_positions.get(errors)
                && at <= cursor
            {
                errors += 1;
                if cursor + ERROR_FRAME_BITS <= budget {
                    let class = [0x88, 0x04, 0x20, 0x10][self.rng.below(4)];
                    let details = self.rng.next_u64().to_le_bytes();
                    cursor += ERROR_FRAME_BITS;
                    self.push(t_ns, cursor, CanFrame::error(class, &details), Tag::Error);
                }
                continue;
            }
            let f = self.pool[self.pool_next];
            let full = classical_bits(u32::from(f.len), f.extended);
            if cursor + full <= budget {
                self.pool_next = (self.pool_next + 1) % self.pool.len();
                let frame = self.filler_frame(f);
                cursor += full;
                self.push(t_ns, cursor, frame, Tag::Filler);
                continue;
            }
            // The last bit times: the longest standard-id frame that fits.
            let Some(len) = (0..8u32)
                .rev()
                .find(|n| cursor + classical_bits(*n, false) <= budget)
            else {
                break;
            };
            let frame = self.filler_frame(FillerId {
                len: len as u8,
                ..self.top_off
            });
            cursor += classical_bits(len, false);
            self.push(t_ns, cursor, frame, Tag::Filler);
        }
    }

    fn push(&mut self, t_ns: i64, end_bits: u32, frame: CanFrame, tag: Tag) {
        self.counts.total += 1;
        self.counts.bits += u64::from(frame_bits(&frame));
        match tag {
            Tag::Filler => self.counts.filler += 1,
            Tag::Error => self.counts.error_frames += 1,
            Tag::Mapped { .. } | Tag::Damaged { .. } => {}
        }
        self.frames.push(TimedFrame {
            timestamp_ns: t_ns + i64::from(end_bits) * NS_PER_BIT,
            frame,
        });
        self.tags.push(tag);
    }

    fn set_gear_hint(&mut self, last_moving_speed_mps: f64) {
        self.window.segments[0] = idle_segment(last_moving_speed_mps);
    }
}

fn idle_segment(speed_mps: f64) -> Segment {
    Segment {
        duration_s: 1.0,
        speed_mps,
        steer_deg: 0.0,
    }
}

// ------------------------------------------------------------------ driving

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    Forward,
    Reverse,
    /// Rolling to a stop, then a pause; `next` follows.
    Stop { next_reverse: bool },
}

/// The simulated rig and its driver.
#[derive(Debug, Clone)]
struct Driver {
    geometry: Geometry,
    state: RigState,
    speed_mps: f64,
    road_wheel_rad: f64,
    phase: Phase,
    phase_end_ns: i64,
    target_speed_mps: f64,
    /// Forward: road-wheel angle; reverse: virtual trailer steer angle.
    target_angle_rad: f64,
    retarget_ns: i64,
    last_moving_speed_mps: f64,
    rng: Rng,
}

/// Longitudinal acceleration limit (wheel-speed plausibility is 150 m/s^2).
const ACCEL_MPS2: f64 = 1.5;
/// Road-wheel angle rate, as [`Scenario::steer_rate_deg_s`]'s default.
const STEER_RATE_DEG_S: f64 = 40.0;
/// Reversing stops here and the driver pulls forward to straighten.
const REVERSE_ABORT_HITCH_DEG: f64 = 35.0;
const PHYSICS_SUBSTEPS: usize = 5;

impl Driver {
    fn new(config: &Config, seed: u64) -> Self {
        let mut driver = Self {
            geometry: config.geometry(),
            state: RigState::at_origin(0.0),
            speed_mps: 0.0,
            road_wheel_rad: 0.0,
            phase: Phase::Forward,
            phase_end_ns: 0,
            target_speed_mps: 0.0,
            target_angle_rad: 0.0,
            retarget_ns: 0,
            last_moving_speed_mps: 0.0,
            rng: Rng::new(seed, 1),
        };
        driver.enter(Phase::Forward, 0);
        driver
    }

    fn enter(&mut self, phase: Phase, now_ns: i64) {
        self.phase = phase;
        let secs = |s: f64| (s * 1e9) as i64;
        match phase {
            Phase::Forward => {
                self.phase_end_ns = now_ns + secs(self.rng.range(8.0, 60.0));
                self.target_speed_mps = self.rng.range(1.0, 8.0);
            }
            Phase::Reverse => {
                self.phase_end_ns = now_ns + secs(self.rng.range(5.0, 30.0));
                self.target_speed_mps = -self.rng.range(0.3, 1.5);
            }
            Phase::Stop { .. } => {
                self.phase_end_ns = i64::MAX;
                self.target_speed_mps = 0.0;
            }
        }
        self.retarget_ns = now_ns;
    }

    fn hitch_deg(&self) -> f64 {
        self.state.hitch_angle_rad().to_degrees()
    }

    /// The truth at `t_ns` and the inputs held from then; advances the rig
    /// to the next sample.
    fn sample(&mut self, t_ns: i64, dt_s: f64) -> TruthSample {
        let phi = self.state.hitch_angle_rad();
        match self.phase {
            Phase::Forward if t_ns >= self.phase_end_ns => {
                self.enter(Phase::Stop { next_reverse: true }, t_ns);
            }
            Phase::Reverse
                if t_ns >= self.phase_end_ns || self.hitch_deg().abs() > REVERSE_ABORT_HITCH_DEG =>
            {
                self.enter(
                    Phase::Stop {
                        next_reverse: false,
                    },
                    t_ns,
                );
            }
            Phase::Stop { next_reverse } => {
                if self.speed_mps == 0.0 && self.phase_end_ns == i64::MAX {
                    self.phase_end_ns = t_ns + (self.rng.range(0.5, 3.0) * 1e9) as i64;
                }
                if t_ns >= self.phase_end_ns {
                    self.enter(
                        if next_reverse {
                            Phase::Reverse
                        } else {
                            Phase::Forward
                        },
                        t_ns,
                    );
                }
            }
            _ => {}
        }
        if t_ns >= self.retarget_ns {
            self.retarget_ns = t_ns + (self.rng.range(2.0, 8.0) * 1e9) as i64;
            self.target_angle_rad = match self.phase {
                Phase::Forward => self.rng.sign() * self.rng.range(0.0, 12.0).to_radians(),
                Phase::Reverse => self.rng.sign() * self.rng.range(0.0, 8.0).to_radians(),
                Phase::Stop { .. } => self.target_angle_rad,
            };
        }
        let lock = self.geometry.max_road_wheel_angle_rad;
        let wanted = match self.phase {
            Phase::Forward if self.hitch_deg().abs() > 25.0 => 0.0,
            Phase::Forward => self.target_angle_rad,
            // Eq. 10 [IV]: the steering that gives this virtual trailer
            // steer angle; reversing with the ball behind the axle, holding
            // it is stable.
            Phase::Reverse => self
                .geometry
                .road_wheel_for_virtual_steer(phi, self.target_angle_rad)
                .unwrap_or(0.0),
            Phase::Stop { .. } => self.road_wheel_rad,
        }
        .clamp(-lock, lock);
        let max_turn = STEER_RATE_DEG_S.to_radians() * dt_s;
        self.road_wheel_rad += (wanted - self.road_wheel_rad).clamp(-max_turn, max_turn);
        let max_dv = ACCEL_MPS2 * dt_s;
        self.speed_mps += (self.target_speed_mps - self.speed_mps).clamp(-max_dv, max_dv);
        if self.speed_mps != 0.0 {
            self.last_moving_speed_mps = self.speed_mps;
        }
        let inputs = Inputs {
            speed_mps: self.speed_mps,
            road_wheel_angle_rad: self.road_wheel_rad,
        };
        let sample = TruthSample {
            time_s: t_ns as f64 * 1e-9,
            state: self.state,
            inputs,
            collided: false,
        };
        let h = dt_s / PHYSICS_SUBSTEPS as f64;
        for _ in 0..PHYSICS_SUBSTEPS {
            self.state = self.geometry.rk4_step(&self.state, inputs, h);
        }
        sample
    }
}

/// What the sender of a message put on the bus, from the truth sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SentTruth {
    pub sample_ns: i64,
    pub hitch_deg: f64,
    pub steering_wheel_deg: f64,
    /// Signed rear-axle speed.
    pub speed_mps: f64,
}

impl SentTruth {
    fn of(sample: &TruthSample, table: &SteeringTable) -> Self {
        Self {
            sample_ns: (sample.time_s * 1e9).round() as i64,
            hitch_deg: sample.state.hitch_angle_rad().to_degrees(),
            steering_wheel_deg: table
                .steering_wheel_from_road_wheel(sample.inputs.road_wheel_angle_rad)
                .to_degrees(),
            speed_mps: sample.inputs.speed_mps,
        }
    }
}

/// The truth behind each input: what the last intact frame of its message
/// carried (`None` before the first).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TruthView {
    pub hitch: Option<SentTruth>,
    pub steering: Option<SentTruth>,
    pub wheels: Option<SentTruth>,
}

// ------------------------------------------------------------------- faults

/// One injected fault and what it must do to `InputsValid`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScheduledFault {
    pub kind: SoakFault,
    /// Plan message it hits (`None`: the bus as a whole).
    pub message: Option<usize>,
    pub start_ns: i64,
    pub end_ns: i64,
    /// `InputsValid` bits it makes invalid.
    pub roles: u16,
    /// Until here the roles must still read valid (a timeout has not run out).
    pub either_from_ns: i64,
    /// From here to `end_ns` the roles must read invalid.
    pub invalid_from_ns: i64,
    /// From here on they must read valid again.
    pub valid_again_ns: i64,
}

/// The clocks the expectations follow from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timing {
    /// Sample (and mapped-message) period.
    pub sample_ns: i64,
    pub cycle_ns: i64,
    pub max_bad_counters: u8,
}

impl ScheduledFault {
    /// The windows, from the decoder's documented rules (module doc of
    /// [`crate::can::health`]) and the sender's period; every frame of an
    /// interval ends within it (at most one sample period after its
    /// sample), fault edges lie between samples.
    pub fn new(
        kind: SoakFault,
        message: Option<usize>,
        start_ns: i64,
        end_ns: i64,
        roles: u16,
        timeout_ns: i64,
        t: &Timing,
    ) -> Self {
        let p = t.sample_ns;
        // Frames the decoder may still refuse after the fault: a CRC or
        // length error leaves the counter behind (one jump), a counter
        // burst up to `max_bad_counters` clean frames.
        let (either_from, invalid_from, after) = match kind {
            SoakFault::HitchDropout | SoakFault::WheelSpeedLoss => (
                start_ns + timeout_ns - p,
                start_ns + timeout_ns + t.cycle_ns,
                0,
            ),
            SoakFault::HitchFaultStatus => (start_ns, start_ns + 2 * p, 0),
            SoakFault::SteeringCrcError
            | SoakFault::WheelSpeedCrcError
            | SoakFault::GarbagePayload
            | SoakFault::ShortFrames => (start_ns, start_ns + 2 * p, 1),
            // The first jumped counter may by chance be the expected one.
            SoakFault::SteeringCounterJump => {
                (start_ns, start_ns + 3 * p, i64::from(t.max_bad_counters))
            }
            SoakFault::ErrorFrames => (end_ns, end_ns, 0),
        };
        Self {
            kind,
            message,
            start_ns,
            end_ns,
            roles,
            either_from_ns: either_from,
            invalid_from_ns: invalid_from,
            valid_again_ns: end_ns + (2 + after) * p,
        }
    }

    fn active(&self, t_ns: i64) -> bool {
        (self.start_ns..self.end_ns).contains(&t_ns)
    }
}

/// What one cycle must show.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Expectation {
    pub must_valid: u16,
    pub must_invalid: u16,
}

/// Where the fault lanes are: one per mapped message the faults hit, one
/// for the bus. Faults in one lane never overlap, so each window follows
/// from one fault alone.
#[derive(Debug, Clone)]
struct Lane {
    faults: Vec<ScheduledFault>,
    /// First fault not yet over (for injection).
    next_active: usize,
    /// First fault whose expectation window is not yet over.
    next_expect: usize,
}

/// The whole run's faults, lane by lane.
#[derive(Debug, Clone)]
pub struct FaultSchedule {
    lanes: Vec<Lane>,
    /// Bits of every mapped role.
    pub mapped: u16,
    startup_ns: i64,
}

/// Which plan message carries which input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Messages {
    hitch: usize,
    steering: usize,
    wheels: usize,
}

impl Messages {
    fn of(plan: &DecodePlan) -> Result<Self, SoakError> {
        let find = |role: Role| {
            plan.roles
                .iter()
                .find(|r| r.role == role)
                .map(|r| r.message)
                .ok_or_else(|| {
                    SoakError::Setup(format!("the soak needs {} mapped", role.key()))
                })
        };
        let m = Self {
            hitch: find(Role::HitchAngle)?,
            steering: find(Role::SteeringWheelAngle)?,
            wheels: find(Role::WheelSpeedRearLeft)?,
        };
        if m.hitch == m.steering || m.hitch == m.wheels || m.steering == m.wheels {
            return Err(SoakError::Setup(
                "the soak needs hitch angle, steering and wheel speeds in three messages".into(),
            ));
        }
        if plan.messages.len() > 8 {
            return Err(SoakError::Setup("the soak handles at most 8 mapped messages".into()));
        }
        Ok(m)
    }
}

fn role_bits(plan: &DecodePlan, message: usize) -> u16 {
    plan.roles
        .iter()
        .filter(|r| r.message == message)
        .fold(0, |bits, r| bits | 1 << r.role.index())
}

impl FaultSchedule {
    /// Random faults up to `run_end_ns`: in each lane a gap of 1..20 s after
    /// the previous fault has fully recovered, then a fault of a kind the
    /// lane takes.
    fn generate(
        plan: &DecodePlan,
        t: &Timing,
        run_end_ns: i64,
        seed: u64,
    ) -> Result<Self, SoakError> {
        let messages = Messages::of(plan)?;
        let mut rng = Rng::new(seed, 2);
        let status_bit = plan
            .roles
            .iter()
            .find(|r| r.role == Role::HitchStatus)
            .map(|r| 1u16 << r.role.index());
        let lanes_spec: Vec<(Option<usize>, Vec<SoakFault>)> = vec![
            (
                Some(messages.hitch),
                [SoakFault::HitchDropout]
                    .into_iter()
                    .chain(status_bit.map(|_| SoakFault::HitchFaultStatus))
                    .chain([SoakFault::GarbagePayload, SoakFault::ShortFrames])
                    .collect(),
            ),
            (
                Some(messages.steering),
                vec![
                    SoakFault::SteeringCrcError,
                    SoakFault::SteeringCounterJump,
                    SoakFault::GarbagePayload,
                    SoakFault::ShortFrames,
                ],
            ),
            (
                Some(messages.wheels),
                vec![
                    SoakFault::WheelSpeedCrcError,
                    SoakFault::WheelSpeedLoss,
                    SoakFault::GarbagePayload,
                    SoakFault::ShortFrames,
                ],
            ),
            (None, vec![SoakFault::ErrorFrames]),
        ];
        let ms = 1_000_000i64;
        let mut lanes = Vec::new();
        for (message, kinds) in lanes_spec {
            let mut kinds = kinds;
            if let Some(m) = message
                && plan.messages[m].crc.is_none()
            {
                // Without a CRC, random bytes may be accepted as values.
                kinds.retain(|k| *k != SoakFault::GarbagePayload);
            }
            let timeout_ns = message.map_or(0, |m| plan.messages[m].timeout_ns);
            let mut faults = Vec::new();
            let mut at_ms = rng.range_i64(2_000, 10_000);
            loop {
                let kind = kinds[rng.below(kinds.len())];
                let duration_ms = match kind {
                    // From shorter than the timeout to several seconds.
                    SoakFault::HitchDropout | SoakFault::WheelSpeedLoss => {
                        rng.range_i64(30, 2_500)
                    }
                    SoakFault::ErrorFrames => rng.range_i64(20, 3_000),
                    _ => rng.range_i64(5, 2_000),
                };
                // Edges half a millisecond off the 1 ms grid the samples lie on.
                let start_ns = at_ms * ms + ms / 2;
                let end_ns = start_ns + duration_ms * ms;
                let roles = match (kind, message) {
                    (SoakFault::ErrorFrames, _) | (_, None) => 0,
                    (SoakFault::HitchFaultStatus, _) => status_bit.unwrap_or(0),
                    (_, Some(m)) => role_bits(plan, m),
                };
                let fault =
                    ScheduledFault::new(kind, message, start_ns, end_ns, roles, timeout_ns, t);
                if fault.valid_again_ns + t.cycle_ns > run_end_ns {
                    break;
                }
                at_ms = fault.valid_again_ns / ms + rng.range_i64(1_000, 20_000);
                faults.push(fault);
            }
            lanes.push(Lane {
                faults,
                next_active: 0,
                next_expect: 0,
            });
        }
        let mapped = plan
            .roles
            .iter()
            .fold(0u16, |bits, r| bits | 1 << r.role.index());
        Ok(Self {
            lanes,
            mapped,
            // The first frames are read by the cycle after the first
            // interval ends.
            startup_ns: 2 * t.sample_ns,
        })
    }

    /// Every fault, in lane order.
    pub fn faults(&self) -> impl Iterator<Item = &ScheduledFault> {
        self.lanes.iter().flat_map(|l| l.faults.iter())
    }

    /// The fault active at `t_ns` in each lane (calls in time order).
    fn active_at(&mut self, t_ns: i64, out: &mut Vec<Option<ScheduledFault>>) {
        out.clear();
        for lane in &mut self.lanes {
            while lane
                .faults
                .get(lane.next_active)
                .is_some_and(|f| f.end_ns <= t_ns)
            {
                lane.next_active += 1;
            }
            out.push(
                lane.faults
                    .get(lane.next_active)
                    .filter(|f| f.active(t_ns))
                    .copied(),
            );
        }
    }

    /// What the cycle at `t_ns` must show (calls in time order).
    pub fn expect_at(&mut self, t_ns: i64) -> Expectation {
        if t_ns < self.startup_ns {
            return Expectation {
                must_valid: 0,
                must_invalid: !self.mapped,
            };
        }
        let mut either = 0u16;
        let mut invalid = 0u16;
        for lane in &mut self.lanes {
            while lane
                .faults
                .get(lane.next_expect)
                .is_some_and(|f| f.valid_again_ns <= t_ns)
            {
                lane.next_expect += 1;
            }
            if let Some(f) = lane.faults.get(lane.next_expect) {
                if (f.invalid_from_ns..f.end_ns).contains(&t_ns) {
                    invalid |= f.roles;
                } else if (f.either_from_ns..f.valid_again_ns).contains(&t_ns) {
                    either |= f.roles;
                }
            }
        }
        Expectation {
            must_valid: self.mapped & !either & !invalid,
            must_invalid: invalid | !self.mapped,
        }
    }
}

// ------------------------------------------------------------------ checking

/// Mismatches by what disagreed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct Mismatches {
    /// `InputsValid` against the fault schedule.
    pub inputs_valid: u64,
    /// The warning against the schedule (unavailable exactly while the
    /// hitch angle must be invalid).
    pub warning: u64,
    /// The advisory against its own inputs (what is present when).
    pub advisory: u64,
    pub hitch_angle: u64,
    pub steering_wheel_angle: u64,
    pub speed: u64,
    pub direction: u64,
    /// `TRAILER_ADVISORY` decoded against the advisory; CRC and counter.
    pub frame: u64,
    /// The decoder's frame counts against what was sent.
    pub decoder_counters: u64,
}

impl Mismatches {
    pub fn total(&self) -> u64 {
        self.inputs_valid
            + self.warning
            + self.advisory
            + self.hitch_angle
            + self.steering_wheel_angle
            + self.speed
            + self.direction
            + self.frame
            + self.decoder_counters
    }
}

/// How many comparisons were made (so that "0 mismatches" means something).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct Compared {
    pub cycles: u64,
    pub hitch_angle: u64,
    pub steering_wheel_angle: u64,
    pub speed: u64,
    pub direction: u64,
    pub frames: u64,
    /// Cycles in which some role had to read invalid.
    pub must_invalid_cycles: u64,
}

/// The output signals, looked up once.
#[derive(Debug, Clone)]
struct OutputSignals {
    encoder: MessageEncoder,
    heading_change: SignalId,
    hitch: SignalId,
    jackknife: SignalId,
    margin: SignalId,
    advice: SignalId,
    warning: SignalId,
    inputs_valid: SignalId,
    distance: Option<SignalId>,
}

/// Checks each cycle's output against the schedule and the truth.
#[derive(Debug, Clone)]
pub struct Checker {
    output: Option<OutputSignals>,
    last_counter: Option<i64>,
    /// Half a raw step of each input on the bus, in the role's unit.
    hitch_tol_deg: f64,
    steering_tol_deg: f64,
    speed_tol_mps: f64,
    hitch_bits: u16,
    steering_bit: u16,
    rear_wheel_bits: u16,
    /// Bits of every mapped role.
    mapped: u16,
    check_offset_deg: f64,
    pub mismatches: Mismatches,
    pub compared: Compared,
    pub examples: Vec<String>,
}

impl Checker {
    pub fn new(
        config: &Config,
        plan: &DecodePlan,
        check_offset_deg: f64,
    ) -> Result<Self, SoakError> {
        let output = match crate::can::output_encoder(config, None)
            .map_err(|e| SoakError::Setup(e.to_string()))?
        {
            Some(encoder) => {
                let find = |name: &str| {
                    encoder.signal(name).ok_or_else(|| {
                        SoakError::Setup(format!("output message lacks signal {name}"))
                    })
                };
                Some(OutputSignals {
                    heading_change: find("PredTrailerHeadingChange")?,
                    hitch: find("HitchAngle")?,
                    jackknife: find("JackknifeAngle")?,
                    margin: find("JackknifeMargin")?,
                    advice: find("AdviceSteeringWheelAngle")?,
                    warning: find("WarningLevel")?,
                    inputs_valid: find("InputsValid")?,
                    distance: encoder.signal("DistanceToJackknife"),
                    encoder,
                })
            }
            None => None,
        };
        let half_step = |role: Role| {
            plan.roles
                .iter()
                .find(|r| r.role == role)
                .map_or(0.0, |r| (r.layout.factor * r.scale).abs() / 2.0)
                + 1e-9
        };
        let bit = |role: Role| {
            if plan.roles.iter().any(|r| r.role == role) {
                1u16 << role.index()
            } else {
                0
            }
        };
        Ok(Self {
            output,
            last_counter: None,
            hitch_tol_deg: half_step(Role::HitchAngle),
            steering_tol_deg: half_step(Role::SteeringWheelAngle),
            speed_tol_mps: half_step(Role::WheelSpeedRearLeft),
            hitch_bits: bit(Role::HitchAngle) | bit(Role::HitchStatus),
            steering_bit: bit(Role::SteeringWheelAngle),
            rear_wheel_bits: bit(Role::WheelSpeedRearLeft) | bit(Role::WheelSpeedRearRight),
            mapped: plan
                .roles
                .iter()
                .fold(0u16, |bits, r| bits | 1 << r.role.index()),
            check_offset_deg,
            mismatches: Mismatches::default(),
            compared: Compared::default(),
            examples: Vec::new(),
        })
    }

    fn note(&mut self, now_ns: i64, what: impl FnOnce() -> String) {
        if self.examples.len() < MAX_EXAMPLES {
            self.examples
                .push(format!("t={:.3} s: {}", now_ns as f64 * 1e-9, what()));
        }
    }

    /// Checks one cycle; returns the mismatches it found.
    pub fn check(&mut self, expect: &Expectation, out: &CycleOutput, truth: &TruthView) -> u64 {
        let before = self.mismatches.total();
        let a = &out.advisory;
        let now = a.time_ns;
        self.compared.cycles += 1;
        if expect.must_invalid & self.mapped != 0 {
            self.compared.must_invalid_cycles += 1;
        }
        let mask = self.check_frame(out);

        // InputsValid as the cluster reads it, against the schedule.
        let missing = expect.must_valid & !mask;
        let extra = expect.must_invalid & mask;
        if missing != 0 || extra != 0 {
            self.mismatches.inputs_valid += 1;
            let why = out.invalid_summary();
            self.note(now, || {
                format!(
                    "InputsValid 0x{mask:03X}: must be valid 0x{missing:03X}, must be invalid 0x{extra:03X} ({why})"
                )
            });
        }

        let unavailable = a.warning == WarningLevel::Unavailable;
        if expect.must_valid & self.hitch_bits == self.hitch_bits && unavailable
            || expect.must_invalid & self.hitch_bits != 0 && !unavailable
        {
            self.mismatches.warning += 1;
            let w = a.warning;
            self.note(now, || format!("warning {w:?} against the hitch faults scheduled"));
        }

        // The advisory's inputs are there exactly when their bits are set.
        let hitch_usable = mask & self.hitch_bits == self.hitch_bits;
        let steering_valid = mask & self.steering_bit != 0;
        let speed_valid = mask & self.rear_wheel_bits == self.rear_wheel_bits;
        let consistent = a.inputs.hitch_angle_rad.is_some() == hitch_usable
            && unavailable != hitch_usable
            && a.inputs.steering_wheel_rad.is_some() == steering_valid
            && a.inputs.speed_abs_mps.is_some() == speed_valid
            && a.prediction.is_some() == (hitch_usable && steering_valid);
        if !consistent {
            self.mismatches.advisory += 1;
            let inputs = a.inputs;
            let has_prediction = a.prediction.is_some();
            self.note(now, || {
                format!("advisory inputs {inputs:?} (prediction {has_prediction}) against InputsValid 0x{mask:03X}")
            });
        }

        // Values against what the senders put on the bus.
        if let Some(hitch) = a.inputs.hitch_angle_rad {
            self.compared.hitch_angle += 1;
            let got = hitch.to_degrees();
            let want = truth.hitch.map(|t| t.hitch_deg + self.check_offset_deg);
            if want.is_none_or(|w| (got - w).abs() > self.hitch_tol_deg) {
                self.mismatches.hitch_angle += 1;
                self.note(now, || format!("hitch angle {got:.4} deg, truth {want:?}"));
            }
        }
        if let Some(swa) = a.inputs.steering_wheel_rad {
            self.compared.steering_wheel_angle += 1;
            let got = swa.to_degrees();
            let want = truth.steering.map(|t| t.steering_wheel_deg);
            if want.is_none_or(|w| (got - w).abs() > self.steering_tol_deg) {
                self.mismatches.steering_wheel_angle += 1;
                self.note(now, || format!("steering wheel {got:.3} deg, truth {want:?}"));
            }
        }
        if let Some(speed) = a.inputs.speed_abs_mps {
            self.compared.speed += 1;
            let want = truth.wheels.map(|t| t.speed_mps.abs());
            if want.is_none_or(|w| (speed - w).abs() > self.speed_tol_mps) {
                self.mismatches.speed += 1;
                self.note(now, || format!("speed {speed:.4} m/s, truth {want:?}"));
            }
        }
        if let (Some(direction), Some(t)) = (a.inputs.direction, truth.wheels)
            && t.speed_mps != 0.0
        {
            self.compared.direction += 1;
            let want = if t.speed_mps > 0.0 {
                Direction::Forward
            } else {
                Direction::Reverse
            };
            if direction != want {
                self.mismatches.direction += 1;
                let v = t.speed_mps;
                self.note(now, || format!("direction {direction:?} at {v} m/s"));
            }
        }
        self.mismatches.total() - before
    }

    /// The frame decoded back against the advisory; returns its
    /// `InputsValid` (the decoder's mask without an output).
    fn check_frame(&mut self, out: &CycleOutput) -> u16 {
        let now = out.advisory.time_ns;
        let Some(sig) = &self.output else {
            return out.inputs.valid_mask();
        };
        let Some(frame) = &out.frame else {
            self.mismatches.frame += 1;
            self.note(now, || "no TRAILER_ADVISORY frame".into());
            return out.inputs.valid_mask();
        };
        self.compared.frames += 1;
        let e = &sig.encoder;
        let raw = |id: SignalId| {
            let layout = &e.signals[id.0].layout;
            layout.raw_value(layout.extract(&frame.data))
        };
        // What the signal must carry: the value rounded to its step and
        // saturated at what the bits hold, or SNA for no value.
        let expected = |id: SignalId, value: Option<f64>| {
            let s = &e.signals[id.0];
            match value.filter(|v| v.is_finite()) {
                Some(v) => {
                    let (lo, hi) = s.layout.raw_range();
                    let r = ((v - s.layout.offset) / s.layout.factor).round();
                    Some(r.clamp(lo as f64, hi as f64) as i64)
                }
                None => s.sna,
            }
        };
        let a = &out.advisory;
        let p = a.prediction.as_ref();
        let deg = |v: Option<f64>| v.map(f64::to_degrees);
        let mut wrong: Vec<(&str, i64, i64)> = Vec::new();
        let mut compare = |name: &'static str, id: SignalId, want: Option<i64>| {
            if let Some(want) = want {
                let got = raw(id);
                if got != want {
                    wrong.push((name, got, want));
                }
            }
        };
        compare(
            "PredTrailerHeadingChange",
            sig.heading_change,
            expected(
                sig.heading_change,
                deg(p.map(|p| p.trailer_heading_change_rad)),
            ),
        );
        compare(
            "HitchAngle",
            sig.hitch,
            expected(sig.hitch, deg(a.inputs.hitch_angle_rad)),
        );
        compare(
            "JackknifeAngle",
            sig.jackknife,
            expected(sig.jackknife, deg(a.jackknife_angle_rad())),
        );
        compare(
            "JackknifeMargin",
            sig.margin,
            expected(sig.margin, deg(a.jackknife_margin_rad)),
        );
        compare(
            "AdviceSteeringWheelAngle",
            sig.advice,
            expected(sig.advice, deg(a.advice.map(|x| x.steering_wheel_rad))),
        );
        compare(
            "WarningLevel",
            sig.warning,
            Some(i64::from(a.warning.code())),
        );
        compare(
            "InputsValid",
            sig.inputs_valid,
            Some(i64::from(out.inputs.valid_mask())),
        );
        if let Some(d) = sig.distance {
            compare(
                "DistanceToJackknife",
                d,
                expected(d, p.and_then(|p| p.distance_to_jackknife_m)),
            );
        }
        let fill = e.e2e();
        let len = usize::from(frame.len);
        if let Some(byte) = fill.crc_byte {
            let computed = crc8(fill.kind, fill.data_id, &frame.data[..len], byte);
            if frame.data[byte] != computed {
                wrong.push(("crc", i64::from(frame.data[byte]), i64::from(computed)));
            }
        }
        if let Some(counter) = fill.counter {
            let got = raw(counter);
            if let Some(last) = self.last_counter {
                let want = (last + 1) % i64::from(fill.counter_modulus.max(1));
                if got != want {
                    wrong.push(("counter", got, want));
                }
            }
            self.last_counter = Some(got);
        }
        let mask = raw(sig.inputs_valid) as u16;
        if !wrong.is_empty() {
            self.mismatches.frame += 1;
            self.note(now, || {
                wrong
                    .iter()
                    .map(|(n, got, want)| format!("{n} raw {got}, expected {want}"))
                    .collect::<Vec<_>>()
                    .join("; ")
            });
        }
        mask
    }
}

// ------------------------------------------------------------------ the run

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
        let f = &self.frames;
        s.push_str(&format!(
            "frames: {} ({} mapped, {} filler, {} error frames, {} garbage, {} short)\n",
            f.total, f.mapped, f.filler, f.error_frames, f.garbage, f.short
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
        s.push_str("faults injected (observable):");
        for (i, c) in self.faults.iter().enumerate() {
            s.push_str(if i % 3 == 0 { "\n  " } else { ", " });
            s.push_str(&format!("{} {} ({})", c.kind.name(), c.injected, c.observable));
        }
        s.push('\n');
        let c = &self.compared;
        s.push_str(&format!(
            "checked: {} cycles ({} with inputs that had to be invalid), hitch {}, steering {}, speed {}, direction {}, frames {}\n",
            c.cycles,
            c.must_invalid_cycles,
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
    let Ok(status) = std::fs::read_to_string("/proc/self/status") else {
        return (0, 0);
    };
    let field = |name: &str| {
        status
            .lines()
            .find_map(|l| l.strip_prefix(name))
            .and_then(|rest| rest.split_whitespace().next())
            .and_then(|n| n.parse().ok())
            .unwrap_or(0)
    };
    (field("VmRSS:"), field("VmHWM:"))
}

/// The overlay at the soak's rate, into memory only.
#[derive(Debug)]
struct SoakDisplay {
    renderer: Renderer,
    builder: SceneBuilder,
    period_ns: i64,
    next_ns: i64,
    frames: u64,
    errors: u64,
}

impl SoakDisplay {
    fn render(&mut self, out: &CycleOutput) {
        if out.advisory.time_ns < self.next_ns {
            return;
        }
        self.next_ns += self.period_ns;
        // As the daemon's display does it each frame.
        self.builder.observe(&out.advisory);
        let status = crate::daemon::status_messages(out);
        let scene = self.builder.scene(&out.advisory, &status);
        match self.renderer.render(&scene) {
            Ok(_) => self.frames += 1,
            Err(_) => self.errors += 1,
        }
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
    table: SteeringTable,
    messages: Messages,
    timing: Timing,
    expected_cycles: u64,
    cycles: u64,
    sample_ns: i64,
    next_cycle_ns: i64,
    last_sent: [Option<SentTruth>; 8],
    active: Vec<Option<ScheduledFault>>,
    fault_intervals: Vec<(SoakFault, u64)>,
    ingested: u64,
}

impl Run {
    fn done(&self) -> bool {
        self.cycles >= self.expected_cycles
    }

    fn interval(&mut self) {
        let p = self.timing.sample_ns;
        let dt_s = p as f64 * 1e-9;
        let truth = self.driver.sample(self.sample_ns, dt_s);
        self.traffic
            .set_gear_hint(self.driver.last_moving_speed_mps);
        self.schedule.active_at(self.sample_ns, &mut self.active);
        for f in self.active.iter().flatten() {
            if let Some(c) = self.fault_intervals.iter_mut().find(|c| c.0 == f.kind) {
                c.1 += 1;
            }
        }
        let advisory_due = self.sample_ns % self.timing.cycle_ns == 0;
        self.traffic
            .interval(self.sample_ns, p, &truth, &self.active, advisory_due);
        let sent = SentTruth::of(&truth, &self.table);
        for i in 0..self.traffic.frames.len() {
            let frame = self.traffic.frames[i];
            while !self.done() && self.next_cycle_ns < frame.timestamp_ns {
                self.cycle();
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

    fn cycle(&mut self) {
        let now = self.next_cycle_ns;
        let out = self.pipeline.cycle(now);
        self.cycles += 1;
        self.next_cycle_ns += self.timing.cycle_ns;
        let expect = self.schedule.expect_at(now);
        let m = self.messages;
        let truth = TruthView {
            hitch: self.last_sent[m.hitch],
            steering: self.last_sent[m.steering],
            wheels: self.last_sent[m.wheels],
        };
        self.checker.check(&expect, &out, &truth);
        if let Some(d) = &mut self.display {
            d.render(&out);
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
        if !wrong.is_empty() {
            self.checker.mismatches.decoder_counters += wrong.len() as u64;
            let now = self.next_cycle_ns;
            for w in wrong {
                self.checker.note(now, || format!("decoder counters: {w}"));
            }
        }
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
    let pipeline = Pipeline::new(config, None)?;
    let plan = pipeline.decoder.plan().clone();
    let messages = Messages::of(&plan)?;
    let mut traffic = Traffic::new(config, &plan, options.seed)?;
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
    let expected_cycles = (options.hours * 3600.0 * 1e9 / timing.cycle_ns as f64).round() as u64;
    let end_ns = expected_cycles as i64 * timing.cycle_ns;
    let schedule = FaultSchedule::generate(&plan, &timing, end_ns, options.seed)?;
    let checker = Checker::new(config, &plan, options.check_offset_deg)?;
    let mut display_config = config.display.clone();
    display_config.width = 800;
    display_config.height = 480;
    display_config.rotation_deg = 0;
    display_config.dump_dir = None;
    let display = if options.render_fps > 0.0 {
        Some(SoakDisplay {
            renderer: Renderer::offscreen(&display_config)?,
            builder: SceneBuilder::new(config)?,
            period_ns: (1e9 / options.render_fps).round().max(1.0) as i64,
            next_ns: 0,
            frames: 0,
            errors: 0,
        })
    } else {
        None
    };
    traffic.counts = FrameCounts::default();
    let mut run = Run {
        pipeline,
        traffic,
        driver: Driver::new(config, options.seed),
        schedule,
        checker,
        display,
        table: config.steering_table()?,
        messages,
        timing,
        expected_cycles,
        cycles: 0,
        sample_ns: 0,
        next_cycle_ns: 0,
        last_sent: [None; 8],
        active: Vec::with_capacity(4),
        fault_intervals: SoakFault::ALL.iter().map(|k| (*k, 0)).collect(),
        ingested: 0,
    };

    let mut rss = RssReport {
        warmup_minutes: RSS_WARMUP_MIN,
        bound_kib: RSS_GROWTH_BOUND_KIB,
        ..RssReport::default()
    };
    rss.samples_kib.reserve(((end_ns / MINUTE_NS) + 2) as usize);
    rss.samples_kib.push(rss_kib().0);
    let mut panics = 0u64;
    let mut panic_messages = Vec::new();
    while !run.done() {
        let step = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| run.interval()));
        if let Err(payload) = step {
            panics += 1;
            if panic_messages.len() < 5 {
                panic_messages.push(format!(
                    "t={:.3} s: {}",
                    run.sample_ns as f64 * 1e-9,
                    panic_text(payload.as_ref())
                ));
            }
            if panics >= MAX_PANICS {
                break;
            }
            // Go on with the next interval, as a restarted daemon would.
            run.sample_ns += run.timing.sample_ns;
        }
        if run.sample_ns % MINUTE_NS == 0 {
            rss.samples_kib.push(rss_kib().0);
        }
    }
    if run.sample_ns % MINUTE_NS != 0 {
        rss.samples_kib.push(rss_kib().0);
    }
    run.check_counters();
    let wall_s = wall.elapsed().as_secs_f64();

    rss.first_kib = rss.samples_kib.first().copied().unwrap_or(0);
    rss.last_kib = rss.samples_kib.last().copied().unwrap_or(0);
    rss.max_kib = rss.samples_kib.iter().copied().max().unwrap_or(0);
    rss.peak_kib = rss_kib().1;
    rss.growth_kib = rss
        .samples_kib
        .get(RSS_WARMUP_MIN)
        .filter(|_| rss.samples_kib.len() > RSS_WARMUP_MIN + 1)
        .map(|&base| {
            let after = rss.samples_kib[RSS_WARMUP_MIN..].iter().copied().max();
            after.unwrap_or(base) as i64 - base as i64
        });

    let simulated_s = run.cycles as f64 * timing.cycle_ns as f64 * 1e-9;
    let mut faults: Vec<FaultCount> = SoakFault::ALL
        .iter()
        .map(|&kind| FaultCount {
            kind,
            injected: 0,
            observable: 0,
            intervals: 0,
        })
        .collect();
    for f in run.schedule.faults() {
        if let Some(c) = faults.iter_mut().find(|c| c.kind == f.kind) {
            c.injected += 1;
            // Some cycle (on the cycle grid) lies in the must-invalid window.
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
    for c in &mut faults {
        c.intervals = run
            .fault_intervals
            .iter()
            .find(|x| x.0 == c.kind)
            .map_or(0, |x| x.1);
    }
    let counts = run.traffic.counts;
    let (renders, render_errors) = run.display.as_ref().map_or((0, 0), |d| (d.frames, d.errors));
    let mismatches = run.checker.mismatches;
    let mut failures = Vec::new();
    if panics > 0 {
        failures.push(format!("{panics} panics"));
    }
    if run.cycles != expected_cycles {
        failures.push(format!(
            "{} cycles, expected {expected_cycles}",
            run.cycles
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
    Ok(SoakReport {
        seed: options.seed,
        hours: options.hours,
        simulated_s,
        config: config.source.display().to_string(),
        bus: BusReport {
            bitrate_bps: BITRATE_BPS,
            fd_data_ratio: FD_DATA_RATIO,
            stuffing: "worst-case",
            frames_per_s: counts.total as f64 / simulated_s.max(1e-9),
            load: counts.bits as f64 / (simulated_s.max(1e-9) * BITRATE_BPS as f64),
        },
        frames: counts,
        cycles: run.cycles,
        expected_cycles,
        renders,
        render_fps: options.render_fps,
        render_size: [display_config.width, display_config.height],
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
