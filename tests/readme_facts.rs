//! The README's facts a new user following it once found wrong, each checked against what the program does, through
//! the binary: the README's words are read from the README, the program's
//! behaviour from its outputs, and the two must agree.
//!
//! - the opendbc DBC file each real-vehicle config names;
//! - the ranges of `trailer.body_front_m`/`body_rear_m` and the two
//!   `track_m` (with their `width_m`): `check` accepts each bound and
//!   refuses a step past it, naming the key;
//! - what `report.html` shows and links;
//! - `summary.json`'s `warning_cycles` (cycles, not seconds) and `events`
//!   (a count, the rows of the page's events table);
//! - `render` without `--config`;
//! - `sim study virtual-steer`'s flags and `virtual-steer.csv`'s columns;
//! - the unit's comment on the watchdog against the pings the daemon sends
//!   under the unit's `WatchdogSec`.

// Helpers outside #[test] functions are test code too: a panic is the report.
#![allow(clippy::unwrap_used)]

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn manifest(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_trailer-advisor"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c.stdin(Stdio::null());
    c
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().unwrap()
}

fn run_ok(args: &[&str]) -> Output {
    let out = run(args);
    assert!(
        out.status.success(),
        "{args:?}: {}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn readme() -> String {
    std::fs::read_to_string(manifest("README.md")).unwrap()
}

/// The README table row (a line starting with `| `) whose first cell
/// starts with `first`: its cells, trimmed.
fn row(readme: &str, first: &str) -> Vec<String> {
    let line = readme
        .lines()
        .find(|l| l.starts_with("| ") && l[2..].starts_with(first))
        .unwrap_or_else(|| panic!("README has no table row starting {first:?}"));
    line.trim_matches('|')
        .split(" | ")
        .map(|c| c.trim().to_owned())
        .collect()
}

/// The `code spans` of a text.
fn code_spans(text: &str) -> Vec<String> {
    text.split('`')
        .skip(1)
        .step_by(2)
        .map(str::to_owned)
        .collect()
}

#[test]
fn the_readme_names_the_dbc_file_each_real_vehicle_config_maps() {
    let readme = readme();
    for (config, opendbc) in [
        ("hyundai-genesis.toml", true),
        ("ford-trailer-aid.toml", true),
    ] {
        let text = std::fs::read_to_string(manifest("firmware-config").join(config)).unwrap();
        let value: toml::Value = toml::from_str(&text).unwrap();
        let dbc = value["can"]["dbc"].as_str().unwrap();
        // The sentence of "Shipped CAN mappings" about this config quotes
        // the path as the config writes it: the first code span after
        // "`NAME` maps".
        let at = readme
            .find(&format!("`{config}` maps "))
            .unwrap_or_else(|| panic!("README does not say what {config} maps"));
        let said = code_spans(&readme[at + config.len() + 2..])
            .into_iter()
            .next();
        assert_eq!(said.as_deref(), Some(dbc), "README's DBC of {config}");
        // Where the DBCs are fetched, the file is there and `check` loads it.
        if opendbc && let Some(dir) = std::env::var_os("OPENDBC_DIR") {
            let file = dbc.replace("${OPENDBC_DIR}", &dir.to_string_lossy());
            assert!(Path::new(&file).is_file(), "{config}: no {file}");
            let path = format!("firmware-config/{config}");
            let out = run_ok(&["check", "--config", &path]);
            let name = dbc.rsplit('/').next().unwrap();
            assert!(
                String::from_utf8_lossy(&out.stdout).contains(name),
                "check --config {path} does not name {name}"
            );
        } else {
            println!("OPENDBC_DIR not set: {config}'s DBC not loaded");
        }
    }
}

/// A bound as the README writes it: a number, a key of the same section
/// (`` `width_m` ``), or a key plus a number (`` `body_front_m` + 0.1 ``).
fn bound(text: &str, section: &toml::Value) -> f64 {
    let text = text.trim();
    if let Some(rest) = text.strip_prefix('`') {
        let (key, tail) = rest.split_once('`').unwrap();
        let base = section[key].as_float().unwrap();
        let tail = tail.trim();
        return match tail.strip_prefix('+') {
            Some(d) => base + d.trim().parse::<f64>().unwrap(),
            None if tail.is_empty() => base,
            None => panic!("cannot read the bound {text:?}"),
        };
    }
    text.parse()
        .unwrap_or_else(|_| panic!("cannot read the bound {text:?}"))
}

/// The `n`th range of a `A..B; C..D` cell: its low and its high bound.
fn ranges_lo(cell: &str, n: usize) -> String {
    cell.split(';')
        .nth(n)
        .unwrap()
        .split_once("..")
        .unwrap()
        .0
        .to_owned()
}

fn ranges_hi(cell: &str, n: usize) -> String {
    cell.split(';')
        .nth(n)
        .unwrap()
        .split_once("..")
        .unwrap()
        .1
        .to_owned()
}

/// `default.toml` with `section.key = value` for each of `values`, its DBC path made absolute,
/// in `dir`; `check`'s result.
fn check_with(dir: &Path, section: &str, values: &[(&str, f64)]) -> Output {
    let text = std::fs::read_to_string(manifest("firmware-config/default.toml")).unwrap();
    let mut doc: toml::Table = toml::from_str(&text).unwrap();
    for (key, value) in values {
        doc[section].as_table_mut().unwrap()[*key] = toml::Value::Float(*value);
    }
    let dbc = manifest("dbc/reference.dbc").display().to_string();
    doc["can"].as_table_mut().unwrap()["dbc"] = toml::Value::String(dbc);
    let path = dir.join("vehicle.toml");
    std::fs::write(&path, toml::to_string(&doc).unwrap()).unwrap();
    bin()
        .args(["check", "--config"])
        .arg(&path)
        .output()
        .unwrap()
}

#[test]
fn the_body_and_track_ranges_are_what_check_accepts() {
    let readme = readme();
    let defaults: toml::Table =
        toml::from_str(&std::fs::read_to_string(manifest("firmware-config/default.toml")).unwrap())
            .unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let mut figures = Vec::new();
    // Each row names two keys and gives their ranges as `A..B; C..D`.
    for (first, section, keys) in [
        (
            "`trailer.body_front_m`, `trailer.body_rear_m`",
            "trailer",
            ["body_front_m", "body_rear_m"],
        ),
        (
            "`vehicle.width_m`, `vehicle.track_m`",
            "vehicle",
            ["width_m", "track_m"],
        ),
        (
            "`trailer.width_m`, `trailer.track_m`",
            "trailer",
            ["width_m", "track_m"],
        ),
    ] {
        let cells = row(&readme, first);
        assert_eq!(cells[1], "m", "{first}: unit");
        let ranges: Vec<&str> = cells[2].split(';').collect();
        assert_eq!(ranges.len(), 2, "{first}: ranges {:?}", cells[2]);
        let values = &defaults[section];
        for (key, range) in keys.iter().zip(ranges) {
            let (lo, hi) = range.split_once("..").unwrap();
            let (lo, hi) = (bound(lo, values), bound(hi, values));
            let name = format!("{section}.{key}");
            // The other key of the row where it bounds this one: the rear
            // at its largest while the front moves, the track at its
            // smallest while the width does.
            let other = match *key {
                "body_front_m" => Some(("body_rear_m", bound(&ranges_hi(&cells[2], 1), values))),
                "width_m" => Some(("track_m", bound(&ranges_lo(&cells[2], 1), values))),
                _ => None,
            };
            for (value, accepted) in [
                (lo, true),
                (hi, true),
                (lo - 0.01, false),
                (hi + 0.01, false),
            ] {
                let out = check_with(
                    tmp.path(),
                    section,
                    &[(*key, value)].into_iter().chain(other).collect::<Vec<_>>(),
                );
                let stderr = String::from_utf8_lossy(&out.stderr);
                if accepted {
                    assert!(
                        out.status.success(),
                        "README gives {name} {lo}..{hi}, but check refuses {value}: {stderr}"
                    );
                } else {
                    assert_eq!(
                        out.status.code(),
                        Some(2),
                        "README gives {name} {lo}..{hi}, but check accepts {value}"
                    );
                    assert!(
                        stderr.contains(&format!("{name} = ")),
                        "the refusal of {name} = {value} does not name it: {stderr}"
                    );
                }
            }
            figures.push(format!("{name} {lo}..={hi}"));
        }
    }
    println!(
        "accepted at both bounds, refused 0.01 past: {}",
        figures.join(", ")
    );
}

/// `replay drives/jackknife.log` with everything rendered, into `dir`.
fn review(dir: &Path) -> PathBuf {
    let out = dir.join("review");
    let run = bin()
        .args(["replay", "drives/jackknife.log", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    out
}

/// The values of `attr="..."` in an HTML text.
fn attributes(html: &str, attr: &str) -> Vec<String> {
    let pattern = format!("{attr}=\"");
    html.split(&pattern)
        .skip(1)
        .map(|s| s[..s.find('"').unwrap()].to_owned())
        .collect()
}

#[test]
fn report_html_shows_and_links_what_the_readme_says() {
    let readme = readme();
    let cell = &row(&readme, "`report.html`")[1];
    // "the animation, the three plots, ..., with links to `a`, `b` and `c`.
    // The PNGs in `frames/` are not on the page"
    let (before, after) = cell.split_once("The PNGs in").unwrap();
    let (_, links) = before.split_once("with links to").unwrap();
    let said_links: BTreeSet<String> = code_spans(links).into_iter().collect();
    assert!(
        after.contains("`frames/` are not on the page"),
        "README cell: {cell}"
    );
    assert!(cell.contains("the plots, the events table and the summary"));
    let tmp = tempfile::tempdir().unwrap();
    let dir = review(tmp.path());
    let html = std::fs::read_to_string(dir.join("report.html")).unwrap();
    let hrefs: BTreeSet<String> = attributes(&html, "href").into_iter().collect();
    assert_eq!(hrefs, said_links, "report.html links against the README");
    let images: BTreeSet<String> = attributes(&html, "src").into_iter().collect();
    let expected: BTreeSet<String> = [
        "animation.png",
        "trajectory.png",
        "hitch.png",
        "inputs.png",
        "trailer.png",
    ]
    .into_iter()
    .map(str::to_owned)
    .collect();
    assert_eq!(images, expected, "report.html images");
    assert!(!html.contains("frames/"), "report.html refers to frames/");
    assert!(
        dir.join("frames").is_dir(),
        "the review has no frames/ to leave out"
    );
    for file in hrefs.iter().chain(&images) {
        assert!(
            dir.join(file).is_file(),
            "report.html names {file}, not in the review"
        );
    }
    assert!(html.contains("<table id=\"events\">") && html.contains("<pre id=\"summary\">"));
    println!("report.html: images {images:?}, links {hrefs:?}");
}

#[test]
fn summary_json_counts_cycles_per_warning_level_and_events() {
    let readme = readme();
    let cell = &row(&readme, "`summary.json`")[1];
    assert!(
        cell.contains("the number of cycles at each warning level (`warning_cycles`; a cycle is 1/`daemon.cycle_hz` s)"),
        "{cell}"
    );
    assert!(
        cell.contains(
            "the number of events (`events`; the events themselves are the table in `report.html`)"
        ),
        "{cell}"
    );
    let tmp = tempfile::tempdir().unwrap();
    let dir = review(tmp.path());
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    // The keys the cell names are summary.json's.
    for key in ["complete", "rejected_frames", "warning_cycles", "events"] {
        assert!(
            cell.contains(&format!("`{key}`")) || cell.contains(&format!("`\"{key}\"")),
            "{key}"
        );
        assert!(summary.get(key).is_some(), "summary.json has no {key:?}");
    }
    assert_eq!(summary["complete"], true);
    // warning_cycles: whole numbers of cycles, over the four levels, that
    // add up to the cycles (not seconds: 5.3 s of drive at 50 Hz).
    let levels = summary["warning_cycles"].as_object().unwrap();
    let names: Vec<&str> = levels.keys().map(String::as_str).collect();
    assert_eq!(
        names,
        ["none", "caution", "jackknife_imminent", "unavailable"]
    );
    let total: u64 = levels.values().map(|v| v.as_u64().unwrap()).sum();
    let cycles = summary["cycles"].as_u64().unwrap();
    assert_eq!(total, cycles, "warning_cycles do not add up to the cycles");
    let rows = std::fs::read_to_string(dir.join("advisory.csv"))
        .unwrap()
        .lines()
        .count() as u64
        - 1;
    assert_eq!(cycles, rows, "cycles against advisory.csv's rows");
    // events: a count, the rows of report.html's events table.
    let events = summary["events"].as_u64().expect("events is a count");
    let html = std::fs::read_to_string(dir.join("report.html")).unwrap();
    let table = &html[html.find("<table id=\"events\">").unwrap()..];
    let table = &table[..table.find("</table>").unwrap()];
    let table_rows = table.matches("<tr><td>").count() as u64;
    assert_eq!(events, table_rows, "events against report.html's table");
    assert!(events > 0);
    println!("warning_cycles {levels:?} = {cycles} cycles; events {events}");
}

#[test]
fn render_needs_no_config() {
    let readme = readme();
    let cells = row(
        &readme,
        "`trailer-advisor render [--config FILE] (--hitch-deg A",
    );
    assert!(
        cells[1].contains("(config default `firmware-config/default.toml`)"),
        "{}",
        cells[1]
    );
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a.png"), tmp.path().join("b.png"));
    let args = ["render", "--hitch-deg", "20", "--steer-deg", "5", "--out"];
    let without = bin().args(args).arg(&a).output().unwrap();
    assert!(
        without.status.success(),
        "render without --config: {}",
        String::from_utf8_lossy(&without.stderr)
    );
    let with = bin()
        .args(args)
        .arg(&b)
        .args(["--config", "firmware-config/default.toml"])
        .output()
        .unwrap();
    assert!(with.status.success());
    assert_eq!(
        std::fs::read(&a).unwrap(),
        std::fs::read(&b).unwrap(),
        "render without --config is not render of default.toml"
    );
}

#[test]
fn sim_study_flags_and_its_csv_columns_are_the_readmes() {
    let readme = readme();
    let cells = row(&readme, "`trailer-advisor sim study virtual-steer");
    let help =
        String::from_utf8(run_ok(&["sim", "study", "virtual-steer", "--help"]).stdout).unwrap();
    let mut flags = Vec::new();
    for line in help.lines() {
        let line = line.trim_start();
        let flag = line
            .split([' ', ','])
            .find(|w| w.starts_with("--"))
            .filter(|_| line.starts_with('-'));
        if let Some(flag) = flag
            && flag != "--help"
        {
            flags.push(flag.to_owned());
        }
    }
    assert!(flags.len() >= 3, "flags in --help: {flags:?}");
    for flag in &flags {
        assert!(
            cells[0].contains(&format!("[{flag} ")),
            "README's usage lacks {flag}: {}",
            cells[0]
        );
        assert!(
            cells[1].contains(&format!("`{flag}`")),
            "README does not explain {flag}"
        );
        // The default --help gives is the one the README gives.
        let line = help.lines().find(|l| l.contains(flag.as_str())).unwrap();
        if let Some((_, default)) = line.split_once("[default: ") {
            let default = default.trim_end_matches(']');
            let after = &cells[1][cells[1].find(&format!("`{flag}`")).unwrap()..];
            let said = after
                .split_once("(default `")
                .and_then(|(_, d)| d.split_once('`'))
                .map(|(d, _)| d);
            assert_eq!(said, Some(default), "README's default of {flag}");
        }
    }
    let columns = code_spans(&cells[1])
        .into_iter()
        .find(|s| s.starts_with("figure,"))
        .unwrap_or_else(|| panic!("README gives no virtual-steer.csv columns"));
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("study");
    let run = bin()
        .args(["sim", "study", "virtual-steer", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let csv = std::fs::read_to_string(out.join("virtual-steer.csv")).unwrap();
    assert_eq!(
        csv.lines().next(),
        Some(columns.as_str()),
        "virtual-steer.csv header"
    );
    // "every 10 ms sample": within one figure and direction, time steps by 0.01 s.
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    let mut steps = 0;
    for pair in rows.windows(2) {
        if pair[0][..2] == pair[1][..2] {
            let dt: f64 = pair[1][2].parse::<f64>().unwrap() - pair[0][2].parse::<f64>().unwrap();
            assert!((dt - 0.01).abs() < 1e-6, "a step of {dt} s in {pair:?}");
            steps += 1;
        }
    }
    assert!(steps > 100);
    for png in ["fig6-hitch-behind.png", "fig7-hitch-in-front.png"] {
        assert!(
            cells[1].contains(&format!("`{png}`")),
            "README does not name {png}"
        );
        assert!(out.join(png).is_file(), "the study wrote no {png}");
    }
    println!("flags {flags:?}; {} rows of {columns}", rows.len());
}

/// `WatchdogSec=` of the unit, in seconds.
fn watchdog_sec(unit: &str) -> f64 {
    let value = unit
        .lines()
        .find_map(|l| l.strip_prefix("WatchdogSec="))
        .unwrap()
        .trim();
    value
        .strip_suffix('s')
        .unwrap_or(value)
        .parse()
        .unwrap_or_else(|_| panic!("WatchdogSec={value}"))
}

#[test]
fn the_units_watchdog_comment_is_what_the_daemon_does() {
    use std::os::unix::net::UnixDatagram;
    let unit = std::fs::read_to_string(manifest("deploy/trailer-advisor.service")).unwrap();
    let period = watchdog_sec(&unit);
    // "# The daemon pings the watchdog ..., once every half\n# WatchdogSec (1 s)"
    let comment: String = unit
        .lines()
        .filter_map(|l| l.strip_prefix("# "))
        .collect::<Vec<_>>()
        .join(" ");
    let said = comment
        .split("once every half WatchdogSec (")
        .nth(1)
        .and_then(|r| r.split(" s)").next())
        .unwrap_or_else(|| panic!("the unit's comment: {comment}"));
    let said: f64 = said.parse().unwrap();
    assert_eq!(
        said,
        period / 2.0,
        "the comment's half of WatchdogSec={period}s"
    );
    assert!(
        readme().contains(&format!("(Type=notify with a {period} s watchdog,")),
        "README's Deployment does not give WatchdogSec={period}s"
    );
    // The daemon under the unit's WatchdogSec, as systemd starts it
    // (NOTIFY_SOCKET, WATCHDOG_USEC), on an interface that does not exist:
    // the cycle, and its pings, run without a bus.
    let tmp = tempfile::tempdir().unwrap();
    let socket_path = tmp.path().join("notify");
    let socket = UnixDatagram::bind(&socket_path).unwrap();
    socket
        .set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let mut daemon = bin()
        .args([
            "run",
            "--config",
            "firmware-config/default.toml",
            "--iface",
            "ta-nosuch0",
            "--no-display",
        ])
        .env("NOTIFY_SOCKET", &socket_path)
        .env("WATCHDOG_USEC", format!("{}", (period * 1e6) as u64))
        .env_remove("WATCHDOG_PID")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let started = Instant::now();
    let listen = Duration::from_secs_f64(period * 2.0 + 0.5);
    let mut pings = Vec::new();
    let mut ready = None;
    let mut buf = [0u8; 256];
    while started.elapsed() < listen {
        if let Ok(n) = socket.recv(&mut buf) {
            let t = started.elapsed().as_secs_f64();
            let text = String::from_utf8_lossy(&buf[..n]).into_owned();
            if text.contains("WATCHDOG=1") {
                pings.push(t);
            }
            if text.contains("READY=1") {
                ready.get_or_insert(t);
            }
        }
    }
    let _ = nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(daemon.id() as i32),
        nix::sys::signal::Signal::SIGTERM,
    );
    let _ = daemon.wait();
    let ready = ready.unwrap_or_else(|| panic!("no READY=1 in {listen:?}"));
    let mut marks = vec![ready];
    marks.extend(&pings);
    let gaps: Vec<f64> = marks.windows(2).map(|w| w[1] - w[0]).collect();
    println!("WatchdogSec {period} s: READY at {ready:.3} s, pings {pings:.3?}, gaps {gaps:.3?}");
    assert!(pings.len() >= 3, "{} pings in {listen:?}", pings.len());
    // Every half period, to the 20 ms cycle (and a busy host's delay).
    for gap in &gaps {
        assert!(
            (gap - period / 2.0).abs() <= 0.15,
            "a ping {gap:.3} s after the last, the comment says every {said} s"
        );
    }
}
