//! `trailer-advisor predict`: the model's answer for one instant, as JSON or a
//! table.

use super::check_arg;
use anyhow::{Context, Result};
use serde_json::{Value, json};
use std::path::PathBuf;
use trailer_advisor::config::Config;
use trailer_advisor::core::predict::{PredictionInput, SteerAdvice};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Vehicle configuration (TOML).
    #[arg(long, default_value = "firmware-config/default.toml")]
    config: PathBuf,
    /// Hitch angle phi = vehicle yaw - trailer yaw, degrees, left positive.
    // `allow_hyphen_values`, not `allow_negative_numbers`: the latter takes
    // `-inf` and `-nan` for flags ("unexpected argument '-i'") instead of
    // letting the range check name the flag and its range.
    #[arg(long, allow_hyphen_values = true)]
    hitch_deg: f64,
    /// Front road-wheel angle, degrees, left positive.
    #[arg(long, allow_hyphen_values = true)]
    steer_deg: f64,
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

fn deg(rad: f64) -> f64 {
    rad.to_degrees()
}

fn opt_deg(rad: Option<f64>) -> Value {
    rad.map_or(Value::Null, |r| json!(deg(r)))
}

fn advice_deg(advice: &SteerAdvice) -> Value {
    opt_deg(advice.road_wheel_angle_rad())
}

pub fn run(args: &Args) -> Result<()> {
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
    let state = super::StateArgs::of(&config);
    let hitch = state.hitch_deg(args.hitch_deg)?;
    let steer = state.steer_deg(args.steer_deg)?;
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
        "max_steer_deg": deg(g.max_road_wheel_angle_rad),
        "hitch_deg": hitch,
        "steer_deg": steer,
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
        "distance_to_jackknife_m": p.distance_to_jackknife_m,
        "hold_steer_deg": advice_deg(&p.hold_steer),
        "hold_steer_clamped": p.hold_steer.clamped(),
        "straight_back_steer_deg": advice_deg(&p.straight_back_steer),
        "straight_back_steer_clamped": p.straight_back_steer.clamped(),
    });
    if let (Some(required), Some(map)) = (p.required_steer, object.as_object_mut()) {
        map.insert("required_steer_deg".into(), advice_deg(&required));
        map.insert("required_steer_clamped".into(), json!(required.clamped()));
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&object)?);
    } else if let Some(map) = object.as_object() {
        for (key, value) in map {
            let shown = match value {
                Value::Null => "undefined".to_owned(),
                Value::Number(n) => n
                    .as_f64()
                    .map_or_else(|| n.to_string(), |f| format!("{f:.4}")),
                other => other.to_string().trim_matches('"').to_owned(),
            };
            println!("{key:<30} {shown}");
        }
    }
    Ok(())
}
