//! The output rule of every command that writes (README "Bad input",
//! "Outputs: ... not ours"), through the binary: nothing it did not write
//! is replaced, no output is or holds an input, no staging folder outlives
//! its replay, conflicting outputs are refused.

// Helpers outside #[test] functions unwrap too: a failure is a test failure.
#![allow(clippy::expect_used, clippy::unwrap_used)]

#[path = "bad_input_support/mod.rs"]
mod bad_input_support;

use bad_input_support as bi;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

fn refused_with(run: &bi::Run, first: &str) {
    println!("{}", run.first_line());
    assert_eq!(run.code, Some(2), "{}", run.stderr);
    assert_eq!(run.first_line(), first, "{}", run.stderr);
}

const RENDER: [&str; 5] = ["render", "--hitch-deg", "0", "--steer-deg", "0"];

fn render(extra: &[&str]) -> bi::Run {
    let mut args = RENDER.to_vec();
    args.extend_from_slice(extra);
    bi::bin(&args)
}

/// The config with its DBC path made absolute, so it works from anywhere.
fn config_copy(dir: &Path, name: &str) -> PathBuf {
    let text = std::fs::read_to_string(bi::manifest("firmware-config/default.toml")).unwrap();
    let dbc = bi::manifest("dbc/reference.dbc");
    let text = text.replace("\"../dbc/reference.dbc\"", &format!("{:?}", bi::s(&dbc)));
    assert!(
        text.contains(bi::s(&dbc)),
        "the default config names no ../dbc"
    );
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn render_and_sim_never_replace_a_file_they_did_not_write() {
    let dir = tempfile::tempdir().unwrap();
    let keep = dir.path().join("keep.txt");
    std::fs::write(&keep, "keep me\n").unwrap();
    let k = bi::s(&keep);
    for flag in ["--out", "--raw"] {
        let run = render(&[flag, k]);
        let what = if flag == "--out" {
            "a PNG trailer-advisor wrote (with its Software text chunk)".to_owned()
        } else {
            // 800 x 480 RGB565: two bytes a pixel.
            format!("a raw frame of this size ({} bytes)", 800 * 480 * 2)
        };
        refused_with(
            &run,
            &format!(
                "error: {k}: exists and is not {what}: choose another {flag} or remove it; {k} left as it was"
            ),
        );
    }
    // A PNG someone else made (no `Software: trailer-advisor` text).
    let photo = dir.path().join("photo.png");
    std::fs::write(&photo, b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR").unwrap();
    assert_eq!(render(&["--out", bi::s(&photo)]).code, Some(2));

    let important = dir.path().join("important.md");
    std::fs::write(&important, "# notes\n").unwrap();
    let i = bi::s(&important);
    let run = bi::bin(&["sim", "drives/jackknife.toml", "--out", i]);
    refused_with(
        &run,
        &format!(
            "error: {i}: exists and is not a drive log written by sim (with sim's ground-truth CSV beside it): \
             choose another --out or remove it; {i} left as it was"
        ),
    );
    assert_eq!(std::fs::read_to_string(&keep).unwrap(), "keep me\n");
    assert_eq!(std::fs::read_to_string(&important).unwrap(), "# notes\n");
    assert_eq!(
        bi::entries(dir.path()),
        ["important.md", "keep.txt", "photo.png"]
    );

    // Our own outputs of the same kind are replaced: twice each.
    let png = dir.path().join("frame.png");
    let raw = dir.path().join("frame.raw");
    let log = dir.path().join("drive.log");
    for _ in 0..2 {
        let run = render(&["--out", bi::s(&png), "--raw", bi::s(&raw)]);
        assert_eq!(run.code, Some(0), "{}", run.stderr);
        let run = bi::bin(&["sim", "drives/jackknife.toml", "--out", bi::s(&log)]);
        assert_eq!(run.code, Some(0), "{}", run.stderr);
    }
    assert_eq!(std::fs::metadata(&raw).unwrap().len(), 800 * 480 * 2);
}

#[test]
fn an_output_that_is_an_input_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let config = config_copy(dir.path(), "my.toml");
    let before = std::fs::read(&config).unwrap();
    let c = bi::s(&config);
    let mut args = RENDER.to_vec();
    args.extend_from_slice(&["--config", c, "--out", c]);
    refused_with(
        &bi::bin(&args),
        &format!(
            "error: {c}: is the configuration given as input ({c}): choose another --out; {c} left as it was"
        ),
    );
    assert_eq!(std::fs::read(&config).unwrap(), before);

    // sim s.toml --out s.toml: the scenario.
    let scenario = dir.path().join("s.toml");
    let text = std::fs::read_to_string(bi::manifest("drives/jackknife.toml")).unwrap();
    let text = text.replace(
        "config = \"../firmware-config/default.toml\"",
        &format!("config = {:?}", c),
    );
    std::fs::write(&scenario, &text).unwrap();
    let s = bi::s(&scenario);
    refused_with(
        &bi::bin(&["sim", s, "--out", s]),
        &format!(
            "error: {s}: is the scenario given as input ({s}): choose another --out; {s} left as it was"
        ),
    );
    assert_eq!(std::fs::read_to_string(&scenario).unwrap(), text);

    // replay R/drive.log --out R, R a previous review: the log is kept.
    let review = dir.path().join("R");
    let run = bi::bin(&[
        "replay",
        "drives/jackknife.log",
        "--no-render",
        "--out",
        bi::s(&review),
    ]);
    assert_eq!(run.code, Some(0), "{}", run.stderr);
    let log = review.join("drive.log");
    std::fs::copy(bi::manifest("drives/jackknife.log"), &log).unwrap();
    let (l, r) = (bi::s(&log), bi::s(&review));
    refused_with(
        &bi::bin(&["replay", l, "--no-render", "--out", r]),
        &format!(
            "error: {l}: {r}: holds the log {l}, an input: choose an --out outside it; {r} left as it was"
        ),
    );
    assert_eq!(
        std::fs::read(&log).unwrap(),
        std::fs::read(bi::manifest("drives/jackknife.log")).unwrap()
    );
}

/// The files a review folder holds, as its manifest lists them.
fn listed(review: &Path) -> Vec<String> {
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(review.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["written_by"], "trailer-advisor");
    manifest["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f.as_str().unwrap().to_owned())
        .collect()
}

#[test]
fn replay_over_a_previous_review_replaces_only_what_its_manifest_lists() {
    let dir = tempfile::tempdir().unwrap();
    let review = dir.path().join("R");
    let r = bi::s(&review);
    let run = bi::bin(&["replay", "drives/jackknife.log", "--no-render", "--out", r]);
    assert_eq!(run.code, Some(0), "{}", run.stderr);
    let mut expected = [
        "advisory.csv",
        "advisory.log",
        "hitch.png",
        "inputs.png",
        "report.html",
        "summary.json",
        "trailer.png",
        "trailers/",
        "trailers/default.toml",
        "trajectory.png",
    ];
    expected.sort_unstable();
    assert_eq!(listed(&review), expected);

    // A file the user put there: refused, naming it; all kept.
    std::fs::write(review.join("notes.txt"), "my notes\n").unwrap();
    let csv = std::fs::read(review.join("advisory.csv")).unwrap();
    let run = bi::bin(&["replay", "drives/faults.log", "--no-render", "--out", r]);
    refused_with(
        &run,
        &format!(
            "error: drives/faults.log: {r}: holds notes.txt, which is not one of the files its manifest.json \
             lists (not written by trailer-advisor): move it out or choose another --out; {r} left as it was"
        ),
    );
    assert_eq!(std::fs::read(review.join("advisory.csv")).unwrap(), csv);
    assert_eq!(
        std::fs::read_to_string(review.join("notes.txt")).unwrap(),
        "my notes\n"
    );

    // Without it, the review is replaced.
    std::fs::remove_file(review.join("notes.txt")).unwrap();
    let run = bi::bin(&["replay", "drives/faults.log", "--no-render", "--out", r]);
    assert_eq!(run.code, Some(0), "{}", run.stderr);
    assert_ne!(std::fs::read(review.join("advisory.csv")).unwrap(), csv);

    // A summary.json does not make a folder a review.
    let fake = dir.path().join("fake");
    std::fs::create_dir(&fake).unwrap();
    std::fs::write(fake.join("summary.json"), "{}\n").unwrap();
    std::fs::write(fake.join("thesis.tex"), "chapter 1\n").unwrap();
    let f = bi::s(&fake);
    refused_with(
        &bi::bin(&["replay", "drives/jackknife.log", "--no-render", "--out", f]),
        &format!(
            "error: drives/jackknife.log: {f}: exists and is not a review folder (no manifest.json of ours \
             listing its files): choose another --out or remove it; {f} left as it was"
        ),
    );
    assert_eq!(bi::files_under(&fake), ["summary.json", "thesis.tex"]);
}

/// Starts a replay that draws frames (a few seconds in a debug build) and
/// waits for its staging folder beside `out`.
fn replay_in_progress(out: &Path) -> std::process::Child {
    let child = Command::new(bi::BIN)
        .current_dir(bi::manifest(""))
        .args([
            "replay",
            "drives/park-fig11.log",
            "--frames-every",
            "1",
            "--out",
        ])
        .arg(out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let parent = out.parent().unwrap().to_owned();
    bi::wait_for("the staging folder", || {
        bi::entries(&parent).iter().any(|e| e.contains(".partial-"))
    });
    child
}

#[test]
fn a_replay_ended_by_a_signal_leaves_no_staging_folder() {
    use nix::sys::signal::{Signal, kill};
    use nix::unistd::Pid;
    for signal in [Signal::SIGINT, Signal::SIGTERM, Signal::SIGHUP] {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("review");
        let child = replay_in_progress(&out);
        kill(Pid::from_raw(child.id() as i32), signal).unwrap();
        let output = child.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr);
        println!("{signal}: {stderr}");
        assert_eq!(output.status.code(), Some(2), "{signal}: {stderr}");
        assert_eq!(
            stderr.lines().next(),
            Some(
                format!(
                    "error: interrupted by {signal}; {} not written",
                    out.display()
                )
                .as_str()
            )
        );
        assert_eq!(bi::entries(dir.path()), Vec::<String>::new(), "{signal}");
    }
}

#[test]
fn staging_folders_of_a_killed_replay_are_removed_by_the_next() {
    use nix::sys::signal::{Signal, kill};
    use nix::unistd::Pid;
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("review");
    let mut child = replay_in_progress(&out);
    kill(Pid::from_raw(child.id() as i32), Signal::SIGKILL).unwrap();
    child.wait().unwrap();
    let left = bi::entries(dir.path());
    assert_eq!(left.len(), 1, "{left:?}");
    assert!(left[0].contains(".partial-"), "{left:?}");
    // The old format's name, of a PID that is no process.
    std::fs::create_dir(dir.path().join(".review.partial-4194999")).unwrap();
    let run = bi::bin(&[
        "replay",
        "drives/jackknife.log",
        "--no-render",
        "--out",
        bi::s(&out),
    ]);
    assert_eq!(run.code, Some(0), "{}", run.stderr);
    assert_eq!(bi::entries(dir.path()), ["review"]);
}

#[test]
fn a_250_byte_out_name_gets_a_staging_name_within_255_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let name = "r".repeat(250);
    let out = dir.path().join(&name);
    let run = bi::bin(&[
        "replay",
        "drives/jackknife.log",
        "--no-render",
        "--out",
        bi::s(&out),
    ]);
    assert_eq!(run.code, Some(0), "{}", run.stderr);
    assert_eq!(bi::entries(dir.path()), std::slice::from_ref(&name));
    // And over the previous one (the commit's second name is as short).
    let run = bi::bin(&[
        "replay",
        "drives/jackknife.log",
        "--no-render",
        "--out",
        bi::s(&out),
    ]);
    assert_eq!(run.code, Some(0), "{}", run.stderr);
    assert_eq!(bi::entries(dir.path()), [name]);
}

#[test]
fn several_logs_never_nest_in_an_old_review_nor_escape_out() {
    let dir = tempfile::tempdir().unwrap();
    let review = dir.path().join("R");
    let r = bi::s(&review);
    let run = bi::bin(&["replay", "drives/jackknife.log", "--no-render", "--out", r]);
    assert_eq!(run.code, Some(0), "{}", run.stderr);
    let before = bi::files_under(&review);
    let run = bi::bin(&[
        "replay",
        "drives/jackknife.log",
        "drives/faults.log",
        "--no-render",
        "--out",
        r,
    ]);
    refused_with(
        &run,
        &format!(
            "error: {r}: holds a review folder (its manifest.json), not a folder of reviews (one per log): \
             choose another --out or remove it; {r} left as it was"
        ),
    );
    assert_eq!(bi::files_under(&review), before);

    // `...log` (stem `..`) would be R/..; `..log` (stem `.`) R itself, and
    // its X.toml the folder it is in.
    for (name, stem) in [("...log", ".."), ("..log", ".")] {
        let log = dir.path().join(name);
        std::fs::copy(bi::manifest("drives/jackknife.log"), &log).unwrap();
        let sets = dir.path().join("sets");
        for logs in [vec![bi::s(&log)], vec!["drives/faults.log", bi::s(&log)]] {
            let mut args = vec!["replay", "--no-render", "--out", bi::s(&sets)];
            args.extend(logs);
            refused_with(
                &bi::bin(&args),
                &format!(
                    "error: {}: the log's name has no stem (\"{stem}\") to name its review folder, scenario \
                     (X.toml) and ground truth (X.truth.csv) after: rename it",
                    log.display()
                ),
            );
        }
        assert!(!sets.exists());
        std::fs::remove_file(&log).unwrap();
    }
    assert_eq!(bi::entries(dir.path()), ["R"]);

    // Several logs into a new folder, twice: a folder of reviews.
    let sets = dir.path().join("sets");
    for _ in 0..2 {
        let run = bi::bin(&[
            "replay",
            "drives/jackknife.log",
            "drives/faults.log",
            "--no-render",
            "--out",
            bi::s(&sets),
        ]);
        assert_eq!(run.code, Some(0), "{}", run.stderr);
    }
    assert_eq!(bi::entries(&sets), ["faults", "jackknife", "manifest.json"]);
    assert_eq!(listed(&sets), ["faults/", "jackknife/"]);
}

/// `sim [SCENARIO] --interactive` in `cwd` with `stdin`.
fn interactive(cwd: &Path, args: &[&str], stdin: &str) -> bi::Run {
    use std::io::Write as _;
    let mut child = Command::new(bi::BIN)
        .current_dir(cwd)
        .arg("sim")
        .args(args)
        .arg("--interactive")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(stdin.as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    bi::Run {
        code: out.status.code(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

#[test]
fn sim_interactive_writes_its_own_folder_and_a_scenario_that_replays() {
    let dir = tempfile::tempdir().unwrap();
    let config = config_copy(dir.path(), "car.toml");
    let run = interactive(dir.path(), &["--config", bi::s(&config)], "-1 5\nq\n");
    assert_eq!(run.code, Some(0), "{}", run.stderr);
    // Not under review/, where the next plain `replay` writes.
    assert_eq!(bi::entries(dir.path()), ["car.toml", "interactive"]);
    assert_eq!(
        bi::entries(&dir.path().join("interactive")),
        [
            "interactive.toml",
            "manifest.json",
            "step-000.png",
            "step-001.png"
        ]
    );

    // From a scenario with a slot, into a folder elsewhere: the config path
    // still leads to the config from there, and the slot is kept.
    let out = dir.path().join("deep/session");
    let scenario = bi::manifest("drives/park-fig11.toml");
    let run = interactive(
        &bi::manifest(""),
        &[bi::s(&scenario), "--out", bi::s(&out)],
        "-1 5\n-1 5\nq\n",
    );
    assert_eq!(run.code, Some(0), "{}", run.stderr);
    let recorded = out.join("interactive.toml");
    let table: toml::Table = toml::from_str(&std::fs::read_to_string(&recorded).unwrap()).unwrap();
    let original: toml::Table =
        toml::from_str(&std::fs::read_to_string(&scenario).unwrap()).unwrap();
    assert_eq!(table["slot"], original["slot"]);
    let named = out.join(table["config"].as_str().unwrap());
    assert_eq!(
        std::fs::canonicalize(named).unwrap(),
        std::fs::canonicalize(bi::manifest("firmware-config/default.toml")).unwrap()
    );
    let log = dir.path().join("replayed.log");
    let run = bi::bin(&["sim", bi::s(&recorded), "--out", bi::s(&log)]);
    assert_eq!(run.code, Some(0), "{}", run.stderr);

    // A second session into the first one's folder replaces its files
    // (quit at once: its first overlay, and no scenario without a step).
    let run = interactive(dir.path(), &["--config", bi::s(&config)], "q\n");
    assert_eq!(run.code, Some(0), "{}", run.stderr);
    assert_eq!(
        bi::entries(&dir.path().join("interactive")),
        ["manifest.json", "step-000.png"]
    );
}

#[test]
fn sim_study_into_a_foreign_folder_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("src");
    std::fs::create_dir(&src).unwrap();
    std::fs::write(src.join("main.rs"), "fn main() {}\n").unwrap();
    let s = bi::s(&src);
    refused_with(
        &bi::bin(&["sim", "study", "virtual-steer", "--out", s]),
        &format!(
            "error: {s}: exists and is not a virtual-steer study folder (no manifest.json of ours listing \
             its files): choose another --out or remove it; {s} left as it was"
        ),
    );
    assert_eq!(bi::files_under(&src), ["main.rs"]);
    // A study over a study is fine.
    let study = dir.path().join("study");
    for _ in 0..2 {
        let run = bi::bin(&["sim", "study", "virtual-steer", "--out", bi::s(&study)]);
        assert_eq!(run.code, Some(0), "{}", run.stderr);
    }
    assert_eq!(
        listed(&study),
        [
            "fig6-hitch-behind.png",
            "fig7-hitch-in-front.png",
            "virtual-steer.csv"
        ]
    );
}

/// Pixels of the plots' slot colour (RGB 44, 160, 44) in a PNG.
fn slot_pixels(png_path: &Path) -> usize {
    let decoder = png::Decoder::new(std::io::BufReader::new(
        std::fs::File::open(png_path).unwrap(),
    ));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb);
    buf[..info.buffer_size()]
        .chunks(3)
        .filter(|p| p == &[44, 160, 44])
        .count()
}

#[test]
fn a_simulated_drive_has_its_scenario_beside_it_and_replays_with_its_slot() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("x.log");
    let run = bi::bin(&["sim", "drives/park-fig11.toml", "--out", bi::s(&log)]);
    assert_eq!(run.code, Some(0), "{}", run.stderr);
    let beside = dir.path().join("x.toml");
    let table: toml::Table = toml::from_str(&std::fs::read_to_string(&beside).unwrap()).unwrap();
    let original: toml::Table =
        toml::from_str(&std::fs::read_to_string(bi::manifest("drives/park-fig11.toml")).unwrap())
            .unwrap();
    assert_eq!(table["slot"], original["slot"]);
    assert_eq!(table["segment"], original["segment"]);
    let named = dir.path().join(table["config"].as_str().unwrap());
    assert_eq!(
        std::fs::canonicalize(named).unwrap(),
        std::fs::canonicalize(bi::manifest("firmware-config/default.toml")).unwrap()
    );

    let with_slot = dir.path().join("with");
    let run = bi::bin(&[
        "replay",
        bi::s(&log),
        "--no-render",
        "--out",
        bi::s(&with_slot),
    ]);
    assert_eq!(run.code, Some(0), "{}", run.stderr);
    let shown = slot_pixels(&with_slot.join("trajectory.png"));
    std::fs::remove_file(&beside).unwrap();
    let without = dir.path().join("without");
    let run = bi::bin(&[
        "replay",
        bi::s(&log),
        "--no-render",
        "--out",
        bi::s(&without),
    ]);
    assert_eq!(run.code, Some(0), "{}", run.stderr);
    println!(
        "slot pixels: {shown} with x.toml, {} without",
        slot_pixels(&without.join("trajectory.png"))
    );
    assert!(shown > 100, "{shown}");
    assert_eq!(slot_pixels(&without.join("trajectory.png")), 0);

    // Regenerating a shipped drive in place: its scenario is the input
    // and stays as it is.
    let copy = dir.path().join("drives");
    std::fs::create_dir(&copy).unwrap();
    let config = config_copy(dir.path(), "car.toml");
    let text = std::fs::read_to_string(bi::manifest("drives/jackknife.toml"))
        .unwrap()
        .replace(
            "config = \"../firmware-config/default.toml\"",
            &format!("config = {:?}", bi::s(&config)),
        );
    std::fs::write(copy.join("j.toml"), &text).unwrap();
    for _ in 0..2 {
        let run = bi::bin(&[
            "sim",
            bi::s(&copy.join("j.toml")),
            "--out",
            bi::s(&copy.join("j.log")),
        ]);
        assert_eq!(run.code, Some(0), "{}", run.stderr);
    }
    assert_eq!(std::fs::read_to_string(copy.join("j.toml")).unwrap(), text);
    assert_eq!(bi::entries(&copy), ["j.log", "j.toml", "j.truth.csv"]);
}

#[test]
fn conflicting_outputs_and_flags_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let x = dir.path().join("x");
    let xs = bi::s(&x);
    refused_with(
        &render(&["--out", xs, "--raw", xs]),
        &format!("error: {xs}: given to both --out and --raw: give each its own file"),
    );
    assert_eq!(bi::entries(dir.path()), Vec::<String>::new());

    let out = dir.path().join("review");
    let run = bi::bin(&[
        "replay",
        "drives/jackknife.log",
        "--no-render",
        "--frames-every",
        "5",
        "--out",
        bi::s(&out),
    ]);
    refused_with(
        &run,
        "error: the argument '--no-render' cannot be used with '--frames-every <FRAMES_EVERY>'",
    );
    let run = bi::bin(&[
        "sim",
        "drives/jackknife.toml",
        "--config",
        "firmware-config/semi-tractor.toml",
        "--out",
        bi::s(&dir.path().join("j.log")),
    ]);
    refused_with(
        &run,
        "error: the argument '[SCENARIO]' cannot be used with '--config <CONFIG>'",
    );
    assert_eq!(bi::entries(dir.path()), Vec::<String>::new());
}

/// Every PNG a review writes, the animation and the frames included,
/// carries the `Software` chunk by which the output rule knows it as ours.
#[test]
fn every_png_of_a_review_says_it_is_ours() {
    let dir = tempfile::tempdir().unwrap();
    let review = dir.path().join("R");
    let run = bi::bin(&[
        "replay",
        "drives/jackknife.log",
        "--frames-every",
        "100",
        "--out",
        bi::s(&review),
    ]);
    assert_eq!(run.code, Some(0), "{}", run.stderr);
    let pngs: Vec<String> = bi::files_under(&review)
        .into_iter()
        .filter(|f| f.ends_with(".png"))
        .collect();
    assert!(pngs.iter().any(|f| f == "animation.png"), "{pngs:?}");
    assert!(pngs.iter().any(|f| f.starts_with("frames/")), "{pngs:?}");
    for png in &pngs {
        assert_eq!(
            bi::software_chunk(&review.join(png)).as_deref(),
            Some("trailer-advisor"),
            "{png}"
        );
    }
}

/// A session quit before its first step has no drive: no `interactive.toml`
/// (a scenario without a segment would not load), and it says so.
#[test]
fn sim_interactive_quit_at_once_writes_no_scenario() {
    let dir = tempfile::tempdir().unwrap();
    let cwd = dir.path();
    std::fs::create_dir(cwd.join("firmware-config")).unwrap();
    std::fs::copy(
        bi::manifest("firmware-config/default.toml"),
        cwd.join("firmware-config/default.toml"),
    )
    .unwrap();
    let run = interactive(
        cwd,
        &["--config", "firmware-config/default.toml", "--out", "s"],
        "q\n",
    );
    assert_eq!(run.code, Some(0), "{}", run.stderr);
    assert!(
        run.stdout
            .contains("no steps taken: s/interactive.toml not written"),
        "{}",
        run.stdout
    );
    assert!(!cwd.join("s/interactive.toml").exists());
}

/// Several logs, some failing: the folder's manifest claims only the
/// reviews written, and a folder made by a run that wrote none is gone.
#[test]
fn several_logs_claim_only_the_reviews_written() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("none.log");
    let out = dir.path().join("R");
    let run = bi::bin(&[
        "replay",
        "drives/jackknife.log",
        bi::s(&missing),
        "--no-render",
        "--out",
        bi::s(&out),
    ]);
    assert_eq!(run.code, Some(2), "{}", run.stderr);
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["files"], serde_json::json!(["jackknife/"]));
    assert_eq!(bi::entries(&out), ["jackknife", "manifest.json"]);

    let nothing = dir.path().join("N");
    let run = bi::bin(&[
        "replay",
        bi::s(&missing),
        bi::s(&dir.path().join("other.log")),
        "--out",
        bi::s(&nothing),
    ]);
    assert_eq!(run.code, Some(2), "{}", run.stderr);
    assert!(!nothing.exists(), "{:?}", bi::entries(&nothing));
}

/// `sim SCENARIO --out x.toml` names the log as the scenario written
/// beside it: refused before anything is written (it wrote `x.toml` and
/// `x.truth.csv`, then failed, the log lost, with "No such file").
#[test]
fn sim_out_ending_in_toml_is_refused_before_anything_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.toml");
    let run = bi::bin(&["sim", "drives/jackknife.toml", "--out", bi::s(&out)]);
    refused_with(
        &run,
        &format!(
            "error: --out {}: the log would be its own scenario X.toml (X.log, X.truth.csv and X.toml are written): expected a log name such as {}; nothing written",
            out.display(),
            dir.path().join("x.log").display()
        ),
    );
    assert_eq!(bi::entries(dir.path()), Vec::<String>::new());
}
