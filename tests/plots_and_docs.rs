//! The review's plots, the overlay's status block, the head-unit install
//! and the README's setup facts, checked where a user meets them: the
//! PNGs `replay` writes, the frame `render` draws, `deploy/install`'s
//! messages and the README's text against the code and files it describes.
//!
//! Pixels are read back from the PNGs and measured against geometry and
//! times taken from the drive's own files (the scenario's slot, the
//! review's `advisory.csv`), not from the plotting code.

// Helpers outside #[test] functions are test code too: a panic is the report.
#![allow(clippy::unwrap_used)]

mod bad_input_support;

use bad_input_support::{plot_axes, software_chunk};
use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::process::Command;

fn manifest(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_trailer-advisor"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

/// `replay LOG --no-render` into a new folder; the folder.
fn replay(log: &str, tmp: &Path) -> PathBuf {
    let out = tmp.join("review");
    let run = bin()
        .args(["replay", log, "--no-render", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "replay {log} failed: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    out
}

/// An RGB8 image.
struct Image {
    width: usize,
    height: usize,
    rgb: Vec<u8>,
}

impl Image {
    fn load(path: &Path) -> Self {
        let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let mut reader = png::Decoder::new(std::io::BufReader::new(file))
            .read_info()
            .unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!(info.color_type, png::ColorType::Rgb, "{}", path.display());
        buf.truncate(info.buffer_size());
        Self {
            width: info.width as usize,
            height: info.height as usize,
            rgb: buf,
        }
    }

    fn at(&self, x: usize, y: usize) -> [u8; 3] {
        let i = (y * self.width + x) * 3;
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }

    /// The 4-connected components of the pixels of exactly `color`, each as
    /// its pixels, largest first.
    fn components(&self, color: [u8; 3]) -> Vec<Vec<(usize, usize)>> {
        let mut seen = HashSet::new();
        let mut out = Vec::new();
        for y in 0..self.height {
            for x in 0..self.width {
                if self.at(x, y) != color || !seen.insert((x, y)) {
                    continue;
                }
                let mut stack = vec![(x, y)];
                let mut pixels = Vec::new();
                while let Some((px, py)) = stack.pop() {
                    pixels.push((px, py));
                    let mut near = Vec::new();
                    if px > 0 {
                        near.push((px - 1, py));
                    }
                    if py > 0 {
                        near.push((px, py - 1));
                    }
                    if px + 1 < self.width {
                        near.push((px + 1, py));
                    }
                    if py + 1 < self.height {
                        near.push((px, py + 1));
                    }
                    for n in near {
                        if self.at(n.0, n.1) == color && seen.insert(n) {
                            stack.push(n);
                        }
                    }
                }
                out.push(pixels);
            }
        }
        out.sort_by_key(|c| std::cmp::Reverse(c.len()));
        out
    }

    /// Runs of columns (x from, x to inclusive) holding at least
    /// `min_pixels` pixels of `color` within `rows`.
    fn column_runs(
        &self,
        rows: std::ops::Range<usize>,
        color: [u8; 3],
        min_pixels: usize,
    ) -> Vec<(usize, usize)> {
        let mut runs = Vec::new();
        let mut start = None;
        for x in 0..=self.width {
            let hit = x < self.width
                && rows.clone().filter(|&y| self.at(x, y) == color).count() >= min_pixels;
            match (hit, start) {
                (true, None) => start = Some(x),
                (false, Some(s)) => {
                    runs.push((s, x - 1));
                    start = None;
                }
                _ => {}
            }
        }
        runs
    }
}

/// Bounding box (x0, y0, x1, y1) of some pixels.
fn bbox(pixels: &[(usize, usize)]) -> (usize, usize, usize, usize) {
    let xs = pixels.iter().map(|p| p.0);
    let ys = pixels.iter().map(|p| p.1);
    (
        xs.clone().min().unwrap(),
        ys.clone().min().unwrap(),
        xs.max().unwrap(),
        ys.max().unwrap(),
    )
}

const SLOT: [u8; 3] = [44, 160, 44];
const VEHICLE: [u8; 3] = [31, 119, 180];
const TRAILER: [u8; 3] = [214, 39, 40];
const INVALID_SHADE: [u8; 3] = [222, 222, 230];
const IMMINENT_SHADE: [u8; 3] = [255, 208, 208];

#[test]
fn trajectory_has_one_scale_for_both_axes_and_its_legend_beside_the_data() {
    let tmp = tempfile::tempdir().unwrap();
    let review = replay("drives/park-fig11.log", tmp.path());
    let image = Image::load(&review.join("trajectory.png"));

    // The slot from the scenario: heading 90°, so its length runs along y.
    let scenario: toml::Value =
        toml::from_str(&std::fs::read_to_string(manifest("drives/park-fig11.toml")).unwrap())
            .unwrap();
    let slot = &scenario["slot"];
    assert_eq!(slot["heading_deg"].as_float(), Some(90.0));
    let (along_x_m, along_y_m) = (
        slot["width_m"].as_float().unwrap(),
        slot["length_m"].as_float().unwrap(),
    );

    let green = image.components(SLOT);
    assert!(green.len() >= 2, "expected the slot and its legend key");
    let (x0, y0, x1, y1) = bbox(&green[0]);
    // The outline is 2 px wide: its outer box is 1 px larger on each side.
    let px_per_m_x = (x1 - x0 - 1) as f64 / along_x_m;
    let px_per_m_y = (y1 - y0 - 1) as f64 / along_y_m;
    println!(
        "slot {}x{} px: {px_per_m_x:.1} px/m in x, {px_per_m_y:.1} px/m in y",
        x1 - x0,
        y1 - y0
    );
    assert!(
        (px_per_m_x / px_per_m_y - 1.0).abs() < 0.03,
        "trajectory.png is not equal-aspect: {px_per_m_x:.1} px/m in x against {px_per_m_y:.1} px/m in y"
    );
    // All four sides are there, uncovered: a closed 2 px outline.
    let perimeter = 2 * ((x1 - x0 + 1) + (y1 - y0 + 1));
    assert!(
        green[0].len() * 100 >= perimeter * 2 * 95,
        "the slot outline is broken ({} of about {} pixels): something covers it",
        green[0].len(),
        perimeter * 2
    );

    // The legend's keys sit right of the plotting area, whose light grid
    // lines (235, 235, 235) reach its right edge.
    let (key_x0, ..) = bbox(&green[1]);
    let grid = image.column_runs(0..image.height, [235, 235, 235], 100);
    let plot_right = grid.last().unwrap().1;
    assert!(
        key_x0 > plot_right && x1 < plot_right,
        "the legend (slot key at x = {key_x0}) is not beside the plotting area (right edge x = {plot_right})"
    );
}

/// The runs of consecutive cycles where `column` of `advisory.csv` is
/// empty, as (first time, time of the next cycle).
fn csv_runs(csv: &str, column: &str, missing: impl Fn(&str) -> bool) -> Vec<(f64, f64)> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let i = header.iter().position(|h| *h == column).unwrap();
    let mut runs = Vec::new();
    let mut start = None;
    let mut last = 0.0;
    for line in lines {
        let fields: Vec<&str> = line.split(',').collect();
        let t: f64 = fields[0].parse().unwrap();
        match (missing(fields[i]), start) {
            (true, None) => start = Some(t),
            (false, Some(s)) => {
                runs.push((s, t));
                start = None;
            }
            _ => {}
        }
        last = t;
    }
    if let Some(s) = start {
        runs.push((s, last));
    }
    runs
}

/// Checks one panel: a shaded column run per CSV run, each as wide as its
/// duration at `px_per_s`, and no pixel of the panel's line inside it.
/// Returns the pixels per second the runs give.
fn check_shading(
    image: &Image,
    rows: std::ops::Range<usize>,
    runs: &[(f64, f64)],
    line: [u8; 3],
    what: &str,
) -> Vec<f64> {
    assert!(!runs.is_empty(), "{what}: the drive has no fault to shade");
    let shaded = image.column_runs(rows.clone(), INVALID_SHADE, 30);
    assert_eq!(
        shaded.len(),
        runs.len(),
        "{what}: shaded column runs {shaded:?}, expected one per invalid interval {runs:?}"
    );
    let mut scales = Vec::new();
    for (&(c0, c1), &(t0, t1)) in shaded.iter().zip(runs) {
        scales.push((c1 + 1 - c0) as f64 / (t1 - t0));
        // Two pixels in from each edge: the line stops at the gap.
        for x in c0 + 2..c1.saturating_sub(1) {
            for y in rows.clone() {
                assert_ne!(
                    image.at(x, y),
                    line,
                    "{what}: the line is drawn across the gap {t0}..{t1} s (pixel {x},{y})"
                );
            }
        }
    }
    scales
}

#[test]
fn fault_intervals_are_shaded_and_lines_stop_at_them() {
    let tmp = tempfile::tempdir().unwrap();
    let review = replay("drives/faults.log", tmp.path());
    let csv = std::fs::read_to_string(review.join("advisory.csv")).unwrap();
    let empty = |v: &str| v.is_empty();

    let inputs = Image::load(&review.join("inputs.png"));
    let half = inputs.height / 2;
    let mut scales = check_shading(
        &inputs,
        0..half,
        &csv_runs(&csv, "road_wheel_deg", empty),
        VEHICLE,
        "inputs.png road-wheel angle",
    );
    scales.extend(check_shading(
        &inputs,
        half..inputs.height,
        &csv_runs(&csv, "speed_mps", empty),
        TRAILER,
        "inputs.png speed",
    ));
    // Both panels share one time axis: every interval at one scale.
    for s in &scales {
        assert!(
            (s / scales[0] - 1.0).abs() < 0.05,
            "inputs.png: shaded widths do not match the intervals' durations: {scales:?} px/s"
        );
    }

    let hitch = Image::load(&review.join("hitch.png"));
    let scales = check_shading(
        &hitch,
        0..hitch.height,
        &csv_runs(&csv, "hitch_deg", empty),
        TRAILER,
        "hitch.png",
    );
    for s in &scales {
        assert!(
            (s / scales[0] - 1.0).abs() < 0.05,
            "hitch.png: shaded widths do not match the intervals' durations: {scales:?} px/s"
        );
    }
}

#[test]
fn warning_levels_are_shaded_on_the_hitch_plot() {
    let tmp = tempfile::tempdir().unwrap();
    let review = replay("drives/jackknife.log", tmp.path());
    let csv = std::fs::read_to_string(review.join("advisory.csv")).unwrap();
    let imminent = csv_runs(&csv, "warning_level", |v| v == "2");
    assert!(!imminent.is_empty(), "the jackknife drive has no warning");
    let hitch = Image::load(&review.join("hitch.png"));
    let shaded = hitch.column_runs(0..hitch.height, IMMINENT_SHADE, 30);
    assert_eq!(
        shaded.len(),
        imminent.len(),
        "imminent shading {shaded:?} against the CSV's intervals {imminent:?}"
    );
    // It starts where the CSV's first warning cycle is on the time axis,
    // taken from the hitch line's first pixel (the first cycle) and the
    // shading's end (the last cycle: the warning lasts to the end).
    let first_t: f64 = csv
        .lines()
        .nth(1)
        .unwrap()
        .split(',')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    let last_t: f64 = csv
        .lines()
        .last()
        .unwrap()
        .split(',')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert_eq!(imminent.last().unwrap().1, last_t);
    let line_left = hitch
        .components(TRAILER)
        .iter()
        .map(|c| bbox(c).0)
        .min()
        .unwrap() as f64;
    let px_per_s = (shaded[0].1 as f64 + 1.0 - line_left) / (last_t - first_t);
    let expected = line_left + (imminent[0].0 - first_t) * px_per_s;
    assert!(
        (shaded[0].0 as f64 - expected).abs() < 4.0,
        "imminent shading starts at x = {}, expected {expected:.0} (t = {} s)",
        shaded[0].0,
        imminent[0].0
    );
}

#[test]
fn a_constant_series_gets_a_readable_axis_and_no_tick_reads_minus_zero() {
    use trailer_advisor::review::plots::{axis_range, tick_label};
    // A constant input: a range of one unit each side, not 1e-6.
    let (lo, hi) = axis_range(-20.00178, -20.00178);
    assert!(
        (lo + 21.00178).abs() < 1e-9 && (hi + 19.00178).abs() < 1e-9,
        "{lo}..{hi}"
    );
    let labels: Vec<String> = (0..=4)
        .map(|i| tick_label(lo + f64::from(i) * 0.5, hi - lo))
        .collect();
    assert_eq!(labels, ["-21.0", "-20.5", "-20.0", "-19.5", "-19.0"]);
    // A varying series keeps its own span, padded by 5 %.
    let (lo, hi) = axis_range(0.0, 10.0);
    assert!(
        (lo + 0.5).abs() < 1e-12 && (hi - 10.5).abs() < 1e-12,
        "{lo}..{hi}"
    );
    // Zero from below prints as zero; small values keep their sign.
    assert_eq!(tick_label(-1e-17, 0.9), "0.00");
    assert_eq!(tick_label(-0.0, 50.0), "0");
    assert_eq!(tick_label(-0.1, 0.9), "-0.10");
    assert_eq!(tick_label(12.0, 100.0), "12");
}

/// Through the binary: `drives/jackknife.log` holds the steering at one
/// value for the whole drive (`advisory.csv`'s `road_wheel_deg` is one
/// number in every row: checked here). The review's `inputs.png` records
/// the ticks it drew; the road-wheel panel's y axis must reach one unit each
/// side of that value and carry at least three ticks, each a different
/// number, increasing, inside the range (before the fix every tick read
/// "-20.00178"). No tick of any plot of the review reads minus zero (the
/// speed panel, -1.05..0.05 m/s, drew "-0.0" before).
#[test]
fn a_constant_input_in_a_replayed_drive_gets_distinct_ticks_and_no_minus_zero() {
    let tmp = tempfile::tempdir().unwrap();
    let review = replay("drives/jackknife.log", tmp.path());
    let csv = std::fs::read_to_string(review.join("advisory.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "road_wheel_deg").unwrap();
    let values: HashSet<&str> = lines.map(|l| l.split(',').nth(col).unwrap()).collect();
    assert_eq!(values.len(), 1, "steering not constant: {values:?}");
    let steer: f64 = values.iter().next().unwrap().parse().unwrap();
    let number = |t: &serde_json::Value| -> f64 {
        let text = t.as_str().unwrap();
        text.parse()
            .unwrap_or_else(|_| panic!("tick {text:?} is not a number"))
    };
    let mut checked = 0;
    for plot in ["inputs.png", "hitch.png", "trajectory.png"] {
        for axes in plot_axes(&review.join(plot)) {
            for key in ["x_ticks", "y_ticks"] {
                for tick in axes[key].as_array().unwrap() {
                    let text = tick.as_str().unwrap();
                    assert!(
                        !(text.starts_with('-') && number(tick) == 0.0),
                        "{plot} {}: a tick reads {text:?}",
                        axes["panel"]
                    );
                    checked += 1;
                }
            }
            if axes["panel"] != "(c) inputs: road-wheel angle" {
                continue;
            }
            let range = &axes["y_range"];
            let (lo, hi) = (range[0].as_f64().unwrap(), range[1].as_f64().unwrap());
            assert!(
                lo <= steer - 0.99 && hi >= steer + 0.99,
                "y axis {lo}..{hi} for a constant {steer}"
            );
            let ticks: Vec<f64> = axes["y_ticks"]
                .as_array()
                .unwrap()
                .iter()
                .map(number)
                .collect();
            let texts: HashSet<&str> = axes["y_ticks"]
                .as_array()
                .unwrap()
                .iter()
                .map(|t| t.as_str().unwrap())
                .collect();
            assert!(ticks.len() >= 3, "ticks {ticks:?}");
            assert_eq!(texts.len(), ticks.len(), "repeated tick labels: {ticks:?}");
            assert!(
                ticks.windows(2).all(|w| w[1] > w[0]),
                "ticks not increasing: {ticks:?}"
            );
            assert!(
                ticks.iter().all(|t| (lo - 0.05..=hi + 0.05).contains(t)),
                "ticks {ticks:?} outside {lo}..{hi}"
            );
            println!("road-wheel {steer} deg constant: y axis {lo:.3}..{hi:.3}, ticks {ticks:?}");
        }
    }
    assert!(checked > 20, "only {checked} ticks recorded");
}

/// The status block's colour (its left-most pixels) in a `render` frame.
fn status_block_color(extra: &[&str]) -> [u8; 3] {
    let tmp = tempfile::tempdir().unwrap();
    let png = tmp.path().join("frame.png");
    let out = bin()
        .args(["render", "--steer-deg", "0", "--out"])
        .arg(&png)
        .args(extra)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "render failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let image = Image::load(&png);
    image.at(3, image.height - 3)
}

#[test]
fn the_status_block_is_not_green_ok_beside_a_missing_input() {
    let ok = status_block_color(&["--hitch-deg", "0"]);
    assert!(
        ok[1] > ok[0] && ok[1] > ok[2],
        "all inputs valid: green, got {ok:?}"
    );
    let degraded = status_block_color(&["--hitch-deg", "0", "--status", "NO WHEEL SPEED"]);
    // The amber of the status messages (255, 172, 60 before RGB565).
    assert!(
        degraded[0] > 240 && (150..200).contains(&degraded[1]) && degraded[2] < 90,
        "NO WHEEL SPEED shown beside a block of {degraded:?}: expected amber, not {ok:?}"
    );
    // A warning shown already says more, and keeps its colour.
    let lost = status_block_color(&["--hitch-lost", "--status", "NO WHEEL SPEED"]);
    assert!(
        lost[0] == lost[1] || lost[1] == lost[2] || lost[0].abs_diff(lost[2]) < 24,
        "no advice: grey, got {lost:?}"
    );
}

fn readme() -> String {
    std::fs::read_to_string(manifest("README.md")).unwrap()
}

#[test]
fn install_defaults_to_the_headunit_build_without_its_debug_info() {
    let cargo: toml::Value =
        toml::from_str(&std::fs::read_to_string(manifest("Cargo.toml")).unwrap()).unwrap();
    let headunit = &cargo["profile"]["headunit"];
    assert_eq!(headunit["inherits"].as_str(), Some("release"));
    assert!(
        matches!(headunit["strip"].as_str(), Some("debuginfo" | "symbols"))
            || headunit["strip"].as_bool() == Some(true),
        "[profile.headunit] keeps its debug info: {headunit:?}"
    );
    // deploy/install in a tree with no build: it names the head-unit build
    // and how to make it.
    let tmp = tempfile::tempdir().unwrap();
    let project = tmp.path().join("project");
    std::fs::create_dir_all(project.join("deploy")).unwrap();
    for f in ["install", "unit.sh", "trailer-advisor.service"] {
        std::fs::copy(manifest("deploy").join(f), project.join("deploy").join(f)).unwrap();
    }
    let root = tmp.path().join("root");
    std::fs::create_dir_all(root.join("etc")).unwrap();
    std::fs::write(root.join("etc/passwd"), "").unwrap();
    std::fs::write(root.join("etc/group"), "").unwrap();
    let out = Command::new(project.join("deploy/install"))
        .arg("--prefix-root")
        .arg(&root)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    let expected = format!(
        "no binary at {}: build it first with 'cargo build --profile headunit'",
        project.join("target/headunit/trailer-advisor").display()
    );
    assert!(
        stderr.contains(&expected),
        "expected `{expected}` in:\n{stderr}"
    );
    assert!(readme().contains("cargo build --profile headunit\n    sudo deploy/install"));
}

/// The fenced block that follows `heading` in the README.
fn readme_block(heading: &str) -> String {
    let text = readme();
    let at = text
        .find(heading)
        .unwrap_or_else(|| panic!("no `{heading}` in the README"));
    let rest = &text[at..];
    let start = rest.find("```sh\n").unwrap() + "```sh\n".len();
    let end = start + rest[start..].find("```").unwrap();
    rest[start..end].to_owned()
}

#[test]
fn the_vcan_recipe_is_what_the_readme_quotes_and_what_the_harness_runs() {
    let script = std::fs::read_to_string(manifest("scripts/vcan-recipe")).unwrap();
    let block = readme_block("### Trying the daemon on a virtual bus by hand");
    assert!(
        script.contains(&block),
        "the README's recipe is not scripts/vcan-recipe's:\n{block}"
    );
    let syntax = Command::new("bash")
        .arg("-n")
        .arg(manifest("scripts/vcan-recipe"))
        .output()
        .unwrap();
    assert!(
        syntax.status.success(),
        "{}",
        String::from_utf8_lossy(&syntax.stderr)
    );
    // Every command of the recipe, as the vcan harness runs it.
    let harness = std::fs::read_to_string(manifest("tests/vcan.rs")).unwrap()
        + &std::fs::read_to_string(manifest("tests/vcan_harness/mod.rs")).unwrap();
    for (recipe, harness_form) in [
        (
            "ip link add dev \"$IFACE\" type vcan",
            r#"ip(&["link", "add", "dev", name, "type", "vcan"])"#,
        ),
        (
            "ip link set \"$IFACE\" up",
            r#"ip(&["link", "set", name, "up"])"#,
        ),
        ("candump -L \"$IFACE\"", r#"Command::new("candump")"#),
        ("candump -L \"$IFACE\"", r#".args(["-L", "-r", "4194304"])"#),
        (
            "run --config firmware-config/default.toml --iface \"$IFACE\" --no-display",
            r#".arg("run")"#,
        ),
        (
            "--iface \"$IFACE\" --no-display",
            r#"command.arg("--no-display")"#,
        ),
        (
            "sim drives/jackknife.toml --to \"$IFACE\"",
            r#".arg(manifest("drives/jackknife.toml"))"#,
        ),
        (
            "sim drives/jackknife.toml --to \"$IFACE\"",
            r#".arg("--to")"#,
        ),
        ("replay \"$OUT/bus.log\" --config", r#".arg("replay")"#),
    ] {
        assert!(block.contains(recipe), "the recipe lost `{recipe}`");
        assert!(
            harness.contains(harness_form),
            "the vcan harness no longer runs `{recipe}` (looked for `{harness_form}`)"
        );
    }
}

#[test]
fn the_readme_states_the_setup_facts_the_code_has() {
    let text = readme();
    let cargo: toml::Value =
        toml::from_str(&std::fs::read_to_string(manifest("Cargo.toml")).unwrap()).unwrap();
    let msrv = cargo["package"]["rust-version"].as_str().unwrap();
    assert!(
        text.contains(&format!("**Rust ≥ {msrv}, from rustup**")),
        "README lacks Rust ≥ {msrv}"
    );
    assert!(text.contains("eval \"$(scripts/fetch-test-deps)\""));
    assert!(text.contains("sudo OPENDBC_DIR=\"$OPENDBC_DIR\""));
    // Every DBC a shipped config names is named by its file name.
    for entry in std::fs::read_dir(manifest("firmware-config")).unwrap() {
        let path = entry.unwrap().path();
        let config = std::fs::read_to_string(&path).unwrap();
        let value: toml::Value = toml::from_str(&config).unwrap();
        let dbc = value
            .get("can")
            .and_then(|c| c.get("dbc"))
            .and_then(|d| d.as_str());
        if let Some(dbc) = dbc {
            let name = dbc.rsplit('/').next().unwrap();
            assert!(
                text.contains(name),
                "{}: its DBC {name} is not in the README",
                path.display()
            );
        }
    }
    // The unit's watchdog comment says what the daemon does: a ping every
    // half period, from the cycle (src/daemon/state.rs).
    let unit = std::fs::read_to_string(manifest("deploy/trailer-advisor.service")).unwrap();
    assert!(unit.contains("pings the watchdog from its advisory cycle, once every half"));
    assert!(!unit.contains("every cycle summary"));
}

/// Runs the binary with `args`, asserting it succeeds.
fn run_ok(args: &[&str], out: &Path) {
    let run = bin().args(args).arg(out).output().unwrap();
    assert!(
        run.status.success(),
        "{args:?} failed: {}",
        String::from_utf8_lossy(&run.stderr)
    );
}

#[test]
fn the_docs_figures_are_what_the_commands_the_readme_names_draw_now() {
    let tmp = tempfile::tempdir().unwrap();
    let t = tmp.path();
    // The README's recipes: replay of the two park drives (Figs. 11, 12 and
    // the overlay at t = 26 s, frame 1300 at 50 Hz), the virtual-steer
    // study (Figs. 6, 7) and the render of "How to read the screen".
    run_ok(
        &["replay", "drives/park-fig11.log", "--out"],
        &t.join("r11"),
    );
    run_ok(
        &["replay", "drives/park-fig12.log", "--no-render", "--out"],
        &t.join("r12"),
    );
    run_ok(
        &["sim", "study", "virtual-steer", "--out"],
        &t.join("study"),
    );
    run_ok(
        &["render", "--hitch-deg", "20", "--steer-deg", "5", "--out"],
        &t.join("screen.png"),
    );
    let readme = readme();
    assert!(readme.contains("--hitch-deg 20 --steer-deg 5 --out docs/screen.png"));
    let mut pairs = vec![
        ("docs/screen.png".to_owned(), t.join("screen.png")),
        (
            "docs/figures/overlay-fig11-26s.png".to_owned(),
            t.join("r11/frames/frame-001300.png"),
        ),
    ];
    for fig in ["fig6-hitch-behind", "fig7-hitch-in-front"] {
        pairs.push((
            format!("docs/figures/{fig}.png"),
            t.join(format!("study/{fig}.png")),
        ));
    }
    for (n, review) in [("11", "r11"), ("12", "r12")] {
        for plot in ["trajectory", "hitch", "inputs"] {
            pairs.push((
                format!("docs/figures/fig{n}-{plot}.png"),
                t.join(format!("{review}/{plot}.png")),
            ));
        }
    }
    // Every PNG under docs/ is one of them.
    let mut listed: Vec<String> = pairs.iter().map(|(d, _)| d.clone()).collect();
    listed.sort();
    let mut found = vec!["docs/screen.png".to_owned()];
    for entry in std::fs::read_dir(manifest("docs/figures")).unwrap() {
        let name = entry.unwrap().file_name().into_string().unwrap();
        found.push(format!("docs/figures/{name}"));
    }
    found.sort();
    assert_eq!(listed, found, "docs/ PNGs without a recipe in this test");
    let mut stale = Vec::new();
    for (doc, made) in &pairs {
        assert!(readme.contains(doc.as_str()), "README does not show {doc}");
        let (old, new) = (Image::load(&manifest(doc)), Image::load(made));
        if (old.width, old.height) != (new.width, new.height) {
            stale.push(format!(
                "{doc}: {}x{} against {}x{}",
                old.width, old.height, new.width, new.height
            ));
            continue;
        }
        let differ = old
            .rgb
            .chunks(3)
            .zip(new.rgb.chunks(3))
            .filter(|(a, b)| a != b)
            .count();
        if differ > 0 {
            stale.push(format!(
                "{doc}: {differ} pixels differ from {}",
                made.display()
            ));
        }
        let software = software_chunk(&manifest(doc));
        if software.as_deref() != Some("trailer-advisor") {
            stale.push(format!("{doc}: Software chunk {software:?}"));
        }
    }
    assert!(
        stale.is_empty(),
        "stale docs figures:\n{}",
        stale.join("\n")
    );
}
