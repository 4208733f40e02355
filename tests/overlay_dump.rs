//! PNG dumps: which frames the schedule picks, the dumper thread writing
//! whole PNGs atomically, and the directory kept within its count and size.

// Helpers outside #[test] functions are test code too: a panic is the report.
#![allow(clippy::unwrap_used)]

use embedded_graphics::Drawable;
use std::path::Path;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};
use trailer_advisor::config::Config;
use trailer_advisor::core::warning::WarningLevel;
use trailer_advisor::overlay::StillState;
use trailer_advisor::overlay::{Framebuffer, Overlay, PixelFormat, Rotation};
use trailer_advisor::sink::dump::{DumpReason, DumpSchedule, DumpStore, Dumper};

#[test]
fn schedule_picks_requested_periodic_and_warning_change_frames() {
    let mut s = DumpSchedule::new(3, true);
    let trigger = s.trigger();
    use WarningLevel::{Caution, None as Clear};
    let mut picked = Vec::new();
    for (frame, level) in [
        (0, Clear),
        (1, Clear),
        (2, Clear),
        (3, Clear),
        (4, Caution),
        (5, Caution),
        (6, Caution),
        (7, Caution),
    ] {
        if frame == 5 {
            trigger.request();
        }
        picked.push(s.due(frame, level));
    }
    use DumpReason::*;
    assert_eq!(
        picked,
        [
            Some(Periodic),
            None,
            None,
            Some(Periodic),
            Some(WarningChange),
            Some(Requested),
            Some(Periodic),
            None
        ]
    );
    // Everything off: only requests.
    let mut off = DumpSchedule::new(0, false);
    assert_eq!(off.due(0, Clear), None);
    assert_eq!(off.due(1, Caution), None);
    off.trigger().request();
    assert_eq!(off.due(2, Caution), Some(Requested));
    assert_eq!(off.due(3, Caution), None);
}

fn frame() -> Framebuffer {
    let config =
        Config::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("firmware-config/default.toml"))
            .unwrap();
    let scene = config
        .still_scene(StillState::new(Some(10.0), 3.0, -1.0))
        .unwrap();
    let mut fb = Framebuffer::new(800, 480, PixelFormat::Rgb565, Rotation::Deg0).unwrap();
    let Ok(()) = Overlay::new(&scene).draw(&mut fb);
    fb
}

fn wait_for(what: &str, done: impl Fn() -> bool) {
    let start = Instant::now();
    while !done() {
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "timed out waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn names(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

#[test]
fn dumper_keeps_the_newest_within_the_count_and_writes_whole_pngs() {
    let dir = tempfile::tempdir().unwrap();
    let store = DumpStore {
        dir: dir.path().to_owned(),
        max_count: 3,
        max_bytes: 1 << 30,
    };
    let mut dumper = Dumper::start(store, DumpSchedule::new(1, false)).unwrap();
    let fb = frame();
    for i in 0..5u64 {
        assert_eq!(
            dumper.offer(i, WarningLevel::None, &fb),
            Some(DumpReason::Periodic)
        );
        // One at a time, so none is dropped for a busy thread.
        wait_for("the dump", || {
            dumper.stats().written.load(Ordering::Relaxed) == i + 1
        });
    }
    let stats = dumper.finish();
    assert_eq!(stats.removed.load(Ordering::Relaxed), 2);
    assert_eq!(stats.failed.load(Ordering::Relaxed), 0);
    let files = names(dir.path());
    assert_eq!(
        files,
        [
            "overlay-00000002-frame00000002-periodic.png",
            "overlay-00000003-frame00000003-periodic.png",
            "overlay-00000004-frame00000004-periodic.png"
        ]
    );
    // Each decodes to the frame that was offered (no temporary files left).
    let expected = fb.to_rgb8();
    for name in files {
        let file = std::fs::File::open(dir.path().join(name)).unwrap();
        let mut reader = ::png::Decoder::new(std::io::BufReader::new(file))
            .read_info()
            .unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (800, 480));
        assert!(buf[..info.buffer_size()] == expected[..]);
    }

    // A restart continues the numbering instead of overwriting.
    let store = DumpStore {
        dir: dir.path().to_owned(),
        max_count: 3,
        max_bytes: 1 << 30,
    };
    let mut dumper = Dumper::start(store, DumpSchedule::new(0, true)).unwrap();
    dumper.trigger().request();
    assert_eq!(
        dumper.offer(77, WarningLevel::Caution, &fb),
        Some(DumpReason::Requested)
    );
    drop(dumper.finish());
    assert!(names(dir.path()).contains(&"overlay-00000005-frame00000077-requested.png".to_owned()));
}

#[test]
fn byte_budget_removes_the_oldest_and_refuses_a_png_larger_than_it() {
    let fb = frame();
    let size = trailer_advisor::sink::png::encode(&fb).unwrap().len() as u64;
    let dir = tempfile::tempdir().unwrap();
    // Room for two and a half frames: two are kept.
    let store = DumpStore {
        dir: dir.path().to_owned(),
        max_count: 100,
        max_bytes: size * 5 / 2,
    };
    let mut dumper = Dumper::start(store, DumpSchedule::new(1, false)).unwrap();
    for i in 0..4u64 {
        dumper.offer(i, WarningLevel::None, &fb);
        wait_for("the dump", || {
            dumper.stats().written.load(Ordering::Relaxed) == i + 1
        });
    }
    drop(dumper.finish());
    assert_eq!(names(dir.path()).len(), 2);

    let small = tempfile::tempdir().unwrap();
    let store = DumpStore {
        dir: small.path().to_owned(),
        max_count: 100,
        max_bytes: size / 2,
    };
    let mut dumper = Dumper::start(store, DumpSchedule::new(1, false)).unwrap();
    dumper.offer(0, WarningLevel::None, &fb);
    wait_for("the refusal", || {
        dumper.stats().failed.load(Ordering::Relaxed) == 1
    });
    drop(dumper.finish());
    assert!(names(small.path()).is_empty());
}

#[test]
fn a_busy_dumper_drops_frames_instead_of_blocking_the_renderer() {
    let dir = tempfile::tempdir().unwrap();
    let store = DumpStore {
        dir: dir.path().to_owned(),
        max_count: 1000,
        max_bytes: 1 << 30,
    };
    let mut dumper = Dumper::start(store, DumpSchedule::new(1, false)).unwrap();
    let fb = frame();
    let start = Instant::now();
    let offered = 50u64;
    let mut queued = 0u64;
    for i in 0..offered {
        if dumper.offer(i, WarningLevel::None, &fb).is_some() {
            queued += 1;
        }
    }
    // 50 offers cost 50 frame copies at most, far less than 50 encodes.
    assert!(
        start.elapsed() < Duration::from_secs(2),
        "{:?}",
        start.elapsed()
    );
    let stats = dumper.finish();
    let dropped = stats.dropped_busy.load(Ordering::Relaxed);
    assert_eq!(queued + dropped, offered);
    assert_eq!(stats.written.load(Ordering::Relaxed), queued);
    assert!(dropped > 0, "all 50 were queued: the queue is not bounded");
}

#[test]
fn renderer_dumps_on_warning_change_and_on_request() {
    let dir = tempfile::tempdir().unwrap();
    let config =
        Config::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("firmware-config/default.toml"))
            .unwrap();
    let display = trailer_advisor::config::display::DisplayConfig {
        dump_dir: Some(dir.path().to_owned()),
        ..config.display.clone()
    };
    let mut renderer = trailer_advisor::sink::Renderer::offscreen(&display).unwrap();
    let calm = config
        .still_scene(StillState::new(Some(5.0), 0.0, -1.0))
        .unwrap();
    let close = config
        .still_scene(StillState::new(Some(44.0), 10.0, -1.0))
        .unwrap();
    assert_eq!(calm.warning, WarningLevel::None);
    assert_eq!(close.warning, WarningLevel::JackknifeImminent);
    for scene in [&calm, &calm, &close, &close] {
        renderer.render(scene).unwrap();
        let index = renderer.frame_index();
        wait_for("the dumper", || {
            let s = renderer.dump_stats().unwrap();
            s.written.load(Ordering::Relaxed) + s.dropped_busy.load(Ordering::Relaxed)
                >= u64::from(index > 2)
        });
    }
    renderer.dump_trigger().unwrap().request();
    renderer.render(&close).unwrap();
    let stats = renderer.finish(false).unwrap();
    assert_eq!(stats.written.load(Ordering::Relaxed), 2);
    assert_eq!(
        names(dir.path()),
        [
            "overlay-00000000-frame00000002-warning.png",
            "overlay-00000001-frame00000004-requested.png"
        ]
    );
}
