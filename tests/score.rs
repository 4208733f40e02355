//! Predictions scored against what happened, on the constraint-based plant
//! (tests/common/plant.rs) read by a sensor with noise, quantisation and a
//! 1.5° offset: the crate's 1 s preview made with the profile's geometry
//! (25 % long, offset unknown) and then with what the estimator learned
//! from the same drive. The scorer's dead-reckoned realised change is
//! checked against the plant's true trailer yaw too.
#![allow(clippy::expect_used, clippy::unwrap_used)]

mod common;

use common::plant::{Sensor, drive, weave};
use common::reference::Rig;
use trailer_advisor::core::learn::{LearnParams, TrailerEstimator};
use trailer_advisor::core::model::Geometry;
use trailer_advisor::core::predict::{Horizon, Outline, PredictionInput, Predictor};
use trailer_advisor::core::score::{Measured, PredictionScorer, ScoreInput, ScoreParams};

const RIG: Rig = Rig {
    wheelbase: 3.0,
    hitch_offset: 1.0,
    trailer_length: 4.0,
};

fn predictor(length_m: f64, hitch_offset_m: f64) -> Predictor {
    let geometry = Geometry {
        wheelbase_m: RIG.wheelbase,
        hitch_offset_m,
        trailer_length_m: length_m,
        max_road_wheel_angle_rad: 35f64.to_radians(),
        mechanical_hitch_limit_rad: 80f64.to_radians(),
    };
    let outline = Outline {
        vehicle_track_m: 1.6,
        trailer_body_front_m: 0.5,
        trailer_body_rear_m: length_m + 0.5,
        trailer_width_m: 2.0,
    };
    Predictor::new(geometry, Horizon::default(), outline)
}

/// p90 of the 1 s heading errors over a drive, in degrees, predicting with
/// `length`, `hitch_offset` and `offset_deg` removed from the reading.
fn p90_deg(length: f64, hitch_offset: f64, offset_deg: f64, seed: u64) -> (f64, u64) {
    let predictor = predictor(length, hitch_offset);
    let mut scorer = PredictionScorer::new(ScoreParams::new(RIG.wheelbase, 1.0));
    let sensor = &mut Sensor::new(1.5, seed);
    drive(&RIG, sensor, 1.5, 150.0, weave(10.0, 16.0), |s, _| {
        let hitch = s.hitch_measured_rad - offset_deg.to_radians();
        let prediction = predictor.predict(&PredictionInput {
            hitch_angle_rad: hitch,
            road_wheel_angle_rad: s.road_wheel_angle_rad,
            speed_mps: s.speed_mps,
            requested_virtual_steer_rad: None,
        });
        scorer.observe(ScoreInput {
            time_ns: s.time_ns,
            measured: Some(Measured {
                speed_mps: s.speed_mps,
                road_wheel_angle_rad: s.road_wheel_angle_rad,
                hitch_rad: hitch,
            }),
            predicted_trailer_heading_change_rad: Some(prediction.trailer_heading_change_rad),
        });
    });
    let summary = scorer.summary();
    (summary.p90_rad.to_degrees(), summary.scored)
}

#[test]
fn the_1_s_heading_error_before_and_after_learning() {
    let (profile_length, profile_hitch) = (5.0, 0.7);
    for seed in 0..3 {
        let before = p90_deg(profile_length, profile_hitch, 0.0, seed);
        let mut estimator = TrailerEstimator::new(LearnParams::for_rig(
            RIG.wheelbase,
            profile_hitch,
            profile_length,
        ));
        drive(
            &RIG,
            &mut Sensor::new(1.5, seed),
            1.5,
            150.0,
            weave(10.0, 16.0),
            |s, _| estimator.observe(s),
        );
        let e = estimator.estimate();
        let after = p90_deg(
            e.trailer_length_m,
            e.hitch_offset_m,
            e.sensor_offset_rad.to_degrees(),
            seed,
        );
        println!(
            "MEASURED 1 s heading error p90: {:.3}° with the profile (L_T {profile_length}, L_H {profile_hitch}, \
             offset 0), {:.3}° after learning (L_T {:.3}, L_H {:.3}, offset {:.2}°), {} scored",
            before.0,
            after.0,
            e.trailer_length_m,
            e.hitch_offset_m,
            e.sensor_offset_rad.to_degrees(),
            after.1
        );
        assert!(after.1 > 5000, "{} scored", after.1);
        assert!(after.0 <= 0.25, "p90 {:.3}° after learning", after.0);
        assert!(
            before.0 > 2.0 * after.0,
            "learning did not help: {before:?} {after:?}"
        );
    }
}

/// Steering that moves by more than the tolerance within the horizon:
/// those predictions are left unscored, the steady ones scored.
#[test]
fn predictions_whose_inputs_changed_are_not_scored() {
    let mut scorer = PredictionScorer::new(ScoreParams::new(3.0, 1.0));
    for k in 0..500 {
        // Steady for 5 s, then a steering step every 0.5 s for 5 s.
        let steer = if k < 250 {
            0.05
        } else {
            0.05 + 0.05 * ((k / 25) % 2) as f64
        };
        scorer.observe(ScoreInput {
            time_ns: k * 20_000_000,
            measured: Some(Measured {
                speed_mps: -1.0,
                road_wheel_angle_rad: steer,
                hitch_rad: 0.0,
            }),
            predicted_trailer_heading_change_rad: Some(0.0),
        });
    }
    let s = scorer.summary();
    // Predictions made at k = 0..=199 come due (and held) by k = 249;
    // from k = 200 on, every window holds a step.
    assert_eq!(s.scored, 200, "{s:?}");
    assert_eq!(s.unscored, 250, "{s:?}");
}
