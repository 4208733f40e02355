//! The per-cycle checks: the output against the fault schedule, the
//! simulator's truth and the `TRAILER_ADVISORY` frame decoded back.

use super::SoakError;
use super::drive::TruthView;
use super::schedule::Expectation;
use crate::can::e2e::crc8;
use crate::can::{DecodePlan, Role, SignalId};
use crate::config::Config;
use crate::core::advisor::Direction;
use crate::core::pipeline::CycleOutput;
use crate::core::warning::WarningLevel;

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
    /// Cycles per warning level (none, caution, imminent, unavailable).
    pub warning_cycles: [u64; 4],
}

/// Checks each cycle's output against the schedule and the truth.
#[derive(Debug, Clone)]
pub struct Checker {
    output: Option<crate::core::pipeline::AdvisoryEncoder>,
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
        let output = config
            .output_encoder(None)
            .map_err(|e| SoakError::Setup(e.to_string()))?
            .map(crate::core::pipeline::AdvisoryEncoder::new)
            .transpose()
            .map_err(|e| {
                SoakError::Setup(format!("{}: [can.output] {e}", config.source.display()))
            })?;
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

    pub(super) fn note(&mut self, now_ns: i64, what: impl FnOnce() -> String) {
        if self.examples.len() < super::MAX_EXAMPLES {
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
        if let Some(n) = self
            .compared
            .warning_cycles
            .get_mut(usize::from(a.warning.code()))
        {
            *n += 1;
        }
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
            self.note(now, || {
                format!("warning {w:?} against the hitch faults scheduled")
            });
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
            // The advisory's hitch is the reading less the sensor offset
            // in use (learned, once learned).
            let offset_deg = a
                .trailer
                .map_or(0.0, |t| t.in_use.sensor_offset_rad.to_degrees());
            let want = truth
                .hitch
                .map(|t| t.hitch_deg + self.check_offset_deg - offset_deg);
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
                self.note(now, || {
                    format!("steering wheel {got:.3} deg, truth {want:?}")
                });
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
        if let (Some(direction), Some(t)) = (a.inputs.direction, truth.gear)
            && t.speed_mps != 0.0
        {
            self.compared.direction += 1;
            let want = Direction::from_speed(t.speed_mps, 0.0);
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
