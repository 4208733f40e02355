//! One pipeline core for every source: timestamped frames and cycle ticks in,
//! one advisory (and its `TRAILER_ADVISORY` frame) per cycle out.
//!
//! The live daemon calls [`Pipeline::ingest`] for each frame read and
//! [`Pipeline::cycle`] on its fixed-rate timer (monotonic clock); the replay
//! and the simulator call [`Pipeline::feed`], which runs the cycles that fall
//! due on the recorded clock before each frame. No clock of its own, so the
//! same frames at the same times give the same advisories live and offline.

use crate::can::Role;
use crate::can::{
    CanFrame, DecodePlan, Decoder, FrameKind, IngestOutcome, InputSnapshot, MessageEncoder,
    SignalId, TimedFrame,
};
use crate::core::advisor::{Advisor, AdvisorParams, Advisory, CycleInputs};
use crate::core::trailer::{HitchReading, TrailerParams, TrailerTracker};

/// A signal `TRAILER_ADVISORY` must have and its DBC message lacks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("the message lacks signal {0}")]
pub struct MissingSignal(pub &'static str);

/// The `TRAILER_ADVISORY` encoder with its signals looked up once (also
/// what the soak decodes the frames with).
#[derive(Debug, Clone)]
pub struct AdvisoryEncoder {
    pub encoder: MessageEncoder,
    pub heading_change: SignalId,
    pub hitch: SignalId,
    pub jackknife: SignalId,
    pub margin: SignalId,
    pub advice: SignalId,
    pub warning: SignalId,
    pub inputs_valid: SignalId,
    pub distance: Option<SignalId>,
}

impl AdvisoryEncoder {
    pub fn new(encoder: MessageEncoder) -> Result<Self, MissingSignal> {
        let find = |signal: &'static str| encoder.signal(signal).ok_or(MissingSignal(signal));
        Ok(Self {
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

    /// The frame for one advisory; `InputsValid` carries `valid_mask`, the
    /// decoder's per-role mask ([`InputSnapshot::valid_mask`]).
    pub fn encode(&mut self, cycle: &Advisory, valid_mask: u16) -> CanFrame {
        let p = cycle.prediction.as_ref();
        let deg = |v: Option<f64>| v.map_or(f64::NAN, f64::to_degrees);
        // A value out of the signal's range saturates; the advisory is still
        // sent (the cluster shows the limit), so the error is not propagated.
        let e = &mut self.encoder;
        let _ = e.set(
            self.heading_change,
            deg(p.map(|p| p.trailer_heading_change_rad)),
        );
        let _ = e.set(self.hitch, deg(cycle.inputs.hitch_angle_rad));
        let _ = e.set(self.jackknife, deg(cycle.jackknife_angle_rad()));
        let _ = e.set(self.margin, deg(cycle.jackknife_margin_rad));
        let _ = e.set(self.advice, deg(cycle.advice.map(|a| a.steering_wheel_rad)));
        e.set_raw(self.warning, i64::from(cycle.warning.code()));
        e.set_raw(self.inputs_valid, i64::from(valid_mask));
        if let Some(distance) = self.distance {
            let _ = e.set(
                distance,
                p.and_then(|p| p.distance_to_jackknife_m)
                    .unwrap_or(f64::NAN),
            );
        }
        e.finish()
    }
}

/// What one cycle produced.
#[derive(Debug, Clone)]
pub struct CycleOutput {
    pub advisory: Advisory,
    /// Every role's reading and health at the cycle time.
    pub inputs: InputSnapshot,
    /// The `TRAILER_ADVISORY` frame to send (when the config has an output).
    pub frame: Option<CanFrame>,
}

impl CycleOutput {
    /// `role: reason` for each invalid role, then `input: reason` for each
    /// input the advisor set aside ([`Advisory::set_aside`]),
    /// `; `-separated.
    pub fn invalid_summary(&self) -> String {
        let decoder = self
            .inputs
            .invalid_roles()
            .into_iter()
            .map(|(role, why)| format!("{}: {}", role.name(), why.name()));
        let advisor = self
            .advisory
            .set_aside(&self.inputs)
            .into_iter()
            .map(|(input, why)| format!("{input}: {}", why.name()));
        decoder.chain(advisor).collect::<Vec<_>>().join("; ")
    }
}

/// What a pipeline is built from (the config module builds it from a
/// vehicle configuration and its DBC).
#[derive(Debug, Clone)]
pub struct PipelineParams {
    pub plan: DecodePlan,
    pub advisor: AdvisorParams,
    /// `None` without a `[can.output]`: no frame is sent.
    pub output: Option<AdvisoryEncoder>,
    /// Advisory cycle period (`daemon.cycle_hz`).
    pub cycle_ns: i64,
    /// Lookup key (id, bit 31 when extended) of the message whose arrival
    /// runs a cycle (`daemon.sync_message`); `None`: the fixed grid.
    pub sync_key: Option<u32>,
    /// Below this speed, Park or Neutral counts as stopped.
    pub standstill_speed_mps: f64,
    /// Learning, the sensor monitor and the scoring (`None`: the advisor
    /// alone, with the configured trailer).
    pub trailer: Option<TrailerParams>,
}

/// Decoder, advisor and output encoder, driven by frames and ticks.
#[derive(Debug, Clone)]
pub struct Pipeline {
    pub decoder: Decoder,
    pub advisor: Advisor,
    output: Option<AdvisoryEncoder>,
    cycle_ns: i64,
    /// When the next timer cycle is due: the fixed grid, or with a sync
    /// message the fallback after it stopped coming.
    next_cycle_ns: Option<i64>,
    sync_key: Option<u32>,
    last_cycle_ns: Option<i64>,
    standstill_mps: f64,
    pub trailer: Option<TrailerTracker>,
    /// The plan's message carrying the hitch angle (looked up once, not per
    /// frame).
    hitch_message: Option<usize>,
}

impl Pipeline {
    pub fn new(params: PipelineParams) -> Self {
        let hitch_message = params.plan.role(Role::HitchAngle).map(|r| r.message);
        Self {
            hitch_message,
            decoder: Decoder::new(params.plan),
            advisor: Advisor::new(params.advisor),
            output: params.output,
            cycle_ns: params.cycle_ns.max(1),
            next_cycle_ns: None,
            sync_key: params.sync_key,
            last_cycle_ns: None,
            standstill_mps: params.standstill_speed_mps,
            trailer: params.trailer.map(TrailerTracker::new),
        }
    }

    /// Swaps in new parameters (SIGHUP), keeping the pose and the cycle
    /// phase, and what was learned unless the trailer's parameters changed.
    /// The caller builds them completely first, so a configuration error
    /// leaves the old pipeline running.
    pub fn reconfigure(&mut self, params: PipelineParams) {
        let same_trailer =
            self.trailer.as_ref().map(TrailerTracker::params) == params.trailer.as_ref();
        let mut fresh = Self::new(params);
        if same_trailer {
            fresh.trailer = self.trailer.take();
            if let Some(t) = &fresh.trailer {
                fresh.advisor.predictor.geometry = t.apply(&fresh.advisor.predictor.geometry);
            }
        }
        let pose = self.advisor.pose();
        fresh.advisor.set_pose(
            pose.rear_axle(),
            pose.vehicle_yaw_rad(),
            pose.trailer_yaw_rad(),
        );
        fresh.next_cycle_ns = self.next_cycle_ns;
        fresh.last_cycle_ns = self.last_cycle_ns;
        *self = fresh;
    }

    /// A new trailer tracker from `params` (another trailer's profile, or
    /// the same trailer's once its profile is read): it starts from its
    /// prior, and the next cycle already predicts with the prior's
    /// geometry. Nothing else changes.
    pub fn set_trailer(&mut self, params: TrailerParams) {
        let tracker = TrailerTracker::new(params);
        self.advisor.predictor.geometry = tracker.apply(&self.advisor.predictor.geometry);
        self.trailer = Some(tracker);
    }

    /// Places the rig at the origin pointing up the screen (+y), the pose
    /// `render` draws a state in: where `run` starts its world frame.
    pub fn place_upright(&mut self) {
        let up = std::f64::consts::FRAC_PI_2;
        self.advisor.set_pose(nalgebra::Point2::origin(), up, up);
    }

    pub fn cycle_ns(&self) -> i64 {
        self.cycle_ns
    }

    /// Hands one frame to the decoder; a new hitch reading goes to the
    /// trailer tracker at once, with the steering and speed valid at its
    /// time (see [`TrailerTracker::take_reading`]).
    pub fn ingest(&mut self, frame: &TimedFrame) -> IngestOutcome {
        let outcome = self.decoder.ingest(frame);
        if let IngestOutcome::Decoded { message, .. } = outcome {
            self.take_hitch_reading(message, frame.timestamp_ns);
        }
        outcome
    }

    fn take_hitch_reading(&mut self, message: usize, now_ns: i64) {
        if self.hitch_message != Some(message) {
            return;
        }
        let Some(tracker) = self.trailer.as_mut() else {
            return;
        };
        let snapshot = self.decoder.snapshot(now_ns);
        let inputs = CycleInputs::from_snapshot(&snapshot, self.standstill_mps);
        let (inputs, road_wheel, speed) = self.advisor.model_inputs(inputs);
        let received_ns = snapshot.get(Role::HitchAngle).and_then(|r| r.timestamp_ns);
        if let (Some(measured_rad), Some(received_ns)) = (inputs.hitch_angle_rad, received_ns) {
            tracker.take_reading(
                road_wheel,
                speed,
                HitchReading {
                    measured_rad,
                    received_ns,
                },
            );
        }
    }

    /// One advisory cycle at `now_ns`, whatever the schedule (callers that
    /// keep the schedule use [`Self::cycle_on_frame`] and
    /// [`Self::cycle_on_timer`]).
    pub fn cycle(&mut self, now_ns: i64) -> CycleOutput {
        self.last_cycle_ns = Some(now_ns);
        self.decoder.tick(now_ns);
        let snapshot = self.decoder.snapshot(now_ns);
        let mut inputs = CycleInputs::from_snapshot(&snapshot, self.standstill_mps);
        let measured_hitch = inputs.hitch_angle_rad;
        if let Some(t) = &self.trailer {
            inputs.hitch_angle_rad = measured_hitch.map(|h| t.corrected(h));
        }
        let mut advisory = self.advisor.cycle(now_ns, inputs);
        let mut valid_mask = snapshot.valid_mask();
        if let Some(t) = self.trailer.as_mut() {
            let status = t.observe(
                now_ns,
                advisory.road_wheel_rad,
                advisory.speed_mps,
                measured_hitch.filter(|_| advisory.inputs.hitch_angle_rad.is_some()),
                advisory
                    .prediction
                    .as_ref()
                    .map(|p| p.trailer_heading_change_rad),
            );
            advisory.trailer = Some(status);
            if status.fault.is_some() {
                advisory.withdraw();
                valid_mask &= !(1 << Role::HitchAngle.index());
            }
            // The next cycle predicts with the geometry in use.
            self.advisor.predictor.geometry = t.apply(&self.advisor.predictor.geometry);
        }
        let frame = self
            .output
            .as_mut()
            .map(|o| o.encode(&advisory, valid_mask));
        CycleOutput {
            advisory,
            inputs: snapshot,
            frame,
        }
    }

    /// Whether cycles follow `daemon.sync_message` (else the fixed grid).
    pub fn synced(&self) -> bool {
        self.sync_key.is_some()
    }

    /// The cycle a frame just ingested triggers: with `daemon.sync_message`,
    /// a frame of that message once at least 3/4 of a cycle has passed since
    /// the last one (so a 100 Hz sync message gives a 50 Hz cycle on every
    /// other frame). The timer then waits 1.5 cycles before it takes over.
    pub fn cycle_on_frame(&mut self, frame: &TimedFrame) -> Option<CycleOutput> {
        let key = self.sync_key?;
        let f = &frame.frame;
        if matches!(f.kind, FrameKind::Error | FrameKind::Remote) || f.key() != key {
            return None;
        }
        let t = frame.timestamp_ns;
        let due = self
            .last_cycle_ns
            .is_none_or(|last| t.saturating_sub(last) >= self.cycle_ns * 3 / 4);
        if !due {
            return None;
        }
        let out = self.cycle(t);
        self.next_cycle_ns = Some(t.saturating_add(self.cycle_ns * 3 / 2));
        Some(out)
    }

    /// When the timer's next cycle is due (the first at `now_ns`).
    pub fn next_timer_ns(&mut self, now_ns: i64) -> i64 {
        *self.next_cycle_ns.get_or_insert(now_ns)
    }

    /// The timer's cycle at `now_ns` (at or after [`Self::next_timer_ns`]):
    /// the grid moves on by one cycle, skipping the ones missed.
    pub fn cycle_on_timer(&mut self, now_ns: i64) -> CycleOutput {
        let due = self.next_timer_ns(now_ns);
        let mut next = due.saturating_add(self.cycle_ns);
        if next <= now_ns {
            next = next.saturating_add(
                (now_ns.saturating_sub(next) / self.cycle_ns).saturating_mul(self.cycle_ns),
            );
            next = next.saturating_add(self.cycle_ns);
        }
        self.next_cycle_ns = Some(next);
        self.cycle(now_ns)
    }

    /// Offline: runs every timer cycle due before `frame` on the recorded
    /// clock (the first at the first frame's time), ingests the frame, and
    /// runs the cycle it triggers (`daemon.sync_message`).
    pub fn feed(
        &mut self,
        frame: &TimedFrame,
        on_cycle: &mut impl FnMut(CycleOutput),
    ) -> IngestOutcome {
        self.run_until(frame.timestamp_ns, on_cycle);
        let outcome = self.ingest(frame);
        if let Some(out) = self.cycle_on_frame(frame) {
            on_cycle(out);
        }
        outcome
    }

    /// Runs the cycles due up to and including `end_ns`.
    pub fn finish(&mut self, end_ns: i64, on_cycle: &mut impl FnMut(CycleOutput)) {
        self.run_until(end_ns.saturating_add(1), on_cycle);
    }

    /// Timer cycles strictly before `t_ns`.
    fn run_until(&mut self, t_ns: i64, on_cycle: &mut impl FnMut(CycleOutput)) {
        let next = *self.next_cycle_ns.get_or_insert(t_ns);
        if t_ns < next {
            return;
        }
        // A gap in the log longer than a second (the recording paused):
        // resume the cycle grid, in phase, just before the new time instead
        // of emitting a row for every silent cycle.
        let mut next = next;
        if t_ns.saturating_sub(next) > 1_000_000_000 {
            next += t_ns.saturating_sub(next) / self.cycle_ns * self.cycle_ns;
        }
        while next < t_ns {
            on_cycle(self.cycle(next));
            // A clock near i64::MAX (a log stamped 9223372036.85 s) must
            // not wrap round to a negative time and cycle for ever.
            let Some(after) = next.checked_add(self.cycle_ns) else {
                next = i64::MAX;
                break;
            };
            next = after;
        }
        self.next_cycle_ns = Some(next);
    }
}
