//! Predictions scored against what happened, on the constraint-based plant
//! (tests/common/plant.rs) read by a sensor with noise, quantisation and a
//! 1.5° offset: the crate's 1 s preview made with the profile's geometry
//! (25 % long, offset unknown) and then with what the estimator learned
//! from the same drive. Read by an exact sensor, the errors left are the
//! geometry's; read by the noisy one, they are the sensor's noise, whose
//! floor follows from its standard deviation.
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

/// Piecewise-constant steering, 6 m per value, so most 1 s predictions
/// (1.5 m at 1.5 m/s) see their inputs hold and are scored.
fn steps(s: f64) -> f64 {
    const DEG: [f64; 6] = [0.0, 8.0, -6.0, 12.0, -10.0, 4.0];
    DEG[((s / 6.0) as usize) % DEG.len()].to_radians()
}

/// p90 of the 1 s heading errors over a drive, in degrees, predicting with
/// `length`, `hitch_offset` and `offset_deg` removed from the reading.
fn p90_deg(length: f64, hitch_offset: f64, offset_deg: f64, sensor: &mut Sensor) -> (f64, u64) {
    let predictor = predictor(length, hitch_offset);
    let mut scorer = PredictionScorer::new(ScoreParams::new(RIG.wheelbase, 1.0));
    drive(&RIG, sensor, 1.5, 150.0, steps, |s, _| {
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

/// The plant's sensor with its offset and no noise or quantisation.
fn exact(seed: u64) -> Sensor {
    let mut sensor = Sensor::new(1.5, seed);
    sensor.noise_deg = 0.0;
    sensor.quantum_deg = 1e-6;
    sensor
}

#[test]
fn the_1_s_heading_error_before_and_after_learning() {
    let (profile_length, profile_hitch) = (5.0, 0.7);
    // The noise floor. The realised change, dpsi1 - (phi_end - phi_start),
    // takes two readings, each with noise sigma 0.3 deg and quantisation
    // 0.1 deg (sigma 0.1/sqrt(12)). The prediction starts from the first
    // reading too: driving forward the hitch angle relaxes as
    // exp(-s / L_T) (small angles), so a reading n too large adds
    // (1 - exp(-d / L_T)) n to the predicted change over d = 1.5 m. The
    // error is then -(1 - k) n_start + n_end, near normal with sigma
    // sqrt((1 - k)^2 + 1) sigma_r; |error|'s p90 is 1.645 of that.
    let sigma_r = (0.3f64.powi(2) + 0.1f64.powi(2) / 12.0).sqrt();
    let k = 1.0 - (-1.5 / RIG.trailer_length).exp();
    let floor = 1.645 * ((1.0 - k).powi(2) + 1.0).sqrt() * sigma_r;
    for seed in 0..3 {
        // Learned on the noisy sensor, from a weave.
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
        let offset = e.sensor_offset_rad.to_degrees();
        let before = p90_deg(profile_length, profile_hitch, 0.0, &mut exact(seed));
        let after = p90_deg(
            e.trailer_length_m,
            e.hitch_offset_m,
            offset,
            &mut exact(seed),
        );
        let noisy = p90_deg(
            e.trailer_length_m,
            e.hitch_offset_m,
            offset,
            &mut Sensor::new(1.5, seed + 100),
        );
        println!(
            "MEASURED 1 s heading error p90, exact sensor: {:.3}° with the profile (L_T {profile_length}, \
             L_H {profile_hitch}, offset 0), {:.4}° after learning (L_T {:.3}, L_H {:.3}, offset {offset:.2}°), \
             {} of 5000 scored; noisy sensor after learning {:.3}° (noise floor {floor:.3}°)",
            before.0, after.0, e.trailer_length_m, e.hitch_offset_m, after.1, noisy.0
        );
        assert!(after.1 > 3000, "{} scored", after.1);
        assert!(after.0 <= 0.05, "p90 {:.4}° after learning", after.0);
        assert!(
            before.0 > 5.0 * after.0,
            "learning did not help: {before:?} {after:?}"
        );
        assert!(
            (noisy.0 - floor).abs() <= 0.1 * floor,
            "noisy p90 {:.3}° against the floor {floor:.3}°",
            noisy.0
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
    // The steering first changes at k = 275 ((k / 25) % 2 is 0 up to
    // k = 274); a prediction made at k is checked at k + 50, so those of
    // k = 0..=224 held (225 scored). From k = 225 on every window holds a
    // change (one every 25 cycles): the other 225 due by k = 499 (made at
    // k <= 449) are unscored.
    assert_eq!(s.scored, 225, "{s:?}");
    assert_eq!(s.unscored, 225, "{s:?}");
}

mod histogram {
    use proptest::prelude::*;
    use trailer_advisor::core::score::ErrorHistogram;

    /// The exact nearest-rank quantile: sort, take rank round((n − 1)·q).
    fn exact(errors: &[f64], q: f64) -> f64 {
        let mut sorted: Vec<f64> = errors.iter().map(|e| e.abs()).collect();
        sorted.sort_unstable_by(f64::total_cmp);
        sorted[((sorted.len() - 1) as f64 * q).round() as usize]
    }

    proptest! {
        /// The constant-memory histogram's percentiles are within its stated
        /// 0.5 % of the exact ones (or both under its 1e-6 rad floor), over
        /// errors spanning six decades, and its maximum is exact.
        #[test]
        fn quantiles_are_within_half_a_percent_of_the_sorted_ones(
            errors in prop::collection::vec(
                (-6.0f64..0.49).prop_map(|e| 10f64.powf(e)).prop_flat_map(|m| prop_oneof![Just(m), Just(-m)]),
                1..400,
            ),
            q in 0.0f64..=1.0,
        ) {
            let mut h = ErrorHistogram::new();
            for &e in &errors {
                h.add(e);
            }
            prop_assert_eq!(h.count(), errors.len() as u64);
            let want = exact(&errors, q);
            let got = h.quantile_rad(q).unwrap();
            if want <= ErrorHistogram::FLOOR_RAD {
                prop_assert!(got <= ErrorHistogram::FLOOR_RAD, "{} {}", got, want);
            } else {
                prop_assert!((got / want - 1.0).abs() <= 0.00500001, "q {}: {} against {}", q, got, want);
            }
            let max = errors.iter().fold(0f64, |m, e| m.max(e.abs()));
            prop_assert_eq!(h.max_rad(), max);
        }
    }

    #[test]
    fn no_error_has_no_quantile_and_a_non_finite_one_is_not_counted() {
        let mut h = ErrorHistogram::new();
        assert_eq!(h.quantile_rad(0.5), None);
        h.add(f64::NAN);
        h.add(f64::INFINITY);
        assert_eq!(h.count(), 0);
        h.add(-0.01);
        assert_eq!(h.count(), 1);
        let q = h.quantile_rad(0.9).unwrap();
        assert!((q / 0.01 - 1.0).abs() <= 0.005, "{q}");
    }
}
