//! What the advisory says, shared by the CAN output, the overlay and the
//! replay: the warning level and how it follows from a prediction.

use crate::core::model::JackknifeLimit;
use crate::core::predict::Prediction;

/// The margins and the distance the warning levels are judged by
/// (`[warning]` in a vehicle configuration).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WarningThresholds {
    /// Margin to the jackknife angle below which the warning is "caution".
    pub caution_margin_deg: f64,
    /// Margin below which it is "jackknife imminent".
    pub imminent_margin_deg: f64,
    /// Reverse distance to jackknife below which it is "imminent" as well.
    pub imminent_distance_m: f64,
}

/// `TRAILER_ADVISORY.WarningLevel`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum WarningLevel {
    /// Inside the green zone.
    None = 0,
    /// Within `caution_margin_deg` of the jackknife angle.
    Caution = 1,
    /// Within `imminent_margin_deg`, or less than `imminent_distance_m` of
    /// reversing left at the current steering.
    JackknifeImminent = 2,
    /// No valid hitch angle: no prediction.
    Unavailable = 3,
}

impl WarningLevel {
    pub fn code(self) -> u8 {
        self as u8
    }
}

/// Jackknife margin: how far the hitch angle is from the jackknife angle,
/// positive inside the safe range. ([`crate::core::advisor::Advisory::jackknife_angle_rad`]
/// is its inverse.)
pub fn jackknife_margin_rad(jackknife: &JackknifeLimit, hitch_angle_rad: f64) -> f64 {
    jackknife.angle_rad - hitch_angle_rad.abs()
}

/// The warning for a valid prediction. Reversing only: the distance rule
/// applies when the rig is not driving forward.
pub fn warning_level(
    prediction: &Prediction,
    hitch_angle_rad: f64,
    speed_mps: f64,
    thresholds: &WarningThresholds,
) -> WarningLevel {
    let reversing_or_still = speed_mps <= 0.0 || prediction.preview_speed_mps < 0.0;
    let close = reversing_or_still
        && prediction
            .distance_to_jackknife_m
            .is_some_and(|d| d < thresholds.imminent_distance_m);
    if close {
        WarningLevel::JackknifeImminent
    } else {
        margin_warning(
            jackknife_margin_rad(&prediction.jackknife, hitch_angle_rad),
            thresholds,
        )
    }
}

/// The warning from the margin alone (no prediction, e.g. the steering
/// angle is missing).
pub fn margin_warning(margin_rad: f64, thresholds: &WarningThresholds) -> WarningLevel {
    let margin_deg = margin_rad.to_degrees();
    if margin_deg <= thresholds.imminent_margin_deg {
        WarningLevel::JackknifeImminent
    } else if margin_deg <= thresholds.caution_margin_deg {
        WarningLevel::Caution
    } else {
        WarningLevel::None
    }
}
