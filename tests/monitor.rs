//! The hitch-sensor monitor against the constraint-based plant
//! (tests/common/plant.rs): no alarm on clean drives forward and in
//! reverse, and each fault found within the distance the targets give.
#![allow(clippy::expect_used, clippy::unwrap_used)]

mod common;

use common::plant::{Sensor, drive, weave};
use common::reference::Rig;
use trailer_advisor::core::model::Geometry;
use trailer_advisor::core::monitor::{HitchMonitor, MonitorParams, SensorFault};

/// A steering angle for each distance travelled.
type Steer = Box<dyn Fn(f64) -> f64>;

const RIG: Rig = Rig {
    wheelbase: 3.0,
    hitch_offset: 1.0,
    trailer_length: 4.0,
};

/// The monitor with the profile's length, known to ±5 % (learned) when
/// it is the true one, to ±30 % (the prior) otherwise.
fn monitor(length_m: f64) -> HitchMonitor {
    let geometry = Geometry {
        wheelbase_m: RIG.wheelbase,
        hitch_offset_m: RIG.hitch_offset,
        trailer_length_m: length_m,
        max_road_wheel_angle_rad: 35f64.to_radians(),
        mechanical_hitch_limit_rad: 80f64.to_radians(),
    };
    let mut params = MonitorParams::new(geometry, 0.0);
    if length_m == RIG.trailer_length {
        params.trailer_length_sigma_m = 0.05 * length_m;
    }
    HitchMonitor::new(params)
}

/// The distance at which the monitor first reports a fault, and which.
fn first_fault(
    mut sensor: Sensor,
    speed: f64,
    distance_m: f64,
    steer: impl Fn(f64) -> f64,
    length_m: f64,
) -> Option<(f64, SensorFault)> {
    let mut m = monitor(length_m);
    let mut found = None;
    drive(&RIG, &mut sensor, speed, distance_m, steer, |sample, s| {
        if let (None, Some(fault)) = (found, m.observe(sample)) {
            found = Some((s, fault));
        }
    });
    found
}

#[test]
fn no_alarm_on_clean_drives() {
    for seed in 0..4 {
        // Forward weaves, a steady turn, and short reverses with a little
        // steering; with the true length and with the profile's 20 % off.
        for length in [4.0, 4.8, 3.2] {
            let cases: [(f64, f64, Steer); 4] = [
                (1.5, 200.0, Box::new(weave(10.0, 16.0))),
                (2.0, 200.0, Box::new(weave(3.0, 40.0))),
                (1.0, 60.0, Box::new(|_| 8f64.to_radians())),
                (-0.8, 6.0, Box::new(|_| 2f64.to_radians())),
            ];
            for (speed, distance, steer) in cases {
                let found = first_fault(Sensor::new(0.0, seed), speed, distance, steer, length);
                assert_eq!(
                    found, None,
                    "seed {seed}, profile length {length} m, speed {speed}"
                );
            }
        }
    }
}

#[test]
fn a_stuck_sensor_is_found_within_two_trailer_lengths() {
    let mut worst: f64 = 0.0;
    for seed in 0..5 {
        let mut sensor = Sensor::new(0.0, seed);
        sensor.stuck_from_m = Some(20.0);
        let (at, fault) =
            first_fault(sensor, 1.5, 60.0, weave(10.0, 16.0), 4.0).expect("stuck sensor not found");
        assert!(matches!(fault, SensorFault::Stuck { .. }), "{fault:?}");
        let after = at - 20.0;
        assert!(
            (0.0..=8.0).contains(&after),
            "found {after:.1} m after it stuck"
        );
        worst = worst.max(after);
    }
    println!("MEASURED stuck sensor found at most {worst:.2} m after it stuck (bound 2·L_T = 8 m)");
}

#[test]
fn a_bias_step_of_3_degrees_is_found_within_three_trailer_lengths() {
    let mut worst: f64 = 0.0;
    for (seed, deg) in [(0, 3.0), (1, -3.0), (2, 3.0), (3, -3.0)] {
        let mut sensor = Sensor::new(0.0, seed);
        sensor.step_at_m = Some((25.0, deg));
        let (at, fault) =
            first_fault(sensor, 1.5, 60.0, weave(10.0, 16.0), 4.0).expect("bias step not found");
        let SensorFault::BiasStep { step_rad } = fault else {
            panic!("{fault:?}");
        };
        let after = at - 25.0;
        assert!(
            (0.0..=12.0).contains(&after),
            "found {after:.1} m after the step"
        );
        assert!(
            (step_rad.to_degrees() - deg).abs() < 1.5,
            "step {:.2}°",
            step_rad.to_degrees()
        );
        worst = worst.max(after);
    }
    println!("MEASURED 3° bias step found at most {worst:.2} m after it (bound 3·L_T = 12 m)");
}

#[test]
fn a_wrong_sign_is_found_within_a_metre_of_reversing() {
    let mut worst: f64 = 0.0;
    for seed in 0..5 {
        let mut sensor = Sensor::new(0.0, seed);
        sensor.scale = -1.0;
        let (at, fault) = first_fault(sensor, -0.8, 3.0, |_| 8f64.to_radians(), 4.0)
            .expect("wrong sign not found");
        assert_eq!(fault, SensorFault::WrongSign);
        assert!(at <= 1.0 + 1e-9, "found after {at:.2} m");
        worst = worst.max(at);
    }
    println!("MEASURED wrong sign found within {worst:.2} m of reversing (bound 1 m)");
}

#[test]
fn a_wrong_scale_is_found_at_the_forward_equilibrium() {
    let mut sensor = Sensor::new(0.0, 7);
    sensor.scale = 1.5;
    let (at, fault) =
        first_fault(sensor, 1.5, 40.0, |_| 8f64.to_radians(), 4.0).expect("scale not found");
    let SensorFault::OffEquilibrium {
        expected_rad,
        measured_rad,
    } = fault
    else {
        panic!("{fault:?}");
    };
    println!(
        "MEASURED scale 1.5: off equilibrium after {at:.1} m: reads {:.1}°, expected {:.1}°",
        measured_rad.to_degrees(),
        expected_rad.to_degrees()
    );
    assert!(at <= 3.0 * 4.0 + 1.0, "after {at:.1} m");
    assert!((measured_rad / expected_rad - 1.5).abs() < 0.15);
}
