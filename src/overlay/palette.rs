//! The overlay's colours, chosen for a dark head-unit theme: dim panels,
//! light outlines, and the green / yellow / red of the jackknife zones kept
//! for warnings only. Every colour survives RGB565 quantisation distinctly.

use crate::core::warning::WarningLevel;
use embedded_graphics::pixelcolor::Rgb888;

pub const BACKGROUND: Rgb888 = Rgb888::new(10, 12, 16);
pub const PANEL: Rgb888 = Rgb888::new(20, 24, 30);
pub const DIVIDER: Rgb888 = Rgb888::new(54, 60, 72);
pub const GRID: Rgb888 = Rgb888::new(34, 39, 48);
pub const TEXT: Rgb888 = Rgb888::new(236, 239, 244);
pub const TEXT_DIM: Rgb888 = Rgb888::new(150, 158, 172);
pub const TEXT_MISSING: Rgb888 = Rgb888::new(110, 116, 128);

pub const VEHICLE_FILL: Rgb888 = Rgb888::new(56, 68, 90);
pub const VEHICLE_EDGE: Rgb888 = Rgb888::new(196, 206, 226);
pub const WHEEL: Rgb888 = Rgb888::new(150, 154, 162);
pub const TRAILER_FILL: Rgb888 = Rgb888::new(66, 56, 40);
pub const TRAILER_EDGE: Rgb888 = Rgb888::new(226, 220, 206);
pub const HITCH: Rgb888 = Rgb888::new(255, 255, 255);

pub const WHEEL_TRACK: Rgb888 = Rgb888::new(110, 186, 255);
pub const TRAILER_PATH: Rgb888 = Rgb888::new(0, 226, 196);
pub const ENVELOPE_FILL: Rgb888 = Rgb888::new(66, 52, 22);
pub const ENVELOPE_EDGE: Rgb888 = Rgb888::new(176, 136, 58);
/// The uncertainty band around the trailer path: hatched in a dimmer
/// teal, so the nominal path stays the brightest line in it.
pub const BAND_HATCH: Rgb888 = Rgb888::new(0, 128, 112);
pub const BAND_EDGE: Rgb888 = Rgb888::new(0, 176, 152);
pub const HEADING: Rgb888 = Rgb888::new(255, 84, 224);
pub const TRAIL: Rgb888 = Rgb888::new(170, 178, 198);
pub const SLOT: Rgb888 = Rgb888::new(236, 236, 236);
pub const EQUILIBRIUM: Rgb888 = Rgb888::new(80, 220, 255);

pub const ZONE_GREEN: Rgb888 = Rgb888::new(28, 168, 78);
pub const ZONE_YELLOW: Rgb888 = Rgb888::new(240, 200, 24);
pub const ZONE_RED: Rgb888 = Rgb888::new(226, 44, 44);
/// Between the kinematic jackknife angle and the mechanical limit.
pub const ZONE_BEYOND: Rgb888 = Rgb888::new(120, 20, 24);
/// Zones drawn while the hitch angle is unknown.
pub const ZONE_UNKNOWN: Rgb888 = Rgb888::new(60, 66, 78);

pub const MESSAGE: Rgb888 = Rgb888::new(255, 172, 60);
/// Text readable on [`MESSAGE`] (the status block on degraded inputs).
pub const ON_MESSAGE: Rgb888 = Rgb888::new(0, 0, 0);

/// The colour that stands for a warning level (status block, trailer).
pub fn warning(level: WarningLevel) -> Rgb888 {
    match level {
        WarningLevel::None => ZONE_GREEN,
        WarningLevel::Caution => ZONE_YELLOW,
        WarningLevel::JackknifeImminent => ZONE_RED,
        WarningLevel::Unavailable => Rgb888::new(104, 110, 124),
    }
}

/// Text colour readable on [`warning`]'s colour.
pub fn on_warning(level: WarningLevel) -> Rgb888 {
    match level {
        WarningLevel::Caution => Rgb888::new(0, 0, 0),
        _ => TEXT,
    }
}

/// The learning mark's text colour, and its tag's fill when it has one
/// (the driver should look: the learned trailer differs from its profile).
pub fn learn_mark(mark: crate::overlay::scene::LearnMark) -> (Rgb888, Option<Rgb888>) {
    use crate::overlay::scene::LearnMark;
    match mark {
        LearnMark::Prior => (TEXT_DIM, None),
        LearnMark::Learning { .. } => (WHEEL_TRACK, None),
        LearnMark::Learned => (ZONE_GREEN_TEXT, None),
        LearnMark::CheckTrailer => (ON_MESSAGE, Some(MESSAGE)),
        LearnMark::Off => (TEXT_MISSING, None),
    }
}

/// The zones' green, lighter for text on the dark background.
pub const ZONE_GREEN_TEXT: Rgb888 = Rgb888::new(64, 208, 112);

/// `from` faded towards `to`; `t` in 0..=1 (1 = `to`).
pub fn mix(from: Rgb888, to: Rgb888, t: f64) -> Rgb888 {
    use embedded_graphics::prelude::RgbColor;
    let t = t.clamp(0.0, 1.0);
    let lerp = |a: u8, b: u8| (f64::from(a) + (f64::from(b) - f64::from(a)) * t).round() as u8;
    Rgb888::new(
        lerp(from.r(), to.r()),
        lerp(from.g(), to.g()),
        lerp(from.b(), to.b()),
    )
}
