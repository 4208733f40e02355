//! Configuration loading: the shipped files load, and broken ones are refused
//! with the file, the key and the allowed range.

use std::path::Path;
use trailer_advisor::config::Config;

fn shipped(name: &str) -> String {
    std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("firmware-config")
            .join(name),
    )
    .unwrap_or_else(|e| panic!("{name}: {e}"))
}

#[test]
fn shipped_configs_load() {
    for name in [
        "default.toml",
        "car-short-trailer.toml",
        "semi-tractor.toml",
    ] {
        let c =
            Config::from_toml(&shipped(name), Path::new(name)).unwrap_or_else(|e| panic!("{e}"));
        assert!(c.geometry().wheelbase_m > 0.0);
    }
    let semi = Config::from_toml(&shipped("semi-tractor.toml"), Path::new("semi"))
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(semi.geometry().hitch_offset_m < 0.0);
    assert_eq!(
        semi.geometry()
            .equilibrium_hitch_angle(semi.geometry().max_road_wheel_angle_rad),
        None
    );
}

fn refused(edit: impl Fn(String) -> String) -> String {
    let text = edit(shipped("default.toml"));
    match Config::from_toml(&text, Path::new("broken.toml")) {
        Ok(_) => panic!("accepted:\n{text}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn errors_name_file_key_and_range() {
    let e = refused(|t| t.replace("wheelbase_m = 2.80", "wheelbase_m = 0.1"));
    assert!(
        e.starts_with("broken.toml:7: vehicle.wheelbase_m = 0.1: expected a number in 0.5..=12 m"),
        "{e}"
    );
    let e = refused(|t| t.replace("length_m = 2.5 ", "length_m = nan "));
    assert!(e.contains("trailer.length_m = NaN"), "{e}");
    let e = refused(|t| t.replace("[0.0, 0.0], [90.0, 6.0]", "[0.0, 0.0], [90.0, -6.0]"));
    assert!(
        e.contains("vehicle.steering_table_deg") && e.contains("entry 1"),
        "{e}"
    );
    let e = refused(|t| {
        t.replace(
            "track_m = 1.60\n\n[trailer]",
            "track_m = 1.60\ntrak = 1\n\n[trailer]",
        )
    });
    assert!(
        e.contains("broken.toml") && e.contains("unknown field `trak`") && e.contains("line"),
        "{e}"
    );
    let e = refused(|t| t.replace("wheelbase_m = 2.80", "wheelbase_m = \"long\""));
    assert!(
        e.contains("broken.toml") && e.contains("wheelbase_m"),
        "{e}"
    );
    let e = refused(|t| t.replace("[480.0, 33.5]", "[480.0, 32.5]"));
    assert!(e.contains("max_road_wheel_angle_deg"), "{e}");
    let e = refused(|t| t.replace("hitch_type = \"ball\"", "hitch_type = \"rope\""));
    assert!(e.contains("hitch_type") || e.contains("rope"), "{e}");
}

/// Every encoder comes from `Config::message_encoder`, with the protection
/// the reference config writes down (data ids from `default.toml` and the
/// DBC comment of `dbc/reference.dbc`).
#[test]
fn message_encoders_carry_the_configured_protection() {
    use trailer_advisor::can::E2eKind;
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("firmware-config/default.toml");
    let mut config = Config::load(&path).unwrap_or_else(|e| panic!("{e}"));
    config.daemon.health_message = Some("ADVISOR_HEALTH".into());
    let protection = |name: &str| {
        let e = config
            .message_encoder(name, None)
            .unwrap_or_else(|e| panic!("{name}: {e}"))
            .e2e();
        (e.kind, e.counter.is_some(), e.crc_byte.is_some(), e.data_id)
    };
    let crc = E2eKind::Crc8SaeJ1850;
    assert_eq!(protection("SAS_STEERING"), (crc, true, true, 0x0101));
    assert_eq!(
        protection("HITCH_ANGLE"),
        (E2eKind::Crc8H2f, true, true, 0x0103)
    );
    assert_eq!(protection("TRAILER_ADVISORY"), (crc, true, true, 0x0201));
    assert_eq!(protection("ADVISOR_HEALTH"), (crc, true, true, 0x0202));
    let output = config
        .output_encoder(None)
        .unwrap_or_else(|e| panic!("{e}"))
        .unwrap_or_else(|| panic!("default.toml has a [can.output]"));
    assert_eq!(output.name, "TRAILER_ADVISORY");
    let error = config
        .message_encoder("NO_SUCH_MESSAGE", None)
        .err()
        .unwrap_or_else(|| panic!("an unknown message was encoded"))
        .to_string();
    assert!(error.contains("NO_SUCH_MESSAGE"), "{error}");
}
