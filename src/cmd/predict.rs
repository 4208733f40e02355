//! `trailer-advisor predict`: the model's answer for one instant, as JSON or a
//! table: the prediction, the warning the daemon would send for it, and the
//! steering advice as road-wheel and steering-wheel angles.

use super::{check_arg, print_stdout};
use anyhow::{Context, Result};
use serde_json::{Map, Value, json};
use std::path::PathBuf;
use trailer_advisor::config::{Config, round_noise};
use trailer_advisor::core::predict::{Prediction, PredictionInput, SteerAdvice};
use trailer_advisor::core::steering::SteeringTable;
use trailer_advisor::core::warning::{jackknife_margin_rad, warning_level};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Vehicle configuration (TOML); default: firmware-config/default.toml
    /// in the current folder, else the installed
    /// /etc/trailer-advisor/config.toml.
    #[arg(long, default_value_os_t = super::default_config())]
    config: PathBuf,
    /// Hitch angle phi = vehicle yaw - trailer yaw, degrees, left positive.
    // `allow_hyphen_values`, not `allow_negative_numbers`: the latter takes
    // `-inf` and `-nan` for flags ("unexpected argument '-i'") instead of
    // letting the range check name the flag and its range.
    #[arg(long, allow_hyphen_values = true)]
    hitch_deg: f64,
    /// Front road-wheel angle, degrees, left positive.
    #[arg(
        long,
        allow_hyphen_values = true,
        required_unless_present = "steering_wheel_deg",
        conflicts_with = "steering_wheel_deg"
    )]
    steer_deg: Option<f64>,
    /// Steering-wheel angle, degrees, left positive (instead of
    /// --steer-deg): turned into the road-wheel angle by the config's
    /// vehicle.steering_table_deg.
    #[arg(long, allow_hyphen_values = true)]
    steering_wheel_deg: Option<f64>,
    /// Signed rear-axle speed, m/s (negative = reversing).
    #[arg(long, default_value_t = -1.0, allow_hyphen_values = true)]
    speed: f64,
    /// Preview horizon, s (default: the config's, 1 s in the shipped ones).
    #[arg(long, allow_hyphen_values = true)]
    horizon: Option<f64>,
    /// Requested virtual trailer steer angle, degrees: adds the road-wheel
    /// angle that produces it (eq. 10 [IV]).
    #[arg(long, allow_hyphen_values = true)]
    virtual_steer_deg: Option<f64>,
    /// Override the wheelbase L, m.
    #[arg(long, allow_hyphen_values = true)]
    wheelbase_m: Option<f64>,
    /// Override the hitch offset L_H, m (+ behind the rear axle).
    #[arg(long, allow_hyphen_values = true)]
    hitch_offset_m: Option<f64>,
    /// Override the trailer length L_T (hitch to trailer axle), m.
    #[arg(long, allow_hyphen_values = true)]
    trailer_length_m: Option<f64>,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
}

/// Degrees as printed: without the last-bit noise of the trip through
/// radians (30, not 29.999999999999996).
fn deg(rad: f64) -> f64 {
    round_noise(rad.to_degrees())
}

fn opt_deg(rad: Option<f64>) -> Value {
    rad.map_or(Value::Null, |r| json!(deg(r)))
}

/// The config with the geometry and horizon overrides applied, validated.
fn load_config(args: &Args) -> Result<Config> {
    let mut config = Config::load(&args.config)?;
    let overridden = args.wheelbase_m.is_some()
        || args.hitch_offset_m.is_some()
        || args.trailer_length_m.is_some();
    if let Some(v) = args.wheelbase_m {
        config.vehicle.wheelbase_m = v;
    }
    if let Some(v) = args.hitch_offset_m {
        config.vehicle.hitch_offset_m = v;
    }
    if let Some(v) = args.trailer_length_m {
        config.trailer.length_m = v;
    }
    if let Some(h) = args.horizon {
        config.prediction.horizon_s = check_arg("--horizon", h, 0.01, 60.0, "s")?;
    }
    if overridden {
        config.validate().context(
            "--wheelbase-m / --hitch-offset-m / --trailer-length-m give an invalid geometry",
        )?;
    }
    Ok(config)
}

/// The road-wheel angle in degrees, from `--steer-deg` or, through the
/// steering table, from `--steering-wheel-deg` (whose range is the steering
/// wheel at the lock).
fn road_wheel_deg(args: &Args, config: &Config, table: &SteeringTable) -> Result<f64> {
    let state = super::StateArgs::of(config);
    match (args.steer_deg, args.steering_wheel_deg) {
        (Some(steer), _) => state.steer_deg(steer),
        (None, Some(wheel)) => {
            let lock_rad = config.vehicle.max_road_wheel_angle_deg.to_radians();
            // Compared unrounded: a value just short of the lock is taken
            // (the message prints the bound short).
            let at_lock = table.steering_wheel_from_road_wheel(lock_rad).to_degrees();
            let wheel = check_arg(
                "--steering-wheel-deg",
                wheel,
                -at_lock,
                at_lock,
                "deg (the steering wheel at vehicle.max_road_wheel_angle_deg, by vehicle.steering_table_deg)",
            )?;
            // Unrounded: the steering wheel is computed back from it.
            Ok(table
                .road_wheel_from_steering_wheel(wheel.to_radians())
                .to_degrees())
        }
        // clap requires one of the two.
        (None, None) => state.steer_deg(f64::NAN),
    }
}

pub fn run(args: &Args) -> Result<()> {
    let config = load_config(args)?;
    let table = config.steering_table()?;
    let state = super::StateArgs::of(&config);
    let hitch = state.hitch_deg(args.hitch_deg)?;
    let steer = road_wheel_deg(args, &config, &table)?;
    let speed = state.speed(args.speed)?;
    let requested = args
        .virtual_steer_deg
        .map(|v| check_arg("--virtual-steer-deg", v, -89.9, 89.9, "deg"))
        .transpose()?;

    let predictor = config.predictor();
    let p = predictor.predict(&PredictionInput {
        hitch_angle_rad: hitch.to_radians(),
        road_wheel_angle_rad: steer.to_radians(),
        speed_mps: speed,
        requested_virtual_steer_rad: requested.map(f64::to_radians),
    });
    let g = predictor.geometry;
    let mut object = json!({
        "wheelbase_m": g.wheelbase_m,
        "hitch_offset_m": g.hitch_offset_m,
        "trailer_length_m": g.trailer_length_m,
        "max_steer_deg": config.vehicle.max_road_wheel_angle_deg,
        "hitch_deg": hitch,
        "steer_deg": round_noise(steer),
        "steering_wheel_deg": deg(table.steering_wheel_from_road_wheel(steer.to_radians())),
        "speed_mps": speed,
        "horizon_s": predictor.horizon.duration_s,
        "preview_speed_mps": p.preview_speed_mps,
        "virtual_steer_deg": deg(p.virtual_steer_rad),
        "trailer_yaw_rate_deg_s": deg(p.trailer_yaw_rate_rad_s),
        "trailer_heading_change_deg": deg(p.trailer_heading_change_rad),
        "hitch_after_deg": deg(p.hitch_after_rad),
        "equilibrium_hitch_deg": opt_deg(p.equilibrium_hitch_rad),
        "hitch_limit_reached": p.hitch_limit_reached,
        "equilibrium_beyond_limit": p.equilibrium_beyond_limit,
        "jackknife_hitch_deg": deg(p.jackknife.angle_rad),
        "jackknife_source": p.jackknife.source,
        "jackknife_margin_deg": deg(jackknife_margin_rad(&p.jackknife, hitch.to_radians())),
        "distance_to_jackknife_m": p.distance_to_jackknife_m.map(round_noise),
        "max_jackknife_search_m": predictor.horizon.max_jackknife_search_m,
        "warning": warning_level(&p, hitch.to_radians(), speed, &config.warning_thresholds()),
    });
    if let Some(map) = object.as_object_mut() {
        insert_advice(map, &p, &table);
    }
    if args.json {
        print_stdout(&format!("{}\n", serde_json::to_string_pretty(&object)?))
    } else {
        print_stdout(&table_text(&object))
    }
}

/// Each advice as a road-wheel angle, a steering-wheel angle (by the
/// steering table, as the daemon sends it) and whether it is clamped.
fn insert_advice(map: &mut Map<String, Value>, p: &Prediction, table: &SteeringTable) {
    let advice = [
        ("hold", Some(p.hold_steer)),
        ("straight_back", Some(p.straight_back_steer)),
        ("required", p.required_steer),
    ];
    for (name, advice) in advice {
        let Some(advice) = advice else { continue };
        let road_wheel = advice.road_wheel_angle_rad();
        map.insert(format!("{name}_steer_deg"), opt_deg(road_wheel));
        map.insert(
            format!("{name}_steering_wheel_deg"),
            opt_deg(road_wheel.map(|r| table.steering_wheel_from_road_wheel(r))),
        );
        map.insert(
            format!("{name}_steer_clamped"),
            json!(SteerAdvice::clamped(&advice)),
        );
    }
}

/// The object as `key value` lines; a `null` says what it means.
fn table_text(object: &Value) -> String {
    let search_m = object["max_jackknife_search_m"]
        .as_f64()
        .unwrap_or(f64::NAN);
    let mut text = String::new();
    for (key, value) in object.as_object().into_iter().flatten() {
        let shown = match (key.as_str(), value) {
            ("distance_to_jackknife_m", Value::Null) => {
                format!("beyond {search_m} m (prediction.max_jackknife_search_m)")
            }
            ("equilibrium_hitch_deg", Value::Null)
                if object["equilibrium_beyond_limit"] == Value::Bool(true) =>
            {
                "beyond the mechanical hitch limit".to_owned()
            }
            ("equilibrium_hitch_deg", Value::Null) => "none at this steering".to_owned(),
            (_, Value::Null) => "undefined".to_owned(),
            // A value that rounds to zero prints without a sign.
            (_, Value::Number(n)) => n.as_f64().map_or_else(
                || n.to_string(),
                |f| match format!("{f:.4}") {
                    zero if zero == "-0.0000" => "0.0000".to_owned(),
                    shown => shown,
                },
            ),
            (_, other) => other.to_string().trim_matches('"').to_owned(),
        };
        text.push_str(&format!("{key:<32} {shown}\n"));
    }
    text
}
