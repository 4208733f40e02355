//! The `[display]` section: defaults without it, every key read with it,
//! and each bad value refused with the file, the key and the range.

// Helpers outside #[test] functions are test code too: a panic is the report.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use trailer_advisor::config::{Config, ConfigError};
use trailer_advisor::{config::display::DisplayConfig, overlay::PixelFormat, overlay::Rotation};

fn base() -> String {
    std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("firmware-config/default.toml"),
    )
    .unwrap()
}

fn with_display(section: &str) -> Result<Config, ConfigError> {
    Config::from_toml(
        &format!("{}\n[display]\n{section}\n", base()),
        Path::new("rig.toml"),
    )
}

#[test]
fn shipped_configs_drive_an_800x480_rgb565_panel_on_fb0() {
    let d = Config::from_toml(&base(), Path::new("rig.toml"))
        .unwrap()
        .display;
    assert_eq!(d, DisplayConfig::default());
    assert_eq!((d.width, d.height, d.fps), (800, 480, 30));
    assert_eq!(d.pixel_format, PixelFormat::Rgb565);
    assert_eq!(d.rotation(), Rotation::Deg0);
    assert_eq!(d.device, PathBuf::from("/dev/fb0"));
    assert_eq!(d.dump_dir, None);
    assert_eq!(d.dump_every_n_frames, 0);
}

#[test]
fn every_key_is_read() {
    let d = with_display(
        r#"width = 1280
height = 720
rotation_deg = 270
pixel_format = "xrgb8888"
fps = 20
device = "/dev/fb1"
set_mode = false
dump_dir = "/tmp/dumps"
dump_max_count = 10
dump_max_bytes = 2097152
dump_every_n_frames = 300
dump_on_warning_change = false"#,
    )
    .unwrap()
    .display;
    assert_eq!((d.width, d.height, d.fps), (1280, 720, 20));
    assert_eq!(d.rotation(), Rotation::Deg270);
    assert_eq!(d.pixel_format, PixelFormat::Xrgb8888);
    assert_eq!(d.device, PathBuf::from("/dev/fb1"));
    assert!(!d.set_mode && !d.dump_on_warning_change);
    assert_eq!(d.dump_dir, Some(PathBuf::from("/tmp/dumps")));
    assert_eq!(
        (d.dump_max_count, d.dump_max_bytes, d.dump_every_n_frames),
        (10, 2 << 20, 300)
    );
}

#[test]
fn bad_values_name_file_key_and_range() {
    for (line, key, expected) in [
        ("width = 100", "display.width = 100", "240..=4096"),
        ("height = 9000", "display.height = 9000", "240..=4096"),
        (
            "rotation_deg = 45",
            "display.rotation_deg = 45",
            "0, 90, 180 or 270",
        ),
        ("fps = 0", "display.fps = 0", "1..=120"),
        ("device = \"\"", "display.device", "a device path"),
        (
            "dump_max_count = 0",
            "display.dump_max_count = 0",
            "1..=100000",
        ),
        (
            "dump_max_bytes = 1000",
            "display.dump_max_bytes = 1000",
            "1 MiB",
        ),
    ] {
        let message = with_display(line).unwrap_err().to_string();
        assert!(
            // `rig.toml:LINE: key = value`, the line of the key.
            message.starts_with("rig.toml:")
                && message.contains(&format!(": {key}"))
                && message.contains(key)
                && message.contains(expected),
            "{line}: {message}"
        );
    }
    // serde refuses unknown keys and formats, naming the file.
    for line in ["colour_depth = 16", "pixel_format = \"rgb555\""] {
        let message = with_display(line).unwrap_err().to_string();
        assert!(message.starts_with("rig.toml: "), "{line}: {message}");
    }
    let message = with_display("pixel_format = \"rgb555\"")
        .unwrap_err()
        .to_string();
    assert!(message.contains("rgb565"), "{message}");
}
