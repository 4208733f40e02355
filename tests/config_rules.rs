//! Configuration rules that need more than one key, through the binary as a
//! user meets them (`predict --config`, `check --config`): degenerate rigs
//! refused, every physical rig accepted, direction lists that overlap,
//! a standstill speed no speed can pass, and numbers printed as a person
//! reads them.

#![allow(clippy::unwrap_used)]

mod bad_input_support;
use bad_input_support as bi;

/// `firmware-config/default.toml` with `key = old` lines replaced.
fn config_with(dir: &std::path::Path, edits: &[(&str, &str)]) -> std::path::PathBuf {
    let mut text = std::fs::read_to_string(bi::manifest("firmware-config/default.toml")).unwrap();
    for (from, to) in edits {
        assert!(text.contains(from), "default.toml has no {from:?}");
        text = text.replacen(from, to, 1);
    }
    // The DBC path is relative to the config: keep it pointing at dbc/.
    text = text.replace(
        "\"../dbc/",
        &format!("\"{}/dbc/", bi::manifest("").display()),
    );
    let path = dir.join("rig.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn predict(config: &std::path::Path) -> bi::Run {
    bi::bin(&[
        "predict",
        "--config",
        bi::s(config),
        "--hitch-deg",
        "5",
        "--steer-deg",
        "2",
    ])
}

#[test]
fn a_hitch_ahead_of_the_front_axle_is_refused_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let config = config_with(
        dir.path(),
        &[
            ("wheelbase_m = 2.80", "wheelbase_m = 0.5"),
            ("hitch_offset_m = 1.05", "hitch_offset_m = -3.0"),
        ],
    );
    let run = predict(&config);
    println!("{}", run.first_line());
    assert_eq!(run.code, Some(2), "{}", run.stderr);
    assert!(
        run.first_line().contains("vehicle.hitch_offset_m = -3: expected a hitch behind the front axle: more than -vehicle.wheelbase_m = -0.5"),
        "{}",
        run.stderr
    );
    assert_eq!(run.stderr.lines().count(), 1, "{}", run.stderr);
}

#[test]
fn a_rig_that_cannot_turn_is_refused_with_its_jackknife_angle() {
    // A 0.5 m trailer on the axle of a 12 m wheelbase with 5° of lock:
    // phi_e = asin(L_T tan(lock) / L) = 0.21°, so no hitch angle a driver
    // could hold is recoverable: the numbers are wrong, not the rig.
    let dir = tempfile::tempdir().unwrap();
    let config = config_with(
        dir.path(),
        &[
            ("wheelbase_m = 2.80", "wheelbase_m = 12.0"),
            ("hitch_offset_m = 1.05", "hitch_offset_m = 0.0"),
            (
                "max_road_wheel_angle_deg = 33.0",
                "max_road_wheel_angle_deg = 5.0",
            ),
            ("length_m = 2.5 ", "length_m = 0.5 "),
            ("body_front_m = 1.2", "body_front_m = 0.2"),
            ("body_rear_m = 3.7", "body_rear_m = 0.6"),
        ],
    );
    let run = predict(&config);
    println!("{}", run.first_line());
    assert_eq!(run.code, Some(2), "{}", run.stderr);
    assert!(
        run.first_line()
            .contains("trailer.length_m = 0.5: expected a rig that can turn")
            && run.first_line().contains("the jackknife angle is 0.21°")
            && run.first_line().contains("expected at least 1°"),
        "{}",
        run.stderr
    );
}

#[test]
fn a_hitch_farther_behind_the_axle_than_the_trailer_is_long_is_a_real_rig() {
    // A motorhome: 3.5 m of rear overhang towing a 1.8 m trailer.
    let dir = tempfile::tempdir().unwrap();
    let config = config_with(
        dir.path(),
        &[
            ("wheelbase_m = 2.80", "wheelbase_m = 4.3"),
            ("hitch_offset_m = 1.05", "hitch_offset_m = 3.6"),
            ("rear_overhang_m = 0.95", "rear_overhang_m = 3.5"),
            ("length_m = 2.5 ", "length_m = 1.8 "),
            ("body_front_m = 1.2", "body_front_m = 0.9"),
            ("body_rear_m = 3.7", "body_rear_m = 2.9"),
        ],
    );
    let run = predict(&config);
    assert_eq!(run.code, Some(0), "{}", run.stderr);
    // The model's equilibrium for this rig at 2° of steering, from the
    // closed form tan(d)(L_T + L_H cos(phi)) = L sin(phi), solved here by
    // bisection: the prediction must print the same angle.
    let (l, lh, lt, d) = (4.3_f64, 3.6_f64, 1.8_f64, 2.0_f64.to_radians());
    let f = |phi: f64| d.tan() * (lt + lh * phi.cos()) - l * phi.sin();
    let (mut lo, mut hi) = (0.0_f64, 1.5_f64);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if f(lo) * f(mid) <= 0.0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    let expected = format!("{:.2}", lo.to_degrees());
    assert!(
        run.stdout.contains(&expected),
        "equilibrium {expected} deg not in:\n{}",
        run.stdout
    );
}

#[test]
fn a_standstill_speed_above_the_top_speed_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let config = config_with(
        dir.path(),
        &[
            ("standstill_speed_mps = 0.05", "standstill_speed_mps = 1.0"),
            ("max_speed_mps = 10.0", "max_speed_mps = 0.1"),
        ],
    );
    let run = predict(&config);
    println!("{}", run.first_line());
    assert_eq!(run.code, Some(2), "{}", run.stderr);
    assert!(
        run.first_line().contains(
            "prediction.standstill_speed_mps = 1: expected less than prediction.max_speed_mps = 0.1"
        ),
        "{}",
        run.stderr
    );
}

#[test]
fn huge_and_noisy_numbers_print_short() {
    let dir = tempfile::tempdir().unwrap();
    let config = config_with(dir.path(), &[("wheelbase_m = 2.80", "wheelbase_m = 1e300")]);
    let run = predict(&config);
    println!("{}", run.first_line());
    assert_eq!(run.code, Some(2), "{}", run.stderr);
    assert!(
        run.first_line()
            .contains("vehicle.wheelbase_m = 1e300: expected a number in 0.5..=12 m"),
        "{}",
        run.stderr
    );
    // A range computed from another key: body_front_m + 0.1.
    let config = config_with(
        dir.path(),
        &[
            ("body_front_m = 1.2", "body_front_m = 0.2"),
            ("body_rear_m = 3.7", "body_rear_m = 0.25"),
        ],
    );
    let run = predict(&config);
    println!("{}", run.first_line());
    assert!(
        run.first_line()
            .contains("trailer.body_rear_m = 0.25: expected a number in 0.3..=25 m"),
        "{}",
        run.stderr
    );
}

#[test]
fn a_raw_gear_value_in_two_direction_lists_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(bi::manifest("firmware-config/default.toml")).unwrap();
    let Some(at) = text.find("[can.direction]") else {
        panic!("default.toml has a [can.direction]")
    };
    let section = &text[at..];
    let end = section[1..].find("\n[").map_or(section.len(), |e| e + 1);
    println!("{}", &section[..end]);
    let reverse_line = section[..end]
        .lines()
        .find(|l| l.trim_start().starts_with("reverse"))
        .unwrap();
    let forward_line = section[..end]
        .lines()
        .find(|l| l.trim_start().starts_with("forward"));
    let reverse_value = reverse_line
        .split(['[', ']'])
        .nth(1)
        .unwrap()
        .split(',')
        .next()
        .unwrap()
        .trim()
        .to_owned();
    let edited = match forward_line {
        Some(f) => text.replacen(f, &format!("forward = [{reverse_value}]"), 1),
        None => text.replacen(
            reverse_line,
            &format!("{reverse_line}\nforward = [{reverse_value}]"),
            1,
        ),
    };
    let edited = edited.replace(
        "\"../dbc/",
        &format!("\"{}/dbc/", bi::manifest("").display()),
    );
    let config = dir.path().join("rig.toml");
    std::fs::write(&config, edited).unwrap();
    let run = bi::bin(&["check", "--config", bi::s(&config)]);
    println!("{}", run.first_line());
    assert_eq!(run.code, Some(2), "{}", run.stderr);
    assert!(
        run.first_line().contains(&format!(
            "can.direction.forward = [.., {reverse_value}, ..]: expected no raw value that is also in can.direction.reverse"
        )),
        "{}",
        run.stderr
    );
}

/// `check --config` of default.toml with `edits`, its DBC replaced by
/// `dbc` (the reference DBC with its own edits) when given.
fn check_with(edits: &[(&str, &str)], dbc_edits: &[(&str, &str)]) -> bi::Run {
    let dir = tempfile::tempdir().unwrap();
    let config = config_with(dir.path(), edits);
    let mut dbc = std::fs::read_to_string(bi::manifest("dbc/reference.dbc")).unwrap();
    for (from, to) in dbc_edits {
        assert!(dbc.contains(from), "reference.dbc has no {from:?}");
        dbc = dbc.replacen(from, to, 1);
    }
    std::fs::write(dir.path().join("vehicle.dbc"), dbc).unwrap();
    let text = std::fs::read_to_string(&config).unwrap();
    let dbc_line = text.lines().find(|l| l.starts_with("dbc =")).unwrap();
    std::fs::write(&config, text.replacen(dbc_line, "dbc = \"vehicle.dbc\"", 1)).unwrap();
    bi::bin(&["check", "--config", bi::s(&config)])
}

#[test]
fn a_dbc_factor_of_zero_is_refused_naming_the_signal() {
    let run = check_with(
        &[],
        &[(
            "SG_ HitchAngle : 23|16@0- (0.01,0)",
            "SG_ HitchAngle : 23|16@0- (0,0)",
        )],
    );
    println!("{}", run.first_line());
    assert_eq!(run.code, Some(2), "{}", run.stderr);
    assert!(
        run.stderr.contains("vehicle.dbc:56: can.hitch_angle: signal HITCH_ANGLE.HitchAngle has factor 0; expected a finite, non-zero factor"),
        "{}",
        run.stderr
    );
}

#[test]
fn a_role_on_its_messages_crc_or_counter_is_refused() {
    for (signal, what) in [("HitchCrc", "CRC"), ("HitchCounter", "counter")] {
        let run = check_with(
            &[(
                "signal = \"HitchAngle\"          # deg",
                &format!("signal = \"{signal}\"          # deg"),
            )],
            &[],
        );
        println!("{}", run.first_line());
        assert_eq!(run.code, Some(2), "{}", run.stderr);
        assert!(
            run.stderr.contains(&format!(
                "can.hitch_angle: signal HITCH_ANGLE.{signal} is the message's {what}; expected a signal carrying the value"
            )),
            "{}",
            run.stderr
        );
    }
}

#[test]
fn two_roles_on_one_signal_are_refused() {
    let run = check_with(
        &[(
            "rear_right = { message = \"WHEEL_SPEEDS\", signal = \"WheelSpeedRR\" }",
            "rear_right = { message = \"WHEEL_SPEEDS\", signal = \"WheelSpeedRL\" }",
        )],
        &[],
    );
    println!("{}", run.first_line());
    assert_eq!(run.code, Some(2), "{}", run.stderr);
    assert!(
        run.stderr.contains("can.wheel_speeds.rear_right: signal WHEEL_SPEEDS.WheelSpeedRL is already can.wheel_speeds.rear_left's; expected a signal of its own"),
        "{}",
        run.stderr
    );
}
