//! The simulated bus: the mapped messages as [`BusEncoder`] makes them, with
//! the soak's own faults applied (garbage and short payloads, error
//! frames), and filler traffic up to full load, laid out in arbitration
//! order and stamped with the end of each frame's transmission.

use super::schedule::{MessageTiming, ScheduledFault};
use super::{SoakError, SoakFault};
use crate::can::e2e::crc8;
use crate::can::frame::message_key;
use crate::can::{CanFrame, DbcFile, DecodePlan, FrameKind, TimedFrame};
use crate::config::Config;
use crate::sim::bus::BusEncoder;
use crate::sim::rng::Rng;
use crate::sim::scenario::{Fault, Noise, Scenario, Segment, StartPose, TruthSample};
use std::path::PathBuf;

/// Nominal (arbitration-phase) bit rate of the simulated bus.
pub const BITRATE_BPS: u64 = 500_000;
/// CAN FD data phase against the nominal rate (2 Mbit/s over 500 kbit/s).
pub const FD_DATA_RATIO: u32 = 4;
const NS_PER_BIT: i64 = 1_000_000_000 / BITRATE_BPS as i64;
/// An error frame: 6-bit flag, up to 6 bits of other nodes' flags, 8-bit
/// delimiter, 3-bit intermission.
const ERROR_FRAME_BITS: u32 = 23;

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
pub(super) enum Tag {
    /// A mapped message as its sender made it (values are the truth, though
    /// a fault may have corrupted its CRC or counter).
    Mapped {
        message: usize,
    },
    /// A mapped message's id with a garbage or short payload.
    Damaged {
        message: usize,
    },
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
    /// Sent in the intervals `k` with `k % every == phase` (DBC messages);
    /// `None`: fills the rest.
    period: Option<Period>,
}

/// A periodic message's place on the interval grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Period {
    /// Period in sample intervals.
    every: i64,
    /// The interval, within the period, it is sent in.
    phase: i64,
}

/// The most sample intervals the bus layout is planned over (a minute at
/// 10 ms); a DBC message whose period would make the plan longer is left
/// out.
const MAX_LAYOUT_INTERVALS: i64 = 6_000;

fn gcd(a: i64, b: i64) -> i64 {
    if b == 0 { a } else { gcd(b, a % b) }
}

/// What the bus carries, as laid out before the run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct Layout {
    /// Bit times one sample interval holds.
    pub budget_bits: u32,
    /// The busiest interval's bit times of the mapped messages and
    /// `TRAILER_ADVISORY` alone.
    pub mapped_peak_bits: u32,
    /// The DBC's unmapped messages sent at their own periods.
    pub dbc_messages: u32,
    /// Those left out: with them some interval would need more bit times
    /// than the bus has.
    pub dbc_messages_left_out: u32,
}

/// Bit times of each interval of the layout's period, the frames that must
/// be sent (mapped messages and the advisory) already in; fills in the
/// DBC's unmapped messages, each at the phase that keeps the busiest
/// interval least busy, leaving out any that would overflow one.
fn lay_out(
    required: &[(i64, u32)],
    periodic: &mut Vec<FillerId>,
    budget: u32,
) -> Result<Layout, String> {
    let mut n = 1i64;
    for &(every, _) in required {
        n = n / gcd(n, every) * every;
        if n > MAX_LAYOUT_INTERVALS {
            return Err(format!(
                "the mapped messages' periods repeat only after {n} intervals of the bus (at most {MAX_LAYOUT_INTERVALS})"
            ));
        }
    }
    let mut load = vec![0u32; n as usize];
    for &(every, bits) in required {
        for k in (0..n).step_by(every as usize) {
            load[k as usize] += bits;
        }
    }
    let mapped_peak_bits = load.iter().copied().max().unwrap_or(0);
    if mapped_peak_bits > budget {
        return Err(format!(
            "the mapped messages and TRAILER_ADVISORY need {mapped_peak_bits} bit times in the busiest {} ms: {:.1} % of the {budget} that a {} kbit/s bus carries (expected at most 100 %)",
            f64::from(budget) * 1e3 / BITRATE_BPS as f64,
            100.0 * f64::from(mapped_peak_bits) / f64::from(budget),
            BITRATE_BPS / 1000
        ));
    }
    // Heaviest first: they are the hardest to place.
    periodic.sort_by_key(|f| {
        let every = f.period.map_or(1, |p| p.every);
        std::cmp::Reverse(u64::from(classical_or_fd_bits(f)) * 1_000_000 / every as u64)
    });
    let mut kept = Vec::with_capacity(periodic.len());
    let mut left_out = 0u32;
    for mut f in periodic.drain(..) {
        let Some(period) = f.period else { continue };
        let every = period.every;
        let wider = n / gcd(n, every) * every;
        if wider > MAX_LAYOUT_INTERVALS {
            left_out += 1;
            continue;
        }
        if wider > n {
            load = (0..wider).map(|k| load[(k % n) as usize]).collect();
            n = wider;
        }
        let bits = classical_or_fd_bits(&f);
        let peak_at = |phase: i64| {
            (phase..n)
                .step_by(every as usize)
                .map(|k| load[k as usize])
                .max()
                .unwrap_or(0)
        };
        let Some(phase) = (0..every).min_by_key(|&phase| peak_at(phase)) else {
            continue;
        };
        if peak_at(phase) + bits > budget {
            left_out += 1;
            continue;
        }
        for k in (phase..n).step_by(every as usize) {
            load[k as usize] += bits;
        }
        f.period = Some(Period { every, phase });
        kept.push(f);
    }
    *periodic = kept;
    Ok(Layout {
        budget_bits: budget,
        mapped_peak_bits,
        dbc_messages: periodic.len() as u32,
        dbc_messages_left_out: left_out,
    })
}

fn classical_or_fd_bits(f: &FillerId) -> u32 {
    if f.fd {
        fd_bits(u32::from(f.len), f.extended)
    } else {
        classical_bits(u32::from(f.len), f.extended)
    }
}

/// Makes the frames of each sample interval.
#[derive(Debug)]
pub(super) struct Traffic {
    pub(super) bus: BusEncoder,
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
    pub(super) advisory_bits: u32,
    advisory_priority: u64,
    rng: Rng,
    encoded: Vec<TimedFrame>,
    queued: Vec<(u64, Option<CanFrame>, Tag)>,
    pub(super) frames: Vec<TimedFrame>,
    pub(super) tags: Vec<Tag>,
    error_positions: Vec<u32>,
    pub(super) counts: FrameCounts,
    pub(super) layout: Layout,
    sample_ns: i64,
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
    /// The bus of `config`, its advisory sent every `cycle_ns`.
    pub(super) fn new(
        config: &Config,
        plan: &DecodePlan,
        cycle_ns: i64,
        seed: u64,
    ) -> Result<Self, SoakError> {
        let bus = BusEncoder::new(config, &Noise::default())?;
        let sample_ns = bus.base_period_ns();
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
            plant: Default::default(),
            trailer_swaps: Vec::new(),
            source: PathBuf::new(),
        };
        let output = config
            .output_encoder(None)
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
        let mut periodic = Vec::new();
        let mut taken: Vec<u32> = plan.messages.iter().map(|m| m.key).collect();
        taken.extend(output_key);
        for path in &plan.dbc_paths {
            let dbc = DbcFile::load(path).map_err(|e| SoakError::Setup(e.to_string()))?;
            for m in &dbc.dbc.messages {
                let key = crate::can::dbc::key_of(m.id);
                if taken.contains(&key) {
                    continue;
                }
                taken.push(key);
                let period_ns = (dbc.cycle_time_ms(m).unwrap_or(100.0) * 1e6).round() as i64;
                periodic.push(FillerId {
                    id: key & 0x1FFF_FFFF,
                    extended: key & 0x8000_0000 != 0,
                    len: m.size.min(64) as u8,
                    fd: dbc.is_fd(m),
                    // On the sample grid: the nearest multiple of its interval.
                    period: Some(Period {
                        every: ((period_ns as f64 / sample_ns as f64).round() as i64).max(1),
                        phase: 0,
                    }),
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
                    period: None,
                });
            }
        }
        let Some(top_off) = pool.iter().find(|f| !f.extended).copied() else {
            return Err(SoakError::Setup("no free ids for filler traffic".into()));
        };
        let required = required_frames(plan, sample_ns, cycle_ns, advisory_bits)?;
        let budget = (sample_ns / NS_PER_BIT) as u32;
        let layout = lay_out(&required, &mut periodic, budget).map_err(|why| {
            SoakError::Setup(format!(
                "{}: cannot simulate its bus: {why}",
                config.source.display()
            ))
        })?;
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
            layout,
            sample_ns,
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
    pub(super) fn interval(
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
        self.encoded.clear();
        self.bus
            .frames_at(truth, &self.window, 0, &mut self.encoded);

        self.queued.clear();
        for i in 0..self.encoded.len() {
            let frame = self.encoded[i].frame;
            let Some(message) = self.plan.messages.iter().position(|m| m.key == frame.key()) else {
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
        let k = t_ns / self.sample_ns;
        for i in 0..self.periodic.len() {
            let f = self.periodic[i];
            if f.period.is_some_and(|p| k % p.every == p.phase) {
                let frame = self.filler_frame(f);
                self.queued
                    .push((priority(&frame), Some(frame), Tag::Filler));
            }
        }
        if advisory_due && self.advisory_bits > 0 {
            // The daemon's own frame: it takes its bit times, it is not read back.
            self.queued
                .push((self.advisory_priority, None, Tag::Filler));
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
                    // Linux CAN_ERR_PROT | CAN_ERR_BUSERROR, CAN_ERR_CRTL,
                    // CAN_ERR_ACK, CAN_ERR_TRX.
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

    /// Standing still, the bus encoder sends reverse when the scenario has
    /// a reversing segment, else park: the window's one segment is the last
    /// move, so the gear stays in reverse between reversing moves.
    pub(super) fn set_gear_hint(&mut self, last_moving_speed_mps: f64) {
        self.window.segments[0] = idle_segment(last_moving_speed_mps);
    }
}

/// The frames every interval grid must carry: each mapped message at its
/// own period (sent where `k % every == 0`, as the bus encoder sends it)
/// and `TRAILER_ADVISORY` every cycle, as `(every, bit times)`. A period
/// that is not a whole number of sample intervals cannot be simulated.
fn required_frames(
    plan: &DecodePlan,
    sample_ns: i64,
    cycle_ns: i64,
    advisory_bits: u32,
) -> Result<Vec<(i64, u32)>, SoakError> {
    if sample_ns <= 0 {
        return Err(SoakError::Setup(format!(
            "{}: cannot simulate its bus: a mapped message has no period",
            plan.config_path.display()
        )));
    }
    let mut required = Vec::with_capacity(plan.messages.len() + 1);
    for (i, m) in plan.messages.iter().enumerate() {
        let period_ns = MessageTiming::of(plan, i).map_or(sample_ns, |t| t.period_ns);
        if period_ns <= 0 || period_ns % sample_ns != 0 {
            return Err(SoakError::Setup(format!(
                "{}: cannot simulate its bus: message {} every {} ms is not a multiple of the shortest mapped period, {} ms",
                plan.config_path.display(),
                m.name,
                period_ns as f64 * 1e-6,
                sample_ns as f64 * 1e-6
            )));
        }
        let kind = if m.fd {
            FrameKind::Fd {
                brs: true,
                esi: false,
            }
        } else {
            FrameKind::Classical
        };
        let frame = CanFrame {
            id: m.id,
            extended: m.extended,
            kind,
            len: m.len,
            data: [0; 64],
        };
        required.push((period_ns / sample_ns, frame_bits(&frame)));
    }
    if advisory_bits > 0 {
        required.push(((cycle_ns / sample_ns).max(1), advisory_bits));
    }
    Ok(required)
}

fn idle_segment(speed_mps: f64) -> Segment {
    Segment {
        duration_s: 1.0,
        speed_mps,
        steer_deg: 0.0,
    }
}
