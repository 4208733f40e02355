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
        e.starts_with("broken.toml: vehicle.wheelbase_m = 0.1: expected a number in 0.5..=12 m"),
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
