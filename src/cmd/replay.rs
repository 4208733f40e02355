//! `trailer-advisor replay`: recorded drives through the advisor, into a
//! review folder per log.

use anyhow::{Result, bail};
use std::fs::File;
use std::io::{BufWriter, IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;
use trailer_advisor::config::Config;
use trailer_advisor::core::model::Geometry;
use trailer_advisor::core::pipeline::CycleOutput;
use trailer_advisor::core::warning::WarningLevel;
use trailer_advisor::files::{MAX_LOG_BYTES, error_chain, read_capped, read_capped_to_string};
use trailer_advisor::overlay::scene_builder::SceneBuilder;
use trailer_advisor::replay::{ReplaySink, ReplayStats, replay};
use trailer_advisor::review::{
    self, CSV_HEADER, EventTracker, PlotExtras, PlotRow, ReviewCycle, StagedDir, io_error,
};
use trailer_advisor::sim::scenario::Scenario;
use trailer_advisor::sink::png;
use trailer_advisor::sink::renderer::Renderer;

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
    /// Write an overlay frame (PNG) every N cycles; 0: none.
    #[arg(long, default_value_t = 50)]
    frames_every: usize,
    /// No overlay frames and no animation (fastest: plots and tables only).
    #[arg(long, conflicts_with = "frames_every")]
    no_render: bool,
}

/// At most this many overlay PNGs per log; the summary says when the cap hit.
const MAX_FRAMES: usize = 1000;
/// The animation keeps at most this many (half-size) frames, thinning
/// evenly when a long log would give more.
const MAX_ANIMATION_FRAMES: usize = 300;
/// One animation frame per this many cycles at first (2.5 per second at 50 Hz).
const ANIMATION_EVERY: usize = 20;

/// Overlay frames and the animation, drawn as cycles arrive.
struct FrameWriter {
    renderer: Renderer,
    builder: SceneBuilder,
    predictor: trailer_advisor::core::predict::Predictor,
    dir: PathBuf,
    every: usize,
    written: usize,
    capped: bool,
    animation: Vec<Vec<u8>>,
    animation_every: usize,
    animation_size: (u32, u32),
    index: usize,
    error: Option<String>,
}

impl FrameWriter {
    fn cycle(&mut self, advisory: &trailer_advisor::core::advisor::Advisory, status: &[String]) {
        if self.error.is_some() {
            // The review fails at the end anyway (a full disk, say): do
            // not draw and fail again every cycle.
            return;
        }
        self.builder.observe(advisory);
        let i = self.index;
        self.index += 1;
        let want_frame = self.every > 0 && i.is_multiple_of(self.every);
        let want_animation = i.is_multiple_of(self.animation_every);
        if !want_frame && !want_animation {
            return;
        }
        // The replay predicts without paths; a drawn frame needs them.
        let mut advisory = advisory.clone();
        if let Some(input) = advisory.prediction_input() {
            advisory.prediction = Some(self.predictor.predict(&input));
        }
        let scene = self.builder.scene(&advisory, status);
        let frame = match self.renderer.render(&scene) {
            Ok(frame) => frame,
            Err(e) => {
                self.error.get_or_insert(error_chain(&e));
                return;
            }
        };
        let rgb = frame.to_rgb8();
        let (w, h) = (frame.width(), frame.height());
        if want_frame {
            if self.written < MAX_FRAMES {
                let path = self.dir.join(format!("frame-{i:06}.png"));
                match png::encode_rgb8(w, h, &rgb)
                    .and_then(|bytes| png::write_atomically(&path, &bytes))
                {
                    Ok(()) => self.written += 1,
                    Err(e) => {
                        self.error.get_or_insert(error_chain(&e));
                    }
                }
            } else {
                self.capped = true;
            }
        }
        if want_animation {
            let (aw, ah, small) = png::half_size(w, h, &rgb);
            self.animation_size = (aw, ah);
            self.animation.push(small);
            if self.animation.len() > MAX_ANIMATION_FRAMES {
                // Keep every other frame and sample half as often from now on.
                let kept: Vec<Vec<u8>> = std::mem::take(&mut self.animation)
                    .into_iter()
                    .step_by(2)
                    .collect();
                self.animation = kept;
                self.animation_every *= 2;
            }
        }
    }
}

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
    config.pipeline(args.dbc.as_deref())?;
    // The output rule (files::outputs): refused before any work.
    let targets = super::outputs::review_targets(&logs, &args.out, &config, args.dbc.as_deref())?;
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
                        done.push((i, replay_named(log, out, &config, args, show_progress)));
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
    for (_, result) in &results {
        match result {
            Ok(line) => println!("{line}"),
            Err(e) => {
                failed += 1;
                eprintln!("error: {e:#}");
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
    /// Places the trailer axle of the plotted rows.
    geometry: Geometry,
    t0_ns: Option<i64>,
    /// The first write error, with the file it hit.
    io_error: Option<(PathBuf, std::io::Error)>,
    csv_path: PathBuf,
    log_path: PathBuf,
    frames: Option<FrameWriter>,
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
        self.rows.push(PlotRow::of(&relative, &self.geometry));
        if let Some(frames) = &mut self.frames {
            frames.cycle(a, &trailer_advisor::overlay::status::status_messages(out));
        }
        if self.io_error.is_some() {
            return;
        }
        if let Err(e) = self.csv.write_all(review::csv_row(&cycle).as_bytes()) {
            self.io_error = Some((self.csv_path.clone(), e));
        } else if let Some(frame) = &out.frame
            && let Err(e) =
                trailer_advisor::logs::candump::write_line(&mut self.log, a.time_ns, "can0", frame)
        {
            self.io_error = Some((self.log_path.clone(), e));
        }
    }
}

/// What the replay compares of one ground-truth sample (the samples are
/// 10 ms apart, found by index).
#[derive(Debug, Clone, Copy, PartialEq)]
struct TruthRow {
    hitch_deg: f64,
    trailer_yaw_deg: f64,
    trailer_x_m: f64,
    trailer_y_m: f64,
}

/// Columns of [`super::sim::TRUTH_CSV_HEADER`] up to the last one read,
/// `trailer_y_m`; all must be numbers.
const TRUTH_COLUMNS_READ: usize = 8;

/// The ground truth beside a simulated log (`X.truth.csv` for `X.log`).
fn load_truth(log: &Path) -> Result<Option<Vec<TruthRow>>> {
    let path = log.with_extension("truth.csv");
    if !path.exists() {
        return Ok(None);
    }
    let text = read_capped_to_string(&path, MAX_LOG_BYTES, "a ground-truth CSV")?;
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate().skip(1) {
        let f: Vec<f64> = line
            .split(',')
            .map(|x| x.parse().unwrap_or(f64::NAN))
            .collect();
        if f.len() < TRUTH_COLUMNS_READ || f.iter().take(TRUTH_COLUMNS_READ).any(|x| !x.is_finite())
        {
            let columns: Vec<&str> = super::sim::TRUTH_CSV_HEADER
                .trim_end()
                .split(',')
                .take(TRUTH_COLUMNS_READ)
                .collect();
            bail!(
                "{}:{}: expected at least {TRUTH_COLUMNS_READ} numeric columns ({})",
                path.display(),
                i + 1,
                columns.join(", ")
            );
        }
        rows.push(TruthRow {
            hitch_deg: f[5],
            trailer_yaw_deg: f[4],
            trailer_x_m: f[6],
            trailer_y_m: f[7],
        });
    }
    Ok(Some(rows))
}

/// [`replay_one`] with its error naming the log once, the review by its
/// final name (not the staging folder's), and saying nothing was kept.
fn replay_named(
    log: &Path,
    out: &Path,
    config: &Config,
    args: &Args,
    show_progress: bool,
) -> Result<String> {
    replay_one(log, out, config, args, show_progress).map_err(|e| {
        let staging = StagedDir::staging_path(out).display().to_string();
        let text = format!("{e:#}").replace(&staging, &out.display().to_string());
        let name = log.display().to_string();
        let text = if text.starts_with(&name) {
            text
        } else {
            format!("{name}: {text}")
        };
        anyhow::anyhow!("{text}; {} left as it was", out.display())
    })
}

fn replay_one(
    log: &Path,
    out: &Path,
    config: &Config,
    args: &Args,
    show_progress: bool,
) -> Result<String> {
    let started = Instant::now();
    // Refused from its size before reading; a stream is read up to the cap.
    let bytes = read_capped(log, MAX_LOG_BYTES, "a candump log (split it)")?;
    let mut pipeline = config.pipeline(args.dbc.as_deref())?;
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

    let staged = StagedDir::new(out, trailer_advisor::files::outputs::FolderKind::Review)?;
    let dir = staged.path().to_owned();
    let create = |path: &Path| -> Result<BufWriter<File>> {
        Ok(BufWriter::new(File::create(path).map_err(io_error(path))?))
    };
    let csv_path = dir.join("advisory.csv");
    let log_path = dir.join("advisory.log");
    let mut sink = ReviewSink {
        csv: create(&csv_path)?,
        log: create(&log_path)?,
        rows: Vec::new(),
        events: EventTracker::default(),
        warning_cycles: [0; 4],
        max_abs_hitch_deg: 0.0,
        min_margin_deg: None,
        first_imminent_s: None,
        geometry: config.geometry(),
        t0_ns: None,
        io_error: None,
        csv_path,
        log_path,
        frames: None,
    };
    if !args.no_render {
        let frames_dir = dir.join("frames");
        std::fs::create_dir_all(&frames_dir).map_err(io_error(&frames_dir))?;
        let mut display = config.display.clone();
        display.dump_dir = None;
        let slot = scenario
            .as_ref()
            .and_then(|s| s.slot.as_ref().map(|slot| slot.corners()));
        sink.frames = Some(FrameWriter {
            renderer: Renderer::offscreen(&display)?,
            builder: config.scene_builder()?.with_slot(slot),
            predictor: config.predictor(),
            dir: frames_dir,
            every: args.frames_every,
            written: 0,
            capped: false,
            animation: Vec::new(),
            animation_every: ANIMATION_EVERY,
            animation_size: (0, 0),
            index: 0,
            error: None,
        });
    }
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
    if let Some((path, e)) = sink.io_error.take() {
        return Err(io_error(&path)(e).into());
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
        true_trailer_path: truth.as_ref().map_or_else(Vec::new, |t| {
            t.iter().map(|r| (r.trailer_x_m, r.trailer_y_m)).collect()
        }),
    };
    let images = review::plots(&dir, &sink.rows, &extras)?;
    let mut animation = None;
    let mut frames_summary = serde_json::Value::Null;
    if let Some(frames) = sink.frames.take() {
        if let Some(e) = frames.error {
            bail!("{}: cannot draw the overlay frames: {e}", dir.display());
        }
        let (w, h) = frames.animation_size;
        let fps = (50 / frames.animation_every.max(1)).max(1) as u16;
        let bytes = png::encode_apng(w, h, &frames.animation, fps)?;
        let path = dir.join("animation.png");
        std::fs::write(&path, bytes).map_err(io_error(&path))?;
        animation = Some("animation.png");
        frames_summary = serde_json::json!({
            "every_cycles": frames.every,
            "written": frames.written,
            "capped_at": frames.capped.then_some(MAX_FRAMES),
            "animation_frames": frames.animation.len(),
            "animation_every_cycles": frames.animation_every,
        });
    }
    let truth_check = truth.as_ref().map(|t| compare_with_truth(t, &sink.rows));
    let mut summary = summary_json(log, config, &stats, &sink, truth_check);
    if let Some(map) = summary.as_object_mut() {
        map.insert("overlay_frames".into(), frames_summary);
    }
    let summary_text = serde_json::to_string_pretty(&summary)?;
    let summary_path = dir.join("summary.json");
    std::fs::write(&summary_path, format!("{summary_text}\n")).map_err(io_error(&summary_path))?;
    let html = review::report_html(
        &format!("trailer-advisor replay: {name}"),
        &summary_text,
        &images,
        animation,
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
fn compare_with_truth(truth: &[TruthRow], rows: &[PlotRow]) -> serde_json::Value {
    let mut max_hitch: f64 = 0.0;
    let mut max_heading: f64 = 0.0;
    let mut max_position: f64 = 0.0;
    let mut compared = 0usize;
    for r in rows {
        let index = ((r.time_s / 0.01).round() as usize).min(truth.len().saturating_sub(1));
        let Some(t) = truth.get(index) else { continue };
        compared += 1;
        if let Some(h) = r.hitch_deg {
            max_hitch = max_hitch.max((h - t.hitch_deg).abs());
        }
        max_heading = max_heading.max((r.trailer_yaw_deg - t.trailer_yaw_deg).abs());
        max_position = max_position
            .max((r.trailer_axle.0 - t.trailer_x_m).hypot(r.trailer_axle.1 - t.trailer_y_m));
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
