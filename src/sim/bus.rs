//! The simulator's bus: the true motion turned into the frames a real
//! vehicle would send, through the configuration's own role mapping and
//! DBC, at each message's cycle time, quantized by the DBC encoding, with
//! optional noise and the scenario's faults, through the plant's sensors
//! (hitch-sensor errors, the wheel-speed scale, the commanded steering).

use crate::can::{CanFrame, MessageEncoder, PlanErrors, SignalId, TimedFrame};
use crate::config::Config;
use crate::core::steering::SteeringTable;
use crate::sim::plant::HitchSensor;
use crate::sim::rng::Rng;
use crate::sim::scenario::{FaultKind, Noise, Scenario, TruthSample};

/// What a signal carries.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Quantity {
    SteeringWheelDeg,
    SteeringRateDegS,
    WheelSpeed { front: bool, left: bool },
    VehicleSpeed,
    Gear,
    HitchDeg,
    HitchRateDegS,
    HitchStatus,
}

/// The inverse of a role's `(invert ? -x : x) * scale + offset`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Transform {
    invert: bool,
    scale: f64,
    offset: f64,
}

impl Transform {
    fn to_dbc(self, value: f64) -> f64 {
        let x = (value - self.offset) / self.scale;
        if self.invert { -x } else { x }
    }
}

#[derive(Debug, Clone)]
struct SimSignal {
    id: SignalId,
    quantity: Quantity,
    transform: Transform,
}

#[derive(Debug, Clone)]
struct SimMessage {
    encoder: MessageEncoder,
    period_ns: i64,
    signals: Vec<SimSignal>,
    /// Which scenario faults hit this message.
    carries_steering: bool,
    carries_wheel_speed: bool,
    carries_hitch: bool,
}

/// Raw gear values to send.
#[derive(Debug, Clone, Copy, PartialEq)]
struct GearRaw {
    reverse: i64,
    forward: i64,
    park: i64,
}

/// Produces the bus frames of a drive.
#[derive(Debug, Clone)]
pub struct BusEncoder {
    messages: Vec<SimMessage>,
    gear: GearRaw,
    hitch_ok: i64,
    hitch_fault: i64,
    steering: SteeringTable,
    track_m: f64,
    wheelbase_m: f64,
    noise: Noise,
    rng: Rng,
    last_hitch_deg: Option<(f64, f64)>,
    hitch_sensor: HitchSensor,
}

/// Why the bus could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    #[error("{0}")]
    Plan(#[from] PlanErrors),
    #[error("{0}")]
    Other(String),
}

impl BusEncoder {
    pub fn new(config: &Config, noise: &Noise) -> Result<Self, BusError> {
        let plan = config.decode_plan(None)?;
        let can = config.can.as_ref().ok_or_else(|| {
            BusError::Other(format!("{}: no [can] section", config.source.display()))
        })?;
        let t = |r: &crate::config::can::RoleSignal| Transform {
            invert: r.invert,
            scale: r.scale,
            offset: r.offset,
        };
        let identity = Transform {
            invert: false,
            scale: 1.0,
            offset: 0.0,
        };
        let mut wanted: Vec<(String, String, Quantity, Transform)> = Vec::new();
        if let Some(r) = &can.steering_wheel_angle {
            wanted.push((
                r.message.get_ref().clone(),
                r.signal.get_ref().clone(),
                Quantity::SteeringWheelDeg,
                t(r),
            ));
        }
        if let Some(r) = &can.steering_wheel_rate {
            wanted.push((
                r.message.get_ref().clone(),
                r.signal.get_ref().clone(),
                Quantity::SteeringRateDegS,
                t(r),
            ));
        }
        if let Some(w) = &can.wheel_speeds {
            for (r, front, left) in [
                (&w.front_left, true, true),
                (&w.front_right, true, false),
                (&w.rear_left, false, true),
                (&w.rear_right, false, false),
            ] {
                wanted.push((
                    r.message.get_ref().clone(),
                    r.signal.get_ref().clone(),
                    Quantity::WheelSpeed { front, left },
                    t(r),
                ));
            }
        }
        if let Some(r) = &can.vehicle_speed {
            wanted.push((
                r.message.get_ref().clone(),
                r.signal.get_ref().clone(),
                Quantity::VehicleSpeed,
                t(r),
            ));
        }
        let mut gear = GearRaw {
            reverse: 0,
            forward: 0,
            park: 0,
        };
        if let Some(d) = &can.direction {
            wanted.push((
                d.message.get_ref().clone(),
                d.signal.get_ref().clone(),
                Quantity::Gear,
                identity,
            ));
            gear = GearRaw {
                reverse: d.reverse.first().copied().unwrap_or(0),
                forward: d
                    .forward
                    .first()
                    .copied()
                    .unwrap_or_else(|| d.reverse.first().map_or(1, |r| r + 1)),
                park: d.park.first().or(d.neutral.first()).copied().unwrap_or(0),
            };
        }
        if let Some(r) = &can.hitch_angle {
            wanted.push((
                r.message.get_ref().clone(),
                r.signal.get_ref().clone(),
                Quantity::HitchDeg,
                t(r),
            ));
        }
        let (mut hitch_ok, mut hitch_fault) = (0, 2);
        if let Some(s) = &can.hitch_status {
            wanted.push((
                s.message.get_ref().clone(),
                s.signal.get_ref().clone(),
                Quantity::HitchStatus,
                identity,
            ));
            hitch_ok = s.ok.first().copied().unwrap_or(0);
            hitch_fault = (0..16)
                .find(|v| !s.ok.contains(v) && !s.sna.contains(v))
                .unwrap_or(hitch_ok + 1);
        }

        let mut messages: Vec<SimMessage> = Vec::new();
        for (message, signal, quantity, transform) in wanted {
            let index = match messages.iter().position(|m| m.encoder.name == message) {
                Some(i) => i,
                None => {
                    let encoder = config.message_encoder(&message, None)?;
                    let cycle_ms = plan
                        .messages
                        .iter()
                        .find(|m| m.name == message)
                        .map_or(10.0, |m| m.cycle_ms);
                    messages.push(SimMessage {
                        encoder,
                        period_ns: (cycle_ms * 1e6).round() as i64,
                        signals: Vec::new(),
                        carries_steering: false,
                        carries_wheel_speed: false,
                        carries_hitch: false,
                    });
                    messages.len() - 1
                }
            };
            let m = &mut messages[index];
            let id = m.encoder.signal(&signal).ok_or_else(|| {
                BusError::Other(format!("signal {message}.{signal} is not in the DBC"))
            })?;
            match quantity {
                Quantity::SteeringWheelDeg => m.carries_steering = true,
                Quantity::WheelSpeed { .. } | Quantity::VehicleSpeed => {
                    m.carries_wheel_speed = true
                }
                Quantity::HitchDeg => m.carries_hitch = true,
                _ => {}
            }
            m.signals.push(SimSignal {
                id,
                quantity,
                transform,
            });
        }
        // The hitch rate rides along when the hitch message has one.
        for m in &mut messages {
            if m.carries_hitch
                && let Some(id) = m.encoder.signal("HitchAngleRate")
                && !m.signals.iter().any(|s| s.id == id)
            {
                m.signals.push(SimSignal {
                    id,
                    quantity: Quantity::HitchRateDegS,
                    transform: identity,
                });
            }
        }
        Ok(Self {
            messages,
            gear,
            hitch_ok,
            hitch_fault,
            steering: config
                .steering_table()
                .map_err(|e| BusError::Other(e.to_string()))?,
            track_m: config.vehicle.track_m,
            wheelbase_m: config.vehicle.wheelbase_m,
            noise: noise.clone(),
            rng: Rng::from_seed(noise.seed),
            last_hitch_deg: None,
            hitch_sensor: HitchSensor::default(),
        })
    }

    /// The shortest message period: the simulator samples the truth at it.
    pub fn base_period_ns(&self) -> i64 {
        self.messages
            .iter()
            .map(|m| m.period_ns)
            .min()
            .unwrap_or(10_000_000)
    }

    /// Frames due at this truth sample (`time_ns` since the drive's start,
    /// offset by `epoch_ns` on the bus).
    pub fn frames_at(
        &mut self,
        truth: &TruthSample,
        scenario: &Scenario,
        epoch_ns: i64,
        out: &mut Vec<TimedFrame>,
    ) {
        let time_ns = (truth.time_s * 1e9).round() as i64;
        let active = |kind: FaultKind| scenario.fault_active(kind, truth.time_s);
        let plant = &scenario.plant;
        let v = truth.controls.speed_mps;
        let delta = truth.controls.road_wheel_angle_rad;
        let yaw_rate = v * delta.tan() / self.wheelbase_m;
        // What the hitch sensor makes of the true angle, before its noise.
        let hitch_deg = self.hitch_sensor.clean_reading(
            plant,
            truth.time_s,
            truth.state.hitch_angle_rad().to_degrees(),
        );
        let speed_scale = plant.wheel_speed_scale;
        let hitch_rate = self.last_hitch_deg.map_or(0.0, |(t, h)| {
            if truth.time_s > t {
                (hitch_deg - h) / (truth.time_s - t)
            } else {
                0.0
            }
        });
        self.last_hitch_deg = Some((truth.time_s, hitch_deg));
        // The steering-wheel sensor sits on the column: it reads the
        // commanded angle, which the road wheels follow with the lag.
        let swa_deg = self
            .steering
            .steering_wheel_from_road_wheel(truth.commanded_road_wheel_rad)
            .to_degrees();
        let (n_swa, n_hitch, n_speed) = (
            self.noise.steering_wheel_deg,
            self.noise.hitch_deg,
            self.noise.wheel_speed_mps,
        );
        for index in 0..self.messages.len() {
            if time_ns % self.messages[index].period_ns != 0 {
                continue;
            }
            let (hitch_msg, wheel_msg, steer_msg) = {
                let m = &self.messages[index];
                (m.carries_hitch, m.carries_wheel_speed, m.carries_steering)
            };
            if (hitch_msg && active(FaultKind::HitchDropout))
                || (wheel_msg && active(FaultKind::WheelSpeedLoss))
            {
                continue;
            }
            let signals = self.messages[index].signals.clone();
            for s in &signals {
                let value = match s.quantity {
                    Quantity::SteeringWheelDeg => swa_deg + n_swa * self.rng.gaussian(),
                    Quantity::SteeringRateDegS => 0.0,
                    Quantity::WheelSpeed { front, left } => {
                        let side = if left { -1.0 } else { 1.0 } * yaw_rate * self.track_m / 2.0;
                        let axle = if front { v / delta.cos() } else { v };
                        ((axle + side).abs() * speed_scale + n_speed * self.rng.gaussian()).max(0.0)
                    }
                    Quantity::VehicleSpeed => {
                        (v.abs() * speed_scale + n_speed * self.rng.gaussian()).max(0.0)
                    }
                    Quantity::Gear => {
                        let raw = if v < 0.0 {
                            self.gear.reverse
                        } else if v > 0.0 {
                            self.gear.forward
                        } else if scenario.segments.iter().any(|seg| seg.speed_mps < 0.0) {
                            // Standing still between reversing moves: keep reverse engaged.
                            self.gear.reverse
                        } else {
                            self.gear.park
                        };
                        self.messages[index].encoder.set_raw(s.id, raw);
                        continue;
                    }
                    Quantity::HitchDeg => {
                        let noisy = hitch_deg + n_hitch * self.rng.gaussian();
                        self.hitch_sensor.output(plant, truth.time_s, noisy)
                    }
                    Quantity::HitchRateDegS if self.hitch_sensor.stuck() => 0.0,
                    Quantity::HitchRateDegS => hitch_rate,
                    Quantity::HitchStatus => {
                        let raw = if active(FaultKind::HitchFaultStatus) {
                            self.hitch_fault
                        } else {
                            self.hitch_ok
                        };
                        self.messages[index].encoder.set_raw(s.id, raw);
                        continue;
                    }
                };
                // Saturation is what a real sensor does at its range end.
                let _ = self.messages[index]
                    .encoder
                    .set(s.id, s.transform.to_dbc(value));
            }
            let m = &mut self.messages[index];
            if steer_msg && active(FaultKind::SteeringCounterJump) {
                // Skip two counter values per frame.
                let e2e = m.encoder.e2e();
                if e2e.counter.is_some() {
                    let next = (time_ns / m.period_ns) as u16;
                    m.encoder.set_next_counter(next.wrapping_mul(3));
                }
            }
            let mut frame: CanFrame = m.encoder.finish();
            let corrupt = (steer_msg && active(FaultKind::SteeringCrcError))
                || (wheel_msg && active(FaultKind::WheelSpeedCrcError));
            if corrupt && let Some(byte) = m.encoder.e2e().crc_byte {
                frame.data[byte] ^= 0x5A;
            }
            out.push(TimedFrame {
                timestamp_ns: epoch_ns + time_ns,
                frame,
            });
        }
    }
}
