//! `trailer-advisor replay`: recorded drives through the advisor, into a
//! review folder per log.

use anyhow::{Context, Result, bail};
use std::fs::File;
use std::io::{BufWriter, IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;
use trailer_advisor::advisory::WarningLevel;
use trailer_advisor::config::Config;
use trailer_advisor::pipeline::{CycleOutput, Pipeline};
use trailer_advisor::replay::{ReplaySink, ReplayStats, replay};
use trailer_advisor::review::{
    self, CSV_HEADER, EventTracker, PlotExtras, PlotRow, ReviewCycle, StagedDir, io_error,
};
use trailer_advisor::sim::scenario::Scenario;

/// The drive replayed when no log is given.
pub const BUNDLED_DRIVE: &str = "drives/park-fig11.log";

#[derive(Debug, clap::Args)]
pub struct Args {
    /// candump logs (`candump -l` format). Default: the bundled drive.
    logs: Vec<PathBuf>,
    /// Vehicle configuration (its [can] section maps the DBC's signals).
    #[arg(long, default_value = "firmware-config/default.toml")]
    config: PathBuf,
    /// DBC overriding the config's `can.dbc`.
    #[arg(long)]
    dbc: Option<PathBuf>,
    /// Output folder (with several logs: one subfolder per log).
    #[arg(long, default_value = "review")]
    out: PathBuf,
    /// Fail on the first line that cannot be read, instead of counting it.
    #[arg(long)]
    strict: bool,
    /// Logs replayed in parallel.
    #[arg(long, default_value_t = 1)]
    jobs: usize,
}

/// Logs larger than this are refused: they are read into memory whole.
const MAX_LOG_BYTES: u64 = 4 << 30;

pub fn run(args: &Args) -> Result<()> {
    let config = Config::load(&args.config)?;
    let logs = if args.logs.is_empty() {
        vec![PathBuf::from(BUNDLED_DRIVE)]
    } else {
        args.logs.clone()
    };
    if args.jobs == 0 || args.jobs > 256 {
        bail!("--jobs {}: expected 1..=256", args.jobs);
    }
    // Fail early, before any work, on a broken config or DBC.
    Pipeline::new(&config, args.dbc.as_deref())?;
    let targets: Vec<(PathBuf, PathBuf)> = if logs.len() == 1 {
        vec![(logs[0].clone(), args.out.clone())]
    } else {
        let mut seen = std::collections::BTreeSet::new();
        logs.iter()
            .map(|log| {
                let stem = log
                    .file_stem()
                    .map_or_else(|| "log".into(), |s| s.to_string_lossy().into_owned());
                let mut name = stem.clone();
                let mut n = 1;
                while !seen.insert(name.clone()) {
                    n += 1;
                    name = format!("{stem}-{n}");
                }
                (log.clone(), args.out.join(name))
            })
            .collect()
    };
    let show_progress = std::io::stderr().is_terminal() && targets.len() == 1;
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results: Vec<(usize, Result<String>)> = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..args.jobs.min(targets.len()))
            .map(|_| {
                scope.spawn(|| {
                    let mut done = Vec::new();
                    loop {
                        let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some((log, out)) = targets.get(i) else {
                            break;
                        };
                        done.push((i, replay_one(log, out, &config, args, show_progress)));
                    }
                    done
                })
            })
            .collect();
        workers
            .into_iter()
            .flat_map(|w| w.join().unwrap_or_default())
            .collect()
    });
    let mut results = results;
    results.sort_by_key(|(i, _)| *i);
    let mut failed = 0;
    for (i, result) in &results {
        match result {
            Ok(line) => println!("{line}"),
            Err(e) => {
                failed += 1;
                eprintln!("error: {}: {e:#}", targets[*i].0.display());
            }
        }
    }
    if results.len() != targets.len() {
        bail!(
            "{} of {} replays did not finish",
            targets.len() - results.len(),
            targets.len()
        );
    }
    if failed > 0 {
        bail!("{failed} of {} logs failed", targets.len());
    }
    Ok(())
}

/// Writes the review folder's streaming parts as cycles arrive.
struct ReviewSink {
    csv: BufWriter<File>,
    log: BufWriter<File>,
    rows: Vec<PlotRow>,
    events: EventTracker,
    warning_cycles: [u64; 4],
    max_abs_hitch_deg: f64,
    min_margin_deg: Option<f64>,
    first_imminent_s: Option<f64>,
    hitch_offset_m: f64,
    trailer_length_m: f64,
    t0_ns: Option<i64>,
    io_error: Option<std::io::Error>,
}

impl ReplaySink for ReviewSink {
    fn cycle(&mut self, out: &CycleOutput) {
        let a = &out.advisory;
        let t0 = *self.t0_ns.get_or_insert(a.time_ns);
        // Times in the review are relative to the first frame.
        let mut relative = a.clone();
        relative.time_ns -= t0;
        let invalid = out.invalid_summary();
        let cycle = ReviewCycle {
            advisory: &relative,
            invalid: &invalid,
        };
        let t = relative.time_ns as f64 * 1e-9;
        self.events.observe(t, a.warning, &invalid);
        self.warning_cycles[usize::from(a.warning.code())] += 1;
        if let Some(h) = a.inputs.hitch_angle_rad {
            self.max_abs_hitch_deg = self.max_abs_hitch_deg.max(h.to_degrees().abs());
        }
        if let Some(m) = a.jackknife_margin_rad {
            let m = m.to_degrees();
            self.min_margin_deg = Some(self.min_margin_deg.map_or(m, |x: f64| x.min(m)));
        }
        if a.warning == WarningLevel::JackknifeImminent && self.first_imminent_s.is_none() {
            self.first_imminent_s = Some(t);
        }
        self.rows.push(PlotRow::of(
            &relative,
            self.hitch_offset_m,
            self.trailer_length_m,
        ));
        let mut write = || -> std::io::Result<()> {
            self.csv.write_all(review::csv_row(&cycle).as_bytes())?;
            if let Some(frame) = &out.frame {
                trailer_advisor::candump::write_line(&mut self.log, a.time_ns, "can0", frame)?;
            }
            Ok(())
        };
        if let Err(e) = write()
            && self.io_error.is_none()
        {
            self.io_error = Some(e);
        }
    }
}

/// The ground truth beside a simulated log (`X.truth.csv` for `X.log`):
/// (time, hitch deg, trailer yaw deg, trailer axle x, y).
fn load_truth(log: &Path) -> Result<Option<Vec<[f64; 5]>>> {
    let path = log.with_extension("truth.csv");
    if !path.exists() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate().skip(1) {
        let f: Vec<f64> = line
            .split(',')
            .map(|x| x.parse().unwrap_or(f64::NAN))
            .collect();
        if f.len() < 8 || f.iter().take(8).any(|x| !x.is_finite()) {
            bail!("{}:{}: expected 10 numeric columns", path.display(), i + 1);
        }
        rows.push([f[0], f[5], f[4], f[6], f[7]]);
    }
    Ok(Some(rows))
}

fn replay_one(
    log: &Path,
    out: &Path,
    config: &Config,
    args: &Args,
    show_progress: bool,
) -> Result<String> {
    let started = Instant::now();
    let size = std::fs::metadata(log)
        .with_context(|| format!("{}: cannot read", log.display()))?
        .len();
    if size > MAX_LOG_BYTES {
        bail!(
            "{}: {size} bytes: expected at most {MAX_LOG_BYTES} (split the log)",
            log.display()
        );
    }
    let bytes = std::fs::read(log).with_context(|| format!("{}: cannot read", log.display()))?;
    let mut pipeline = Pipeline::new(config, args.dbc.as_deref())?;
    pipeline.advisor.set_paths(false);
    let scenario = Scenario::load(&log.with_extension("toml"))
        .ok()
        .map(|(s, _)| s);
    if let Some(s) = &scenario {
        let start = s.start_state();
        pipeline.advisor.set_pose(
            start.rear_axle(),
            start.vehicle_yaw_rad(),
            start.trailer_yaw_rad(),
        );
    }
    let truth = load_truth(log)?;

    let staged = StagedDir::new(out)?;
    let dir = staged.path().to_owned();
    let create = |name: &str| -> Result<BufWriter<File>> {
        let path = dir.join(name);
        Ok(BufWriter::new(
            File::create(&path).map_err(io_error(&path))?,
        ))
    };
    let mut sink = ReviewSink {
        csv: create("advisory.csv")?,
        log: create("advisory.log")?,
        rows: Vec::new(),
        events: EventTracker::default(),
        warning_cycles: [0; 4],
        max_abs_hitch_deg: 0.0,
        min_margin_deg: None,
        first_imminent_s: None,
        hitch_offset_m: config.vehicle.hitch_offset_m,
        trailer_length_m: config.trailer.length_m,
        t0_ns: None,
        io_error: None,
    };
    sink.csv
        .write_all(CSV_HEADER.as_bytes())
        .map_err(io_error(&dir.join("advisory.csv")))?;
    let name = log.display().to_string();
    let mut last_shown = 0usize;
    let stats = replay(&bytes, &mut pipeline, args.strict, &mut sink, |fraction| {
        if show_progress {
            let pct = (fraction * 100.0) as usize;
            if pct != last_shown || pct == 0 {
                last_shown = pct;
                let bar = "#".repeat(pct / 4);
                eprint!("\r{name} [{bar:<25}] {pct:3}%");
                if pct >= 100 {
                    eprintln!();
                }
            }
        }
    })
    .map_err(|e| anyhow::anyhow!("{}: {e}", log.display()))?;
    if let Some(e) = sink.io_error.take() {
        return Err(e).with_context(|| format!("{}: cannot write the review", dir.display()));
    }
    sink.csv
        .flush()
        .map_err(io_error(&dir.join("advisory.csv")))?;
    sink.log
        .flush()
        .map_err(io_error(&dir.join("advisory.log")))?;

    let extras = PlotExtras {
        slot: scenario
            .as_ref()
            .and_then(|s| s.slot.as_ref().map(|slot| slot.corners())),
        true_trailer_path: truth
            .as_ref()
            .map_or_else(Vec::new, |t| t.iter().map(|r| (r[3], r[4])).collect()),
    };
    let images = review::plots(&dir, &sink.rows, &extras)?;
    let truth_check = truth.as_ref().map(|t| compare_with_truth(t, &sink.rows));
    let summary = summary_json(
        log,
        config,
        &stats,
        &sink,
        truth_check,
        started.elapsed().as_secs_f64(),
    );
    let summary_text = serde_json::to_string_pretty(&summary)?;
    let summary_path = dir.join("summary.json");
    std::fs::write(&summary_path, format!("{summary_text}\n")).map_err(io_error(&summary_path))?;
    let html = review::report_html(
        &format!("trailer-advisor replay: {name}"),
        &summary_text,
        &images,
        None,
        &sink.events.events,
    );
    let html_path = dir.join("report.html");
    std::fs::write(&html_path, html).map_err(io_error(&html_path))?;
    let target = staged.commit()?;
    Ok(format!(
        "{name}: {} frames, {} cycles, {} bad lines -> {} ({:.2} s)",
        stats.frames,
        stats.cycles,
        stats.bad_lines,
        target.display(),
        started.elapsed().as_secs_f64()
    ))
}

/// Largest differences between the replayed and the true hitch angle and
/// trailer heading, at the cycle times (truth at 10 ms, nearest sample).
fn compare_with_truth(truth: &[[f64; 5]], rows: &[PlotRow]) -> serde_json::Value {
    let mut max_hitch: f64 = 0.0;
    let mut max_heading: f64 = 0.0;
    let mut max_position: f64 = 0.0;
    let mut compared = 0usize;
    for r in rows {
        let index = ((r.time_s / 0.01).round() as usize).min(truth.len().saturating_sub(1));
        let Some(t) = truth.get(index) else { continue };
        compared += 1;
        if let Some(h) = r.hitch_deg {
            max_hitch = max_hitch.max((h - t[1]).abs());
        }
        max_heading = max_heading.max((r.trailer_yaw_deg - t[2]).abs());
        max_position = max_position.max((r.trailer_axle.0 - t[3]).hypot(r.trailer_axle.1 - t[4]));
    }
    let round = |v: f64| (v * 1e4).round() / 1e4;
    serde_json::json!({
        "cycles_compared": compared,
        "max_hitch_error_deg": round(max_hitch),
        "max_trailer_heading_error_deg": round(max_heading),
        "max_trailer_axle_error_m": round(max_position),
    })
}

fn summary_json(
    log: &Path,
    config: &Config,
    stats: &ReplayStats,
    sink: &ReviewSink,
    truth: Option<serde_json::Value>,
    _elapsed_s: f64,
) -> serde_json::Value {
    let duration_s = match (stats.first_timestamp_ns, stats.last_timestamp_ns) {
        (Some(a), Some(b)) => (b - a) as f64 * 1e-9,
        _ => 0.0,
    };
    serde_json::json!({
        "complete": true,
        "log": log.display().to_string(),
        "config": config.source.display().to_string(),
        "lines": stats.lines,
        "frames": stats.frames,
        "bad_lines": stats.bad_lines,
        "bad_line_examples": stats.bad_line_examples,
        "ignored_frames": stats.ignored_frames,
        "error_frames": stats.error_frames,
        "rejected_frames": stats.rejected_frames,
        "time_reversals": stats.time_reversals,
        "cycles": stats.cycles,
        "duration_s": (duration_s * 1000.0).round() / 1000.0,
        "warning_cycles": {
            "none": sink.warning_cycles[0],
            "caution": sink.warning_cycles[1],
            "jackknife_imminent": sink.warning_cycles[2],
            "unavailable": sink.warning_cycles[3],
        },
        "max_abs_hitch_deg": (sink.max_abs_hitch_deg * 1000.0).round() / 1000.0,
        "min_jackknife_margin_deg": sink.min_margin_deg.map(|m| (m * 1000.0).round() / 1000.0),
        "first_jackknife_imminent_s": sink.first_imminent_s,
        "events": sink.events.events.len(),
        "truth": truth,
    })
}
