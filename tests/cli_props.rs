//! A CLI-level property test: the built binary on random, mutated inputs.
//!
//! Each case copies a shipped config (`firmware-config/*.toml` on the
//! reference DBC), `dbc/reference.dbc`, the start of a shipped drive
//! (`drives/*.log`) and a shipped scenario (`drives/*.toml`) into a fresh
//! temporary folder, mutates them (keys deleted, duplicated or given
//! out-of-range, non-finite, huge or ill-typed values; DBC lines deleted,
//! duplicated or with a token replaced; log lines with bad hex, a wrong
//! length, time going backwards, garbage), and runs one subcommand (`check`,
//! `predict`, `render`, `replay`, `sim`, `sim soak`) with random flags from
//! its own list, writing only under `out/`. For every run:
//!
//! - the exit status is 0 or 2 (the README's rule: 0 done, 2 every refusal
//!   and every error; no other status), and on 2 stderr's first line starts
//!   with `error:`;
//! - no panic (no `panicked` on stderr, no 101, no signal);
//! - no input changed and nothing written outside `out/` (every file of
//!   the folder hashed before and after);
//! - no staging folder (`.NAME.partial-PID`) left;
//! - on 0 from `replay` with the reference mapping intact, every value
//!   `advisory.csv` marks valid (steering wheel, hitch angle, speed, and the
//!   direction by the gear or standstill behind it) is one
//!   that some frame of the log carried, decoded here from the reference
//!   DBC's layouts by a decoder of this file's own;
//! - each run ends within [`CASE_TIMEOUT`] (else it is killed and the case
//!   fails).
//!
//! `CLI_PROPS_CASES` sets the number of cases (default [`DEFAULT_CASES`]).
//! Failures found and not yet fixed are kept below as explicit, ignored
//! regression tests.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use proptest::prelude::*;
use proptest::test_runner::{Config as ProptestConfig, FileFailurePersistence, TestRunner};
use std::collections::{BTreeMap, BTreeSet};
use std::hash::{Hash, Hasher};
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const DEFAULT_CASES: u32 = 200;
const CASE_TIMEOUT: Duration = Duration::from_secs(20);
/// Lines of a drive a case starts from (about 1.5 s of the reference bus).
const LOG_LINES: usize = 500;

const CONFIGS: [&str; 3] = [
    "default.toml",
    "car-short-trailer.toml",
    "semi-tractor.toml",
];
const LOGS: [&str; 5] = [
    "park-fig11.log",
    "park-fig12.log",
    "jackknife.log",
    "faults.log",
    "semi-reverse.log",
];
const SCENARIOS: [&str; 5] = [
    "park-fig11.toml",
    "park-fig12.toml",
    "jackknife.toml",
    "faults.toml",
    "semi-reverse.toml",
];

fn manifest(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

// ---------------------------------------------------------------- mutations

/// A value put where a TOML value was.
const TOML_VALUES: [&str; 22] = [
    "nan",
    "inf",
    "-inf",
    "1e300",
    "-1e300",
    "1e-300",
    "0",
    "-0.0",
    "-1",
    "0.5",
    "99999999999999999999",
    "9223372036854775807",
    "-9223372036854775808",
    "\"text\"",
    "\"\"",
    "true",
    "[]",
    "[1, 2]",
    "{}",
    "0x7FFFFFFF",
    "\"../dbc/none.dbc\"",
    "[[0.0, 0.0], [1e300, 1e300]]",
];

/// A line put into a config.
const TOML_LINES: [&str; 8] = [
    "[vehicle]",
    "bogus = 1",
    "= =",
    "\u{0}",
    "[[can]]",
    "[can.messages.NOPE]",
    "name = \"\u{202e}x\"",
    "\u{feff}",
];

#[derive(Debug, Clone)]
enum TextMut {
    Delete(usize),
    Duplicate(usize),
    /// The value after `=` on a `key = value` line.
    SetValue(usize, &'static str),
    /// The number after `=` multiplied.
    Scale(usize, f64),
    Insert(usize, &'static str),
}

fn toml_mut() -> impl Strategy<Value = TextMut> {
    let at = any::<usize>();
    prop_oneof![
        at.prop_map(TextMut::Delete),
        at.prop_map(TextMut::Duplicate),
        (at, proptest::sample::select(&TOML_VALUES[..])).prop_map(|(i, v)| TextMut::SetValue(i, v)),
        (
            at,
            proptest::sample::select(&[-1.0, 0.0, 1e-6, 10.0, 1000.0, 1e12][..])
        )
            .prop_map(|(i, f)| TextMut::Scale(i, f)),
        (at, proptest::sample::select(&TOML_LINES[..])).prop_map(|(i, l)| TextMut::Insert(i, l)),
    ]
}

/// Applies line mutations; lines that are blank or comments are skipped
/// when choosing, so that most mutations hit a key.
fn apply_toml(text: &str, muts: &[TextMut]) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    for m in muts {
        let keys: Vec<usize> = (0..lines.len())
            .filter(|&i| {
                let l = lines[i].trim();
                !l.is_empty() && !l.starts_with('#')
            })
            .collect();
        if keys.is_empty() {
            break;
        }
        let pick = |i: usize| keys[i % keys.len()];
        match *m {
            TextMut::Delete(i) => {
                lines.remove(pick(i));
            }
            TextMut::Duplicate(i) => {
                let at = pick(i);
                lines.insert(at, lines[at].clone());
            }
            TextMut::SetValue(i, v) => {
                let at = pick(i);
                if let Some((key, _)) = lines[at].split_once('=') {
                    lines[at] = format!("{key}= {v}");
                }
            }
            TextMut::Scale(i, f) => {
                let at = pick(i);
                if let Some((key, value)) = lines[at].split_once('=') {
                    let value = value.split('#').next().unwrap_or("").trim();
                    if let Ok(x) = value.parse::<f64>() {
                        lines[at] = format!("{key}= {:?}", x * f);
                    }
                }
            }
            TextMut::Insert(i, l) => lines.insert(pick(i), l.to_owned()),
        }
    }
    let mut out = lines.join("\n");
    out.push('\n');
    out
}

const DBC_TOKENS: [&str; 14] = [
    "0",
    "-1",
    "999999",
    "4294967295",
    "(0,0)",
    "(1e300,0)",
    "(0.1,1e300)",
    "[0|0]",
    "[5|-5]",
    "0|64@1+",
    "63|16@0-",
    "\"",
    "BO_",
    ":",
];

#[derive(Debug, Clone)]
enum DbcMut {
    Delete(usize),
    Duplicate(usize),
    Token(usize, usize, &'static str),
}

fn dbc_mut() -> impl Strategy<Value = DbcMut> {
    let at = any::<usize>();
    prop_oneof![
        at.prop_map(DbcMut::Delete),
        at.prop_map(DbcMut::Duplicate),
        (at, 0usize..8, proptest::sample::select(&DBC_TOKENS[..]))
            .prop_map(|(i, t, v)| DbcMut::Token(i, t, v)),
    ]
}

/// Mutations hit the message and signal lines.
fn apply_dbc(text: &str, muts: &[DbcMut]) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    for m in muts {
        let hits: Vec<usize> = (0..lines.len())
            .filter(|&i| {
                let l = lines[i].trim_start();
                l.starts_with("BO_ ") || l.starts_with("SG_ ") || l.starts_with("VAL_ ")
            })
            .collect();
        if hits.is_empty() {
            break;
        }
        let pick = |i: usize| hits[i % hits.len()];
        match *m {
            DbcMut::Delete(i) => {
                lines.remove(pick(i));
            }
            DbcMut::Duplicate(i) => {
                let at = pick(i);
                lines.insert(at, lines[at].clone());
            }
            DbcMut::Token(i, t, v) => {
                let at = pick(i);
                let mut tokens: Vec<&str> = lines[at].split_whitespace().collect();
                let t = t % tokens.len().max(1);
                if t < tokens.len() {
                    tokens[t] = v;
                }
                lines[at] = format!(" {}", tokens.join(" "));
            }
        }
    }
    let mut out = lines.join("\n");
    out.push('\n');
    out
}

const LOG_GARBAGE: [&str; 12] = [
    "hello world",
    "\u{feff}(1765000000.000000) can0 110#00",
    "(1765000000.000000) can0 110##1000102030405060708",
    "(1765000000.000000) can0 110#R",
    "(1765000000.000000) can0 20000080#0000000000000000",
    "(9999999999.999999) can0 110#0000000000000000",
    "(0.000000) can0 18FF2A42#0000000000000000",
    "(1765000000.000000) can1 1A0#5010000000000000",
    "()",
    "(1765000000.000000) can0 110#0",
    "\u{0}\u{1}\u{2}",
    "(1765000000.000000)  can0  110#00.11.22.33.44.55.66.77",
];

#[derive(Debug, Clone)]
enum LogMut {
    Delete(usize),
    Duplicate(usize),
    /// Two lines swapped: time goes backwards.
    Swap(usize, usize),
    /// A character of the data replaced (bad hex).
    BadHex(usize, usize, char),
    /// The data cut to this many hex digits (wrong length, odd digits).
    Cut(usize, usize),
    /// Bytes appended (more than the DBC length, or than 8).
    Extend(usize, usize),
    /// The timestamp replaced.
    Time(usize, &'static str),
    Insert(usize, &'static str),
    /// The id replaced.
    Id(usize, &'static str),
}

fn log_mut() -> impl Strategy<Value = LogMut> {
    let at = any::<usize>();
    prop_oneof![
        at.prop_map(LogMut::Delete),
        at.prop_map(LogMut::Duplicate),
        (at, at).prop_map(|(a, b)| LogMut::Swap(a, b)),
        (
            at,
            0usize..16,
            proptest::sample::select(&['G', 'x', ' ', '#', '.', 'f'][..])
        )
            .prop_map(|(i, p, c)| LogMut::BadHex(i, p, c)),
        (at, 0usize..16).prop_map(|(i, n)| LogMut::Cut(i, n)),
        (at, 1usize..60).prop_map(|(i, n)| LogMut::Extend(i, n)),
        (
            at,
            proptest::sample::select(
                &[
                    "(0.000000)",
                    "(1.5)",
                    "(-1.000000)",
                    "(1764999999.000000)",
                    "(1765000100.000000)",
                    "(9223372036.854775)",
                    "(99999999999.000000)",
                    "(1765000000.000000000)",
                ][..]
            )
        )
            .prop_map(|(i, t)| LogMut::Time(i, t)),
        (at, proptest::sample::select(&LOG_GARBAGE[..])).prop_map(|(i, l)| LogMut::Insert(i, l)),
        (
            at,
            proptest::sample::select(
                &[
                    "7FF", "800", "1FFFFFFF", "110", "1A0", "18FF2A42", "00000110", "3C0"
                ][..]
            )
        )
            .prop_map(|(i, id)| LogMut::Id(i, id)),
    ]
}

fn apply_log(lines: &[String], muts: &[LogMut]) -> String {
    let mut lines = lines.to_vec();
    for m in muts {
        if lines.is_empty() {
            lines.push(String::new());
        }
        let n = lines.len();
        let frame_part = |l: &str| l.rfind(' ').map(|i| i + 1).unwrap_or(0);
        match *m {
            LogMut::Delete(i) => {
                lines.remove(i % n);
            }
            LogMut::Duplicate(i) => {
                let l = lines[i % n].clone();
                lines.insert(i % n, l);
            }
            LogMut::Swap(a, b) => lines.swap(a % n, b % n),
            LogMut::BadHex(i, p, c) => {
                let l = &mut lines[i % n];
                if let Some(hash) = l.find('#') {
                    let at = hash + 1 + p;
                    if at < l.len() && l.is_char_boundary(at) && l.is_char_boundary(at + 1) {
                        l.replace_range(at..at + 1, &c.to_string());
                    }
                }
            }
            LogMut::Cut(i, k) => {
                let l = &mut lines[i % n];
                if let Some(hash) = l.find('#') {
                    let end = (hash + 1 + k).min(l.len());
                    if l.is_char_boundary(end) {
                        l.truncate(end);
                    }
                }
            }
            LogMut::Extend(i, k) => lines[i % n].push_str(&"A5".repeat(k)),
            LogMut::Time(i, t) => {
                let l = &mut lines[i % n];
                if let Some(close) = l.find(')') {
                    l.replace_range(..=close, t);
                }
            }
            LogMut::Insert(i, g) => lines.insert(i % n, g.to_owned()),
            LogMut::Id(i, id) => {
                let l = &mut lines[i % n];
                let start = frame_part(l);
                if let Some(hash) = l[start..].find('#') {
                    l.replace_range(start..start + hash, id);
                }
            }
        }
    }
    let mut out = lines.join("\n");
    out.push('\n');
    out
}

// ---------------------------------------------------------------- arguments

/// A number given to a flag.
const NUMBERS: [&str; 24] = [
    "0",
    "1",
    "-1",
    "5",
    "20",
    "-20",
    "33",
    "-33",
    "75",
    "90",
    "0.5",
    "-0.5",
    "1e9",
    "-1e9",
    "nan",
    "-nan",
    "inf",
    "-inf",
    "1e400",
    "1e-300",
    "abc",
    "",
    "99999999999999999999",
    "-0",
];
const SIZES: [&str; 10] = [
    "0", "1", "239", "240", "320", "800", "8192", "8193", "-5", "100000",
];

#[derive(Debug, Clone)]
enum Sub {
    Check {
        dbc: bool,
    },
    Predict {
        flags: Vec<(&'static str, &'static str)>,
        json: bool,
    },
    Render {
        flags: Vec<(&'static str, &'static str)>,
        raw: bool,
        png: bool,
        hitch_lost: bool,
        status: Option<&'static str>,
    },
    Replay {
        dbc: bool,
        strict: bool,
        no_render: bool,
        jobs: Option<&'static str>,
        frames_every: Option<&'static str>,
        twice: bool,
    },
    Sim {
        scenario: usize,
    },
    Soak {
        hours: &'static str,
        seed: u64,
    },
}

fn number() -> impl Strategy<Value = &'static str> {
    proptest::sample::select(&NUMBERS[..])
}

fn predict_flags() -> impl Strategy<Value = Vec<(&'static str, &'static str)>> {
    const NAMES: [&str; 8] = [
        "--hitch-deg",
        "--steer-deg",
        "--speed",
        "--horizon",
        "--virtual-steer-deg",
        "--wheelbase-m",
        "--hitch-offset-m",
        "--trailer-length-m",
    ];
    proptest::collection::vec((proptest::sample::select(&NAMES[..]), number()), 0..6).prop_map(
        |mut v| {
            // Usually the two required flags, so that the model runs.
            v.insert(0, ("--steer-deg", "5"));
            v.insert(0, ("--hitch-deg", "10"));
            v
        },
    )
}

fn render_flags() -> impl Strategy<Value = Vec<(&'static str, &'static str)>> {
    let numeric = proptest::sample::select(&["--hitch-deg", "--steer-deg", "--speed"][..]);
    let size = proptest::sample::select(&["--width", "--height"][..]);
    let one = prop_oneof![
        (numeric, number()),
        (size, proptest::sample::select(&SIZES[..])),
        Just("--rotation").prop_flat_map(|f| (
            Just(f),
            proptest::sample::select(&["0", "90", "180", "270", "45", "-90"][..])
        )),
        Just("--pixel-format").prop_flat_map(|f| (
            Just(f),
            proptest::sample::select(&["rgb565", "xbgr8888", "rgb888", "rgb555", ""][..])
        )),
    ];
    proptest::collection::vec(one, 0..4).prop_map(|mut v| {
        v.insert(0, ("--steer-deg", "-5"));
        v.insert(0, ("--hitch-deg", "20"));
        v
    })
}

fn sub() -> impl Strategy<Value = Sub> {
    prop_oneof![
        1 => any::<bool>().prop_map(|dbc| Sub::Check { dbc }),
        1 => (predict_flags(), any::<bool>()).prop_map(|(flags, json)| Sub::Predict { flags, json }),
        1 => (
            render_flags(),
            any::<bool>(),
            any::<bool>(),
            proptest::bool::weighted(0.2),
            proptest::option::weighted(
                0.2,
                proptest::sample::select(&["CRC ERRORS: STEERING", "a\nb", ""][..])
            )
        )
            .prop_map(|(flags, raw, png, hitch_lost, status)| Sub::Render {
                flags,
                raw,
                png,
                hitch_lost,
                status
            }),
        4 => (
            any::<bool>(),
            proptest::bool::weighted(0.2),
            proptest::bool::weighted(0.7),
            proptest::option::weighted(0.2, proptest::sample::select(&["0", "1", "2", "257"][..])),
            proptest::option::weighted(
                0.3,
                proptest::sample::select(&["0", "1", "25", "100000", "-1"][..])
            ),
            proptest::bool::weighted(0.15),
        )
            .prop_map(
                |(dbc, strict, no_render, jobs, frames_every, twice)| Sub::Replay {
                    dbc,
                    strict,
                    no_render,
                    jobs,
                    frames_every,
                    twice
                }
            ),
        1 => (0..SCENARIOS.len()).prop_map(|scenario| Sub::Sim { scenario }),
        1 => (
            proptest::sample::select(&["0.001", "0.001", "0.002", "0.0005", "nan", "-1"][..]),
            0u64..1000
        )
            .prop_map(|(hours, seed)| Sub::Soak { hours, seed }),
    ]
}

#[derive(Debug, Clone)]
struct Case {
    config: usize,
    config_muts: Vec<TextMut>,
    dbc_muts: Vec<DbcMut>,
    log: usize,
    log_muts: Vec<LogMut>,
    scenario_muts: Vec<TextMut>,
    sub: Sub,
}

fn case() -> impl Strategy<Value = Case> {
    (
        0..CONFIGS.len(),
        // Often untouched, so that the later stages run too.
        prop_oneof![3 => Just(vec![]), 2 => proptest::collection::vec(toml_mut(), 1..3)],
        prop_oneof![3 => Just(vec![]), 1 => proptest::collection::vec(dbc_mut(), 1..3)],
        0..LOGS.len(),
        prop_oneof![1 => Just(vec![]), 4 => proptest::collection::vec(log_mut(), 1..8)],
        prop_oneof![1 => Just(vec![]), 1 => proptest::collection::vec(toml_mut(), 1..3)],
        sub(),
    )
        .prop_map(
            |(config, config_muts, dbc_muts, log, log_muts, scenario_muts, sub)| Case {
                config,
                config_muts,
                dbc_muts,
                log,
                log_muts,
                scenario_muts,
                sub,
            },
        )
}

// ---------------------------------------------------------------- the run

/// Every file under `root` (relative path to a hash of its bytes; folders
/// with no content hash).
fn snapshot(root: &Path) -> BTreeMap<PathBuf, u64> {
    let mut out = BTreeMap::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for e in entries.flatten() {
            let path = e.path();
            let rel = path.strip_prefix(root).unwrap().to_path_buf();
            let meta = std::fs::symlink_metadata(&path).unwrap();
            if meta.is_dir() {
                out.insert(rel, 0);
                stack.push(path);
            } else {
                let mut h = std::collections::hash_map::DefaultHasher::new();
                std::fs::read(&path).unwrap_or_default().hash(&mut h);
                out.insert(rel, h.finish() | 1);
            }
        }
    }
    out
}

struct Prepared {
    dir: tempfile::TempDir,
    args: Vec<String>,
    /// The reference mapping is intact: the validity check applies.
    reference_mapping: bool,
}

/// The config's role mapping, which the validity check decodes by.
fn mapping_block(config: &str) -> &str {
    let start = config.find("[can.steering_wheel_angle]").unwrap();
    let end = config.find("[can.messages.SAS_STEERING]").unwrap();
    &config[start..end]
}

fn prepare(case: &Case) -> Prepared {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    std::fs::create_dir(root.join("in")).unwrap();
    std::fs::create_dir(root.join("out")).unwrap();
    let original = std::fs::read_to_string(manifest("firmware-config").join(CONFIGS[case.config]))
        .unwrap()
        .replace("\"../dbc/reference.dbc\"", "\"reference.dbc\"");
    let config = apply_toml(&original, &case.config_muts);
    std::fs::write(root.join("in/config.toml"), &config).unwrap();
    let dbc = apply_dbc(
        &std::fs::read_to_string(manifest("dbc/reference.dbc")).unwrap(),
        &case.dbc_muts,
    );
    std::fs::write(root.join("in/reference.dbc"), &dbc).unwrap();
    let log_lines: Vec<String> = std::fs::read_to_string(manifest("drives").join(LOGS[case.log]))
        .unwrap()
        .lines()
        .take(LOG_LINES)
        .map(str::to_owned)
        .collect();
    std::fs::write(
        root.join("in/drive.log"),
        apply_log(&log_lines, &case.log_muts),
    )
    .unwrap();
    let reference_mapping = case.dbc_muts.is_empty() && config.contains(mapping_block(&original));

    let s = |x: &str| x.to_owned();
    let mut args: Vec<String> = Vec::new();
    match &case.sub {
        Sub::Check { dbc } => {
            args.extend([s("check"), s("--config"), s("in/config.toml")]);
            if *dbc {
                args.extend([s("--dbc"), s("in/reference.dbc")]);
            }
        }
        Sub::Predict { flags, json } => {
            args.extend([s("predict"), s("--config"), s("in/config.toml")]);
            for (f, v) in once_each(flags, false) {
                args.extend([s(f), s(v)]);
            }
            if *json {
                args.push(s("--json"));
            }
        }
        Sub::Render {
            flags,
            raw,
            png,
            hitch_lost,
            status,
        } => {
            args.extend([s("render"), s("--config"), s("in/config.toml")]);
            for (f, v) in once_each(flags, *hitch_lost) {
                args.extend([s(f), s(v)]);
            }
            if *png {
                args.extend([s("--out"), s("out/frame.png")]);
            }
            if *raw {
                args.extend([s("--raw"), s("out/frame.raw")]);
            }
            if *hitch_lost {
                args.push(s("--hitch-lost"));
            }
            if let Some(t) = status {
                args.extend([s("--status"), s(t)]);
            }
        }
        Sub::Replay {
            dbc,
            strict,
            no_render,
            jobs,
            frames_every,
            twice,
        } => {
            args.extend([s("replay"), s("in/drive.log")]);
            if *twice {
                std::fs::copy(root.join("in/drive.log"), root.join("in/second.log")).unwrap();
                args.push(s("in/second.log"));
            }
            args.extend([
                s("--config"),
                s("in/config.toml"),
                s("--out"),
                s("out/review"),
            ]);
            if *dbc {
                args.extend([s("--dbc"), s("in/reference.dbc")]);
            }
            if *strict {
                args.push(s("--strict"));
            }
            if *no_render {
                args.push(s("--no-render"));
            }
            if let Some(j) = jobs {
                args.extend([s("--jobs"), s(j)]);
            }
            if let Some(n) = frames_every {
                args.extend([s("--frames-every"), s(n)]);
            }
        }
        Sub::Sim { scenario } => {
            let text =
                std::fs::read_to_string(manifest("drives").join(SCENARIOS[*scenario])).unwrap();
            let text = rewrite_scenario_config(&text);
            std::fs::write(
                root.join("in/scenario.toml"),
                apply_toml(&text, &case.scenario_muts),
            )
            .unwrap();
            args.extend([
                s("sim"),
                s("in/scenario.toml"),
                s("--out"),
                s("out/sim.log"),
            ]);
        }
        Sub::Soak { hours, seed } => {
            args.extend([
                s("sim"),
                s("soak"),
                s("--hours"),
                s(hours),
                s("--seed"),
                seed.to_string(),
                s("--render-fps"),
                s("0"),
                s("--config"),
                s("in/config.toml"),
                s("--json"),
                s("out/soak.json"),
            ]);
        }
    }
    Prepared {
        dir,
        args,
        reference_mapping,
    }
}

/// Each flag once, its last value (repeated and conflicting flags are
/// `tests/bad_input.rs`'s); no `--hitch-deg` beside `--hitch-lost`.
fn once_each(
    flags: &[(&'static str, &'static str)],
    hitch_lost: bool,
) -> Vec<(&'static str, &'static str)> {
    let mut out: Vec<(&'static str, &'static str)> = Vec::new();
    for &(f, v) in flags {
        if hitch_lost && f == "--hitch-deg" {
            continue;
        }
        match out.iter_mut().find(|(g, _)| *g == f) {
            Some(slot) => slot.1 = v,
            None => out.push((f, v)),
        }
    }
    out
}

/// A scenario's `config = "../firmware-config/X.toml"` pointed at the
/// case's (mutated) config beside it.
fn rewrite_scenario_config(text: &str) -> String {
    text.lines()
        .map(|l| {
            if l.trim_start().starts_with("config") && l.contains("firmware-config") {
                "config = \"config.toml\"".to_owned()
            } else {
                l.to_owned()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
        + "\n"
}

struct Ran {
    code: Option<i32>,
    stdout: String,
    stderr: String,
    timed_out: bool,
}

fn run(root: &Path, args: &[String]) -> Ran {
    let logs = tempfile::tempdir().unwrap();
    let out_path = logs.path().join("stdout");
    let err_path = logs.path().join("stderr");
    let mut child = Command::new(env!("CARGO_BIN_EXE_trailer-advisor"))
        .args(args)
        .current_dir(root)
        .env_remove("OPENDBC_DIR")
        .env_remove("UPDATE_GOLDEN")
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&out_path).unwrap())
        .stderr(std::fs::File::create(&err_path).unwrap())
        .spawn()
        .unwrap();
    let began = Instant::now();
    let mut timed_out = false;
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if began.elapsed() > CASE_TIMEOUT {
            timed_out = true;
            let _ = child.kill();
            break child.wait().unwrap();
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    let read = |p: &Path| {
        let mut s = Vec::new();
        std::fs::File::open(p).unwrap().read_to_end(&mut s).unwrap();
        String::from_utf8_lossy(&s).into_owned()
    };
    Ran {
        code: status.code(),
        stdout: read(&out_path),
        stderr: read(&err_path),
        timed_out,
    }
}

// ------------------------------------------- the independent bus decoder

/// Values the log's frames carried, decoded from the reference DBC's
/// layouts (SAS_STEERING.SteeringWheelAngle 16|16@1- x0.1;
/// WHEEL_SPEEDS.WheelSpeedRL/RR 40|12@1+ and 52|12@1+ x0.01, the rear-axle
/// speed their mean; HITCH_ANGLE.HitchAngle 23|16@0- x0.01), in
/// thousandths (the CSV's resolution).
#[derive(Debug, Default)]
struct Carried {
    steering: BTreeSet<i64>,
    speed: BTreeSet<i64>,
    hitch: BTreeSet<i64>,
    /// Raw `WHEEL_SPEEDS.GearPosition` values (the reference mapping:
    /// park 0, reverse 1, neutral 2, drive 3).
    gears: BTreeSet<u8>,
}

fn milli(x: f64) -> i64 {
    (x * 1000.0).round() as i64
}

fn carried(log: &str) -> Carried {
    let mut c = Carried::default();
    for line in log.lines() {
        let Some(frame) = line.split_whitespace().nth(2) else {
            continue;
        };
        let Some((id, data)) = frame.split_once('#') else {
            continue;
        };
        let data: String = data.chars().filter(|ch| *ch != '.').collect();
        if !data.len().is_multiple_of(2) || data.starts_with(['#', 'R']) {
            continue;
        }
        let Some(bytes) = (0..data.len() / 2)
            .map(|i| u8::from_str_radix(data.get(2 * i..2 * i + 2)?, 16).ok())
            .collect::<Option<Vec<u8>>>()
        else {
            continue;
        };
        let Ok(id_value) = u32::from_str_radix(id, 16) else {
            continue;
        };
        let extended = id.len() == 8;
        let mut padded = [0u8; 8];
        let n = bytes.len().min(8);
        padded[..n].copy_from_slice(&bytes[..n]);
        let le = u64::from_le_bytes(padded);
        match (id_value, extended) {
            (0x110, false) if bytes.len() >= 4 => {
                let raw = i16::from_le_bytes([bytes[2], bytes[3]]);
                c.steering.insert(milli(f64::from(raw) * 0.1));
            }
            (0x1A0, false) if bytes.len() >= 2 => {
                c.gears.insert(((le >> 12) & 0xF) as u8);
                if bytes.len() < 7 {
                    continue;
                }
                let rl = ((le >> 40) & 0xFFF) as f64 * 0.01;
                let rr = ((le >> 52) & 0xFFF) as f64 * 0.01;
                c.speed.insert(milli((rl + rr) / 2.0));
            }
            (0x18FF_2A42, true) if bytes.len() >= 4 => {
                let raw = i16::from_be_bytes([bytes[2], bytes[3]]);
                c.hitch.insert(milli(f64::from(raw) * 0.01));
            }
            _ => {}
        }
    }
    c
}

/// Every valid value of `advisory.csv` against what the bus carried;
/// returns what does not match.
fn valid_values_not_carried(csv: &str, bus: &Carried) -> Vec<String> {
    let mut lines = csv.lines();
    let Some(header) = lines.next() else {
        return vec!["advisory.csv is empty".into()];
    };
    let cols: Vec<&str> = header.split(',').collect();
    let col = |name: &str| cols.iter().position(|c| *c == name);
    let checks = [
        ("valid_steering", "steering_wheel_deg", &bus.steering),
        ("valid_wheel_speed", "speed_mps", &bus.speed),
        ("valid_hitch", "hitch_deg", &bus.hitch),
    ];
    let mut wrong = Vec::new();
    for (valid, value, set) in checks {
        let (Some(v), Some(x)) = (col(valid), col(value)) else {
            wrong.push(format!("advisory.csv has no {valid} or {value}"));
            continue;
        };
        for (row, line) in lines.clone().enumerate() {
            let fields: Vec<&str> = line.split(',').collect();
            if fields.get(v) != Some(&"1") {
                continue;
            }
            let got = fields.get(x).and_then(|f| f.parse::<f64>().ok());
            let ok = got.is_some_and(|g| {
                let m = milli(g.abs());
                let near = |k: i64| set.range(k - 1..=k + 1).next().is_some();
                near(milli(g)) || (value == "speed_mps" && near(m))
            });
            if !ok && wrong.len() < 5 {
                wrong.push(format!(
                    "row {}: {value} = {:?} marked valid, but no frame carried it",
                    row + 2,
                    fields.get(x)
                ));
            }
        }
    }
    wrong.extend(directions_not_carried(csv, bus));
    wrong
}

/// Every valid `direction` of `advisory.csv` against the gears and speeds
/// the bus carried: `forward` needs a frame in drive, `reverse` one in
/// reverse, `stopped` one in park or neutral or a speed of at most
/// 0.1 m/s.
fn directions_not_carried(csv: &str, bus: &Carried) -> Vec<String> {
    let mut lines = csv.lines();
    let cols: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |name: &str| cols.iter().position(|c| *c == name);
    let (Some(v), Some(x)) = (col("valid_direction"), col("direction")) else {
        return vec!["advisory.csv has no valid_direction or direction".into()];
    };
    let standing = bus.speed.range(..=100).next().is_some();
    let mut wrong = Vec::new();
    for (row, line) in lines.enumerate() {
        let fields: Vec<&str> = line.split(',').collect();
        if fields.get(v) != Some(&"1") {
            continue;
        }
        let got = fields.get(x).copied().unwrap_or("");
        let ok = match got {
            "forward" => bus.gears.contains(&3),
            "reverse" => bus.gears.contains(&1),
            "stopped" => bus.gears.contains(&0) || bus.gears.contains(&2) || standing,
            _ => false,
        };
        if !ok && wrong.len() < 5 {
            wrong.push(format!(
                "row {}: direction = {got:?} marked valid, but no frame carried that gear (gears {:?})",
                row + 2,
                bus.gears
            ));
        }
    }
    wrong
}

// ------------------------------------------------------------ the property

fn partial_left(root: &Path) -> Vec<PathBuf> {
    snapshot(root)
        .into_keys()
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with('.') && n.contains(".partial-"))
        })
        .collect()
}

/// Runs one case; `Err` says what went wrong.
fn check_case(case: &Case) -> Result<(), String> {
    let p = prepare(case);
    let root = p.dir.path();
    let before = snapshot(root);
    let ran = run(root, &p.args);
    let after = snapshot(root);
    let cmd = format!("trailer-advisor {}", shell_words(&p.args));
    let first = ran.stderr.lines().next().unwrap_or("");
    if std::env::var_os("CLI_PROPS_VERBOSE").is_some() {
        eprintln!("{:?} {cmd}: {first}", ran.code);
    }
    let mut problems = Vec::new();
    if ran.timed_out {
        problems.push(format!("did not end within {CASE_TIMEOUT:?}: killed"));
    }
    match ran.code {
        Some(0) => {}
        Some(2) if !first.starts_with("error:") => {
            problems.push(format!("exit 2 without an `error:` first line: {first:?}"));
        }
        Some(2) => {}
        Some(code) => problems.push(format!("exit {code}")),
        None if !ran.timed_out => problems.push("killed by a signal".into()),
        None => {}
    }
    if ran.stderr.contains("panicked") {
        problems.push("panicked".into());
    }
    for (path, hash) in &before {
        if path.starts_with("out") {
            continue;
        }
        match after.get(path) {
            None => problems.push(format!("{} removed", path.display())),
            Some(h) if h != hash => problems.push(format!("{} changed", path.display())),
            Some(_) => {}
        }
    }
    for path in after.keys() {
        if !path.starts_with("out") && !before.contains_key(path) {
            problems.push(format!("{} written outside out/", path.display()));
        }
    }
    for path in partial_left(root) {
        problems.push(format!("staging folder left: {}", path.display()));
    }
    if ran.code == Some(0)
        && p.reference_mapping
        && let Sub::Replay { twice: false, .. } = case.sub
    {
        let log = std::fs::read_to_string(root.join("in/drive.log")).unwrap_or_default();
        match std::fs::read_to_string(root.join("out/review/advisory.csv")) {
            Ok(csv) => problems.extend(valid_values_not_carried(&csv, &carried(&log))),
            Err(e) => problems.push(format!("exit 0 but no out/review/advisory.csv: {e}")),
        }
    }
    if problems.is_empty() {
        Ok(())
    } else {
        Err(format!(
            "{}\n  command: {cmd}\n  exit: {:?}\n  stderr: {}\n  stdout: {}",
            problems.join("; "),
            ran.code,
            ran.stderr
                .lines()
                .take(6)
                .collect::<Vec<_>>()
                .join("\n          "),
            ran.stdout
                .lines()
                .take(3)
                .collect::<Vec<_>>()
                .join("\n          "),
        ))
    }
}

fn shell_words(args: &[String]) -> String {
    args.iter()
        .map(|a| {
            if a.is_empty() || a.contains([' ', '\n', '"', '\'']) {
                format!("{a:?}")
            } else {
                a.clone()
            }
        })
        .collect::<Vec<_>>()
        .join(" ")
}

fn cases() -> u32 {
    std::env::var("CLI_PROPS_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(DEFAULT_CASES)
}

#[test]
fn every_command_on_mutated_inputs_exits_cleanly_and_writes_only_its_output() {
    let config = ProptestConfig {
        cases: cases(),
        max_shrink_iters: 300,
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/cli_props.proptest-regressions"
        )))),
        ..ProptestConfig::default()
    };
    let mut runner = TestRunner::new(config);
    let began = Instant::now();
    let result = runner.run(&case(), |case| {
        check_case(&case).map_err(TestCaseError::fail)
    });
    eprintln!(
        "cli_props: {} cases in {:.1} s",
        cases(),
        began.elapsed().as_secs_f64()
    );
    if let Err(e) = result {
        panic!("{e}");
    }
}

// ------------------------------------------------------------- regressions

/// The unmutated inputs through every command pass: the property holds
/// where nothing is wrong (and so its checks do not refuse everything).
#[test]
fn unmutated_inputs_pass_every_check() {
    for sub in [
        Sub::Check { dbc: true },
        Sub::Predict {
            flags: vec![("--hitch-deg", "10"), ("--steer-deg", "5")],
            json: true,
        },
        Sub::Render {
            flags: vec![("--hitch-deg", "20"), ("--steer-deg", "-5")],
            raw: true,
            png: true,
            hitch_lost: false,
            status: None,
        },
        Sub::Replay {
            dbc: false,
            strict: true,
            no_render: true,
            jobs: None,
            frames_every: None,
            twice: false,
        },
        Sub::Sim { scenario: 2 },
        Sub::Soak {
            hours: "0.001",
            seed: 1,
        },
    ] {
        let case = Case {
            config: 0,
            config_muts: vec![],
            dbc_muts: vec![],
            log: 0,
            log_muts: vec![],
            scenario_muts: vec![],
            sub,
        };
        let p = prepare(&case);
        assert!(p.reference_mapping);
        let ran = run(p.dir.path(), &p.args);
        assert_eq!(ran.code, Some(0), "{:?}: {}", p.args, ran.stderr);
        check_case(&case).unwrap();
    }
}

/// The validity check can fail: a CSV row marking a value valid that no
/// frame carried is caught.
#[test]
fn a_valid_value_no_frame_carried_is_caught() {
    let log = "(1.000000) can0 110#0000E80300000000\n(1.010000) can0 18FF2A42#0000FF3800000000\n";
    let bus = carried(log);
    // 0x03E8 = 1000 -> 100.0 deg; 0xFF38 = -200 -> -2.00 deg.
    assert!(bus.steering.contains(&100_000));
    assert!(bus.hitch.contains(&-2_000));
    let header = "time_s,steering_wheel_deg,speed_mps,direction,hitch_deg,valid_steering,valid_wheel_speed,valid_direction,valid_hitch";
    let good = format!("{header}\n0.0,100.000,0.0,reverse,-2.000,1,0,0,1\n");
    assert_eq!(valid_values_not_carried(&good, &bus), Vec::<String>::new());
    let bad = format!("{header}\n0.0,0.000,0.0,reverse,-2.000,1,0,0,1\n");
    assert_eq!(valid_values_not_carried(&bad, &bus).len(), 1);
    // A gear the bus carried (0x1A0 byte 1 high nibble: reverse = 1), and
    // one it did not.
    let bus = carried("(1.000000) can0 1A0#0010000000000000\n");
    assert_eq!(bus.gears, BTreeSet::from([1]));
    let reverse = format!("{header}\n0.0,0.000,0.0,reverse,0.000,0,0,1,0\n");
    assert_eq!(
        valid_values_not_carried(&reverse, &bus),
        Vec::<String>::new()
    );
    let forward = format!("{header}\n0.0,0.000,0.0,forward,0.000,0,0,1,0\n");
    assert_eq!(valid_values_not_carried(&forward, &bus).len(), 1);
}
