//! The trailer estimator against a plant that is not its model: the
//! constraint-based simulator of tests/common/reference.rs (a tractrix,
//! not eq. 5), integrated at 1 ms with the steering moving continuously,
//! read at 50 Hz by a hitch sensor with a zero offset, Gaussian noise and
//! 0.1° quantisation, and a profile whose geometry is off by up to 40 %.
#![allow(clippy::expect_used, clippy::unwrap_used)]

mod common;

use common::plant::{Sensor, drive, weave};
use common::reference::Rig;
use trailer_advisor::core::learn::{LearnParams, LearnState, TrailerEstimator};

/// 50 m of ±10° weave: the length within 3 % and inside the 2σ band, for
/// trailers from 1.5 m to 12 m with the profile 40 % long or short.
#[test]
fn fifty_metres_of_weave_learn_the_length_within_3_percent() {
    let mut worst: f64 = 0.0;
    let mut outside_band = 0;
    let mut cases = 0;
    for (k, &(wheelbase, hitch_offset, length)) in [
        (2.8, 1.0, 1.5),
        (2.8, 1.0, 3.0),
        (3.0, 1.0, 4.0),
        (3.5, -0.5, 8.0),
        (3.8, -0.4, 12.0),
    ]
    .iter()
    .enumerate()
    {
        for (j, share) in [0.6, 1.4].into_iter().enumerate() {
            let rig = Rig {
                wheelbase,
                hitch_offset,
                trailer_length: length,
            };
            let mut params = LearnParams::for_rig(wheelbase, hitch_offset, length * share);
            params.length_sigma_share = 0.5;
            let mut estimator = TrailerEstimator::new(params);
            let mut sensor = Sensor::new(1.5, (k * 2 + j) as u64);
            // A weave a few trailer lengths long, so the trailer follows.
            let period = (4.0 * length).max(12.0);
            drive(&rig, &mut sensor, 1.5, 50.0, weave(10.0, period), |s, _| {
                estimator.observe(s)
            });
            let e = estimator.estimate();
            let error = (e.trailer_length_m - length) / length;
            println!(
                "MEASURED L_T {length} m (profile {:.2} m): learned {:.3} m ± {:.3} (2σ), error {:+.2} %, \
                 offset {:.2}° ± {:.2}, L_H {:.2} m ± {:.2}, {:?}",
                length * share,
                e.trailer_length_m,
                2.0 * e.length_sigma_m(),
                100.0 * error,
                e.sensor_offset_rad.to_degrees(),
                2.0 * e.sensor_offset_sigma_rad().to_degrees(),
                e.hitch_offset_m,
                2.0 * e.hitch_offset_sigma_m(),
                e.state,
            );
            worst = worst.max(error.abs());
            if (e.trailer_length_m - length).abs() > 2.0 * e.length_sigma_m() {
                outside_band += 1;
            }
            cases += 1;
        }
    }
    println!(
        "MEASURED worst length error {:.2} % over {cases} cases; {outside_band} outside 2σ",
        100.0 * worst
    );
    assert!(worst <= 0.03, "worst length error {:.2} %", 100.0 * worst);
    assert!(
        outside_band <= 1,
        "{outside_band} of {cases} outside the 2σ band"
    );
}

/// 100 m of near-straight forward driving (±0.5°): the offset within 0.2°,
/// and the length left unlearned (the drive does not excite it).
#[test]
fn straight_driving_learns_the_offset_not_the_length() {
    let rig = Rig {
        wheelbase: 3.0,
        hitch_offset: 1.0,
        trailer_length: 4.0,
    };
    for (seed, offset_deg) in [(1u64, 2.0), (2, -1.0), (3, 0.0)] {
        let params = LearnParams::for_rig(3.0, 1.0, 5.0);
        let mut estimator = TrailerEstimator::new(params);
        let mut sensor = Sensor::new(offset_deg, seed);
        drive(&rig, &mut sensor, 2.0, 100.0, weave(0.5, 30.0), |s, _| {
            estimator.observe(s)
        });
        let e = estimator.estimate();
        println!(
            "MEASURED straight 100 m, offset {offset_deg}°: learned {:.3}° ± {:.3} (2σ); L_T {:.2} ± {:.2} m, {:?}",
            e.sensor_offset_rad.to_degrees(),
            2.0 * e.sensor_offset_sigma_rad().to_degrees(),
            e.trailer_length_m,
            2.0 * e.length_sigma_m(),
            e.state,
        );
        assert!(
            (e.sensor_offset_rad.to_degrees() - offset_deg).abs() <= 0.2,
            "{e:?}"
        );
        assert_eq!(e.state, LearnState::Learning, "the length is not pinned");
    }
}
