//! The uncertainty band in pixels, against positions worked out here from
//! the rig's dimensions and the layout's scale, not from the band's code.

// Helpers outside #[test] functions are test code too: a panic is the report.
#![allow(clippy::unwrap_used)]

use embedded_graphics::Drawable;
use embedded_graphics::prelude::{RgbColor, Size};
use nalgebra::Point2;
use std::path::PathBuf;
use trailer_advisor::config::Config;
use trailer_advisor::core::learn::LearnState;
use trailer_advisor::overlay::{
    Framebuffer, Layout, Overlay, PixelFormat, Rotation, Scene, StillState, StillTrailer,
    TopViewCamera, palette,
};

fn config() -> Config {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("firmware-config/default.toml");
    Config::load(&path).unwrap()
}

fn learned(sigma_m: f64) -> StillTrailer {
    StillTrailer {
        state: LearnState::Learned,
        trailer_length_m: None,
        length_sigma_m: sigma_m,
        sensor_offset_sigma_rad: 0.05f64.to_radians(),
        learning: true,
        fault: None,
    }
}

fn draw(scene: &Scene) -> Framebuffer {
    let mut fb = Framebuffer::new(800, 480, PixelFormat::Xrgb8888, Rotation::Deg0).unwrap();
    let Ok(()) = Overlay::new(scene).draw(&mut fb);
    fb
}

fn pixel(fb: &Framebuffer, x: i32, y: i32) -> [u8; 3] {
    let rgb = fb.to_rgb8();
    let i = (y as usize * 800 + x as usize) * 3;
    [rgb[i], rgb[i + 1], rgb[i + 2]]
}

fn is(c: [u8; 3], color: embedded_graphics::pixelcolor::Rgb888) -> bool {
    c == [color.r(), color.g(), color.b()]
}

/// Straight back: every trailer length follows the trailer's axis, so the
/// band lies on it, and its long edge's path ends 2σ beyond the nominal
/// path's end (the axle of a trailer 2σ longer sits 2σ further back and
/// travels as far). The nominal path ends 4 m (`path_length_m`) behind
/// the axle, which is `L_H + L_T` = 1.05 + 2.5 m behind the rear axle.
#[test]
fn straight_back_the_long_edge_ends_two_sigma_beyond_the_path() {
    let c = config();
    let sigma = 0.25;
    let scene = c
        .still_scene(StillState::new(Some(0.0), 0.0, -1.0).with_trailer(learned(sigma)))
        .unwrap();
    let band = scene.band.as_ref().unwrap();
    assert!((band.long_length_m - (2.5 + 2.0 * sigma)).abs() < 1e-9);
    assert!((band.short_length_m - (2.5 - 2.0 * sigma)).abs() < 1e-9);
    let layout = Layout::for_size(Size::new(800, 480));
    let camera = TopViewCamera::fit(&scene, &layout.top_view);
    let end = camera.to_screen(Point2::new(0.0, -(1.05 + 2.5 + 4.0)), &layout.top_view);
    let fb = draw(&scene);
    let x = end.x.round() as i32;
    // The lowest band-edge pixel in the axis' columns.
    let lowest = (end.y as i32..end.y as i32 + 60)
        .filter(|&y| (x - 1..=x + 1).any(|x| is(pixel(&fb, x, y), palette::BAND_EDGE)))
        .max()
        .unwrap();
    let expected = 2.0 * sigma * camera.px_per_m;
    let measured = f64::from(lowest) - end.y;
    assert!(
        (measured - expected).abs() <= 1.5,
        "band ends {measured:.1} px beyond the path, expected 2σ = {expected:.1} px"
    );
    // And nothing of the band beyond.
    for y in lowest + 1..lowest + 20 {
        assert!(!is(pixel(&fb, x, y), palette::BAND_EDGE), "band at row {y}");
    }
}

/// Turning: the band's width between its edges' ends is the distance the
/// two trailers' axles end apart, and it grows with σ.
#[test]
fn the_band_is_wider_the_less_is_known() {
    let c = config();
    let hatched = |sigma: f64| {
        let scene = c
            .still_scene(StillState::new(Some(20.0), 5.0, -1.0).with_trailer(learned(sigma)))
            .unwrap();
        let fb = draw(&scene);
        let rgb = fb.to_rgb8();
        rgb.chunks_exact(3)
            .filter(|p| is([p[0], p[1], p[2]], palette::BAND_HATCH))
            .count()
    };
    let (thin, mid, wide) = (hatched(0.03), hatched(0.15), hatched(0.75));
    assert!(thin < mid && mid < wide, "{thin} {mid} {wide}");
    // 0.03 m either side is about a pixel at this scale: under the
    // nominal path's 3 px line, nearly nothing shows.
    assert!(thin < 40, "{thin}");
}

/// No tracker status, no band and no mark: the frame is the one drawn
/// before there was a tracker (the goldens hold it byte for byte).
#[test]
fn without_a_tracker_status_nothing_is_added() {
    let scene = config()
        .still_scene(StillState::new(Some(20.0), 5.0, -1.0))
        .unwrap();
    assert!(scene.band.is_none());
    assert!(scene.learn_mark.is_none());
}
