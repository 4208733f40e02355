//! `trailer-advisor render` end to end: the PNG it writes is the golden
//! frame of the same state, `--raw` holds the framebuffer's bytes, and bad
//! arguments give one clear line, a non-zero exit and no file.

// Helpers outside #[test] functions are test code too: a panic is the report.
#![allow(clippy::unwrap_used)]

use embedded_graphics::Drawable;
use std::path::{Path, PathBuf};
use std::process::Command;
use trailer_advisor::config::Config;
use trailer_advisor::overlay::StillState;
use trailer_advisor::overlay::{Framebuffer, Overlay, PixelFormat, Rotation};

fn render(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_trailer-advisor"))
        .arg("render")
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn decode_png(path: &Path) -> (u32, u32, Vec<u8>) {
    let file = std::fs::File::open(path).unwrap();
    let mut reader = ::png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf)
}

fn golden(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("tests/golden/{name}.png"))
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn png_is_the_golden_frame_of_the_same_state() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("frame.png");
    let (code, err) = render(&["--hitch-deg", "20", "--steer-deg", "5", "--out", s(&out)]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(decode_png(&out), decode_png(&golden("hitch20")));

    let lost = dir.path().join("lost.png");
    let (code, err) = render(&[
        "--hitch-lost",
        "--steer-deg",
        "5",
        "--speed",
        "-0.5",
        "--out",
        s(&lost),
    ]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(decode_png(&lost), decode_png(&golden("sensor_lost")));
}

#[test]
fn raw_holds_the_framebuffer_bytes_in_the_asked_format() {
    let dir = tempfile::tempdir().unwrap();
    let config = Config::load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("firmware-config/semi-tractor.toml"),
    )
    .unwrap();
    let scene = config
        .still_scene(StillState::new(Some(-30.0), 12.0, 0.0))
        .unwrap();
    for (format, w, h) in [
        (PixelFormat::Xrgb8888, 640, 480),
        (PixelFormat::Bgr565, 800, 480),
    ] {
        let raw = dir.path().join(format!("{format}.bin"));
        let (code, err) = render(&[
            "--config",
            "firmware-config/semi-tractor.toml",
            "--hitch-deg",
            "-30",
            "--steer-deg",
            "12",
            "--speed",
            "0",
            "--pixel-format",
            format.name(),
            "--width",
            &w.to_string(),
            "--height",
            &h.to_string(),
            "--raw",
            s(&raw),
        ]);
        assert_eq!(code, 0, "{err}");
        let bytes = std::fs::read(&raw).unwrap();
        assert_eq!(bytes.len(), (w * h) as usize * format.bytes_per_pixel());
        let mut fb = Framebuffer::new(w, h, format, Rotation::Deg0).unwrap();
        let Ok(()) = Overlay::new(&scene).draw(&mut fb);
        assert!(
            bytes == fb.bytes(),
            "{format}: raw bytes differ from the library's frame"
        );
    }
}

/// Runs a bad command line: non-zero exit, the message names `needle`, and
/// no output file appears.
fn refused(args: &[&str], needle: &str, single_line: bool) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("frame.png");
    let raw = dir.path().join("frame.bin");
    let mut all: Vec<&str> = args.to_vec();
    all.extend(["--out", s(&out), "--raw", s(&raw)]);
    let (code, err) = render(&all);
    assert_ne!(code, 0, "{args:?} was accepted");
    assert!(err.contains(needle), "{args:?}: {err}");
    assert!(!err.contains("panicked"), "{args:?}: {err}");
    if single_line {
        assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
    }
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert!(left.is_empty(), "{args:?} left files: {left:?}");
}

#[test]
fn bad_arguments_are_refused_with_one_clear_line_and_no_file() {
    refused(
        &["--hitch-deg", "200", "--steer-deg", "0"],
        "--hitch-deg 200",
        true,
    );
    refused(
        &["--hitch-deg", "nan", "--steer-deg", "0"],
        "--hitch-deg",
        true,
    );
    refused(
        &["--hitch-deg", "0", "--steer-deg", "40"],
        "--steer-deg 40",
        true,
    );
    refused(
        &["--hitch-deg", "0", "--steer-deg", "0", "--speed", "50"],
        "--speed",
        true,
    );
    refused(
        &["--hitch-deg", "0", "--steer-deg", "0", "--width", "100"],
        "--width 100",
        true,
    );
    refused(
        &["--hitch-deg", "0", "--steer-deg", "0", "--rotation", "45"],
        "--rotation 45",
        true,
    );
    refused(
        &[
            "--config",
            "nonexistent.toml",
            "--hitch-deg",
            "0",
            "--steer-deg",
            "0",
        ],
        "nonexistent.toml",
        true,
    );
    // clap's own messages end with a usage hint on further lines.
    refused(
        &[
            "--hitch-deg",
            "0",
            "--steer-deg",
            "0",
            "--pixel-format",
            "rgb555",
        ],
        "rgb555",
        false,
    );
    refused(&["--steer-deg", "0"], "--hitch-deg", false);
    refused(
        &["--hitch-deg", "0", "--hitch-lost", "--steer-deg", "0"],
        "--hitch-lost",
        false,
    );
}

#[test]
fn no_output_or_an_unwritable_one_is_an_error() {
    let (code, err) = render(&["--hitch-deg", "0", "--steer-deg", "0"]);
    assert_ne!(code, 0);
    assert!(err.contains("nothing to write"), "{err}");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("missing-dir/frame.png");
    let (code, err) = render(&["--hitch-deg", "0", "--steer-deg", "0", "--out", s(&out)]);
    assert_ne!(code, 0);
    assert!(err.contains("missing-dir"), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
}

#[test]
fn a_device_that_is_not_a_framebuffer_is_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let raw = dir.path().join("frame.bin");
    let (code, err) = render(&[
        "--hitch-deg",
        "0",
        "--steer-deg",
        "0",
        "--fb",
        "/dev/null",
        "--raw",
        s(&raw),
    ]);
    assert_ne!(code, 0);
    assert!(
        err.contains("/dev/null: FBIOGET_VSCREENINFO failed"),
        "{err}"
    );
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(!raw.exists());
}
