//! The fault schedule and what it implies for each cycle: which inputs must
//! read valid, which invalid, and where either is allowed while a timeout
//! runs out or the decoder recovers.

use super::{SoakError, SoakFault};
use crate::can::{DecodePlan, Role};
use crate::sim::rng::Rng;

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
    /// Sample period: the shortest mapped message's period, the bus's
    /// interval, and the longest a frame takes to be on the bus.
    pub sample_ns: i64,
    pub cycle_ns: i64,
    pub max_bad_counters: u8,
}

/// The clock of the message a fault hits: its own period (a multiple of
/// the sample period) and timeout.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MessageTiming {
    pub period_ns: i64,
    pub timeout_ns: i64,
}

impl MessageTiming {
    /// A plan message's period as the bus encoder sends it, and its timeout.
    pub fn of(plan: &DecodePlan, message: usize) -> Option<Self> {
        plan.messages.get(message).map(|m| Self {
            period_ns: (m.cycle_ms * 1e6).round() as i64,
            timeout_ns: m.timeout_ns,
        })
    }
}

impl ScheduledFault {
    /// The windows, from the decoder's documented rules (module doc of
    /// [`crate::can::decoder`]) and the bus layout: fault edges lie between
    /// samples; the message is sent at every multiple of its period `P`
    /// (`m.period_ns`), and a frame sampled at `s` is on the bus by `s + p`
    /// (`p` the sample period). So the first frame a fault touches is sent
    /// before `start + P` and read by `start + P + p`, and the first one
    /// after it by `end + P + p`; each further frame comes `P` later.
    ///
    /// - Dropout: the last frame before it was sent after `start - P` and
    ///   times out `timeout` after it arrived: valid until
    ///   `start + timeout - P`, invalid from `start + timeout + cycle`
    ///   (the bound; it arrived by `start + p`).
    /// - Fault status, CRC error, garbage, short frames: invalid from the
    ///   first frame touched. All but the status leave the alive counter
    ///   behind, so the first clean frame after them is refused as a jump.
    /// - Counter jumps: the first jumped value may be the expected one by
    ///   chance (1 in 15), the second is refused; after the burst up to
    ///   `max_bad_counters` clean frames are refused.
    /// - Error frames: nothing may become invalid.
    pub fn new(
        kind: SoakFault,
        message: Option<usize>,
        (start_ns, end_ns): (i64, i64),
        roles: u16,
        m: MessageTiming,
        t: &Timing,
    ) -> Self {
        let p = t.sample_ns;
        let period = m.period_ns.max(p);
        let first_touched = start_ns + period + p;
        // (either from, invalid from, clean frames refused after the end)
        let (either_from, invalid_from, after) = match kind {
            SoakFault::HitchDropout | SoakFault::WheelSpeedLoss => (
                start_ns + m.timeout_ns - period,
                start_ns + m.timeout_ns + t.cycle_ns,
                0,
            ),
            SoakFault::HitchFaultStatus => (start_ns, first_touched, 0),
            SoakFault::SteeringCrcError
            | SoakFault::WheelSpeedCrcError
            | SoakFault::GarbagePayload
            | SoakFault::ShortFrames => (start_ns, first_touched, 1),
            SoakFault::SteeringCounterJump => (
                start_ns,
                first_touched + period,
                i64::from(t.max_bad_counters),
            ),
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
            valid_again_ns: end_ns + period + p + after * period,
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
pub(super) struct Messages {
    pub(super) hitch: usize,
    pub(super) steering: usize,
    pub(super) wheels: usize,
    /// The direction's (gear) message, when mapped.
    pub(super) direction: Option<usize>,
}

impl Messages {
    pub(super) fn of(plan: &DecodePlan) -> Result<Self, SoakError> {
        let find = |role: Role| {
            plan.roles
                .iter()
                .find(|r| r.role == role)
                .map(|r| r.message)
                .ok_or_else(|| SoakError::Setup(format!("the soak needs {} mapped", role.key())))
        };
        let m = Self {
            hitch: find(Role::HitchAngle)?,
            steering: find(Role::SteeringWheelAngle)?,
            wheels: find(Role::WheelSpeedRearLeft)?,
            direction: find(Role::Direction).ok(),
        };
        if m.hitch == m.steering || m.hitch == m.wheels || m.steering == m.wheels {
            return Err(SoakError::Setup(
                "the soak needs hitch angle, steering and wheel speeds in three messages".into(),
            ));
        }
        if plan.messages.len() > 8 {
            return Err(SoakError::Setup(
                "the soak handles at most 8 mapped messages".into(),
            ));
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
    pub(super) fn generate(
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
        for (message, mut kinds) in lanes_spec {
            if let Some(m) = message {
                // Without a CRC, random bytes may be accepted as values and
                // a CRC error is no error; without a counter, no jump.
                let plan_message = &plan.messages[m];
                if plan_message.crc.is_none() {
                    kinds.retain(|k| {
                        !matches!(
                            k,
                            SoakFault::GarbagePayload
                                | SoakFault::SteeringCrcError
                                | SoakFault::WheelSpeedCrcError
                        )
                    });
                }
                if plan_message.counter.is_none() {
                    kinds.retain(|k| *k != SoakFault::SteeringCounterJump);
                }
            }
            if kinds.is_empty() {
                lanes.push(Vec::new());
                continue;
            }
            let timing =
                message
                    .and_then(|m| MessageTiming::of(plan, m))
                    .unwrap_or(MessageTiming {
                        period_ns: t.sample_ns,
                        timeout_ns: 0,
                    });
            let mut faults = Vec::new();
            let mut at_ms = rng.range_i64(2_000, 10_000);
            loop {
                let kind = kinds[rng.below(kinds.len())];
                let duration_ms = match kind {
                    // From shorter than the timeout to several seconds.
                    SoakFault::HitchDropout | SoakFault::WheelSpeedLoss => rng.range_i64(30, 2_500),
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
                    ScheduledFault::new(kind, message, (start_ns, end_ns), roles, timing, t);
                if fault.valid_again_ns + t.cycle_ns > run_end_ns {
                    break;
                }
                at_ms = fault.valid_again_ns / ms + rng.range_i64(1_000, 20_000);
                faults.push(fault);
            }
            lanes.push(faults);
        }
        let mapped = plan
            .roles
            .iter()
            .fold(0u16, |bits, r| bits | 1 << r.role.index());
        Ok(Self::new(lanes, mapped, t))
    }

    /// A schedule of these lanes (each in time order, its faults and
    /// recoveries not overlapping) for roles `mapped`.
    pub fn new(lanes: Vec<Vec<ScheduledFault>>, mapped: u16, t: &Timing) -> Self {
        Self {
            lanes: lanes
                .into_iter()
                .map(|faults| Lane {
                    faults,
                    next_active: 0,
                    next_expect: 0,
                })
                .collect(),
            mapped,
            // The first frames are read by the cycle after the first
            // interval ends.
            startup_ns: 2 * t.sample_ns,
        }
    }

    /// Every fault, in lane order.
    pub fn faults(&self) -> impl Iterator<Item = &ScheduledFault> {
        self.lanes.iter().flat_map(|l| l.faults.iter())
    }

    /// The fault active at `t_ns` in each lane (calls in time order).
    pub(super) fn active_at(&mut self, t_ns: i64, out: &mut Vec<Option<ScheduledFault>>) {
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
        if t_ns <= 0 {
            // Every frame ends after the clock's zero: nothing read yet.
            return Expectation {
                must_valid: 0,
                must_invalid: u16::MAX,
            };
        }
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
