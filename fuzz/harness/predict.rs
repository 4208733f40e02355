//! Target `predict`: the model, the predictor and the advisor on arbitrary
//! numbers, for every geometry that passes `Config` validation.
//!
//! A shipped config is picked and any of its geometry, prediction and
//! warning numbers replaced by fuzzed floats (NaN, infinities, huge, tiny
//! and plausible values alike); configs that fail validation are dropped,
//! as the daemon would refuse them. Then a run of advisor cycles at a clock
//! that jumps anywhere, with fuzzed inputs, and direct calls of the
//! predictor and the model's closed forms.
//!
//! The contract checked:
//! - nothing panics or hangs, whatever the numbers;
//! - [`Advisor::cycle`] returns `WarningLevel::Unavailable` (no prediction)
//!   or a prediction whose every number is finite, with a finite margin,
//!   advice and pose; a non-finite input counts as missing;
//! - [`Predictor::predict`] on inputs inside the validated domain (finite,
//!   |hitch| <= pi, |road wheel| <= lock, |speed| <= max_speed_mps) gives
//!   finite numbers; outside it, it still returns;
//! - the closed forms hold where they are defined: the equilibrium hitch
//!   angle satisfies `tan(d) (L_T + L_H cos phi) = L sin phi`; eq. 10 [IV]
//!   inverts eq. 12; a distance to jackknife is finite, non-negative and
//!   within the search limit.

use super::input::Input;
use std::path::Path;
use std::sync::OnceLock;
use trailer_advisor::config::Config;
use trailer_advisor::core::advisor::{Advisor, Advisory, CycleInputs, Direction};
use trailer_advisor::core::predict::{Prediction, PredictionInput, SteerAdvice};
use trailer_advisor::core::warning::WarningLevel;

fn shipped() -> &'static [Config] {
    static CONFIGS: OnceLock<Vec<Config>> = OnceLock::new();
    CONFIGS.get_or_init(|| {
        super::SHIPPED_CONFIGS
            .iter()
            .map(|(path, text)| {
                Config::from_toml(text, Path::new(path))
                    .unwrap_or_else(|e| panic!("shipped config: {e}"))
            })
            .collect()
    })
}

pub fn check(data: &[u8]) {
    let mut input = Input::new(data);
    let configs = shipped();
    let mut config = configs[usize::from(input.u8()) % configs.len()].clone();
    let overrides = input.u32();
    {
        let v = &mut config.vehicle;
        let t = &mut config.trailer;
        let p = &mut config.prediction;
        let w = &mut config.warning;
        let fields: [&mut f64; 17] = [
            &mut v.wheelbase_m,
            &mut v.hitch_offset_m,
            &mut v.max_road_wheel_angle_deg,
            &mut t.length_m,
            &mut t.mechanical_hitch_limit_deg,
            &mut p.horizon_s,
            &mut p.nominal_speed_mps,
            &mut p.standstill_speed_mps,
            &mut p.step_m,
            &mut p.path_length_m,
            &mut p.max_jackknife_search_m,
            &mut p.max_speed_mps,
            &mut w.caution_margin_deg,
            &mut w.imminent_margin_deg,
            &mut w.imminent_distance_m,
            &mut t.body_front_m,
            &mut t.body_rear_m,
        ];
        for (i, field) in fields.into_iter().enumerate() {
            if overrides & (1 << i) != 0 {
                *field = input.f64();
            }
        }
        if overrides & (1 << 17) != 0 {
            // Stretch the steering table's road-wheel column.
            let k = input.f64();
            for pair in &mut v.steering_table_deg {
                pair[1] *= k;
            }
        }
    }
    if config.validate().is_err() {
        return;
    }
    let mut advisor = match config.advisor() {
        Ok(a) => a,
        Err(e) => panic!("a validated config builds no advisor: {e}"),
    };
    let lock = config.geometry().max_road_wheel_angle_rad;
    let max_speed = config.prediction.max_speed_mps;
    let mut clock: i64 = 0;
    let mut ops = 0;
    while !input.is_empty() && ops < 64 {
        ops += 1;
        match input.u8() % 6 {
            0 => clock = input.i64(),
            1 | 2 => {
                clock = clock.wrapping_add(i64::from(input.u16()) * 1_000_000);
                let inputs = cycle_inputs(&mut input);
                let advisory = advisor.cycle(clock, inputs);
                check_advisory(&inputs, &advisory);
            }
            3 => {
                let request = PredictionInput {
                    hitch_angle_rad: input.f64(),
                    road_wheel_angle_rad: input.f64(),
                    speed_mps: input.f64(),
                    requested_virtual_steer_rad: input.option_f64(),
                };
                let prediction = advisor.predictor.predict(&request);
                let in_domain = request.hitch_angle_rad.abs() <= std::f64::consts::PI
                    && request.road_wheel_angle_rad.abs() <= lock
                    && request.speed_mps.abs() <= max_speed
                    && request
                        .requested_virtual_steer_rad
                        .is_none_or(f64::is_finite);
                if in_domain {
                    check_prediction(&prediction, &format!("{request:?}"));
                }
            }
            _ => closed_forms(&mut input, &advisor, lock),
        }
    }
}

fn cycle_inputs(input: &mut Input<'_>) -> CycleInputs {
    CycleInputs {
        steering_wheel_rad: input.option_f64(),
        speed_abs_mps: input.option_f64(),
        direction: match input.u8() % 4 {
            0 => None,
            1 => Some(Direction::Forward),
            2 => Some(Direction::Reverse),
            _ => Some(Direction::Stopped),
        },
        hitch_angle_rad: input.option_f64(),
    }
}

fn check_advisory(inputs: &CycleInputs, a: &Advisory) {
    let context = format!("{inputs:?}");
    let pose = a.pose.0;
    assert!(
        pose.iter().all(|x| x.is_finite()),
        "{context}: pose {pose:?}"
    );
    if a.warning == WarningLevel::Unavailable {
        assert!(
            a.jackknife_margin_rad.is_none(),
            "{context}: margin without a warning"
        );
        return;
    }
    // A warning needs the margin; the prediction also needs the steering
    // (without it the margin alone warns).
    let margin = a.jackknife_margin_rad.unwrap_or(f64::NAN);
    assert!(margin.is_finite(), "{context}: margin {margin}");
    if let Some(p) = &a.prediction {
        check_prediction(p, &context);
    } else {
        assert!(
            a.road_wheel_rad.is_none() && a.advice.is_none(),
            "{context}: no prediction but steering or advice"
        );
    }
    for x in [a.road_wheel_rad, a.speed_mps].into_iter().flatten() {
        assert!(x.is_finite(), "{context}: {a:?}");
    }
    if let Some(advice) = a.advice {
        assert!(
            advice.road_wheel_rad.is_finite() && advice.steering_wheel_rad.is_finite(),
            "{context}: {advice:?}"
        );
    }
}

fn check_prediction(p: &Prediction, context: &str) {
    let mut numbers = vec![
        ("preview_speed_mps", p.preview_speed_mps),
        ("virtual_steer_rad", p.virtual_steer_rad),
        ("trailer_yaw_rate_rad_s", p.trailer_yaw_rate_rad_s),
        ("trailer_heading_change_rad", p.trailer_heading_change_rad),
        ("hitch_after_rad", p.hitch_after_rad),
        ("jackknife", p.jackknife.angle_rad),
    ];
    numbers.extend(
        p.equilibrium_hitch_rad
            .map(|x| ("equilibrium_hitch_rad", x)),
    );
    numbers.extend(
        p.distance_to_jackknife_m
            .map(|x| ("distance_to_jackknife_m", x)),
    );
    for (name, advice) in [
        ("hold_steer", Some(p.hold_steer)),
        ("straight_back_steer", Some(p.straight_back_steer)),
        ("required_steer", p.required_steer),
    ] {
        if let Some(SteerAdvice::Defined {
            road_wheel_angle_rad,
            ..
        }) = advice
        {
            numbers.push((name, road_wheel_angle_rad));
        }
    }
    for (name, x) in numbers {
        assert!(x.is_finite(), "{context}: {name} = {x}");
    }
    let paths = &p.paths;
    for (name, path) in [
        ("rear_axle", &paths.rear_axle),
        ("left_rear_wheel", &paths.left_rear_wheel),
        ("right_rear_wheel", &paths.right_rear_wheel),
        ("trailer_axle", &paths.trailer_axle),
    ]
    .into_iter()
    .chain(paths.trailer_corners.iter().map(|c| ("trailer_corner", c)))
    {
        assert!(!path.is_empty(), "{context}: empty {name} path");
        for point in path {
            assert!(
                point.x.is_finite() && point.y.is_finite(),
                "{context}: {name} point {point}"
            );
        }
    }
}

fn closed_forms(input: &mut Input<'_>, advisor: &Advisor, lock: f64) {
    let g = advisor.predictor.geometry;
    let phi = input.f64();
    let delta = input.f64();
    let limit = input.f64();
    let max_distance = input.f64();
    if let Some(s) = g.distance_to_hitch_angle(phi, delta, limit, max_distance) {
        assert!(
            s.is_finite() && s >= 0.0 && (s == 0.0 || s <= max_distance),
            "distance_to_hitch_angle({phi}, {delta}, {limit}, {max_distance}) = {s}"
        );
    }
    if let Some(eq) = g.equilibrium_hitch_angle(delta)
        && delta.abs() <= lock
    {
        let t = delta.tan();
        let residual =
            t * (g.trailer_length_m + g.hitch_offset_m * eq.cos()) - g.wheelbase_m * eq.sin();
        let scale = g.trailer_length_m + g.hitch_offset_m.abs() + g.wheelbase_m;
        assert!(
            residual.abs() <= 1e-9 * scale,
            "equilibrium_hitch_angle({delta}) = {eq}: residual {residual}"
        );
    }
    let _ = g.hold_road_wheel_angle(phi);
    let _ = g.jackknife_limit();
    // Eq. 10 [IV] then eq. 12 gives the requested virtual steer angle back
    // (as a line angle, modulo pi), away from the poles of tan.
    let wanted = delta;
    if phi.abs() <= std::f64::consts::PI
        && wanted.abs() <= 1.4
        && let Some(road) = g.road_wheel_for_virtual_steer(phi, wanted)
        && road.abs() <= 1.4
    {
        let back = g.virtual_steer_angle(phi, road);
        assert!(
            (back - wanted).sin().abs() <= 1e-6,
            "phi {phi}: virtual steer {wanted} -> road wheel {road} -> {back}"
        );
    }
}
