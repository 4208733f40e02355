//! `render --learn-state` and `--sensor-fault` through the binary: each
//! tracker state the overlay goldens hold (tests/golden/learn_*.png,
//! learning_off.png, sensor_fault.png) is drawn pixel for pixel as the
//! golden; the other faults as the library draws the same status, with
//! the reason their flags give (written out here); and flags that do not
//! fit together are refused in one line, with no file written.
#![allow(clippy::unwrap_used)]

use embedded_graphics::Drawable;
use std::path::{Path, PathBuf};
use std::process::Command;
use trailer_advisor::config::Config;
use trailer_advisor::core::learn::LearnState;
use trailer_advisor::core::monitor::SensorFault;
use trailer_advisor::overlay::{
    Framebuffer, Overlay, PixelFormat, Rotation, StillState, StillTrailer,
};

fn manifest(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// `render ARGS --out OUT` from the project folder: exit code and stderr.
fn render(args: &[&str], out: &Path) -> (i32, String) {
    let output = Command::new(env!("CARGO_BIN_EXE_trailer-advisor"))
        .arg("render")
        .args(args)
        .arg("--out")
        .arg(out)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    (
        output.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&output.stderr).into_owned(),
    )
}

fn decode_png(path: &Path) -> (u32, u32, Vec<u8>) {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut reader = ::png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf)
}

/// The golden tests' state: hitch 20° L, steer 5° L, reversing 1 m/s.
const HITCH20: [&str; 4] = ["--hitch-deg", "20", "--steer-deg", "5"];

/// The default config with `[learning] enabled = false`, in `dir`.
fn learning_off_config(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(manifest("firmware-config/default.toml")).unwrap();
    let dbc = manifest("dbc/reference.dbc");
    let text = text.replace(
        "dbc = \"../dbc/reference.dbc\"",
        &format!("dbc = {:?}", dbc.display().to_string()),
    );
    assert!(!text.contains("[learning]"));
    let path = dir.join("learning-off.toml");
    std::fs::write(&path, format!("{text}\n[learning]\nenabled = false\n")).unwrap();
    path
}

#[test]
fn each_learning_state_is_its_golden_frame() {
    let dir = tempfile::tempdir().unwrap();
    let off = learning_off_config(dir.path());
    let learning = [
        "--learn-state",
        "learning",
        "--learned-length",
        "2.6",
        "--length-sigma",
        "0.08",
        "--offset-sigma-deg",
        "0.15",
    ];
    let cases: Vec<(&str, Vec<&str>)> = vec![
        ("learn_prior", vec!["--learn-state", "prior"]),
        ("learn_learning", learning.to_vec()),
        (
            "learn_learned",
            vec![
                "--learn-state",
                "learned",
                "--learned-length",
                "2.52",
                "--length-sigma",
                "0.03",
                "--offset-sigma-deg",
                "0.08",
            ],
        ),
        (
            "learn_differs",
            vec![
                "--learn-state",
                "differs",
                "--learned-length",
                "3.1",
                "--length-sigma",
                "0.04",
                "--offset-sigma-deg",
                "0.08",
            ],
        ),
        (
            "learning_off",
            [&["--config", off.to_str().unwrap()][..], &learning[..]].concat(),
        ),
        (
            "sensor_fault",
            [
                &learning[..],
                &["--sensor-fault", "stuck", "--fault-deg", "12"][..],
            ]
            .concat(),
        ),
    ];
    for (golden, flags) in cases {
        let out = dir.path().join(format!("{golden}.png"));
        let args = [&HITCH20[..], &flags[..]].concat();
        let (code, err) = render(&args, &out);
        assert_eq!(code, 0, "render {}: {err}", args.join(" "));
        let (w, h, rendered) = decode_png(&out);
        let (gw, gh, expected) = decode_png(&manifest(&format!("tests/golden/{golden}.png")));
        assert_eq!((w, h), (gw, gh), "{golden}");
        let differing = rendered
            .chunks_exact(3)
            .zip(expected.chunks_exact(3))
            .filter(|(a, b)| a != b)
            .count();
        assert_eq!(
            differing,
            0,
            "render {} differs from tests/golden/{golden}.png in {differing} pixels",
            args.join(" ")
        );
    }
}

/// The frame the library draws of the hitch20 state with `fault`, the
/// tracker back at the prior (as it is after a fault), and its status line.
fn library_fault_frame(fault: SensorFault) -> (Vec<u8>, Vec<String>) {
    let config = Config::load(&manifest("firmware-config/default.toml")).unwrap();
    let learn = config.trailer_params().learn;
    let scene = config
        .still_scene(
            StillState::new(Some(20.0), 5.0, -1.0).with_trailer(StillTrailer {
                state: LearnState::Prior,
                trailer_length_m: None,
                length_sigma_m: learn.length_sigma_share * learn.trailer_length_m,
                sensor_offset_sigma_rad: learn.sensor_offset_sigma_rad,
                learning: true,
                fault: Some(fault),
            }),
        )
        .unwrap();
    let mut fb = Framebuffer::new(800, 480, PixelFormat::Rgb565, Rotation::Deg0).unwrap();
    let Ok(()) = Overlay::new(&scene).draw(&mut fb);
    (fb.to_rgb8(), scene.status)
}

/// The other faults, each without --learn-state (the prior): the frame the
/// library draws for the fault the flags describe, whose reason is the one
/// written here.
#[test]
fn each_sensor_fault_is_the_librarys_frame_with_its_reason() {
    let dir = tempfile::tempdir().unwrap();
    let cases: [(&[&str], SensorFault, &str); 5] = [
        (
            &["stuck", "--fault-deg", "7"],
            SensorFault::Stuck {
                expected_rad: 7f64.to_radians(),
            },
            "HITCH SENSOR STUCK (should have moved 7°)",
        ),
        (
            &["bias-step", "--fault-deg", "-3"],
            SensorFault::BiasStep {
                step_rad: (-3f64).to_radians(),
            },
            "HITCH SENSOR JUMPED -3.0°",
        ),
        (
            &["wrong-sign"],
            SensorFault::WrongSign,
            "HITCH SENSOR SIGN WRONG",
        ),
        (
            &["wrong-scale", "--fault-scale", "1.5"],
            SensorFault::WrongScale { scale: 1.5 },
            "HITCH SENSOR SCALE x1.50? CHECK HITCH",
        ),
        (
            &["off-equilibrium", "--fault-deg", "6.4"],
            SensorFault::OffEquilibrium {
                expected_rad: 6.4f64.to_radians(),
                measured_rad: 20f64.to_radians(),
            },
            "HITCH SENSOR READS 20.0°, EXPECTED 6.4°",
        ),
    ];
    for (flags, fault, reason) in cases {
        let out = dir.path().join("fault.png");
        let args = [&HITCH20[..], &["--sensor-fault"], flags].concat();
        let (code, err) = render(&args, &out);
        assert_eq!(code, 0, "render {}: {err}", args.join(" "));
        let (expected, status) = library_fault_frame(fault);
        assert_eq!(status, [reason], "{}", args.join(" "));
        let (_, _, rendered) = decode_png(&out);
        assert!(
            rendered == expected,
            "render {} differs from the library's frame",
            args.join(" ")
        );
    }
}

/// Flags that do not fit together: exit 2, one `error:` line saying what
/// is wrong, and no file.
#[test]
fn incoherent_learning_flags_are_refused_in_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let cases: [(&[&str], &str); 14] = [
        (
            &["--learned-length", "2.6"],
            "--learned-length needs --learn-state learning, learned or differs",
        ),
        (
            &["--learn-state", "prior", "--length-sigma", "0.1"],
            "--length-sigma with --learn-state prior: the prior is the config's trailer",
        ),
        (
            &["--learn-state", "learning", "--learned-length", "2.6"],
            "--learn-state learning needs --length-sigma",
        ),
        (
            &[
                "--learn-state",
                "learning",
                "--learned-length",
                "2.6",
                "--length-sigma",
                "0.08",
            ],
            "--learn-state learning needs --offset-sigma-deg",
        ),
        (
            &["--learn-state", "learned", "--length-sigma", "0.03"],
            "--learn-state learned needs --learned-length",
        ),
        (
            &[
                "--learn-state",
                "learned",
                "--learned-length",
                "2.6",
                "--length-sigma",
                "0.2",
            ],
            "--length-sigma 0.2 with --learn-state learned: a length counts as learned once its \
             σ is at most 1.5 % of it (0.039 m); give --learn-state learning",
        ),
        (
            &[
                "--learn-state",
                "learned",
                "--learned-length",
                "3.1",
                "--length-sigma",
                "0.04",
            ],
            "--learned-length 3.1 with --learn-state learned: 24 % off the config's \
             trailer.length_m = 2.5, which the tracker reports as differs (more than 5 %)",
        ),
        (
            &[
                "--learn-state",
                "differs",
                "--learned-length",
                "3.1",
                "--length-sigma",
                "0.04",
                "--offset-sigma-deg",
                "0.5",
            ],
            "--offset-sigma-deg 0.5: expected a number in 0.001..=0.1 deg (--learn-state \
             differs: pinned, at most the 0.1° learned needs)",
        ),
        (
            &[
                "--learn-state",
                "learning",
                "--learned-length",
                "30",
                "--length-sigma",
                "0.08",
                "--offset-sigma-deg",
                "0.15",
            ],
            "--learned-length 30: expected a number in 0.5..=20 m",
        ),
        (&["--fault-deg", "3"], "--fault-deg needs --sensor-fault"),
        (
            &["--sensor-fault", "stuck"],
            "--sensor-fault stuck needs --fault-deg (how far it should have moved)",
        ),
        (
            &["--sensor-fault", "wrong-sign", "--fault-deg", "3"],
            "--fault-deg with --sensor-fault wrong-sign: it quotes no angle",
        ),
        (
            &[
                "--sensor-fault",
                "bias-step",
                "--fault-deg",
                "3",
                "--fault-scale",
                "2",
            ],
            "--fault-scale with --sensor-fault bias-step: only wrong-scale has a scale",
        ),
        (
            &["--sensor-fault", "wrong-scale"],
            "--sensor-fault wrong-scale needs --fault-scale (the scale it reports)",
        ),
    ];
    for (flags, message) in cases {
        let out = dir.path().join("refused.png");
        let args = [&HITCH20[..], flags].concat();
        let (code, err) = render(&args, &out);
        assert_eq!(code, 2, "render {}: {err}", args.join(" "));
        assert_eq!(err.lines().count(), 1, "render {}: {err}", args.join(" "));
        assert!(
            err.starts_with(&format!("error: {message}")),
            "render {}:\n{err}expected error: {message}",
            args.join(" ")
        );
        assert!(
            !out.exists(),
            "render {} wrote {}",
            args.join(" "),
            out.display()
        );
    }
    // A fault needs a reading.
    let out = dir.path().join("lost.png");
    let (code, err) = render(
        &[
            "--hitch-lost",
            "--steer-deg",
            "5",
            "--sensor-fault",
            "wrong-sign",
        ],
        &out,
    );
    assert_eq!(code, 2, "{err}");
    assert_eq!(
        err.trim_end(),
        "error: --sensor-fault with --hitch-lost: a fault is found on a reading; give --hitch-deg"
    );
    assert!(!out.exists());
}
