//! The status line's texts: what the driver is told is missing or invalid,
//! one short upper-case phrase per problem, from a cycle's input health.

use crate::core::advisor::SetAside;
use crate::core::pipeline::CycleOutput;

/// Status-line texts for what is missing or invalid.
pub fn status_messages(output: &CycleOutput) -> Vec<String> {
    use crate::can::{InvalidReason, Role};
    let mut messages = Vec::new();
    for (role, why) in output.inputs.invalid_roles() {
        let what = match role {
            Role::HitchAngle | Role::HitchStatus => "HITCH SENSOR",
            Role::SteeringWheelAngle | Role::SteeringWheelRate => "STEERING",
            Role::Direction => "GEAR",
            _ => "WHEEL SPEED",
        };
        let text = match why {
            InvalidReason::NeverReceived | InvalidReason::Timeout => match role {
                Role::HitchAngle | Role::HitchStatus => "HITCH SENSOR LOST".to_owned(),
                Role::SteeringWheelAngle | Role::SteeringWheelRate => {
                    "NO STEERING ANGLE".to_owned()
                }
                Role::Direction => "NO GEAR".to_owned(),
                _ => "NO WHEEL SPEED".to_owned(),
            },
            InvalidReason::CrcMismatch { .. } => format!("CRC ERRORS: {what}"),
            InvalidReason::CounterJump { .. } => format!("COUNTER ERRORS: {what}"),
            InvalidReason::Sna { .. } => format!("{what} NOT AVAILABLE"),
            InvalidReason::StatusNotOk { .. } => format!("{what} FAULT"),
            InvalidReason::OutOfRange { .. } => format!("{what} OUT OF RANGE"),
            InvalidReason::ImplausibleRate { .. } | InvalidReason::MostlyImplausibleRate { .. } => {
                format!("{what} IMPLAUSIBLE")
            }
            InvalidReason::BadFrame(_) => format!("BAD FRAMES: {what}"),
        };
        if !messages.contains(&text) {
            messages.push(text);
        }
    }
    for (_, why) in output.advisory.set_aside(&output.inputs) {
        let text = match why {
            SetAside::AboveMaxSpeed | SetAside::NotFinite => "SPEED OUT OF RANGE",
            SetAside::RollingInPark => "ROLLING IN PARK",
            SetAside::RollingInNeutral => "NO DIRECTION IN NEUTRAL",
            // The speed's own reason is shown.
            SetAside::NoSpeedForGear => continue,
        };
        if !messages.iter().any(|m| m == text) {
            messages.push(text.to_owned());
        }
    }
    messages
}
