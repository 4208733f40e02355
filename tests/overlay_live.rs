//! The daemon's frame equals `render`'s for the same state: the live path
//! (advisor from the upright start, SceneBuilder, Renderer with its camera
//! kept across frames) against `Scene::from_state` drawn once. The vcan
//! harness checks the same on a real /dev/fb0 with the real daemon.
#![allow(clippy::expect_used, clippy::unwrap_used)]

use embedded_graphics::Drawable;
use std::path::Path;
use trailer_advisor::config::Config;
use trailer_advisor::core::advisor::{CycleInputs, Direction};
use trailer_advisor::overlay::StillState;
use trailer_advisor::overlay::{Framebuffer, Overlay};
use trailer_advisor::sink::renderer::Renderer;

fn config() -> Config {
    Config::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("firmware-config/default.toml"))
        .unwrap()
}

fn still_frame(config: &Config, hitch_deg: f64) -> Vec<u8> {
    let scene = config
        .still_scene(StillState::new(Some(hitch_deg), 0.0, 0.0))
        .unwrap();
    let d = &config.display;
    let mut frame = Framebuffer::new(d.width, d.height, d.pixel_format, d.rotation()).unwrap();
    let Ok(()) = Overlay::new(&scene).draw(&mut frame);
    frame.bytes().to_vec()
}

#[test]
fn live_frames_of_a_standing_rig_equal_render_of_its_state() {
    let config = config();
    let mut pipeline = config.pipeline(None).unwrap();
    pipeline.place_upright();
    let mut builder = config.scene_builder().unwrap();
    let mut renderer = Renderer::offscreen(&config.display).unwrap();
    let hitch_deg: f64 = 12.5;
    let mut last = Vec::new();
    // The first second without a hitch sensor (the view frames the car
    // alone), then 2 s with it, as the daemon sees a sensor come up.
    for i in 0..150 {
        let hitch = (i >= 50).then(|| hitch_deg.to_radians());
        let advisory = pipeline.advisor.cycle(
            i * 20_000_000,
            CycleInputs {
                steering_wheel_rad: Some(0.0),
                speed_abs_mps: Some(0.0),
                direction: Some(Direction::Stopped),
                hitch_angle_rad: hitch,
            },
        );
        builder.observe(&advisory);
        let scene = builder.scene(&advisory, &[]);
        last = renderer.render(&scene).unwrap().bytes().to_vec();
    }
    let still = still_frame(&config, hitch_deg);
    let differing = last.iter().zip(&still).filter(|(a, b)| a != b).count();
    assert_eq!(differing, 0, "{differing} bytes differ");
    // And the comparison can fail: another hitch angle gives another frame.
    let other = still_frame(&config, hitch_deg + 1.0);
    assert!(last.iter().zip(&other).filter(|(a, b)| a != b).count() > 100);

    // After many unchanged frames (which the renderer does not redraw), a
    // changed state is drawn: the hitch moves to 13.5 deg.
    let advisory = pipeline.advisor.cycle(
        150 * 20_000_000,
        CycleInputs {
            steering_wheel_rad: Some(0.0),
            speed_abs_mps: Some(0.0),
            direction: Some(Direction::Stopped),
            hitch_angle_rad: Some((hitch_deg + 1.0).to_radians()),
        },
    );
    builder.observe(&advisory);
    let moved = renderer
        .render(&builder.scene(&advisory, &[]))
        .unwrap()
        .bytes()
        .to_vec();
    // The view keeps its centre (it follows the rig), so compare with the
    // frame before: the trailer moved, so many pixels changed.
    let changed = moved.iter().zip(&last).filter(|(a, b)| a != b).count();
    assert!(changed > 100, "only {changed} bytes changed: not redrawn");
}

/// Every frame of a recorded reversing manoeuvre, painted tile by tile
/// where its fills changed (`overlay::damage`), equals the same scene
/// drawn whole into a fresh frame with the renderer's camera: no tile is
/// left stale, in the device's rotation too.
#[test]
fn frames_painted_where_they_changed_equal_frames_drawn_whole() {
    let mut config = config();
    for rotation in [0u32, 90] {
        config.display.rotation_deg = rotation;
        let mut pipeline = config.pipeline(None).unwrap();
        pipeline.place_upright();
        let mut builder = config.scene_builder().unwrap();
        let mut renderer = Renderer::offscreen(&config.display).unwrap();
        let log =
            std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("drives/park-fig11.log"))
                .unwrap();
        let d = &config.display;
        let mut fresh = Framebuffer::new(d.width, d.height, d.pixel_format, d.rotation()).unwrap();
        let mut compared = 0;
        let mut changed = 0;
        let mut last: Option<Vec<u8>> = None;
        let records: Vec<_> = trailer_advisor::logs::candump::records(&log)
            .map(|r| r.unwrap().timed())
            .collect();
        let mut cycles = 0u64;
        let mut feed = |out: trailer_advisor::core::pipeline::CycleOutput| {
            cycles += 1;
            // Three frames in five cycles, as the daemon draws at 30 fps.
            if cycles % 5 == 1 || cycles % 5 == 3 {
                return;
            }
            builder.observe(&out.advisory);
            let status = trailer_advisor::overlay::status::status_messages(&out);
            let scene = builder.scene(&out.advisory, &status);
            let live = renderer.render(&scene).unwrap().bytes().to_vec();
            let camera = renderer.camera().unwrap();
            let Ok(()) = Overlay::with_camera(&scene, camera).draw(&mut fresh);
            assert!(
                live == fresh.bytes(),
                "rotation {rotation}: frame {compared} differs"
            );
            if last.as_ref().is_some_and(|l| *l != live) {
                changed += 1;
            }
            last = Some(live);
            compared += 1;
        };
        for r in &records {
            pipeline.feed(r, &mut feed);
        }
        // The drive moves: most frames differ from the one before.
        assert!(
            compared > 300 && changed > compared / 2,
            "{compared} frames, {changed} changed"
        );
    }
}
