//! `report.html` in headless Chromium: every plot and the animation load
//! (the page counts loaded images into `data-images` on its body).
#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::path::Path;
use std::process::Command;

#[test]
fn report_shows_every_image_and_the_animation() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("review");
    let replay = Command::new(env!("CARGO_BIN_EXE_trailer-advisor"))
        .current_dir(root)
        .args(["replay", "drives/faults.log", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        replay.status.success(),
        "{}",
        String::from_utf8_lossy(&replay.stderr)
    );
    let profile = tempfile::tempdir().unwrap();
    let chromium = Command::new("chromium")
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-background-networking",
            "--no-first-run",
        ])
        .arg(format!("--user-data-dir={}", profile.path().display()))
        .args(["--virtual-time-budget=10000", "--dump-dom"])
        .arg(format!("file://{}", out.join("report.html").display()))
        .output()
        .expect("Debian's chromium (scripts/test installs it)");
    let dom = String::from_utf8_lossy(&chromium.stdout);
    let counted = dom
        .split("data-images=\"")
        .nth(1)
        .and_then(|rest| rest.split('"').next())
        .unwrap_or_else(|| {
            panic!(
                "no image count in the page: {}",
                String::from_utf8_lossy(&chromium.stderr)
            )
        });
    let (loaded, total) = counted.split_once('/').unwrap();
    // Four plots (trajectory, hitch, inputs, trailer) and the animation.
    assert_eq!(total, "5", "{counted}");
    assert_eq!(loaded, total, "only {counted} images loaded");
    assert!(dom.contains("id=\"animation\""), "no animation element");
    assert!(
        dom.contains("invalid inputs: hitch_angle: timeout"),
        "events table lacks the hitch dropout"
    );
}
