//! `ADVISOR_TRAILER` frames as a receiver reads them: decoded with the
//! reference DBC's layout (`can::MessageEncoder::decode`), the CRC checked
//! with the tests' own bitwise CRC-8, the codes named as the DBC's `VAL_`
//! tables name them (tests/can_cantools.rs checks those names in cantools).
// Helpers outside #[test] functions unwrap too: a failure is a test failure.
#![allow(clippy::unwrap_used)]
#![allow(dead_code)]

use std::path::Path;
use trailer_advisor::can::{CanFrame, DbcFile, E2eKind, MessageEncoder};

/// `ADVISOR_TRAILER`'s id and data id (dbc/reference.dbc).
pub const TRAILER_ID: u32 = 0x3C2;
pub const TRAILER_DATA_ID: u16 = 0x0203;
/// One step of its lengths (m) and angles (deg).
pub const STEP: f64 = 0.001;

/// `LearnState`'s codes 0..=3 by the DBC's names.
pub const LEARN_STATES: [&str; 4] = ["prior", "learning", "learned", "differs_from_profile"];
/// `SensorFault`'s codes 0..=5.
pub const FAULTS: [&str; 6] = [
    "none",
    "stuck",
    "bias_step",
    "wrong_sign",
    "wrong_scale",
    "off_equilibrium",
];

/// One decoded frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrailerFrame {
    pub counter: u8,
    pub crc_ok: bool,
    pub learn_state: &'static str,
    pub learned_in_use: bool,
    pub learning: bool,
    pub sensor_fault: &'static str,
    pub monitoring: bool,
    pub length_m: f64,
    pub hitch_offset_m: f64,
    pub sensor_offset_deg: f64,
    pub length_sigma_m: f64,
    /// `None`: SNA (no prediction scored yet).
    pub error_p50_deg: Option<f64>,
    pub error_p95_deg: Option<f64>,
}

impl TrailerFrame {
    /// The same values, whatever the counter (and so the CRC).
    pub fn same_values(&self, other: &Self) -> bool {
        Self {
            counter: other.counter,
            crc_ok: other.crc_ok,
            ..*self
        } == *other
    }
}

/// The reference DBC's `ADVISOR_TRAILER` layout.
pub struct TrailerDecoder(MessageEncoder);

impl TrailerDecoder {
    pub fn new(dbc: &Path) -> Self {
        let dbc = DbcFile::load(dbc).unwrap();
        Self(
            MessageEncoder::new(
                &dbc,
                "ADVISOR_TRAILER",
                E2eKind::Crc8SaeJ1850,
                Some("TrailerCounter"),
                Some("TrailerCrc"),
                TRAILER_DATA_ID,
            )
            .unwrap(),
        )
    }

    /// The frame, when it is one of `ADVISOR_TRAILER`'s.
    pub fn decode(&self, frame: &CanFrame) -> Option<TrailerFrame> {
        if frame.id != TRAILER_ID || frame.extended {
            return None;
        }
        assert!(frame.is_fd() && frame.len == 16, "{frame:?}");
        let get = |name: &str| self.0.decode(self.0.signal(name).unwrap(), &frame.data);
        let code = |name: &str| get(name).round() as usize;
        let sna = |name: &str| {
            let v = get(name);
            // Raw 65535 x 0.001.
            ((v - 65.535).abs() > 1e-9).then_some(v)
        };
        let crc = crate::can_support::e2e_byte0(
            crate::can_support::J1850,
            TRAILER_DATA_ID,
            &frame.data[..16],
        );
        Some(TrailerFrame {
            counter: code("TrailerCounter") as u8,
            crc_ok: frame.data[0] == crc,
            learn_state: LEARN_STATES[code("LearnState")],
            learned_in_use: code("LearnedInUse") == 1,
            learning: code("LearningEnabled") == 1,
            sensor_fault: FAULTS[code("SensorFault")],
            monitoring: code("MonitorEnabled") == 1,
            length_m: get("TrailerLength"),
            hitch_offset_m: get("HitchOffset"),
            sensor_offset_deg: get("SensorOffset"),
            length_sigma_m: get("TrailerLengthSigma"),
            error_p50_deg: sna("PredErrorP50"),
            error_p95_deg: sna("PredErrorP95"),
        })
    }
}

/// What `replay` wrote into `summary.json`'s `"trailer"` (rounded there
/// to 0.1 mm and 0.0001°).
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayedTrailer {
    pub state: String,
    pub length_m: f64,
    pub hitch_offset_m: f64,
    pub sensor_offset_deg: f64,
    pub learned_in_use: bool,
    pub length_sigma_m: f64,
    pub faults: usize,
    /// Predictions scored, and their errors' percentiles (`None`, null
    /// in the JSON, while none is).
    pub scored: u64,
    pub error_p50_deg: Option<f64>,
    pub error_p95_deg: Option<f64>,
}

impl ReplayedTrailer {
    pub fn read(summary_json: &Path) -> Self {
        let text = std::fs::read_to_string(summary_json).unwrap();
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        let t = &v["trailer"];
        let num = |x: &serde_json::Value| {
            x.as_f64()
                .unwrap_or_else(|| panic!("{x} in {}", summary_json.display()))
        };
        Self {
            state: t["state"].as_str().unwrap().to_owned(),
            length_m: num(&t["in_use"]["length_m"]),
            hitch_offset_m: num(&t["in_use"]["hitch_offset_m"]),
            sensor_offset_deg: num(&t["in_use"]["sensor_offset_deg"]),
            learned_in_use: t["in_use"]["learned"].as_bool().unwrap(),
            length_sigma_m: num(&t["learned"]["length_sigma_m"]),
            faults: t["sensor_faults"].as_array().unwrap().len(),
            scored: t["prediction_error"]["scored"].as_u64().unwrap(),
            error_p50_deg: t["prediction_error"]["p50_deg"].as_f64(),
            error_p95_deg: t["prediction_error"]["p95_deg"].as_f64(),
        }
    }

    /// The frame says what replay learned: the state, whether the learned
    /// values are in use, whether a fault was found, and L_T, L_H, the
    /// offset and σ(L_T) equal within the frame's quantisation (half a
    /// step) and the JSON's rounding (half of its last digit). Returns the
    /// largest difference, in steps.
    pub fn assert_learned_matches(&self, frame: &TrailerFrame) -> f64 {
        assert_eq!(frame.learn_state, self.state, "{frame:?} against {self:?}");
        assert_eq!(frame.learned_in_use, self.learned_in_use, "{frame:?}");
        assert_eq!(frame.sensor_fault == "none", self.faults == 0, "{frame:?}");
        Self::worst_step(&[
            ("L_T", frame.length_m, self.length_m),
            ("L_H", frame.hitch_offset_m, self.hitch_offset_m),
            ("offset", frame.sensor_offset_deg, self.sensor_offset_deg),
            ("σ(L_T)", frame.length_sigma_m, self.length_sigma_m),
        ])
    }

    /// [`Self::assert_learned_matches`], and the prediction errors' p50
    /// and p95 as well (SNA in the frame where the JSON has null): what
    /// holds where the cycles too are the same (the daemon's state fed
    /// the log's frames on the log's clock).
    pub fn assert_matches(&self, frame: &TrailerFrame) -> f64 {
        let learned = self.assert_learned_matches(frame);
        assert_eq!(
            (frame.error_p50_deg.is_some(), frame.error_p95_deg.is_some()),
            (self.error_p50_deg.is_some(), self.error_p95_deg.is_some()),
            "{frame:?} against {self:?}"
        );
        let errors = Self::worst_step(&[
            (
                "p50",
                frame.error_p50_deg.unwrap_or(0.0),
                self.error_p50_deg.unwrap_or(0.0),
            ),
            (
                "p95",
                frame.error_p95_deg.unwrap_or(0.0),
                self.error_p95_deg.unwrap_or(0.0),
            ),
        ]);
        learned.max(errors)
    }

    /// Each `(what, frame's, replay's)` within half a step and the JSON's
    /// rounding (0.00005); the largest difference in steps.
    fn worst_step(values: &[(&str, f64, f64)]) -> f64 {
        let json_half_digit = 0.00005;
        let mut worst: f64 = 0.0;
        for &(what, live, replayed) in values {
            let differ = (live - replayed).abs();
            assert!(
                differ <= STEP / 2.0 + json_half_digit + 1e-9,
                "{what}: the frame says {live}, replay {replayed} ({differ:.5} apart, more than \
                 half a {STEP} step and the JSON's rounding)"
            );
            worst = worst.max(differ / STEP);
        }
        worst
    }
}

/// The scenario's truth: the plant's trailer length and sensor offset,
/// and the config's hitch offset (1.05 m, default.toml's) where the plant
/// keeps it.
pub fn truth(scenario: &Path) -> (f64, f64, f64) {
    let text = std::fs::read_to_string(scenario).unwrap();
    let v: toml::Value = toml::from_str(&text).unwrap();
    let plant = &v["plant"];
    assert!(
        v["config"]
            .as_str()
            .unwrap()
            .ends_with("firmware-config/default.toml"),
        "{}: not default.toml's vehicle",
        scenario.display()
    );
    let length = plant["trailer_length_m"].as_float().unwrap();
    let offset = plant["hitch_offset_deg"].as_float().unwrap();
    assert!(plant.get("hitch_offset_m").is_none(), "the plant moves L_H");
    (length, 1.05, offset)
}

/// The learning tolerances: L_T within 3 % of the truth (the learning
/// target), the sensor offset within 0.2°, L_H within 0.05 m (the σ the
/// scale check needs it pinned to).
pub const LENGTH_TOLERANCE_SHARE: f64 = 0.03;
pub const OFFSET_TOLERANCE_DEG: f64 = 0.2;
pub const HITCH_OFFSET_TOLERANCE_M: f64 = 0.05;

/// The frame's values within the learning tolerances of `(L_T, L_H,
/// offset)`.
pub fn assert_near_truth(f: &TrailerFrame, (length, hitch, offset): (f64, f64, f64)) {
    assert!(
        (f.length_m - length).abs() <= LENGTH_TOLERANCE_SHARE * length,
        "L_T {} ± {} m, truth {length} m",
        f.length_m,
        f.length_sigma_m
    );
    assert!(
        (f.sensor_offset_deg - offset).abs() <= OFFSET_TOLERANCE_DEG,
        "offset {}°, truth {offset}°",
        f.sensor_offset_deg
    );
    assert!(
        (f.hitch_offset_m - hitch).abs() <= HITCH_OFFSET_TOLERANCE_M,
        "L_H {} m, truth {hitch} m",
        f.hitch_offset_m
    );
}
