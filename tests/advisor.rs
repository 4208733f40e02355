//! The advisor's cycle: degradation without valid inputs, warning levels
//! against hand-computed thresholds, and dead reckoning against closed forms.
#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::path::Path;
use trailer_advisor::config::Config;
use trailer_advisor::core::advisor::{AdviceKind, Advisor, CycleInputs, Direction};
use trailer_advisor::core::warning::WarningLevel;

const DEG: f64 = std::f64::consts::PI / 180.0;

fn advisor(name: &str) -> Advisor {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("firmware-config")
        .join(name);
    let config = Config::load(&path).expect("shipped config");
    config.advisor().expect("steering table")
}

fn inputs(hitch_deg: Option<f64>, swa_deg: f64, speed: f64) -> CycleInputs {
    CycleInputs {
        steering_wheel_rad: Some(swa_deg * DEG),
        speed_abs_mps: Some(speed.abs()),
        direction: Some(if speed < 0.0 {
            Direction::Reverse
        } else if speed > 0.0 {
            Direction::Forward
        } else {
            Direction::Stopped
        }),
        hitch_angle_rad: hitch_deg.map(|h| h * DEG),
    }
}

#[test]
fn no_hitch_angle_means_no_prediction_and_unavailable() {
    let mut a = advisor("default.toml");
    let out = a.cycle(0, inputs(None, 30.0, -1.0));
    assert!(out.prediction.is_none());
    assert_eq!(out.warning, WarningLevel::Unavailable);
    assert_eq!(out.inputs.hitch_angle_rad, None);
    assert!(out.inputs.steering_wheel_rad.is_some());
    assert!(out.inputs.speed_abs_mps.is_some());
    assert!(out.inputs.direction.is_some());
    assert!(out.advice.is_none());
}

#[test]
fn missing_speed_still_predicts_at_nominal_speed_and_says_which_input_is_missing() {
    let mut a = advisor("default.toml");
    let mut i = inputs(Some(10.0), 0.0, -1.0);
    i.speed_abs_mps = None;
    let out = a.cycle(0, i);
    let p = out.prediction.expect("prediction");
    assert_eq!(p.preview_speed_mps, -1.0);
    assert_eq!(out.speed_mps, None);
    assert_eq!(out.inputs.speed_abs_mps, None);
}

#[test]
fn warning_levels_follow_the_margins() {
    // Default car: jackknife 47.975 deg; caution within 15 deg, imminent within 5.
    let mut a = advisor("default.toml");
    let level =
        |a: &mut Advisor, hitch: f64, swa: f64| a.cycle(0, inputs(Some(hitch), swa, 0.0)).warning;
    // Straight wheel from 30 deg: s = L_T ln(tan(J/2) / tan(15 deg)) = 1.27 m > 1 m.
    assert_eq!(level(&mut a, 30.0, 0.0), WarningLevel::None);
    // From 34 deg: s = 2.5 ln(tan(23.99 deg) / tan(17 deg)) = 0.94 m < 1 m.
    assert_eq!(level(&mut a, 34.0, 0.0), WarningLevel::JackknifeImminent);
    // At full right lock the equilibrium is -48 deg: -34 deg recovers, so only
    // the margin (13.98 deg) counts.
    assert_eq!(level(&mut a, -34.0, -480.0), WarningLevel::Caution);
    assert_eq!(
        level(&mut a, -43.5, -480.0),
        WarningLevel::JackknifeImminent
    );
    // Margin 47.975 - 43.5 = 4.475 deg.
    let out = a.cycle(0, inputs(Some(43.5), 0.0, 0.0));
    assert!((out.jackknife_margin_rad.unwrap_or(0.0) / DEG - 4.4754).abs() < 1e-3);
}

#[test]
fn advice_is_straight_back_in_steering_wheel_degrees() {
    // Hitch 10 deg, default car: tan(d) = L tan(phi) / L_H = 2.8 * 0.176327 / 1.05
    // = 0.470205 -> 25.183 deg road wheel; the table maps 18.9..25.6 deg to
    // 270..360 deg of wheel: 270 + 90 (25.183 - 18.9) / 6.7 = 354.40 deg.
    let mut a = advisor("default.toml");
    let out = a.cycle(0, inputs(Some(10.0), 0.0, -1.0));
    let advice = out.advice.expect("advice");
    assert_eq!(advice.kind, AdviceKind::StraightBack);
    assert!(
        (advice.road_wheel_rad / DEG - 25.1832).abs() < 1e-3,
        "{}",
        advice.road_wheel_rad / DEG
    );
    assert!(
        (advice.steering_wheel_rad / DEG - 354.40).abs() < 0.01,
        "{}",
        advice.steering_wheel_rad / DEG
    );
    assert!(!advice.clamped);
}

#[test]
fn dead_reckoning_follows_closed_forms() {
    let mut a = advisor("default.toml");
    // Straight reverse at 1 m/s for 2 s, 10 ms cycles: x = -2 m.
    for i in 0..=200 {
        a.cycle(i * 10_000_000, inputs(Some(0.0), 0.0, -1.0));
    }
    let p = a.pose();
    assert!((p.rear_axle().x + 2.0).abs() < 1e-9 && p.rear_axle().y.abs() < 1e-12);
    // A gap longer than 0.5 s is not integrated.
    a.cycle(5_000_000_000, inputs(Some(0.0), 0.0, -1.0));
    assert!((a.pose().rear_axle().x + 2.0).abs() < 1e-9);
    // Forward on a circle: 90 deg of wheel = 6 deg road wheel, radius L / tan(6 deg);
    // after driving a quarter circle the heading is 90 deg.
    let mut a = advisor("default.toml");
    let radius = 2.8 / (6.0 * DEG).tan();
    let quarter = std::f64::consts::FRAC_PI_2 * radius;
    let steps = 1000;
    let dt_ns = (quarter / 2.0 / steps as f64 * 1e9).round() as i64;
    for i in 0..=steps {
        a.cycle(i * dt_ns, inputs(Some(0.0), 90.0, 2.0));
    }
    let travelled = 2.0 * (steps as f64 * dt_ns as f64 * 1e-9);
    let heading = a.pose().vehicle_yaw_rad();
    assert!(
        (heading - travelled / radius).abs() < 1e-9,
        "{}",
        heading / DEG
    );
    let p = a.pose().rear_axle();
    assert!(
        (p.x - radius * heading.sin()).abs() < 1e-6
            && (p.y - radius * (1.0 - heading.cos())).abs() < 1e-6
    );
}

#[test]
fn missing_steering_keeps_the_margin_warning_but_no_prediction() {
    let mut a = advisor("default.toml");
    let mut i = inputs(Some(40.0), 0.0, -1.0);
    i.steering_wheel_rad = None;
    let out = a.cycle(0, i);
    assert!(out.prediction.is_none());
    // 47.975 - 40 = 7.975 deg: inside the 15 deg caution margin.
    assert_eq!(out.warning, WarningLevel::Caution);
    assert!((out.jackknife_margin_rad.unwrap_or(0.0) / DEG - 7.9754).abs() < 1e-3);
    assert!(out.advice.is_none());
    assert_eq!(out.inputs.steering_wheel_rad, None);
}
