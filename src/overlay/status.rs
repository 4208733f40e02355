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
            SetAside::AboveMaxSpeed | SetAside::NotFinite => "SPEED OUT OF RANGE".to_owned(),
            SetAside::RollingInPark => "ROLLING IN PARK".to_owned(),
            SetAside::RollingInNeutral => "NO DIRECTION IN NEUTRAL".to_owned(),
            // The speed's own reason is shown.
            SetAside::NoSpeedForGear => continue,
            SetAside::Implausible => match sensor_fault_message(&output.advisory) {
                Some(text) => text,
                None => continue,
            },
        };
        if !messages.contains(&text) {
            messages.push(text);
        }
    }
    messages
}

/// The status-line text of the hitch sensor's fault, when the tracker
/// found one (the advice is then withdrawn).
pub fn sensor_fault_message(advisory: &crate::core::advisor::Advisory) -> Option<String> {
    advisory.sensor_fault().map(|fault| fault.reason())
}

/// What the status block beside the messages says, and in which colours.
///
/// The block names the warning level, except that a frame never says "OK"
/// in green while the status line names a missing or invalid input: the
/// advice then rests on fewer inputs than it should (no dead reckoning
/// without wheel speed, a nominal preview speed without a gear), so the
/// block reads "DEGRADED" in the messages' amber. A caution, a jackknife
/// warning or "NO ADVICE" already says more than that and is kept.
pub fn status_block(
    level: crate::core::warning::WarningLevel,
    messages: &[String],
) -> (&'static str, super::widgets::StatusStyle) {
    use super::palette;
    use crate::core::warning::WarningLevel;
    let mut style = super::widgets::StatusStyle::for_level(level);
    if level == WarningLevel::None && !messages.is_empty() {
        style.block = palette::MESSAGE;
        style.block_text = palette::ON_MESSAGE;
        return (DEGRADED, style);
    }
    (super::widgets::level_text(level), style)
}

/// The status block's text while the advice is given on degraded inputs.
pub const DEGRADED: &str = "DEGRADED";
