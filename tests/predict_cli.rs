//! `trailer-advisor predict` end to end: the JSON it prints agrees with the
//! reference simulation for all three shipped configs and the overrides, and
//! bad arguments give one clear line and a non-zero exit.

mod common;

use common::reference::{self, Rig, State};
use serde_json::Value;
use std::process::Command;

const DEG: f64 = std::f64::consts::PI / 180.0;

fn predict(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_trailer-advisor"))
        .arg("predict")
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap_or_else(|e| panic!("cannot run the binary: {e}"));
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn num(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} missing or not a number in {v}"))
}

/// A small deterministic generator so the cases are reproducible.
struct Lcg(u64);
impl Lcg {
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        lo + (hi - lo) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
    }
}

#[test]
fn json_has_every_key_and_the_documented_example_works() {
    let (code, out, err) = predict(&[
        "--config",
        "firmware-config/default.toml",
        "--hitch-deg",
        "10",
        "--steer-deg",
        "5",
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let v: Value = serde_json::from_str(&out).unwrap_or_else(|e| panic!("{e}: {out}"));
    for key in [
        "wheelbase_m",
        "hitch_offset_m",
        "trailer_length_m",
        "max_steer_deg",
        "hitch_deg",
        "steer_deg",
        "speed_mps",
        "horizon_s",
        "virtual_steer_deg",
        "trailer_yaw_rate_deg_s",
        "trailer_heading_change_deg",
        "hitch_after_deg",
        "equilibrium_hitch_deg",
        "jackknife_hitch_deg",
        "distance_to_jackknife_m",
        "hold_steer_deg",
        "straight_back_steer_deg",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    assert_eq!(num(&v, "speed_mps"), -1.0);
    assert_eq!(num(&v, "horizon_s"), 1.0);
    assert!(v.get("required_steer_deg").is_none());
}

#[test]
fn agrees_with_reference_across_configs_and_overrides() {
    let mut rng = Lcg(7);
    let configs = [
        "firmware-config/default.toml",
        "firmware-config/car-short-trailer.toml",
        "firmware-config/semi-tractor.toml",
    ];
    for case in 0..24 {
        let config = configs[case % 3];
        let hitch = rng.uniform(-30.0, 30.0);
        let steer = rng.uniform(-30.0, 30.0);
        let speed = if case % 4 == 0 {
            rng.uniform(0.3, 2.0)
        } else {
            rng.uniform(-2.0, -0.3)
        };
        let horizon = rng.uniform(0.5, 2.0);
        let mut args: Vec<String> = vec![
            "--config".into(),
            config.into(),
            format!("--hitch-deg={hitch}"),
            format!("--steer-deg={steer}"),
            format!("--speed={speed}"),
            format!("--horizon={horizon}"),
            "--json".into(),
        ];
        // Every third case overrides the geometry, including L_H = 0 and L_H < 0.
        if case % 3 == 1 {
            let lh = [0.0, -0.4, 1.4][case % 9 / 3];
            args.push(format!("--hitch-offset-m={lh}"));
            args.push(format!("--wheelbase-m={}", rng.uniform(2.4, 3.6)));
            args.push(format!("--trailer-length-m={}", rng.uniform(2.0, 6.0)));
        }
        let refs: Vec<&str> = args.iter().map(String::as_str).collect();
        let (code, out, err) = predict(&refs);
        assert_eq!(code, 0, "{args:?}: {err}");
        let v: Value = serde_json::from_str(&out).unwrap_or_else(|e| panic!("{e}: {out}"));
        let rig = Rig {
            wheelbase: num(&v, "wheelbase_m"),
            hitch_offset: num(&v, "hitch_offset_m"),
            trailer_length: num(&v, "trailer_length_m"),
        };
        let start = State::start(&rig, hitch * DEG);
        let end = reference::drive(&rig, start, speed, steer * DEG, horizon, 1e-4);
        let dpsi2 = (end.trailer_yaw(&rig) - start.trailer_yaw(&rig)) / DEG;
        assert!(
            (num(&v, "trailer_heading_change_deg") - dpsi2).abs() < 0.01,
            "{args:?}: {} vs {dpsi2}",
            v["trailer_heading_change_deg"]
        );
        assert!(
            (num(&v, "hitch_after_deg") - end.hitch_angle(&rig) / DEG).abs() < 0.01,
            "{args:?}"
        );
        let limit = num(&v, "jackknife_hitch_deg") * DEG;
        let reference =
            reference::distance_to_hitch_angle(&rig, hitch * DEG, steer * DEG, limit, 50.0, 2e-3);
        match (v["distance_to_jackknife_m"].as_f64(), reference) {
            (Some(a), Some(b)) => assert!((a - b).abs() < 0.01, "{args:?}: {a} vs {b}"),
            (None, None) => {}
            (a, b) => assert!(a.or(b).unwrap_or(0.0) > 49.5, "{args:?}: {a:?} vs {b:?}"),
        }
        if rig.hitch_offset == 0.0 {
            assert!(v["straight_back_steer_deg"].is_null(), "{args:?}");
        }
    }
}

#[test]
fn bad_arguments_fail_with_one_clear_line() {
    let cases: &[(&[&str], &str)] = &[
        (&["--hitch-deg", "NaN", "--steer-deg", "0"], "--hitch-deg"),
        (&["--hitch-deg", "0", "--steer-deg", "inf"], "--steer-deg"),
        (&["--hitch-deg", "80", "--steer-deg", "0"], "-75..=75"),
        (
            &["--hitch-deg", "0", "--steer-deg", "40"],
            "max_road_wheel_angle_deg",
        ),
        (
            &["--hitch-deg", "0", "--steer-deg", "0", "--speed", "99"],
            "--speed",
        ),
        (
            &["--hitch-deg", "0", "--steer-deg", "0", "--horizon", "0"],
            "--horizon",
        ),
        (
            &[
                "--hitch-deg",
                "0",
                "--steer-deg",
                "0",
                "--wheelbase-m",
                "-2",
            ],
            "vehicle.wheelbase_m",
        ),
        (
            &[
                "--hitch-deg",
                "0",
                "--steer-deg",
                "0",
                "--wheelbase-m",
                "2.0",
                "--hitch-offset-m",
                "-2.5",
            ],
            "vehicle.hitch_offset_m",
        ),
        (
            &[
                "--config",
                "no/such.toml",
                "--hitch-deg",
                "0",
                "--steer-deg",
                "0",
            ],
            "no/such.toml",
        ),
        (
            &[
                "--config",
                "Cargo.toml",
                "--hitch-deg",
                "0",
                "--steer-deg",
                "0",
            ],
            "Cargo.toml",
        ),
        (&["--hitch-deg", "abc", "--steer-deg", "0"], "invalid value"),
    ];
    for (args, expected) in cases {
        let (code, out, err) = predict(args);
        assert_ne!(code, 0, "{args:?} succeeded: {out}");
        assert!(err.contains(expected), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert!(out.is_empty(), "{args:?} printed a result: {out}");
    }
}

/// `--steering-wheel-deg` is bounded by the steering wheel at the lock,
/// compared unrounded: default.toml's table between [450, 31.8] and
/// [480, 33.5] at the 33° lock gives 450 + 30·1.2/1.7 = 471.17647058823…°;
/// just short of it is taken (it was refused against the bound rounded to
/// 12 digits), just past it is not.
#[test]
fn the_steering_wheel_bound_is_the_lock_unrounded() {
    let lock = 450.0 + 30.0 * 1.2 / 1.7;
    let below = format!("{:.11}", lock - 1e-11);
    let above = format!("{:.11}", lock + 1e-11);
    let (code, _, stderr) = predict(&["--hitch-deg", "0", "--steering-wheel-deg", &below]);
    assert_eq!(code, 0, "{below}: {stderr}");
    let (code, _, stderr) = predict(&["--hitch-deg", "0", "--steering-wheel-deg", &above]);
    assert_eq!(code, 2, "{above}");
    // (Printed to 12 digits, the value and the bound then read alike.)
    assert!(
        stderr.starts_with("error: --steering-wheel-deg 471.176470588: expected a number in"),
        "{stderr}"
    );
}

/// The steering-wheel angle given comes back as given: it is computed back
/// from the unrounded road-wheel angle (from the rounded one, 471.17 came
/// back as 471.169999999).
#[test]
fn the_steering_wheel_angle_given_comes_back_unchanged() {
    for given in ["471.17", "471.176", "471.1", "-300", "12.5"] {
        let arg = format!("--steering-wheel-deg={given}");
        let (code, stdout, stderr) = predict(&["--hitch-deg", "0", &arg, "--json"]);
        assert_eq!(code, 0, "{given}: {stderr}");
        let v: Value = serde_json::from_str(&stdout).unwrap();
        let back = num(&v, "steering_wheel_deg");
        let expected: f64 = given.parse().unwrap();
        assert_eq!(back, expected, "{given}: {stdout}");
    }
}

/// The table says why the equilibrium is missing: with the mechanical
/// limit at 40°, full lock's equilibrium (about 48°) lies beyond it, and
/// the table said "none at this steering" beside
/// `equilibrium_beyond_limit true`.
#[test]
fn an_equilibrium_beyond_the_limit_is_named_so_in_the_table() {
    let dir = tempfile::tempdir().unwrap();
    let manifest = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(manifest.join("firmware-config/default.toml")).unwrap();
    let text = text
        .replace(
            "dbc = \"../dbc/reference.dbc\"",
            &format!(
                "dbc = {:?}",
                manifest.join("dbc/reference.dbc").display().to_string()
            ),
        )
        .replace(
            "mechanical_hitch_limit_deg = 75.0",
            "mechanical_hitch_limit_deg = 40.0",
        );
    let config = dir.path().join("limit40.toml");
    std::fs::write(&config, text).unwrap();
    let config = config.display().to_string();
    let args = ["--hitch-deg", "35", "--steer-deg", "33"];
    let (code, stdout, stderr) = predict(&[&args[..], &["--config", &config]].concat());
    assert_eq!(code, 0, "{stderr}");
    let line = stdout
        .lines()
        .find(|l| l.starts_with("equilibrium_hitch_deg "))
        .unwrap_or_else(|| panic!("{stdout}"));
    assert!(
        line.ends_with("beyond the mechanical hitch limit"),
        "{line}"
    );
    // At the 75° limit of default.toml the equilibrium is there.
    let (_, stdout, _) = predict(&args);
    assert!(
        !stdout.contains("beyond the mechanical hitch limit"),
        "{stdout}"
    );
}
