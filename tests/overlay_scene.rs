//! The scene built from a given state, and the top view's camera: a scale
//! from the rig's size, and a view that follows the rig without letting it
//! leave the panel.

// Helpers outside #[test] functions are test code too: a panic is the report.
#![allow(clippy::unwrap_used)]

use embedded_graphics::prelude::*;
use embedded_graphics::primitives::Rectangle;
use nalgebra::Point2;
use std::path::Path;
use trailer_advisor::config::Config;
use trailer_advisor::core::warning::WarningLevel;
use trailer_advisor::overlay::StillState;
use trailer_advisor::overlay::layout::{RIG_FILL, world_extent};
use trailer_advisor::overlay::scene::{Direction, RigPose};
use trailer_advisor::overlay::{Layout, Scene, TopViewCamera};

fn config(name: &str) -> Config {
    Config::load(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("firmware-config")
            .join(name),
    )
    .unwrap()
}

#[test]
fn from_state_fills_readouts_hint_and_warning() {
    let scene = config("default.toml")
        .still_scene(StillState::new(Some(20.0), 5.0, -1.0))
        .unwrap();
    let r = scene.readouts;
    assert_eq!(r.hitch_angle_deg, Some(20.0));
    assert_eq!(r.road_wheel_deg, Some(5.0));
    // Steering table [0,0],[90,6]: 5 degrees of road wheel is 75 of wheel.
    let wheel = r.steering_wheel_deg.unwrap();
    assert!((wheel - 75.0).abs() < 1e-9, "{wheel}");
    assert_eq!(
        (r.speed_mps, r.direction),
        (Some(1.0), Some(Direction::Reverse))
    );
    assert!(scene.prediction.is_some());
    assert_eq!(scene.warning, WarningLevel::None);
    let hint = scene.steering_hint.unwrap();
    // Backing straight needs delta_f = atan(L/L_H tan 20deg) = 44 deg, past
    // the 33 deg lock: full lock, which the table puts at
    // 450 + (33 - 31.8) / (33.5 - 31.8) * 30 = 471.2 deg of wheel.
    assert!(hint.straight_back_at_lock);
    let lock = hint.straight_back_wheel_deg.unwrap();
    assert!((lock - 471.176).abs() < 1e-2, "{lock}");
    assert!(!hint.pull_forward);
    // Trailer yaw = vehicle yaw - hitch angle, the vehicle pointing up.
    let pose = scene.pose.unwrap();
    let t = pose.trailer_yaw_rad.unwrap();
    assert!((pose.vehicle_yaw_rad - t - 20f64.to_radians()).abs() < 1e-12);

    let lost = config("default.toml")
        .still_scene(StillState::new(None, 5.0, 0.0))
        .unwrap();
    assert!(lost.prediction.is_none() && lost.steering_hint.is_none());
    assert_eq!(lost.warning, WarningLevel::Unavailable);
    assert_eq!(lost.readouts.direction, Some(Direction::Stopped));
    assert_eq!(lost.pose.unwrap().trailer_yaw_rad, None);
}

fn inside(camera: &TopViewCamera, scene: &Scene, panel: &Rectangle) -> bool {
    world_extent(scene).iter().all(|&p| {
        let s = camera.to_screen(p, panel);
        let x0 = f64::from(panel.top_left.x);
        let y0 = f64::from(panel.top_left.y);
        s.x >= x0
            && s.y >= y0
            && s.x <= x0 + f64::from(panel.size.width)
            && s.y <= y0 + f64::from(panel.size.height)
    })
}

#[test]
fn scale_fits_the_rig_whatever_its_size() {
    let panel = Layout::for_size(Size::new(800, 480)).top_view;
    for (name, hitch) in [("default.toml", 20.0), ("semi-tractor.toml", 40.0)] {
        let c = config(name);
        let scene = c
            .still_scene(StillState::new(Some(hitch), 0.0, -1.0))
            .unwrap();
        let camera = TopViewCamera::fit(&scene, &panel);
        // Front bumper to trailer rear plus the predicted path.
        let length = c.vehicle.front_overhang_m
            + c.vehicle.wheelbase_m
            + c.vehicle.hitch_offset_m
            + c.trailer.body_rear_m
            + c.prediction.path_length_m;
        let short = f64::from(panel.size.height);
        assert!(
            (camera.px_per_m * length - RIG_FILL * short).abs() < 1e-6,
            "{name}"
        );
        assert!(inside(&camera, &scene, &panel), "{name}");
    }
}

#[test]
fn camera_holds_still_while_the_rig_moves_inside_and_recentres_near_an_edge() {
    let panel = Layout::for_size(Size::new(800, 480)).top_view;
    let mut scene = config("default.toml")
        .still_scene(StillState::new(Some(10.0), 3.0, -1.0))
        .unwrap();
    let mut camera = TopViewCamera::fit(&scene, &panel);
    let start = camera;
    // Reversing down the screen 0.5 m at a time.
    let mut recentred_at = None;
    for step in 1..=40 {
        let y = -0.5 * f64::from(step);
        scene.pose = Some(RigPose {
            rear_axle: Point2::new(0.0, y),
            ..scene.pose.unwrap()
        });
        let moved = camera.follow(&scene, &panel);
        assert!(
            inside(&camera, &scene, &panel),
            "step {step}: rig left the panel"
        );
        if moved {
            recentred_at.get_or_insert(step);
        } else if recentred_at.is_none() {
            assert_eq!(camera, start, "step {step}: moved without recentring");
        }
    }
    // The panel is about 15 m tall at this scale: a few metres of margin
    // first, then it follows.
    let first = recentred_at.unwrap();
    assert!((2..=12).contains(&first), "first recentre at step {first}");
}
