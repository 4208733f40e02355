//! Every physical geometry accepted: rigs whose hitch is farther from the
//! rear axle than the trailer is long (`|L_H| >= L_T`), behind it (a
//! motorhome's long overhang towing a short trailer) or ahead of it (a
//! fifth wheel far forward on a long wheelbase). The config takes them,
//! `predict` gives finite numbers, and the model's equilibrium, hold angle,
//! jackknife angle and distance to it are checked against the
//! constraint-based reference rig of `tests/common/reference.rs`
//! (integrated at a finer step), not against the model's own formulas.
#![allow(clippy::unwrap_used)]

#[path = "bad_input_support/mod.rs"]
mod bad_input_support;
mod common;

use bad_input_support as bi;
use common::reference::{self, Rig, State};
use proptest::prelude::*;
use trailer_advisor::core::model::{Geometry, JackknifeSource};

const DEG: f64 = std::f64::consts::PI / 180.0;

/// `firmware-config/default.toml` with `key = old` lines replaced, in `dir`.
fn config_with(dir: &std::path::Path, edits: &[(&str, &str)]) -> std::path::PathBuf {
    let mut text = std::fs::read_to_string(bi::manifest("firmware-config/default.toml")).unwrap();
    for (from, to) in edits {
        assert!(text.contains(from), "default.toml has no {from:?}");
        text = text.replacen(from, to, 1);
    }
    text = text.replace(
        "\"../dbc/",
        &format!("\"{}/dbc/", bi::manifest("").display()),
    );
    let path = dir.join("rig.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// Every number in a JSON value is finite, and the named advice is given.
fn all_finite(v: &serde_json::Value, path: &str) {
    match v {
        serde_json::Value::Number(n) => {
            assert!(n.as_f64().unwrap().is_finite(), "{path} = {n}");
        }
        serde_json::Value::Object(m) => m.iter().for_each(|(k, v)| all_finite(v, k)),
        serde_json::Value::Array(a) => a.iter().for_each(|v| all_finite(v, path)),
        _ => {}
    }
}

/// The reference rig's hitch-angle rate (rad per m of travel at `speed`)
/// at `phi` with `steer` held: a central difference over one fine step
/// each way.
fn reference_rate(rig: &Rig, phi: f64, steer: f64, speed: f64) -> f64 {
    let s = State::start(rig, phi);
    let h = 1e-5;
    let ahead = reference::step(rig, &s, speed, steer, h).hitch_angle(rig);
    let back = reference::step(rig, &s, -speed, steer, h).hitch_angle(rig);
    (ahead - back) / (2.0 * h)
}

#[test]
fn the_motorhome_and_the_far_forward_fifth_wheel_are_accepted_and_predict_finite() {
    let dir = tempfile::tempdir().unwrap();
    for (name, edits, expect_hold) in [
        (
            // 3.5 m of rear overhang towing a 1.8 m trailer.
            "motorhome",
            vec![
                ("wheelbase_m = 2.80", "wheelbase_m = 4.3"),
                ("hitch_offset_m = 1.05", "hitch_offset_m = 3.6"),
                ("rear_overhang_m = 0.95", "rear_overhang_m = 3.5"),
                ("length_m = 2.5 ", "length_m = 1.8 "),
                ("body_front_m = 1.2", "body_front_m = 0.9"),
                ("body_rear_m = 3.7", "body_rear_m = 2.9"),
            ],
            // L sin(phi) / (L_T + L_H cos(phi)) at phi = 5 deg.
            (4.3 * (5.0 * DEG).sin() / (1.8 + 3.6 * (5.0 * DEG).cos())).atan() / DEG,
        ),
        (
            // A fifth wheel 2.5 m ahead of the rear axle, a 1.5 m trailer.
            "fifth wheel far forward",
            vec![
                ("wheelbase_m = 2.80", "wheelbase_m = 4.0"),
                ("hitch_offset_m = 1.05", "hitch_offset_m = -2.5"),
                ("hitch_type = \"ball\"", "hitch_type = \"fifth_wheel\""),
                ("length_m = 2.5 ", "length_m = 1.5 "),
                ("body_front_m = 1.2", "body_front_m = -1.0"),
                ("body_rear_m = 3.7", "body_rear_m = 2.5"),
            ],
            (4.0 * (5.0 * DEG).sin() / (1.5 - 2.5 * (5.0 * DEG).cos())).atan() / DEG,
        ),
    ] {
        let config = config_with(dir.path(), &edits);
        let check = bi::bin(&["check", "--config", bi::s(&config)]);
        assert_eq!(check.code, Some(0), "{name}: {}", check.stderr);
        for (hitch, steer, speed) in [("5", "2", "-1"), ("0", "0", "0"), ("-20", "33", "1.5")] {
            let run = bi::bin(&[
                "predict",
                "--config",
                bi::s(&config),
                "--hitch-deg",
                hitch,
                "--steer-deg",
                steer,
                "--speed",
                speed,
                "--json",
            ]);
            assert_eq!(run.code, Some(0), "{name}: {}", run.stderr);
            let v: serde_json::Value = serde_json::from_str(&run.stdout).unwrap();
            all_finite(&v, "");
            for key in [
                "trailer_heading_change_deg",
                "hitch_after_deg",
                "jackknife_hitch_deg",
                "virtual_steer_deg",
            ] {
                assert!(v[key].is_number(), "{name}: {key} in {v}");
            }
            if hitch == "5" {
                let hold = v["hold_steer_deg"].as_f64().unwrap();
                println!("{name}: hold {hold:.4} deg (closed form {expect_hold:.4}), {v}");
                assert!((hold - expect_hold).abs() < 1e-6, "{name}: {hold}");
            }
        }
    }
}

fn geometry(l: f64, lh: f64, lt: f64, lock_deg: f64) -> Geometry {
    Geometry {
        wheelbase_m: l,
        hitch_offset_m: lh,
        trailer_length_m: lt,
        max_road_wheel_angle_rad: lock_deg * DEG,
        mechanical_hitch_limit_rad: 89.0 * DEG,
    }
}

fn rig(g: &Geometry) -> Rig {
    Rig {
        wheelbase: g.wheelbase_m,
        hitch_offset: g.hitch_offset_m,
        trailer_length: g.trailer_length_m,
    }
}

prop_compose! {
    /// `|L_H| >= L_T`, the hitch behind the axle or ahead of it (but
    /// behind the front axle), as the config accepts.
    fn long_hitch()(
        l in 2.5f64..6.0,
        lt in 0.5f64..2.5,
        extra in 0.0f64..3.0,
        behind in any::<bool>(),
        lock in 20.0f64..45.0,
    ) -> Geometry {
        let lh = if behind {
            (lt + extra).min(6.0)
        } else {
            -(lt + extra).min(l - 0.3).min(3.0)
        };
        // |L_H| at least L_T, but not L_H = -L_T: the trailer axle on the
        // rear axle when straight is degenerate (and refused by `check`).
        geometry(l, lh, lt.min(0.95 * lh.abs()), lock)
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    /// The equilibrium is where the reference rig's hitch angle stands
    /// still, forward and reversing.
    #[test]
    fn the_equilibrium_stands_still_in_the_reference(g in long_hitch(), k in -1.0f64..1.0) {
        let steer = k * g.max_road_wheel_angle_rad;
        if let Some(phi) = g.equilibrium_hitch_angle(steer) {
            prop_assert!(phi.is_finite());
            if phi.abs() < 85.0 * DEG {
                let r = rig(&g);
                let rate = reference_rate(&r, phi, steer, 1.0);
                prop_assert!(rate.abs() < 1e-6, "{g:?} steer {steer}: phi_e {phi}, rate {rate}");
            }
        }
    }

    /// The hold angle holds: with it the reference's hitch angle stands
    /// still; it is defined wherever the denominator does not vanish.
    #[test]
    fn the_hold_angle_holds_in_the_reference(g in long_hitch(), phi_deg in -80.0f64..80.0) {
        let phi = phi_deg * DEG;
        let den = g.trailer_length_m + g.hitch_offset_m * phi.cos();
        match g.hold_road_wheel_angle(phi) {
            Some(steer) => {
                prop_assert!(steer.is_finite() && steer.abs() < 90.0 * DEG);
                let rate = reference_rate(&rig(&g), phi, steer, -1.0);
                // The rate's terms scale with tan(steer)/L, and so does the
                // rounding of the fine central difference: a hold near 90°
                // (tan ~ 4000, a CI case) stands still only to ~1e-6 of that.
                let tol = 1e-6 * (1.0 + steer.tan().abs());
                prop_assert!(rate.abs() < tol, "{g:?} phi {phi}: hold {steer}, rate {rate}, tol {tol}");
            }
            None => prop_assert!(den.abs() < 1e-9, "{g:?} phi {phi}: no hold, den {den}"),
        }
    }

    /// The kinematic jackknife angle is what its name says, in the
    /// reference: just inside it some steering within the lock brings the
    /// hitch angle back while reversing; just beyond it none does.
    #[test]
    fn the_jackknife_angle_is_the_last_recoverable_one(g in long_hitch()) {
        // L_H = -L_T puts the trailer axle on the vehicle's rear axle when
        // straight: eq. 5 degenerates there, no jackknife angle exists and
        // `check` refuses the rig ("a rig that can turn").
        prop_assume!((g.trailer_length_m + g.hitch_offset_m).abs() > 0.05);
        let j = g.jackknife_limit();
        prop_assert!(j.angle_rad.is_finite() && j.angle_rad > 0.0);
        if j.source == JackknifeSource::Kinematic && j.angle_rad > DEG && j.angle_rad < 80.0 * DEG {
            let r = rig(&g);
            let lock = g.max_road_wheel_angle_rad;
            let steers: Vec<f64> = (0..=40).map(|i| lock * (i as f64 / 20.0 - 1.0)).collect();
            let best = |phi: f64| {
                steers
                    .iter()
                    .map(|&s| reference_rate(&r, phi, s, -1.0))
                    .fold(f64::INFINITY, f64::min)
            };
            let margin = 0.3 * DEG;
            prop_assert!(best(j.angle_rad - margin) < 0.0, "{g:?}: {j:?} not recoverable inside");
            prop_assert!(best(j.angle_rad + margin) > 0.0, "{g:?}: {j:?} recoverable beyond");
        }
    }

    /// The closed-form distance to a hitch angle matches the reference's
    /// integration while reversing.
    #[test]
    fn the_distance_to_the_jackknife_angle_matches_the_reference(
        g in long_hitch(),
        k in -1.0f64..1.0,
        start in 0.0f64..0.6,
    ) {
        let j = g.jackknife_limit().angle_rad;
        let steer = k * g.max_road_wheel_angle_rad;
        let phi0 = start * j;
        let model = g.distance_to_hitch_angle(phi0, steer, j, 30.0);
        let r = rig(&g);
        let reference = reference::distance_to_hitch_angle(&r, phi0, steer, j, 30.0, 1e-3);
        match (model, reference) {
            (Some(m), Some(x)) => prop_assert!((m - x).abs() < 2e-3 + 1e-3 * x, "{g:?}: {m} vs {x}"),
            (None, None) => {}
            // Within a step of the search's end either may miss it.
            (Some(m), None) => prop_assert!(m > 29.9, "{g:?}: model {m}, reference none"),
            (None, Some(x)) => prop_assert!(x > 29.9, "{g:?}: model none, reference {x}"),
        }
    }
}
