//! Whole overlay frames against golden PNGs in `tests/golden/`, which a
//! person has looked at (the README of that folder says what each shows).
//!
//! The comparison is exact: the frame's pixels, decoded from the device
//! bytes of its format, must equal the golden PNG's pixels byte for byte.
//! `UPDATE_GOLDEN=1 cargo test --release --test overlay_golden` rewrites
//! them (on a workstation only: with `CI` set the tests refuse, as does
//! `scripts/test`, since a rewrite passes whatever is drawn); a failing
//! comparison writes the actual frame to `target/tmp/golden/NAME.actual.png`
//! for inspection.

// Helpers outside #[test] functions are test code too: a panic is the report.
#![allow(clippy::unwrap_used)]

use embedded_graphics::Drawable;
use nalgebra::Point2;
use std::path::{Path, PathBuf};
use trailer_advisor::config::Config;
use trailer_advisor::core::learn::LearnState;
use trailer_advisor::core::model::{Controls, RigState};
use trailer_advisor::core::monitor::SensorFault;
use trailer_advisor::core::predict::PredictionInput;
use trailer_advisor::core::warning::warning_level;
use trailer_advisor::overlay::scene::{Direction, RigPose};
use trailer_advisor::overlay::{LearnMark, StillState, StillTrailer};
use trailer_advisor::{
    overlay::Framebuffer, overlay::Overlay, overlay::PixelFormat, overlay::Rotation,
    overlay::Scene, sink::png,
};

fn manifest() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn config(name: &str) -> Config {
    Config::load(&manifest().join("firmware-config").join(name)).unwrap()
}

fn decode_png(path: &Path) -> (u32, u32, Vec<u8>) {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let decoder = ::png::Decoder::new(std::io::BufReader::new(file));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, ::png::ColorType::Rgb, "{}", path.display());
    assert_eq!(info.bit_depth, ::png::BitDepth::Eight, "{}", path.display());
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf)
}

fn frame(scene: &Scene, w: u32, h: u32, format: PixelFormat, rotation: Rotation) -> Framebuffer {
    let mut fb = Framebuffer::new(w, h, format, rotation).unwrap();
    let Ok(()) = Overlay::new(scene).draw(&mut fb);
    fb
}

/// Set to 1, makes `check_golden` rewrite the goldens instead of comparing.
const UPDATE_VAR: &str = "UPDATE_GOLDEN";

/// Whether to rewrite the goldens; panics when asked to under CI, where a
/// rewrite would make every comparison pass.
fn updating_goldens() -> bool {
    let Some(value) = std::env::var_os(UPDATE_VAR) else {
        return false;
    };
    assert!(
        std::env::var_os("CI").is_none(),
        "{UPDATE_VAR}={value:?} while CI is set: CI compares the golden frames, \
         it never rewrites them; unset {UPDATE_VAR}"
    );
    value == "1"
}

/// Compares the frame with `tests/golden/NAME.png`, or rewrites it.
fn check_golden(name: &str, fb: &Framebuffer) {
    let golden = manifest().join("tests/golden").join(format!("{name}.png"));
    if updating_goldens() {
        png::save(fb, &golden).unwrap();
        return;
    }
    let actual = fb.to_rgb8();
    let (w, h, expected) = decode_png(&golden);
    let same_size = (w, h) == (fb.width(), fb.height());
    if same_size && actual == expected {
        return;
    }
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("golden");
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join(format!("{name}.actual.png"));
    png::save(fb, &out).unwrap();
    let differing = if same_size {
        actual
            .chunks_exact(3)
            .zip(expected.chunks_exact(3))
            .filter(|(a, b)| a != b)
            .count()
    } else {
        usize::MAX
    };
    panic!(
        "{name}: frame differs from {} ({differing} pixels, size {}x{} vs {w}x{h}); actual frame in {}",
        golden.display(),
        fb.width(),
        fb.height(),
        out.display()
    );
}

fn hitch20() -> Scene {
    config("default.toml")
        .still_scene(StillState::new(Some(20.0), 5.0, -1.0))
        .unwrap()
}

#[test]
fn straight() {
    let scene = config("default.toml")
        .still_scene(StillState::new(Some(0.0), 0.0, -1.0))
        .unwrap();
    check_golden(
        "straight",
        &frame(&scene, 800, 480, PixelFormat::Rgb565, Rotation::Deg0),
    );
}

#[test]
fn hitch_20_degrees() {
    check_golden(
        "hitch20",
        &frame(&hitch20(), 800, 480, PixelFormat::Rgb565, Rotation::Deg0),
    );
}

#[test]
fn near_jackknife() {
    let scene = config("default.toml")
        .still_scene(StillState::new(Some(44.0), 10.0, -1.0))
        .unwrap();
    assert_eq!(
        scene.warning,
        trailer_advisor::core::warning::WarningLevel::JackknifeImminent
    );
    check_golden(
        "near_jackknife",
        &frame(&scene, 800, 480, PixelFormat::Rgb565, Rotation::Deg0),
    );
}

#[test]
fn sensor_lost() {
    let mut scene = config("default.toml")
        .still_scene(StillState::new(None, 5.0, -0.5))
        .unwrap();
    scene.status.push("HITCH SENSOR LOST".into());
    assert!(scene.prediction.is_none());
    check_golden(
        "sensor_lost",
        &frame(&scene, 800, 480, PixelFormat::Rgb565, Rotation::Deg0),
    );
}

#[test]
fn semi_tractor() {
    let scene = config("semi-tractor.toml")
        .still_scene(StillState::new(Some(25.0), -10.0, -1.0))
        .unwrap();
    check_golden(
        "semi_tractor",
        &frame(&scene, 800, 480, PixelFormat::Rgb565, Rotation::Deg0),
    );
}

#[test]
fn degraded_inputs() {
    // A valid hitch angle but no wheel speed and bad steering CRCs: the
    // prediction runs at the nominal preview speed, the speed reads "--".
    let mut scene = config("default.toml")
        .still_scene(StillState::new(Some(-12.0), -4.0, 0.0))
        .unwrap();
    scene.readouts.speed_mps = None;
    scene.readouts.direction = None;
    scene.status = vec!["NO WHEEL SPEED".into(), "CRC ERRORS: STEERING".into()];
    check_golden(
        "degraded",
        &frame(&scene, 800, 480, PixelFormat::Rgb565, Rotation::Deg0),
    );
}

#[test]
fn hitch_on_axle() {
    let mut config = config("default.toml");
    config.vehicle.hitch_offset_m = 0.0;
    config.validate().unwrap();
    let scene = config
        .still_scene(StillState::new(Some(15.0), 5.0, -1.0))
        .unwrap();
    check_golden(
        "hitch_on_axle",
        &frame(&scene, 800, 480, PixelFormat::Rgb565, Rotation::Deg0),
    );
}

/// A drive in the world frame: forward in a left curve, then reversing with
/// a little left steering (the 1.5 m trailer diverges quickly in reverse),
/// the trailer's trail behind it and a parking slot beyond it.
fn parking_scene() -> Scene {
    let config = config("car-short-trailer.toml");
    let geometry = config.geometry();
    let mut state = RigState::new(Point2::new(0.0, 0.0), 0.0, 0.0);
    let mut trail = Vec::new();
    // (seconds, speed m/s, road-wheel degrees), as the paper's user inputs.
    let segments = [(6.0, 1.0, 10.0), (1.5, 1.0, 0.0), (2.0, -1.0, 3.0)];
    for (seconds, speed_mps, steer_deg) in segments {
        let inputs = Controls {
            speed_mps,
            road_wheel_angle_rad: f64::to_radians(steer_deg),
        };
        for _ in 0..(seconds * 10.0) as usize {
            trail.push(geometry.key_points(&state).trailer_axle);
            state = geometry.integrate(state, inputs, 0.1, 0.01, |_, _| {});
        }
    }
    trail.push(geometry.key_points(&state).trailer_axle);
    let steer = 3f64.to_radians();
    let hitch = state.hitch_angle_rad();
    let mut scene = config
        .still_scene(StillState::new(
            Some(hitch.to_degrees()),
            steer.to_degrees(),
            -1.0,
        ))
        .unwrap();
    scene.pose = Some(RigPose {
        rear_axle: state.rear_axle(),
        vehicle_yaw_rad: state.vehicle_yaw_rad(),
        trailer_yaw_rad: Some(state.trailer_yaw_rad()),
    });
    scene.trail = trail;
    // A 2.6 m x 4 m slot from 2 m behind the trailer axle, turned
    // 10 degrees from the trailer's heading.
    let axle = geometry.key_points(&state).trailer_axle;
    let e = trailer_advisor::core::model::heading_unit(state.trailer_yaw_rad() + 0.17);
    let n = nalgebra::Vector2::new(-e.y, e.x);
    let near = axle - e * 2.0;
    let far = near - e * 4.0;
    scene.parking_slot = Some([near + n * 1.3, near - n * 1.3, far - n * 1.3, far + n * 1.3]);
    // Consistency with the advisory the daemon would compute.
    let p = config.predictor().predict(&PredictionInput {
        hitch_angle_rad: hitch,
        road_wheel_angle_rad: steer,
        speed_mps: -1.0,
        requested_virtual_steer_rad: None,
    });
    assert_eq!(
        scene.warning,
        warning_level(&p, hitch, -1.0, &config.warning_thresholds())
    );
    assert_eq!(scene.readouts.direction, Some(Direction::Reverse));
    scene
}

#[test]
fn parking_with_trail_and_slot() {
    check_golden(
        "parking",
        &frame(
            &parking_scene(),
            800,
            480,
            PixelFormat::Rgb565,
            Rotation::Deg0,
        ),
    );
}

#[test]
fn each_pixel_format() {
    for format in [
        PixelFormat::Xrgb8888,
        PixelFormat::Rgb888,
        PixelFormat::Bgr565,
    ] {
        let fb = frame(&hitch20(), 800, 480, format, Rotation::Deg0);
        assert_eq!(fb.bytes().len(), 800 * 480 * format.bytes_per_pixel());
        check_golden(&format!("format_{format}"), &fb);
    }
}

#[test]
fn rotated_portrait_and_large_panels() {
    check_golden(
        "rotation_90",
        &frame(&hitch20(), 800, 480, PixelFormat::Rgb565, Rotation::Deg90),
    );
    check_golden(
        "size_1280x720",
        &frame(&hitch20(), 1280, 720, PixelFormat::Xrgb8888, Rotation::Deg0),
    );
}

#[test]
fn xrgb8888_and_rgb888_hold_the_same_picture_and_565_is_its_quantisation() {
    let scene = hitch20();
    let full = frame(&scene, 800, 480, PixelFormat::Xrgb8888, Rotation::Deg0).to_rgb8();
    let packed = frame(&scene, 800, 480, PixelFormat::Rgb888, Rotation::Deg0).to_rgb8();
    assert_eq!(full, packed);
    let low = frame(&scene, 800, 480, PixelFormat::Rgb565, Rotation::Deg0).to_rgb8();
    for (a, b) in full.chunks_exact(3).zip(low.chunks_exact(3)) {
        let q = PixelFormat::Rgb565
            .quantize(embedded_graphics::pixelcolor::Rgb888::new(a[0], a[1], a[2]));
        use embedded_graphics::prelude::RgbColor;
        assert_eq!([q.r(), q.g(), q.b()], [b[0], b[1], b[2]]);
    }
}

/// The `hitch20` state with a tracker's status, as the pipeline attaches
/// it: the trailer's learning state, the estimate's length and its
/// uncertainties.
fn learning_scene(trailer: StillTrailer) -> Scene {
    config("default.toml")
        .still_scene(StillState::new(Some(20.0), 5.0, -1.0).with_trailer(trailer))
        .unwrap()
}

fn trailer(
    state: LearnState,
    length_m: Option<f64>,
    sigma_m: f64,
    offset_sigma_deg: f64,
) -> StillTrailer {
    StillTrailer {
        state,
        trailer_length_m: length_m,
        length_sigma_m: sigma_m,
        sensor_offset_sigma_rad: offset_sigma_deg.to_radians(),
        learning: true,
        fault: None,
    }
}

#[test]
fn learn_prior() {
    // The default rig's prior: 2.5 m known to 30 % (0.75 m), the sensor's
    // zero to 3°: the band spans 1.0 m to 4.0 m trailers.
    let scene = learning_scene(trailer(LearnState::Prior, None, 0.75, 3.0));
    assert_eq!(scene.learn_mark, Some(LearnMark::Prior));
    check_golden(
        "learn_prior",
        &frame(&scene, 800, 480, PixelFormat::Rgb565, Rotation::Deg0),
    );
}

#[test]
fn learn_learning() {
    // σ 0.08 m, from the prior's 0.75 m towards 1.5 % of the estimate's
    // 2.6 m (0.039 m): in information (1/σ²)
    // (156.25 - 1.78) / (657.46 - 1.78) = 23.6 %; the offset at 0.15°,
    // from 3° towards 0.1°: (44.44 - 0.11) / (100 - 0.11) = 44 %. The
    // smaller is shown.
    let scene = learning_scene(trailer(LearnState::Learning, Some(2.6), 0.08, 0.15));
    assert_eq!(scene.learn_mark, Some(LearnMark::Learning { percent: 23 }));
    check_golden(
        "learn_learning",
        &frame(&scene, 800, 480, PixelFormat::Rgb565, Rotation::Deg0),
    );
}

#[test]
fn learn_learned() {
    let scene = learning_scene(trailer(LearnState::Learned, Some(2.52), 0.03, 0.08));
    assert_eq!(scene.learn_mark, Some(LearnMark::Learned));
    check_golden(
        "learn_learned",
        &frame(&scene, 800, 480, PixelFormat::Rgb565, Rotation::Deg0),
    );
}

#[test]
fn learn_differs_from_profile() {
    // Learned 3.1 m against the profile's 2.5 m: the advice is predicted
    // with 3.1 m, and the driver is told to check the trailer.
    let scene = learning_scene(trailer(
        LearnState::DiffersFromProfile,
        Some(3.1),
        0.04,
        0.08,
    ));
    assert_eq!(scene.learn_mark, Some(LearnMark::CheckTrailer));
    check_golden(
        "learn_differs",
        &frame(&scene, 800, 480, PixelFormat::Rgb565, Rotation::Deg0),
    );
}

#[test]
fn learning_off() {
    let mut t = trailer(LearnState::Learning, Some(2.6), 0.08, 0.15);
    t.learning = false;
    let scene = learning_scene(t);
    assert_eq!(scene.learn_mark, Some(LearnMark::Off));
    check_golden(
        "learning_off",
        &frame(&scene, 800, 480, PixelFormat::Rgb565, Rotation::Deg0),
    );
}

#[test]
fn sensor_fault_withdraws_the_advice() {
    let mut t = trailer(LearnState::Learning, Some(2.6), 0.08, 0.15);
    t.fault = Some(SensorFault::Stuck {
        expected_rad: 12f64.to_radians(),
    });
    let scene = learning_scene(t);
    assert!(scene.prediction.is_none());
    assert!(scene.band.is_none());
    assert_eq!(
        scene.warning,
        trailer_advisor::core::warning::WarningLevel::Unavailable
    );
    assert_eq!(scene.status, ["HITCH SENSOR STUCK (should have moved 12°)"]);
    check_golden(
        "sensor_fault",
        &frame(&scene, 800, 480, PixelFormat::Rgb565, Rotation::Deg0),
    );
}
