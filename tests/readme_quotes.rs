//! The README's quotes of what a command prints or draws, checked against
//! the command: the keys of `check --json`, and the steering hint of the
//! screen "How to read the screen" describes (from `predict --json` with
//! the same inputs, turned into the hint's words as the overlay does).

#![allow(clippy::unwrap_used)]

use std::path::Path;
use std::process::Command;

fn run_json(args: &[&str]) -> serde_json::Value {
    let out = Command::new(env!("CARGO_BIN_EXE_trailer-advisor"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn readme() -> String {
    std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md")).unwrap()
}

/// The text from `start` up to the next `end`.
fn between<'a>(text: &'a str, start: &str, end: &str) -> &'a str {
    let from = text
        .find(start)
        .unwrap_or_else(|| panic!("README lacks {start:?}"));
    let rest = &text[from..];
    &rest[..rest.find(end).unwrap_or(rest.len())]
}

/// The `code spans` of a text.
fn code_spans(text: &str) -> Vec<String> {
    text.split('`')
        .skip(1)
        .step_by(2)
        .map(|s| s.to_owned())
        .collect()
}

#[test]
fn the_readme_names_every_top_level_key_of_check_json() {
    let json = run_json(&[
        "check",
        "--config",
        "firmware-config/default.toml",
        "--json",
    ]);
    let readme = readme();
    let sentence = between(
        &readme,
        "`--json`: the same as one JSON object (",
        "`--log FILE` reads",
    );
    let named = code_spans(sentence);
    for key in json.as_object().unwrap().keys() {
        assert!(
            named.contains(key),
            "README's check --json sentence does not name {key:?}: {sentence}"
        );
    }
}

/// `12° L`, `5° R`, `0°`: a wheel angle as the hint writes it.
fn side(deg: f64) -> String {
    let shown = format!("{:.0}", deg.abs());
    if shown == "0" {
        "0\u{b0}".to_owned()
    } else if deg > 0.0 {
        format!("{shown}\u{b0} L")
    } else {
        format!("{shown}\u{b0} R")
    }
}

#[test]
fn the_screen_item_quotes_the_hint_the_screen_shows() {
    let readme = readme();
    assert!(readme.contains("render --hitch-deg 20 --steer-deg 5 --out docs/screen.png"));
    // render previews reversing at 1 m/s (README: "reversing at 1 m/s").
    let p = run_json(&[
        "predict",
        "--hitch-deg",
        "20",
        "--steer-deg",
        "5",
        "--speed",
        "-1",
        "--json",
    ]);
    let f = |k: &str| p[k].as_f64().unwrap();
    let straight_at_lock = p["straight_back_steer_clamped"].as_bool().unwrap();
    let target = f("straight_back_steering_wheel_deg");
    let turn = target - f("steering_wheel_deg");
    assert!(turn.abs() >= 10.0, "the screen's hint is BACKING STRAIGHT");
    let way = if turn > 0.0 { "LEFT" } else { "RIGHT" };
    let first = if straight_at_lock {
        format!("FULL {way} LOCK")
    } else {
        format!(
            "TURN {way} {:.0}\u{b0}",
            ((turn.abs() / 10.0).round() * 10.0).max(10.0)
        )
    };
    let straight = if straight_at_lock {
        "STRAIGHT PAST LOCK".to_owned()
    } else {
        format!("STRAIGHT {}", side(target))
    };
    let hold_lock = if p["hold_steer_clamped"].as_bool().unwrap() {
        " LOCK"
    } else {
        ""
    };
    let second = format!(
        "{straight}  HOLD {}{hold_lock}",
        side(f("hold_steering_wheel_deg"))
    );
    let item = between(&readme, "12. *The steering hint*", "**The status line**");
    let spans = code_spans(item);
    assert_eq!(
        spans.first(),
        Some(&first),
        "item 12's first example is not the screen's hint: {item}"
    );
    assert!(
        spans.contains(&second),
        "item 12 does not quote the screen's second line {second:?}: {item}"
    );
    // The neighbouring items quote the same screen.
    let hitch_after = format!("here {:.1}\u{b0}", f("hitch_after_deg"));
    assert!(
        readme.contains(&hitch_after),
        "README lacks {hitch_after:?}"
    );
    let eq = format!("`EQ {}`", {
        let e = f("equilibrium_hitch_deg");
        format!("{:.1}\u{b0} {}", e.abs(), if e > 0.0 { "L" } else { "R" })
    });
    assert!(readme.contains(&eq), "README lacks {eq}");
}
