//! The model against values derived independently: closed forms, and the
//! reference simulation in `common/reference.rs` (constraint-based, finer
//! step) over random geometries, speeds and both signs of the hitch offset.

mod common;

use common::reference::{self, Rig, State};
use proptest::prelude::*;
use trailer_advisor::core::model::{Controls, Geometry, RigState, actual_virtual_steer_angle};
use trailer_advisor::core::predict::{Horizon, Outline, PredictionInput, Predictor, SteerAdvice};

const DEG: f64 = std::f64::consts::PI / 180.0;

fn geometry(l: f64, lh: f64, lt: f64) -> Geometry {
    Geometry {
        wheelbase_m: l,
        hitch_offset_m: lh,
        trailer_length_m: lt,
        max_road_wheel_angle_rad: 40.0 * DEG,
        mechanical_hitch_limit_rad: 85.0 * DEG,
    }
}

fn rig(g: &Geometry) -> Rig {
    Rig {
        wheelbase: g.wheelbase_m,
        hitch_offset: g.hitch_offset_m,
        trailer_length: g.trailer_length_m,
    }
}

fn predictor(g: Geometry) -> Predictor {
    Predictor::new(
        g,
        Horizon::default(),
        Outline {
            vehicle_track_m: 1.6,
            trailer_body_front_m: 0.5,
            trailer_body_rear_m: g.trailer_length_m + 1.0,
            trailer_width_m: 1.8,
        },
    )
}

/// Hitch offsets: behind, in front, and exactly on the axle.
fn hitch_offset() -> impl Strategy<Value = f64> {
    prop_oneof![0.2f64..2.0, -1.0f64..-0.1, Just(0.0)]
}

prop_compose! {
    fn any_geometry()(l in 2.0f64..6.0, lh in hitch_offset(), extra in 0.5f64..12.0) -> Geometry {
        geometry(l, lh, lh.abs() + extra)
    }
}

#[test]
fn equilibrium_closed_form_satisfies_the_defining_equation() {
    for &(l, lh, lt) in &[
        (2.8, 1.05, 2.5),
        (2.8, 1.05, 1.5),
        (3.9, -0.3, 12.5),
        (3.0, 0.0, 3.0),
    ] {
        let g = geometry(l, lh, lt);
        for steer_deg in [-30.0, -10.0, -1.0, 0.0, 2.0, 15.0, 33.0] {
            let delta: f64 = steer_deg * DEG;
            if let Some(phi) = g.equilibrium_hitch_angle(delta) {
                let lhs = delta.tan() * (lt + lh * phi.cos());
                let rhs = l * phi.sin();
                assert!(
                    (lhs - rhs).abs() < 1e-12,
                    "{l} {lh} {lt} {steer_deg}: {lhs} vs {rhs}"
                );
            } else {
                // No equilibrium exactly when L_T tan(d) exceeds the amplitude
                // of L sin(phi) - L_H tan(d) cos(phi).
                let t = delta.tan();
                assert!(
                    (lt * t).abs() > l.hypot(lh * t),
                    "{l} {lh} {lt} {steer_deg}"
                );
            }
        }
    }
}

#[test]
fn jackknife_of_the_shipped_car_is_kinematic_and_of_the_semi_mechanical() {
    // Car, 2.5 m trailer, lock 33 deg: phi_e = atan2(L_H t, L) + asin(L_T t / R)
    // evaluated separately (Python): 47.975424... deg.
    let g = Geometry {
        max_road_wheel_angle_rad: 33.0 * DEG,
        mechanical_hitch_limit_rad: 75.0 * DEG,
        ..geometry(2.8, 1.05, 2.5)
    };
    let jk = g.jackknife_limit();
    assert!(
        (jk.angle_rad / DEG - 47.975_424_7).abs() < 1e-6,
        "{}",
        jk.angle_rad / DEG
    );
    let semi = Geometry {
        max_road_wheel_angle_rad: 45.0 * DEG,
        mechanical_hitch_limit_rad: 80.0 * DEG,
        ..geometry(3.9, -0.3, 12.5)
    };
    assert_eq!(semi.equilibrium_hitch_angle(45.0 * DEG), None);
    assert!((semi.jackknife_limit().angle_rad - 80.0 * DEG).abs() < 1e-12);
}

#[test]
fn hitch_on_the_axle_makes_virtual_steer_equal_the_hitch_angle() {
    let g = geometry(3.0, 0.0, 4.0);
    for phi_deg in [-30.0, -5.0, 0.0, 12.0, 40.0] {
        for steer_deg in [-35.0, 0.0, 20.0] {
            let dt = g.virtual_steer_angle(phi_deg * DEG, steer_deg * DEG);
            assert!((dt - phi_deg * DEG).abs() < 1e-12);
        }
        assert_eq!(g.road_wheel_for_virtual_steer(phi_deg * DEG, 0.0), None);
    }
    let p = predictor(g).predict(&PredictionInput {
        hitch_angle_rad: 10.0 * DEG,
        road_wheel_angle_rad: 5.0 * DEG,
        speed_mps: -1.0,
        requested_virtual_steer_rad: Some(3.0 * DEG),
    });
    assert_eq!(p.straight_back_steer, SteerAdvice::Undefined);
    assert_eq!(p.required_steer, Some(SteerAdvice::Undefined));
    assert!(matches!(p.hold_steer, SteerAdvice::Defined { .. }));
}

#[test]
fn distance_step_independence_straight_steering() {
    // delta = 0: dphi/ds = sin(phi)/L_T, so s = L_T ln(tan(J/2)/tan(phi0/2)).
    let g = geometry(2.8, 1.0, 2.5);
    let j = 48.0 * DEG;
    let phi0: f64 = 5.0 * DEG;
    let s = g
        .distance_to_hitch_angle(phi0, 0.0, j, 50.0)
        .unwrap_or(f64::NAN);
    let expected = 2.5 * ((j / 2.0).tan() / (phi0 / 2.0).tan()).ln();
    assert!((s - expected).abs() < 1e-9, "{s} vs {expected}");
    assert_eq!(g.distance_to_hitch_angle(0.0, 0.0, j, 50.0), None);
    assert_eq!(
        g.distance_to_hitch_angle(50.0 * DEG, 0.0, j, 50.0),
        Some(0.0)
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, ..ProptestConfig::default() })]

    /// eq. 12 and eq. 10 [IV] are inverses (where eq. 10 [IV] is defined).
    #[test]
    fn virtual_steer_round_trip(g in any_geometry(), phi in -60.0f64..60.0, steer in -40.0f64..40.0) {
        let dt = g.virtual_steer_angle(phi * DEG, steer * DEG);
        match g.road_wheel_for_virtual_steer(phi * DEG, dt) {
            Some(back) => prop_assert!((back - steer * DEG).abs() < 1e-9, "{} vs {}", back / DEG, steer),
            None => prop_assert!(g.hitch_offset_m == 0.0),
        }
    }

    /// The heading preview and hitch angle after the horizon agree with the
    /// reference simulation to 0.01 deg.
    #[test]
    fn horizon_agrees_with_reference(
        g in any_geometry(),
        phi in -40.0f64..40.0,
        steer in -35.0f64..35.0,
        speed in prop_oneof![-3.0f64..-0.2, 0.2f64..3.0],
        horizon in 0.2f64..2.0,
    ) {
        let mut p = predictor(g);
        p.horizon.duration_s = horizon;
        let out = p.predict(&PredictionInput {
            hitch_angle_rad: phi * DEG,
            road_wheel_angle_rad: steer * DEG,
            speed_mps: speed,
            requested_virtual_steer_rad: None,
        });
        let r = rig(&g);
        let start = State::start(&r, phi * DEG);
        let end = reference::drive(&r, start, speed, steer * DEG, horizon, 1e-4);
        let heading_change = end.trailer_yaw(&r) - start.trailer_yaw(&r);
        // Past the mechanical limit the rig has collided: no meaning to compare.
        prop_assume!(end.hitch_angle(&r).abs() < g.mechanical_hitch_limit_rad);
        prop_assert!((out.trailer_heading_change_rad - heading_change).abs() < 0.01 * DEG,
            "heading {} vs {}", out.trailer_heading_change_rad / DEG, heading_change / DEG);
        prop_assert!((out.hitch_after_rad - end.hitch_angle(&r)).abs() < 0.01 * DEG);
        // Paths end where the rig ends up after path_length_m.
        let path_end = reference::drive(&r, start, speed, steer * DEG, p.horizon.path_length_m / speed.abs(), 1e-3);
        let last = out.paths.trailer_axle.last().copied().unwrap_or_default();
        prop_assert!((last.x - path_end.0[3]).abs() < 1e-3 && (last.y - path_end.0[4]).abs() < 1e-3);
    }

    /// The closed-form distance to jackknife agrees with integration of the
    /// reference model to 1 cm.
    #[test]
    fn distance_to_jackknife_agrees_with_reference(
        g in any_geometry(),
        phi in -45.0f64..45.0,
        steer in -35.0f64..35.0,
    ) {
        let limit = g.jackknife_limit().angle_rad;
        let ours = g.distance_to_hitch_angle(phi * DEG, steer * DEG, limit, 50.0);
        let reference = reference::distance_to_hitch_angle(&rig(&g), phi * DEG, steer * DEG, limit, 50.0, 2e-3);
        match (ours, reference) {
            (Some(a), Some(b)) => prop_assert!((a - b).abs() < 0.01, "{a} vs {b}"),
            (None, None) => {}
            // Near the 50 m search limit the two may fall either side of it.
            (Some(a), None) | (None, Some(a)) => prop_assert!(a > 49.5, "one-sided {ours:?} {reference:?}"),
        }
    }

    /// At equilibrium the hitch angle stays constant, forward and reverse.
    #[test]
    fn equilibrium_is_constant(g in any_geometry(), steer in -30.0f64..30.0, speed in prop_oneof![-2.0f64..-0.5, 0.5f64..2.0]) {
        if let Some(phi) = g.equilibrium_hitch_angle(steer * DEG) {
            prop_assume!(phi.abs() < 80.0 * DEG);
            let r = rig(&g);
            let start = State::start(&r, phi);
            // 2 m of travel: an unstable equilibrium amplifies the step error
            // by e^(2/L_T) at most.
            let end = reference::drive(&r, start, speed, steer * DEG, 2.0 / speed.abs(), 1e-3);
            prop_assert!((end.hitch_angle(&r) - phi).abs() < 1e-4, "{} vs {}", end.hitch_angle(&r) / DEG, phi / DEG);
        }
    }

    /// Forward, the hitch angle converges to the equilibrium; in reverse it
    /// moves away from it.
    #[test]
    fn forward_converges_reverse_diverges(g in any_geometry(), steer in -20.0f64..20.0, offset in prop_oneof![-6.0f64..-1.0, 1.0f64..6.0]) {
        let Some(phi_e) = g.equilibrium_hitch_angle(steer * DEG) else { return Ok(()) };
        prop_assume!(phi_e.abs() < 50.0 * DEG);
        let r = rig(&g);
        let start = State::start(&r, phi_e + offset * DEG);
        let d0 = (offset * DEG).abs();
        let forward = reference::drive(&r, start, 1.0, steer * DEG, 0.5, 1e-3);
        prop_assert!((forward.hitch_angle(&r) - phi_e).abs() < d0);
        let reverse = reference::drive(&r, start, -1.0, steer * DEG, 0.5, 1e-3);
        prop_assert!((reverse.hitch_angle(&r) - phi_e).abs() > d0);
        // The model's own rate has the same sign structure.
        let rate_rev = g.hitch_angle_rate(phi_e + offset * DEG, Controls { speed_mps: -1.0, road_wheel_angle_rad: steer * DEG });
        prop_assert!(rate_rev * offset > 0.0);
    }

    /// Holding the virtual steer angle at 0 in reverse (re-solving eq. 10 [IV]
    /// every step) keeps the trailer's heading.
    #[test]
    fn straight_back_holds_trailer_heading(
        l in 2.0f64..6.0,
        lh in prop_oneof![0.3f64..2.0, -1.0f64..-0.3],
        extra in 0.5f64..10.0,
        phi in -8.0f64..8.0,
    ) {
        let g = geometry(l, lh, lh.abs() + extra);
        let r = rig(&g);
        let mut s = State::start(&r, phi * DEG);
        let psi2 = s.trailer_yaw(&r);
        // Without the advice (steering straight) the trailer would turn by this much.
        let free = reference::drive(&r, s, -1.0, 0.0, 0.2, 1e-4).trailer_yaw(&r) - psi2;
        let mut travelled = 0.0;
        while travelled < 0.2 {
            let steer = g.road_wheel_for_virtual_steer(s.hitch_angle(&r), 0.0).unwrap_or(f64::NAN);
            // Only meaningful while the steering it asks for is not past 80 deg.
            if steer.abs() > 80.0 * DEG { break; }
            s = reference::step(&r, &s, -1.0, steer, 1e-4);
            travelled += 1e-4;
        }
        // The only error left is the zero-order hold of the steering per step.
        let held = s.trailer_yaw(&r) - psi2;
        prop_assert!(held.abs() < 0.01 * free.abs() + 1e-7, "held {} free {}", held / DEG, free / DEG);
    }

    /// Closed loop as in the paper's Figs. 6/7: a desired virtual steer angle,
    /// mapped through eq. 10 [IV], drives the reference model, and eq. 13 on
    /// the simulated hitch motion gives it back, forward and reverse, hitch
    /// behind and in front of the axle. The sensitivity d(delta_T)/d(delta_f)
    /// has the sign of -L_H: the eq. 11 sign flip.
    #[test]
    fn desired_virtual_steer_is_achieved(
        l in 2.0f64..6.0,
        lh in prop_oneof![0.3f64..2.0, -1.0f64..-0.3],
        extra in 0.5f64..10.0,
        phi in -20.0f64..20.0,
        desired in -10.0f64..10.0,
        speed in prop_oneof![-2.0f64..-0.5, 0.5f64..2.0],
    ) {
        let g = geometry(l, lh, lh.abs() + extra);
        let r = rig(&g);
        let s = State::start(&r, phi * DEG);
        let Some(steer) = g.road_wheel_for_virtual_steer(phi * DEG, desired * DEG) else { unreachable!() };
        prop_assume!(steer.abs() < 60.0 * DEG);
        // Finite difference of the hitch position over a tiny step.
        let dt = 1e-6;
        let (hx0, hy0) = s.hitch(&r);
        let (hx1, hy1) = reference::step(&r, &s, speed, steer, dt).hitch(&r);
        let v = nalgebra::Vector2::new((hx1 - hx0) / dt, (hy1 - hy0) / dt);
        let actual = actual_virtual_steer_angle(v, s.trailer_yaw(&r));
        prop_assert!((actual - desired * DEG).abs() < 1e-4, "{} vs {}", actual / DEG, desired);
        let sens = g.virtual_steer_angle(phi * DEG, steer + 1e-4) - g.virtual_steer_angle(phi * DEG, steer);
        prop_assert!(sens * -lh > 0.0);
        // Eq. 13 on the model's own state derivative agrees as well.
        let state = RigState::at_origin(phi * DEG);
        let vh = g.hitch_velocity(&state, Controls { speed_mps: speed, road_wheel_angle_rad: steer });
        prop_assert!((actual_virtual_steer_angle(vh, state.trailer_yaw_rad()) - desired * DEG).abs() < 1e-9);
    }
}
