//! The decoder and signal health: frames in, per-role readings out, each
//! with its value, timestamp, validity and the reason it is invalid.
//!
//! [`Decoder::ingest`] checks and decodes one frame against the
//! [`DecodePlan`]; [`Decoder::snapshot`] reads every role at a time the
//! caller passes in (the decoder has no clock: live use passes the
//! monotonic clock, replay the log's). Nothing allocates per frame.
//!
//! Rules, per message:
//! - a CAN FD frame where the DBC declares classical CAN, or fewer bytes
//!   than the DBC length: `BadFrame`;
//! - CRC (when configured) not matching: `CrcMismatch`;
//! - alive counter: must be the previous value + 1 modulo the counter's
//!   range. The first frame, and the first after a timeout, resynchronise.
//!   A jump rejects its frame (`CounterJump`) and adds one to a leaky
//!   count, capped at `max_bad_counters` (5, openpilot's MAX_BAD_COUNTER);
//!   each in-sequence frame takes one off and is accepted only when the
//!   count is then zero. An isolated lost frame so costs one frame; a burst
//!   of n jumps keeps the message invalid for n clean frames (at most 5).
//!   A repeated counter counts as a jump (a frozen sender).
//! - no accepted frame for `timeout_cycles` x the cycle time: `Timeout`.
//!
//! Then per role, on an accepted frame: SNA raw value, then the DBC
//! `[min|max]` and the role's range (`OutOfRange`), then the rate of change
//! against the last accepted value (`ImplausibleRate`; after a gap the rate
//! is computed over the gap, so a real step is accepted once it has held
//! long enough), then the gear map or status `ok` list.
//!
//! A role whose rate check refuses half or more of its last
//! [`RATE_WINDOW_FRAMES`] frames is invalid (`MostlyImplausibleRate`) even
//! while its latest frame passed: a signal flipping between two values on
//! alternate frames passes every other frame against the last accepted
//! value. Refusals that the next accepted value bears out (a real step,
//! accepted once it has held long enough) are forgiven.

use super::e2e::crc8;
use super::frame::{FrameKind, TimedFrame};
use super::plan::{DecodePlan, Gear, MessagePlan, Role, RoleKind, RolePlan};

/// What was wrong with a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BadFrame {
    /// Fewer data bytes than the DBC length.
    Short { len: u8, expected: u8 },
    /// A CAN FD frame on an id the DBC declares classical. (A classical
    /// frame for a CAN FD message is accepted when long enough: FD
    /// controllers send short messages either way.)
    FdWhereClassical,
}

/// Why a role is not valid.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum InvalidReason {
    /// No frame of its message has been seen.
    NeverReceived,
    /// No accepted frame for the timeout.
    Timeout,
    CounterJump {
        expected: u8,
        received: u8,
    },
    CrcMismatch {
        computed: u8,
        received: u8,
    },
    /// The raw value is one that means "not available".
    Sna {
        raw: i64,
    },
    OutOfRange {
        value: f64,
    },
    ImplausibleRate {
        rate_per_s: f64,
    },
    /// The rate check refused `refused` of the role's last `frames` frames
    /// (at least half), the latest frame perhaps passing.
    MostlyImplausibleRate {
        refused: u8,
        frames: u8,
    },
    /// Hitch status not in the `ok` list.
    StatusNotOk {
        raw: i64,
    },
    BadFrame(BadFrame),
}

impl InvalidReason {
    pub const NEVER_RECEIVED: &'static str = "never_received";
    pub const TIMEOUT: &'static str = "timeout";
    pub const COUNTER_JUMP: &'static str = "counter_jump";
    pub const CRC_MISMATCH: &'static str = "crc_mismatch";
    pub const SNA: &'static str = "sna";
    pub const OUT_OF_RANGE: &'static str = "out_of_range";
    pub const IMPLAUSIBLE_RATE: &'static str = "implausible_rate";
    pub const MOSTLY_IMPLAUSIBLE_RATE: &'static str = "mostly_implausible_rate";
    pub const STATUS_NOT_OK: &'static str = "status_not_ok";
    pub const BAD_FRAME: &'static str = "bad_frame";

    /// Short name for counters and logs.
    pub fn name(&self) -> &'static str {
        match self {
            InvalidReason::NeverReceived => Self::NEVER_RECEIVED,
            InvalidReason::Timeout => Self::TIMEOUT,
            InvalidReason::CounterJump { .. } => Self::COUNTER_JUMP,
            InvalidReason::CrcMismatch { .. } => Self::CRC_MISMATCH,
            InvalidReason::Sna { .. } => Self::SNA,
            InvalidReason::OutOfRange { .. } => Self::OUT_OF_RANGE,
            InvalidReason::ImplausibleRate { .. } => Self::IMPLAUSIBLE_RATE,
            InvalidReason::MostlyImplausibleRate { .. } => Self::MOSTLY_IMPLAUSIBLE_RATE,
            InvalidReason::StatusNotOk { .. } => Self::STATUS_NOT_OK,
            InvalidReason::BadFrame(_) => Self::BAD_FRAME,
        }
    }
}

impl std::fmt::Display for InvalidReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            InvalidReason::NeverReceived => write!(f, "never received"),
            InvalidReason::Timeout => write!(f, "timeout"),
            InvalidReason::CounterJump { expected, received } => {
                write!(f, "counter jump (expected {expected}, got {received})")
            }
            InvalidReason::CrcMismatch { computed, received } => {
                write!(
                    f,
                    "CRC mismatch (computed 0x{computed:02X}, got 0x{received:02X})"
                )
            }
            InvalidReason::Sna { raw } => write!(f, "signal not available (raw {raw})"),
            InvalidReason::OutOfRange { value } => write!(f, "out of range ({value})"),
            InvalidReason::ImplausibleRate { rate_per_s } => {
                write!(f, "implausible rate of change ({rate_per_s:.1}/s)")
            }
            InvalidReason::MostlyImplausibleRate { refused, frames } => write!(
                f,
                "implausible rate of change in {refused} of the last {frames} frames"
            ),
            InvalidReason::StatusNotOk { raw } => write!(f, "status not OK (raw {raw})"),
            InvalidReason::BadFrame(BadFrame::Short { len, expected }) => {
                write!(f, "short frame ({len} bytes, expected {expected})")
            }
            InvalidReason::BadFrame(BadFrame::FdWhereClassical) => {
                write!(f, "CAN FD frame where classical CAN is expected")
            }
        }
    }
}

/// Why a frame was not decoded although nothing is wrong with it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum IgnoreReason {
    /// Not a mapped message.
    UnknownId,
    /// A remote request for a mapped message (carries no data).
    Remote,
}

/// What [`Decoder::ingest`] did with a frame, so callers can count.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum IngestOutcome {
    Ignored(IgnoreReason),
    /// Accepted; `invalid_roles` has a bit (by [`Role`] index) for each role
    /// of the message whose value was refused (SNA, range, rate, status).
    Decoded {
        message: usize,
        invalid_roles: u16,
    },
    /// The whole frame was refused; its roles carry `reason`.
    Rejected {
        message: usize,
        reason: InvalidReason,
    },
    /// An error frame, counted by class.
    ErrorFrame {
        class_bits: u32,
    },
}

/// Error counts of one message, for the per-minute summary.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct MessageCounters {
    pub frames: u64,
    pub accepted: u64,
    pub remote: u64,
    pub bad_frame: u64,
    pub crc_mismatch: u64,
    pub counter_jump: u64,
    /// Per role value refused, summed over the message's roles.
    pub sna: u64,
    pub out_of_range: u64,
    pub implausible_rate: u64,
    pub status_not_ok: u64,
    /// Transitions into timeout seen by [`Decoder::tick`].
    pub timeouts: u64,
}

impl MessageCounters {
    /// The refusal counters, each under its [`InvalidReason::name`].
    pub fn refusals(&self) -> [(&'static str, u64); 7] {
        [
            (InvalidReason::BAD_FRAME, self.bad_frame),
            (InvalidReason::CRC_MISMATCH, self.crc_mismatch),
            (InvalidReason::COUNTER_JUMP, self.counter_jump),
            (InvalidReason::SNA, self.sna),
            (InvalidReason::OUT_OF_RANGE, self.out_of_range),
            (InvalidReason::IMPLAUSIBLE_RATE, self.implausible_rate),
            (InvalidReason::STATUS_NOT_OK, self.status_not_ok),
        ]
    }
}

/// Linux `CAN_ERR_*` classes in error-frame ids, in bit order.
pub const ERROR_CLASSES: [&str; 10] = [
    "tx_timeout",
    "lost_arbitration",
    "controller",
    "protocol",
    "transceiver",
    "no_ack",
    "bus_off",
    "bus_error",
    "restarted",
    "error_counter",
];

/// Counts not tied to a mapped message.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct BusCounters {
    pub frames: u64,
    pub unknown_id: u64,
    pub error_frames: u64,
    /// Error frames by class bit ([`ERROR_CLASSES`]).
    pub error_classes: [u64; 10],
}

/// Whether a role's reading can be used.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Validity {
    Valid,
    Invalid(InvalidReason),
}

/// One role at the snapshot time.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Reading {
    /// Last accepted value, in the role's unit (kept while invalid, to show
    /// greyed out; use [`Reading::valid_value`] to compute with).
    pub value: Option<f64>,
    /// When that value was received.
    pub timestamp_ns: Option<i64>,
    pub validity: Validity,
}

impl Reading {
    pub fn is_valid(&self) -> bool {
        self.validity == Validity::Valid
    }

    pub fn valid_value(&self) -> Option<f64> {
        if self.is_valid() { self.value } else { None }
    }

    pub fn reason(&self) -> Option<InvalidReason> {
        match self.validity {
            Validity::Valid => None,
            Validity::Invalid(r) => Some(r),
        }
    }
}

/// Every role at one instant. Unmapped roles are `None`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct InputSnapshot {
    pub now_ns: i64,
    pub readings: [Option<Reading>; Role::COUNT],
    /// The gear, when the direction role is valid.
    pub gear: Option<Gear>,
}

impl InputSnapshot {
    pub fn get(&self, role: Role) -> Option<&Reading> {
        self.readings[role.index()].as_ref()
    }

    /// The role's value if it is mapped and valid.
    pub fn valid(&self, role: Role) -> Option<f64> {
        self.get(role).and_then(Reading::valid_value)
    }

    pub fn steering_wheel_angle_deg(&self) -> Option<f64> {
        self.valid(Role::SteeringWheelAngle)
    }

    /// The hitch angle if valid and, when a status signal is mapped, the
    /// sensor reports OK.
    pub fn hitch_angle_deg(&self) -> Option<f64> {
        if self.get(Role::HitchStatus).is_some_and(|s| !s.is_valid()) {
            return None;
        }
        self.valid(Role::HitchAngle)
    }

    /// Speed magnitude of the rear axle: the vehicle-speed signal when
    /// mapped, else the mean of the two rear wheels (both must be valid),
    /// which is exactly the rear-axle speed the model needs; the front
    /// wheels turn faster in a curve (`v / cos(delta)`) and are not used.
    pub fn speed_magnitude_mps(&self) -> Option<f64> {
        if self.get(Role::VehicleSpeed).is_some() {
            return self.valid(Role::VehicleSpeed).map(f64::abs);
        }
        let left = self.valid(Role::WheelSpeedRearLeft)?.abs();
        let right = self.valid(Role::WheelSpeedRearRight)?.abs();
        Some((left + right) / 2.0)
    }

    /// What `TRAILER_ADVISORY.InputsValid` carries: bit [`Role::index`]
    /// set for each mapped role that reads valid (unmapped roles are 0).
    pub fn valid_mask(&self) -> u16 {
        Role::INPUTS
            .iter()
            .filter(|r| self.get(**r).is_some_and(Reading::is_valid))
            .fold(0, |mask, r| mask | (1 << r.index()))
    }

    /// Mapped inputs ([`Role::INPUTS`]) that are not valid, with why.
    pub fn invalid_roles(&self) -> Vec<(Role, InvalidReason)> {
        Role::INPUTS
            .iter()
            .filter_map(|r| self.get(*r).and_then(|x| x.reason().map(|why| (*r, why))))
            .collect()
    }
}

/// Frames of a role the rate-refusal share is taken over.
pub const RATE_WINDOW_FRAMES: u8 = 16;

/// The last [`RATE_WINDOW_FRAMES`] outcomes of a role's rate check.
#[derive(Debug, Clone, Copy, Default)]
struct RateWindow {
    /// Bit 0 the latest frame; a set bit: refused for its rate.
    refused_bits: u16,
    /// Frames recorded, up to the window.
    frames: u8,
    /// The latest refused value and its time.
    last_refused: Option<(f64, i64)>,
}

impl RateWindow {
    fn record(&mut self, refused: bool) {
        self.refused_bits = (self.refused_bits << 1) | u16::from(refused);
        self.frames = (self.frames + 1).min(RATE_WINDOW_FRAMES);
    }

    /// An accepted value that the latest refused one could have led to at
    /// the plausible rate: the refusals were a real step arriving early.
    fn forgive_if_borne_out(&mut self, value: f64, now: i64, max_rate: f64) {
        if let Some((refused_value, at)) = self.last_refused {
            let dt_s = now.saturating_sub(at) as f64 * 1e-9;
            if (value - refused_value).abs() <= max_rate * dt_s.max(0.0) {
                *self = Self::default();
            }
        }
    }

    /// `(refused, frames)` when half or more of at least 4 frames were
    /// refused.
    fn mostly_refused(&self) -> Option<(u8, u8)> {
        let refused = self.refused_bits.count_ones() as u8;
        (self.frames >= 4 && 2 * refused >= self.frames).then_some((refused, self.frames))
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct RoleState {
    value: f64,
    value_ns: i64,
    has_value: bool,
    /// Why the last frame's value was refused (`None`: it was accepted).
    reason: Option<InvalidReason>,
    gear: Option<Gear>,
    rate_window: RateWindow,
}

#[derive(Debug, Clone, Copy, Default)]
struct MessageState {
    last_frame_ns: Option<i64>,
    last_accept_ns: Option<i64>,
    last_counter: Option<u8>,
    bad_counters: u8,
    timed_out: bool,
    counters: MessageCounters,
}

/// The decoder: a plan and the health state it keeps.
#[derive(Debug, Clone)]
pub struct Decoder {
    plan: DecodePlan,
    keys: Vec<u32>,
    /// Role plans by message, as indices into `plan.roles`.
    message_roles: Vec<Vec<usize>>,
    messages: Vec<MessageState>,
    roles: [RoleState; Role::COUNT],
    bus: BusCounters,
}

impl Decoder {
    pub fn new(plan: DecodePlan) -> Self {
        let keys = plan.messages.iter().map(|m| m.key).collect();
        let message_roles = (0..plan.messages.len())
            .map(|m| {
                plan.roles
                    .iter()
                    .enumerate()
                    .filter(|(_, r)| r.message == m)
                    .map(|(i, _)| i)
                    .collect()
            })
            .collect();
        let messages = vec![MessageState::default(); plan.messages.len()];
        Self {
            plan,
            keys,
            message_roles,
            messages,
            roles: [RoleState::default(); Role::COUNT],
            bus: BusCounters::default(),
        }
    }

    pub fn plan(&self) -> &DecodePlan {
        &self.plan
    }

    /// Checks and decodes one frame.
    pub fn ingest(&mut self, timed: &TimedFrame) -> IngestOutcome {
        let frame = &timed.frame;
        self.bus.frames += 1;
        if frame.kind == FrameKind::Error {
            self.bus.error_frames += 1;
            for (bit, count) in self.bus.error_classes.iter_mut().enumerate() {
                if frame.id & (1 << bit) != 0 {
                    *count += 1;
                }
            }
            return IngestOutcome::ErrorFrame {
                class_bits: frame.id,
            };
        }
        let Ok(index) = self.keys.binary_search(&frame.key()) else {
            self.bus.unknown_id += 1;
            return IngestOutcome::Ignored(IgnoreReason::UnknownId);
        };
        let plan = &self.plan.messages[index];
        let state = &mut self.messages[index];
        state.counters.frames += 1;
        if frame.kind == FrameKind::Remote {
            state.counters.remote += 1;
            return IngestOutcome::Ignored(IgnoreReason::Remote);
        }
        let now = timed.timestamp_ns;
        let previous_frame_ns = state.last_frame_ns.replace(now);
        if let Err(reason) = check_frame(
            plan,
            state,
            &timed.frame.data,
            frame.is_fd(),
            // A struct literal can claim more than the 64 bytes there are.
            frame.len.min(64),
            (now, previous_frame_ns),
            self.plan.max_bad_counters,
        ) {
            let counters = &mut state.counters;
            match reason {
                InvalidReason::BadFrame(_) => counters.bad_frame += 1,
                InvalidReason::CrcMismatch { .. } => counters.crc_mismatch += 1,
                InvalidReason::CounterJump { .. } => counters.counter_jump += 1,
                _ => {}
            }
            for &r in &self.message_roles[index] {
                let role = self.plan.roles[r].role;
                self.roles[role.index()].reason = Some(reason);
            }
            return IngestOutcome::Rejected {
                message: index,
                reason,
            };
        }
        state.counters.accepted += 1;
        state.last_accept_ns = Some(now);
        state.timed_out = false;
        let mut invalid_roles = 0u16;
        for &r in &self.message_roles[index] {
            let role_plan = &self.plan.roles[r];
            let role_state = &mut self.roles[role_plan.role.index()];
            let verdict = judge(role_plan, role_state, &frame.data, now);
            if let Err(reason) = verdict {
                invalid_roles |= 1 << role_plan.role.index();
                let counters = &mut self.messages[index].counters;
                match reason {
                    InvalidReason::Sna { .. } => counters.sna += 1,
                    InvalidReason::OutOfRange { .. } => counters.out_of_range += 1,
                    InvalidReason::ImplausibleRate { .. } => counters.implausible_rate += 1,
                    InvalidReason::StatusNotOk { .. } => counters.status_not_ok += 1,
                    _ => {}
                }
            }
            role_state.reason = verdict.err();
        }
        IngestOutcome::Decoded {
            message: index,
            invalid_roles,
        }
    }

    /// Advances time without a frame: counts messages that have just timed
    /// out. Validity itself is computed by [`Self::snapshot`].
    pub fn tick(&mut self, now_ns: i64) {
        for (plan, state) in self.plan.messages.iter().zip(&mut self.messages) {
            if state.last_accept_ns.is_some()
                && !state.timed_out
                && stale(state.last_accept_ns, now_ns, plan.timeout_ns)
            {
                state.timed_out = true;
                state.counters.timeouts += 1;
            }
        }
    }

    /// Every mapped role at `now_ns`.
    pub fn snapshot(&self, now_ns: i64) -> InputSnapshot {
        let mut readings = [None; Role::COUNT];
        for role_plan in &self.plan.roles {
            let state = &self.roles[role_plan.role.index()];
            let message = &self.messages[role_plan.message];
            let timeout = self.plan.messages[role_plan.message].timeout_ns;
            let validity = if message.last_frame_ns.is_none() {
                Validity::Invalid(InvalidReason::NeverReceived)
            } else if stale(message.last_frame_ns, now_ns, timeout) {
                Validity::Invalid(InvalidReason::Timeout)
            } else if let Some((refused, frames)) =
                state.rate_window.mostly_refused().filter(|_| {
                    matches!(
                        state.reason,
                        None | Some(InvalidReason::ImplausibleRate { .. })
                    )
                })
            {
                Validity::Invalid(InvalidReason::MostlyImplausibleRate { refused, frames })
            } else if let Some(reason) = state.reason {
                Validity::Invalid(reason)
            } else if stale(message.last_accept_ns, now_ns, timeout) {
                Validity::Invalid(InvalidReason::Timeout)
            } else {
                Validity::Valid
            };
            readings[role_plan.role.index()] = Some(Reading {
                value: state.has_value.then_some(state.value),
                timestamp_ns: state.has_value.then_some(state.value_ns),
                validity,
            });
        }
        let gear = readings[Role::Direction.index()]
            .filter(Reading::is_valid)
            .and(self.roles[Role::Direction.index()].gear);
        InputSnapshot {
            now_ns,
            readings,
            gear,
        }
    }

    /// Error counts of message `index` (as in [`DecodePlan::messages`]).
    pub fn message_counters(&self, index: usize) -> MessageCounters {
        self.messages[index].counters
    }

    /// Per message, name and counts.
    pub fn all_message_counters(&self) -> impl Iterator<Item = (&str, MessageCounters)> + '_ {
        self.plan
            .messages
            .iter()
            .zip(&self.messages)
            .map(|(p, s)| (p.name.as_str(), s.counters))
    }

    /// Frames refused, whole (bad frame, CRC, counter) or for one role's
    /// value (SNA, out of range, implausible rate, status not OK), summed
    /// over the messages by reason ([`InvalidReason::name`]); reasons never
    /// met are left out.
    pub fn refusals_by_reason(&self) -> std::collections::BTreeMap<&'static str, u64> {
        let mut by_reason = std::collections::BTreeMap::new();
        for m in &self.messages {
            let c = &m.counters;
            for (name, count) in c.refusals() {
                if count > 0 {
                    *by_reason.entry(name).or_insert(0) += count;
                }
            }
        }
        by_reason
    }

    pub fn bus_counters(&self) -> BusCounters {
        self.bus
    }

    /// Zeroes every counter (after a summary), keeping the health state.
    pub fn reset_counters(&mut self) {
        self.bus = BusCounters::default();
        for m in &mut self.messages {
            m.counters = MessageCounters::default();
        }
    }
}

fn stale(last: Option<i64>, now: i64, timeout_ns: i64) -> bool {
    last.is_none_or(|t| now.saturating_sub(t) > timeout_ns)
}

/// Message-level checks: format, length, CRC, counter.
fn check_frame(
    plan: &MessagePlan,
    state: &mut MessageState,
    data: &[u8; 64],
    fd: bool,
    len: u8,
    (now, previous_frame_ns): (i64, Option<i64>),
    max_bad_counters: u8,
) -> Result<(), InvalidReason> {
    if fd && !plan.fd {
        return Err(InvalidReason::BadFrame(BadFrame::FdWhereClassical));
    }
    if len < plan.len {
        return Err(InvalidReason::BadFrame(BadFrame::Short {
            len,
            expected: plan.len,
        }));
    }
    if let Some(crc) = &plan.crc {
        let received = data[crc.byte];
        let computed = crc8(plan.e2e, crc.data_id, &data[..usize::from(len)], crc.byte);
        if computed != received {
            return Err(InvalidReason::CrcMismatch { computed, received });
        }
    }
    if let Some(counter) = &plan.counter {
        let received = counter.layout.extract(data) as u8;
        // Resynchronise on the first frame and after the sender fell silent
        // for a timeout. Not after a timeout of *accepted* frames: a sender
        // whose counter keeps jumping would then get a frame accepted every
        // timeout period.
        let previous = if stale(previous_frame_ns, now, plan.timeout_ns) {
            None
        } else {
            state.last_counter
        };
        state.last_counter = Some(received);
        if let Some(previous) = previous {
            let expected = ((u16::from(previous) + 1) % counter.modulus) as u8;
            if received != expected || u16::from(received) >= counter.modulus {
                state.bad_counters = (state.bad_counters + 1).min(max_bad_counters);
                return Err(InvalidReason::CounterJump { expected, received });
            }
            if state.bad_counters > 0 {
                state.bad_counters -= 1;
                if state.bad_counters > 0 {
                    return Err(InvalidReason::CounterJump { expected, received });
                }
            }
        } else {
            state.bad_counters = 0;
            if u16::from(received) >= counter.modulus {
                state.last_counter = None;
                return Err(InvalidReason::CounterJump {
                    expected: 0,
                    received,
                });
            }
        }
    }
    Ok(())
}

/// Role-level checks on an accepted frame; updates the value when valid.
#[inline]
fn judge(
    plan: &RolePlan,
    state: &mut RoleState,
    data: &[u8; 64],
    now: i64,
) -> Result<(), InvalidReason> {
    let bits = plan.layout.extract(data);
    let raw = plan.layout.raw_value(bits);
    if plan.sna.contains(&raw) {
        return Err(InvalidReason::Sna { raw });
    }
    let dbc_value = plan.layout.physical(bits);
    match &plan.kind {
        RoleKind::Value => {}
        RoleKind::Direction(map) => {
            let gear = map
                .gear(raw)
                .ok_or(InvalidReason::OutOfRange { value: dbc_value })?;
            state.gear = Some(gear);
            set(state, dbc_value, now);
            return Ok(());
        }
        RoleKind::Status { ok } => {
            set(state, dbc_value, now);
            return if ok.contains(&raw) {
                Ok(())
            } else {
                Err(InvalidReason::StatusNotOk { raw })
            };
        }
    }
    if let Some((lo, hi)) = plan.dbc_range {
        // Tolerate rounding of the DBC's printed limits.
        let slack = plan.layout.factor.abs() * 1e-6;
        if dbc_value < lo - slack || dbc_value > hi + slack {
            return Err(InvalidReason::OutOfRange { value: dbc_value });
        }
    }
    let value = plan.transform(dbc_value);
    if !(plan.range.0..=plan.range.1).contains(&value) {
        return Err(InvalidReason::OutOfRange { value });
    }
    if let Some(max_rate) = plan.max_rate_per_s
        && state.has_value
    {
        // Saturating: the clock is the caller's and may jump anywhere.
        let dt_s = now.saturating_sub(state.value_ns) as f64 * 1e-9;
        if dt_s > 0.0 {
            let rate = (value - state.value).abs() / dt_s;
            if rate > max_rate {
                state.rate_window.record(true);
                state.rate_window.last_refused = Some((value, now));
                return Err(InvalidReason::ImplausibleRate { rate_per_s: rate });
            }
        }
        state.rate_window.forgive_if_borne_out(value, now, max_rate);
        state.rate_window.record(false);
    }
    set(state, value, now);
    Ok(())
}

fn set(state: &mut RoleState, value: f64, now: i64) {
    state.value = value;
    state.value_ns = now;
    state.has_value = true;
}
