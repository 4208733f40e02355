//! `trailer-advisor replay`: recorded drives through the advisor, into a
//! review folder per log.

use anyhow::{Result, bail};
use std::fmt::Write as _;
use std::fs::File;
use std::io::{BufWriter, IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;
use trailer_advisor::can::frame::FrameKind;
use trailer_advisor::config::Config;
use trailer_advisor::core::learn::LearnState;
use trailer_advisor::core::model::Geometry;
use trailer_advisor::core::pipeline::CycleOutput;
use trailer_advisor::core::trailer::{ScoreSplit, TrailerStatus};
use trailer_advisor::core::warning::WarningLevel;
use trailer_advisor::files::{
    MAX_CONFIG_BYTES, MAX_DBC_BYTES, MAX_LOG_BYTES, error_chain, read_capped, read_capped_to_string,
};
use trailer_advisor::overlay::hitchview::scene_hint_lines;
use trailer_advisor::overlay::scene_builder::SceneBuilder;
use trailer_advisor::profile::{
    Profile, TrailerName, TrailerSelection, TrailerSelector, TrailerSource,
};
use trailer_advisor::replay::{ReplayOptions, ReplaySink, ReplayStats, replay};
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
    /// candump logs (`candump -L` format). Default: the bundled drive.
    logs: Vec<PathBuf>,
    /// Vehicle configuration (its [can] section maps the DBC's signals).
    /// Default: the scenario's (`config` in `X.toml` beside `X.log`), else
    /// firmware-config/default.toml.
    #[arg(long)]
    config: Option<PathBuf>,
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
    /// Write an overlay frame (PNG) every N cycles; 0: no frames and no
    /// animation.
    #[arg(long, default_value_t = 50)]
    frames_every: usize,
    /// No overlay frames and no animation (fastest: plots and tables only).
    #[arg(long, conflicts_with = "frames_every")]
    no_render: bool,
    /// Only the frames of this interface (a log recorded on several buses).
    #[arg(long, value_name = "NAME")]
    iface: Option<String>,
    /// Only frames at or after this log time (seconds, as the log writes them).
    #[arg(long, value_name = "SECONDS", allow_negative_numbers = true)]
    from: Option<f64>,
    /// Only frames at or before this log time (seconds, as the log writes them).
    #[arg(long, value_name = "SECONDS", allow_negative_numbers = true)]
    to: Option<f64>,
    /// Start from this trailer profile (`NAME.toml`, as a review's
    /// `trailers/NAME.toml` or a state directory's) instead of the
    /// config's geometry; refused, naming the file, when it is not a valid
    /// profile. Only read: the review gets the profile learned.
    #[arg(long, value_name = "FILE")]
    state: Option<PathBuf>,
    /// The trailer's name (its profile's): overrides a mapped CAN signal
    /// and the config's `trailer.profile`.
    #[arg(long, value_name = "NAME")]
    trailer: Option<String>,
    /// Seconds between progress lines on stderr (0: at every percent).
    /// Default: every 2 s on a terminal, redrawn in place and erased when
    /// done; none when stderr is not a terminal.
    #[arg(long, value_name = "SECONDS")]
    progress_every: Option<f64>,
}

/// The configuration used where neither `--config` nor a scenario names one.
pub const DEFAULT_CONFIG: &str = "firmware-config/default.toml";

/// At most this many overlay PNGs per log; the summary says when the cap hit.
const MAX_FRAMES: usize = 1000;
/// The animation keeps at most this many (half-size) frames, thinning
/// evenly when a long log would give more.
const MAX_ANIMATION_FRAMES: usize = 300;
/// Animation frames per second of the drive (and of the animation: it
/// plays at the drive's pace until long logs thin it).
const ANIMATION_FPS: f64 = 2.5;

/// Overlay frames and the animation, drawn as cycles arrive.
struct FrameWriter {
    renderer: Renderer,
    builder: SceneBuilder,
    predictor: trailer_advisor::core::predict::Predictor,
    dir: PathBuf,
    every: usize,
    written: usize,
    /// Frames asked for beyond [`MAX_FRAMES`].
    capped: usize,
    animation: Vec<Vec<u8>>,
    animation_every: usize,
    animation_size: (u32, u32),
    index: usize,
    /// `frames/hints.csv`: the steering hint each written frame shows.
    hints: String,
    /// The first cycle's time: the hints' times are relative to it.
    t0_ns: Option<i64>,
    error: Option<String>,
}

/// The header of `frames/hints.csv`.
const HINTS_HEADER: &str = "frame,time_s,hint,detail\n";

impl FrameWriter {
    fn cycle(&mut self, advisory: &trailer_advisor::core::advisor::Advisory, status: &[String]) {
        if self.error.is_some() {
            // The review fails at the end anyway (a full disk, say): do
            // not draw and fail again every cycle.
            return;
        }
        self.builder.observe(advisory);
        let t0 = *self.t0_ns.get_or_insert(advisory.time_ns);
        let i = self.index;
        self.index += 1;
        let want_frame = self.every > 0 && i.is_multiple_of(self.every);
        if want_frame && self.written >= MAX_FRAMES {
            self.capped += 1;
        }
        let want_frame = want_frame && self.written < MAX_FRAMES;
        let want_animation = i.is_multiple_of(self.animation_every);
        if !want_frame && !want_animation {
            return;
        }
        // The replay predicts without paths; a drawn frame needs them.
        // With the trailer in use, and never where the advice was withdrawn.
        let mut advisory = advisory.clone();
        if let Some(input) = advisory.prediction_input()
            && advisory.prediction.is_some()
        {
            let mut predictor = self.predictor.clone();
            if let Some(t) = &advisory.trailer {
                predictor.geometry.trailer_length_m = t.in_use.trailer_length_m;
                predictor.geometry.hitch_offset_m = t.in_use.hitch_offset_m;
            }
            advisory.prediction = Some(predictor.predict(&input));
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
            let name = format!("frame-{i:06}.png");
            let path = self.dir.join(&name);
            match png::encode_rgb8(w, h, &rgb)
                .and_then(|bytes| png::write_atomically(&path, &bytes))
            {
                Ok(()) => self.written += 1,
                Err(e) => {
                    self.error.get_or_insert(error_chain(&e));
                }
            }
            let (hint, detail, _, _) = scene_hint_lines(&scene);
            let mut row = format!("{name},");
            review::push_fixed(&mut row, Some((advisory.time_ns - t0) as f64 * 1e-9), 3);
            let _ = writeln!(
                row,
                ",{},{}",
                hint.replace(',', ";"),
                detail.replace(',', ";")
            );
            self.hints.push_str(&row);
        }
        if want_animation {
            self.animation_frame(w, h, &rgb);
        }
    }

    fn animation_frame(&mut self, w: u32, h: u32, rgb: &[u8]) {
        let (aw, ah, small) = png::half_size(w, h, rgb);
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

    /// The animation's frame delay as a fraction of a second: one frame per
    /// `animation_every` cycles of `cycle_hz`, so it plays at the drive's
    /// pace (whatever the cycle rate).
    fn animation_delay(&self, cycle_hz: f64) -> (u16, u16) {
        let mut num = self.animation_every as u64 * 100;
        let mut den = ((cycle_hz * 100.0).round() as u64).max(1);
        let divisor = gcd(num, den);
        (num, den) = (num / divisor, den / divisor);
        while num > u64::from(u16::MAX) || den > u64::from(u16::MAX) {
            (num, den) = (num.div_ceil(2), den.div_ceil(2).max(1));
        }
        (num as u16, den as u16)
    }
}

fn gcd(a: u64, b: u64) -> u64 {
    if b == 0 { a.max(1) } else { gcd(b, a % b) }
}

pub fn run(args: &Args) -> Result<()> {
    let logs = if args.logs.is_empty() {
        vec![PathBuf::from(BUNDLED_DRIVE)]
    } else {
        args.logs.clone()
    };
    if args.jobs == 0 || args.jobs > 256 {
        bail!("--jobs {}: expected 1..=256", args.jobs);
    }
    check_flags(args)?;
    let start = profile_start(args)?;
    // Fail early, before any work, on a broken config or DBC.
    let mut inputs = Vec::new();
    if let Some(path) = &args.config {
        let config = Config::load(path)?;
        config.pipeline(args.dbc.as_deref())?;
        inputs = super::outputs::config_inputs(&config);
        check_state_fits(&start, &config)?;
    } else if let Some(dbc) = &args.dbc {
        // Each log's config is its scenario's: the DBC is parsed with it,
        // but an unreadable one is refused once, here.
        read_capped(dbc, MAX_DBC_BYTES, "a DBC")?;
    }
    // The output rule (files::outputs): refused before any work. Each log's
    // own scenario config is checked again once it is read.
    let created = std::fs::symlink_metadata(&args.out).is_err();
    if let Some((path, _)) = &start.state {
        inputs.push(("the state file", path.clone()));
    }
    let targets = super::outputs::review_targets(&logs, &args.out, inputs, args.dbc.as_deref())?;
    let in_place = args.progress_every.is_none() && std::io::stderr().is_terminal();
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results: Vec<(usize, Finished)> = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..args.jobs.min(targets.len()))
            .map(|_| {
                scope.spawn(|| {
                    let mut done = Vec::new();
                    loop {
                        let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some((log, out)) = targets.get(i) else {
                            break;
                        };
                        let progress = Progress {
                            every_s: args.progress_every.unwrap_or(2.0),
                            shown: args.progress_every.is_some() || in_place,
                            in_place,
                            log_number: i + 1,
                            logs: targets.len(),
                        };
                        done.push((i, replay_named(log, out, args, &start, &progress)));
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
    if logs.len() > 1 {
        trailer_advisor::files::outputs::settle_reviews(&args.out, created)?;
    }
    report(&results, targets.len())
}

/// One log's outcome: the result line or the error, and the warnings.
type Finished = (Result<String>, Vec<String>);

/// Prints the errors first (the first line of stderr is an error when
/// there is one), then each review's line and its warnings.
fn report(results: &[(usize, Finished)], targets: usize) -> Result<()> {
    let mut failed = 0;
    for (_, (result, warnings)) in results {
        if let Err(e) = result {
            failed += 1;
            print_error(e);
            // Details of the failed replay: indented under its one line.
            for w in warnings {
                eprintln!("  warning: {w}");
            }
        }
    }
    for (_, (result, warnings)) in results {
        if let Ok(line) = result {
            println!("{line}");
            for w in warnings {
                eprintln!("warning: {w}");
            }
        }
    }
    if results.len() != targets {
        bail!(
            "{} of {} replays did not finish",
            targets - results.len(),
            targets
        );
    }
    if failed > 0 && targets > 1 {
        bail!("{failed} of {targets} logs failed");
    }
    if failed > 0 {
        // One log: its error, printed above, is the only `error:` line.
        return Err(super::Reported.into());
    }
    Ok(())
}

/// `error: FIRST LINE`, then any details (a TOML excerpt) indented on the
/// lines after it, as `main` prints a command's error.
fn print_error(e: &anyhow::Error) {
    let text = format!("{e:#}");
    let mut lines = text
        .lines()
        .map(str::trim_end)
        .filter(|l| !l.trim().is_empty());
    eprintln!("error: {}", lines.next().unwrap_or("failed"));
    for line in lines {
        eprintln!("  {line}");
    }
}

/// The flags checked before any work.
fn check_flags(args: &Args) -> Result<()> {
    for (flag, value) in [("--from", args.from), ("--to", args.to)] {
        if let Some(v) = value
            && !(0.0..=9_223_372_036.0).contains(&v)
        {
            bail!("{flag} {v}: expected a log time in 0..=9223372036 s (as the log writes it)");
        }
    }
    if let (Some(from), Some(to)) = (args.from, args.to)
        && from > to
    {
        bail!("--from {from} --to {to}: expected --from at most --to");
    }
    if let Some(every) = args.progress_every
        && !(0.0..=3600.0).contains(&every)
    {
        bail!("--progress-every {every}: expected 0..=3600 s");
    }
    if args.iface.as_ref().is_some_and(|i| i.is_empty()) {
        bail!("--iface \"\": expected an interface name as the log writes it (can0)");
    }
    Ok(())
}

/// Progress lines on stderr for one log of a run.
struct Progress {
    every_s: f64,
    /// Whether to show any.
    shown: bool,
    /// On a terminal: one line redrawn in place and erased at the end, so
    /// that an error is still the first line left on the screen.
    in_place: bool,
    log_number: usize,
    logs: usize,
}

impl Progress {
    /// The callback of one replay: a line every `every_s` seconds with the
    /// share of the log done, and a last one at 100 % once any was shown.
    fn reporter(&self, name: &str) -> impl FnMut(f64) + use<'_> {
        let started = Instant::now();
        let mut last_shown: Option<f64> = None;
        let of = if self.logs > 1 {
            format!(" (log {} of {})", self.log_number, self.logs)
        } else {
            String::new()
        };
        let name = name.to_owned();
        move |fraction: f64| {
            let elapsed = started.elapsed().as_secs_f64();
            let due = elapsed - last_shown.unwrap_or(0.0) >= self.every_s;
            let done = fraction >= 1.0;
            if !self.shown || !((due && !done) || (done && last_shown.is_some())) {
                return;
            }
            last_shown = Some(elapsed);
            let pct = (fraction * 100.0).floor().min(100.0);
            let text = format!("progress: {name}: {pct:.0}% replayed ({elapsed:.1} s){of}");
            // Not eprintln!: progress is chatter, and a closed stderr
            // (`2>&1 | head -1`) must not end the replay half way (the
            // panic hook's exit would leave the staging folder behind).
            let line = if !self.in_place {
                format!("{text}\n")
            } else if done {
                "\r\x1b[2K".to_owned()
            } else {
                format!("\r\x1b[2K{text}")
            };
            let _ = std::io::Write::write_all(&mut std::io::stderr(), line.as_bytes());
        }
    }
}

/// Writes the review folder's streaming parts as cycles arrive.
struct ReviewSink {
    csv: BufWriter<File>,
    log: BufWriter<File>,
    rows: Vec<PlotRow>,
    events: EventTracker,
    warning_cycles: [u64; 4],
    /// `None` while no hitch angle was valid.
    max_abs_hitch_deg: Option<f64>,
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
    /// The tracker's last status, each sensor fault's onset, and (after
    /// the replay) its prediction scores and new connections.
    trailer: Option<TrailerStatus>,
    fault_onsets: Vec<serde_json::Value>,
    scores: Option<(ScoreSplit, u64)>,
    /// The trailers used and what each learned (`trailers/NAME.toml`).
    profiles: ReviewProfiles,
}

impl ReplaySink for ReviewSink {
    fn after_frame(&mut self, pipeline: &mut trailer_advisor::core::pipeline::Pipeline) {
        self.profiles.after_frame(self.trailer.as_ref(), pipeline);
    }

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
            let h = h.to_degrees().abs();
            self.max_abs_hitch_deg = Some(self.max_abs_hitch_deg.map_or(h, |x: f64| x.max(h)));
        }
        if let Some(m) = a.jackknife_margin_rad {
            let m = m.to_degrees();
            self.min_margin_deg = Some(self.min_margin_deg.map_or(m, |x: f64| x.min(m)));
        }
        if a.warning == WarningLevel::JackknifeImminent && self.first_imminent_s.is_none() {
            self.first_imminent_s = Some(t);
        }
        if let Some(status) = a.trailer {
            let fault = status.fault.map(|f| f.name());
            if fault.is_some() && fault != self.trailer.and_then(|t| t.fault).map(|f| f.name()) {
                self.fault_onsets.push(serde_json::json!({
                    "time_s": (t * 1000.0).round() / 1000.0,
                    "fault": fault,
                    "reason": status.fault.map(|f| f.reason()),
                }));
            }
            self.trailer = Some(status);
        }
        self.rows.push(PlotRow::of(&relative, &self.geometry));
        if let Some(frames) = &mut self.frames {
            frames.cycle(a, &trailer_advisor::overlay::status::status_messages(out));
        }
        self.profiles.cycle(out);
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

/// What the replay compares of one ground-truth sample.
#[derive(Debug, Clone, Copy, PartialEq)]
struct TruthRow {
    time_s: f64,
    hitch_deg: f64,
    trailer_yaw_deg: f64,
    trailer_x_m: f64,
    trailer_y_m: f64,
    /// The plant's trailer length, where the truth has the column
    /// (`sim` with a `[plant]` writes it; it steps at a trailer swap).
    trailer_length_m: Option<f64>,
}

/// The ground truth beside a log, and where it came from.
#[derive(Debug, Clone)]
struct Truth {
    path: PathBuf,
    /// In time order, at least one row.
    rows: Vec<TruthRow>,
}

/// Columns of [`super::sim::TRUTH_CSV_HEADER`] up to the last one read,
/// `trailer_y_m`; all must be numbers.
const TRUTH_COLUMNS_READ: usize = 8;

/// The truth's optional column of the plant's trailer length.
const TRUTH_LENGTH_COLUMN: &str = "true_trailer_length_m";

/// The ground truth beside a simulated log (`X.truth.csv` for `X.log`).
fn load_truth(log: &Path) -> Result<Option<Truth>> {
    let Some(path) = side_file(&log.with_extension("truth.csv"), "a ground-truth CSV")? else {
        return Ok(None);
    };
    let text = read_capped_to_string(&path, MAX_LOG_BYTES, "a ground-truth CSV")?;
    let length_column = text.lines().next().and_then(|header| {
        header
            .split(',')
            .position(|c| c.trim() == TRUTH_LENGTH_COLUMN)
    });
    let mut rows: Vec<TruthRow> = Vec::new();
    for (i, line) in text.lines().enumerate().skip(1) {
        let f: Vec<f64> = line
            .split(',')
            .map(|x| x.trim().parse().unwrap_or(f64::NAN))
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
        if let Some(last) = rows.last()
            && f[0] < last.time_s
        {
            bail!(
                "{}:{}: time_s = {}: expected times in order (the line before has {})",
                path.display(),
                i + 1,
                f[0],
                last.time_s
            );
        }
        let trailer_length_m = match length_column {
            None => None,
            Some(c) => match f.get(c) {
                Some(&l) if l.is_finite() && l > 0.0 => Some(l),
                _ => bail!(
                    "{}:{}: {TRUTH_LENGTH_COLUMN}: expected a positive length in metres",
                    path.display(),
                    i + 1
                ),
            },
        };
        rows.push(TruthRow {
            time_s: f[0],
            hitch_deg: f[5],
            trailer_yaw_deg: f[4],
            trailer_x_m: f[6],
            trailer_y_m: f[7],
            trailer_length_m,
        });
    }
    if rows.is_empty() {
        bail!(
            "{}: no rows after the header: expected the drive's ground truth",
            path.display()
        );
    }
    Ok(Some(Truth { path, rows }))
}

/// `path` when a regular file is there, `None` when nothing is; anything
/// else is refused before it is opened (a FIFO would block the read for
/// ever, a folder or a device is no side file).
fn side_file(path: &Path, what: &str) -> Result<Option<PathBuf>> {
    use std::os::unix::fs::FileTypeExt;
    let metadata = match std::fs::metadata(path) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => bail!("{}: cannot read {what}: {e}", path.display()),
    };
    let t = metadata.file_type();
    let kind = if t.is_file() {
        return Ok(Some(path.to_owned()));
    } else if t.is_fifo() {
        "a FIFO"
    } else if t.is_dir() {
        "a folder"
    } else if t.is_char_device() || t.is_block_device() {
        "a device"
    } else if t.is_socket() {
        "a socket"
    } else {
        "not a regular file"
    };
    bail!(
        "{}: {kind}, not a file: expected {what} beside the log (or nothing there)",
        path.display()
    )
}

/// `a/b/../c` as `a/c`, for messages: the scenario's config path is
/// relative to the scenario's folder.
fn tidy(path: &Path) -> PathBuf {
    use std::path::Component;
    let mut out = PathBuf::new();
    for part in path.components() {
        match part {
            Component::CurDir => {}
            Component::ParentDir
                if matches!(out.components().next_back(), Some(Component::Normal(_))) =>
            {
                out.pop();
            }
            other => out.push(other),
        }
    }
    if out.as_os_str().is_empty() {
        PathBuf::from(".")
    } else {
        out
    }
}

/// What one log is replayed with: the vehicle config and the files beside
/// the log.
struct LogInputs {
    config: Config,
    scenario: Option<Scenario>,
    truth: Option<Truth>,
}

impl LogInputs {
    /// `X.toml` (the scenario, whose `config` is used unless `--config` is
    /// given) and `X.truth.csv` beside `X.log`. A file there that cannot be
    /// used is an error, never skipped.
    fn load(log: &Path, args: &Args, warnings: &mut Vec<String>) -> Result<Self> {
        let scenario = match side_file(&log.with_extension("toml"), "a scenario")? {
            Some(path) => {
                let size = std::fs::metadata(&path).map_or(0, |m| m.len());
                if size > MAX_CONFIG_BYTES {
                    bail!(
                        "{}: {size} bytes: expected at most {MAX_CONFIG_BYTES} bytes (1 MiB) for a scenario",
                        path.display()
                    );
                }
                Some(Scenario::load(&path)?)
            }
            None => None,
        };
        let config = match (&args.config, scenario.as_ref()) {
            (Some(path), scenario) => {
                let config = Config::load(path)?;
                if let Some((s, own)) = scenario
                    && !same_file(&own.source, path)
                {
                    warnings.push(format!(
                        "{}: --config {} differs from the scenario's config {} ({}); --config is used",
                        log.display(),
                        path.display(),
                        tidy(&own.source).display(),
                        s.source.display()
                    ));
                }
                config
            }
            (None, Some((_, own))) => {
                let mut own = own.clone();
                own.source = tidy(&own.source);
                own
            }
            (None, None) => Config::load(Path::new(DEFAULT_CONFIG)).map_err(|e| {
                // Where the default was looked for and what to pass, as
                // predict and render say it.
                let text = format!("{e:#}");
                match super::missing_default_hint(&text) {
                    Some(hint) => anyhow::anyhow!("{text}; {hint}"),
                    None => e.into(),
                }
            })?,
        };
        Ok(Self {
            config,
            scenario: scenario.map(|(s, _)| s),
            truth: load_truth(log)?,
        })
    }

    /// `config C, scenario S, truth T` for the result line.
    fn describe(&self) -> String {
        let name = |p: Option<&Path>| p.map_or("none".to_owned(), |p| p.display().to_string());
        format!(
            "config {}, scenario {}, truth {}",
            self.config.source.display(),
            name(self.scenario.as_ref().map(|s| s.source.as_path())),
            name(self.truth.as_ref().map(|t| t.path.as_path()))
        )
    }
}

/// The same file (by device and inode), or, where either is missing, the
/// same path once tidied.
fn same_file(a: &Path, b: &Path) -> bool {
    trailer_advisor::files::outputs::same_file(a, b) || tidy(a) == tidy(b)
}

/// [`replay_one`] with its error naming the log once, the review by its
/// final name (not the staging folder's), and saying nothing was kept.
fn replay_named(
    log: &Path,
    out: &Path,
    args: &Args,
    start: &ProfileStart,
    progress: &Progress,
) -> Finished {
    let mut warnings = Vec::new();
    let result = replay_one(log, out, args, start, progress, &mut warnings).map_err(|e| {
        let staging = StagedDir::staging_path(out).display().to_string();
        let text = format!("{e:#}").replace(&staging, &out.display().to_string());
        let name = log.display().to_string();
        let text = if text.starts_with(&name) {
            text
        } else {
            format!("{name}: {text}")
        };
        // What became of the review after the first line (the staging
        // folder is gone by now); details (a TOML excerpt) after it.
        super::outputs::with_outcome(&anyhow::anyhow!("{text}"), out)
    });
    (result, warnings)
}

fn replay_one(
    log: &Path,
    out: &Path,
    args: &Args,
    start: &ProfileStart,
    progress: &Progress,
    warnings: &mut Vec<String>,
) -> Result<String> {
    let started = Instant::now();
    // Refused from its size before reading; a stream is read up to the cap.
    let bytes = read_capped(log, MAX_LOG_BYTES, "a candump log (split it)")?;
    let inputs = LogInputs::load(log, args, warnings)?;
    let config = &inputs.config;
    // The scenario's config and its DBCs are inputs too.
    trailer_advisor::files::outputs::refuse_inputs(
        "--out",
        out,
        true,
        &super::outputs::config_inputs(config),
    )?;
    check_state_fits(start, config)?;
    warn_state_unused(log, start, config, warnings);
    let mut pipeline = config.pipeline(args.dbc.as_deref())?;
    pipeline.advisor.set_paths(false);
    let profiles = ReviewProfiles::start(start, config, &mut pipeline);
    if let Some(s) = &inputs.scenario {
        let start = s.start_state();
        pipeline.advisor.set_pose(
            start.rear_axle(),
            start.vehicle_yaw_rad(),
            start.trailer_yaw_rad(),
        );
    }

    let staged = StagedDir::new(out, trailer_advisor::files::outputs::FolderKind::Review)?;
    let dir = staged.path().to_owned();
    let mut sink = review_sink(&dir, &inputs, args, profiles)?;
    let name = log.display().to_string();
    let options = ReplayOptions {
        strict: args.strict,
        iface: args.iface.clone(),
        from_ns: args.from.map(|s| (s * 1e9).round() as i64),
        to_ns: args.to.map(|s| (s * 1e9).round() as i64),
    };
    let stats = replay(
        &bytes,
        &mut pipeline,
        &options,
        &mut sink,
        progress.reporter(&name),
    )
    .map_err(|e| anyhow::anyhow!("{}: {e}", log.display()))?;
    sink.scores = pipeline
        .trailer
        .as_ref()
        .map(|t| (t.scores(), t.reconnections()));
    sink.profiles
        .end(sink.trailer.as_ref(), stats.last_timestamp_ns);
    check_frames(log, &bytes, &stats, args, config)?;
    time_warnings(log, &stats, warnings);
    if let Some((path, e)) = sink.io_error.take() {
        return Err(io_error(&path)(e).into());
    }
    sink.csv
        .flush()
        .map_err(io_error(&dir.join("advisory.csv")))?;
    sink.log
        .flush()
        .map_err(io_error(&dir.join("advisory.log")))?;
    write_review(&dir, log, &inputs, &stats, sink, warnings)?;
    let target = staged.commit()?;
    Ok(format!(
        "{name}: {} frames, {} cycles, {} bad lines -> {} ({:.2} s; {})",
        stats.frames,
        stats.cycles,
        stats.bad_lines,
        target.display(),
        started.elapsed().as_secs_f64(),
        inputs.describe()
    ))
}

/// The sink writing `advisory.csv`, `advisory.log` and (unless off) the
/// overlay frames into `dir`.
fn review_sink(
    dir: &Path,
    inputs: &LogInputs,
    args: &Args,
    profiles: ReviewProfiles,
) -> Result<ReviewSink> {
    let config = &inputs.config;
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
        max_abs_hitch_deg: None,
        min_margin_deg: None,
        first_imminent_s: None,
        geometry: config.geometry(),
        t0_ns: None,
        io_error: None,
        csv_path,
        log_path,
        frames: None,
        trailer: None,
        fault_onsets: Vec::new(),
        scores: None,
        profiles,
    };
    if !args.no_render && args.frames_every > 0 {
        let frames_dir = dir.join("frames");
        // Not `create_dir_all`: after a signal removed the staging folder,
        // this must not make it again.
        std::fs::create_dir(&frames_dir).map_err(io_error(&frames_dir))?;
        let mut display = config.display.clone();
        display.dump_dir = None;
        let slot = inputs
            .scenario
            .as_ref()
            .and_then(|s| s.slot.as_ref().map(|slot| slot.corners()));
        sink.frames = Some(FrameWriter {
            renderer: Renderer::offscreen(&display)?,
            builder: config.scene_builder()?.with_slot(slot),
            predictor: config.predictor(),
            dir: frames_dir,
            every: args.frames_every,
            written: 0,
            capped: 0,
            animation: Vec::new(),
            animation_every: ((config.daemon.cycle_hz / ANIMATION_FPS).round() as usize).max(1),
            animation_size: (0, 0),
            index: 0,
            hints: HINTS_HEADER.to_owned(),
            t0_ns: None,
            error: None,
        });
    }
    sink.csv
        .write_all(CSV_HEADER.as_bytes())
        .map_err(io_error(&sink.csv_path))?;
    Ok(sink)
}

/// Refuses a replay that read nothing a review could show: no frame at all,
/// no frame the configuration maps, or the same ids on several buses.
fn check_frames(
    log: &Path,
    bytes: &[u8],
    stats: &ReplayStats,
    args: &Args,
    config: &Config,
) -> Result<()> {
    let name = log.display();
    let interfaces = || {
        let list: Vec<String> = stats
            .interfaces
            .iter()
            .map(|i| format!("{} ({} frames)", i.name, i.frames))
            .collect();
        list.join(", ")
    };
    if stats.frames == 0 && stats.skipped_frames > 0 {
        bail!(
            "{name}: none of its {} frames is within --iface/--from/--to; its interfaces: {}; its times: {}",
            stats.skipped_frames,
            interfaces(),
            log_times(bytes)
        );
    }
    if stats.frames == 0 {
        let example = match (&stats.bad_line_examples.first(), &stats.first_bad_line_text) {
            (Some(bad), Some(text)) => {
                format!("; line {} looks like {text:?} ({})", bad.line, bad.error)
            }
            _ => String::new(),
        };
        bail!(
            "{name}: no CAN frame to replay: 0 of {} lines are candump -L frames `(seconds) iface id#data`{example}",
            stats.lines
        );
    }
    if stats.mapped_frames == 0 {
        bail!(
            "{name}: none of its {} frames has an id {} maps (ids seen: {}): expected a log of this vehicle's bus (another --config or --dbc?)",
            stats.frames,
            config.source.display(),
            ids_seen(bytes)
        );
    }
    let mapped = stats.mapped_interfaces();
    if mapped.len() > 1 && args.iface.is_none() {
        let list: Vec<String> = mapped
            .iter()
            .map(|i| format!("{} ({} mapped frames)", i.name, i.mapped_frames))
            .collect();
        bail!(
            "{name}: mapped frames on {} interfaces: {}: expected one bus (their counters and times interleave); choose one with --iface NAME",
            mapped.len(),
            list.join(", ")
        );
    }
    Ok(())
}

/// The most frequent ids of a log (for a message: rare, so a second pass).
fn ids_seen(bytes: &[u8]) -> String {
    let mut counts: std::collections::BTreeMap<String, u64> = Default::default();
    for record in trailer_advisor::logs::candump::records(bytes).flatten() {
        let f = &record.frame;
        let id = if f.kind == FrameKind::Error {
            "error frames".to_owned()
        } else if f.extended {
            format!("0x{:08X}", f.id)
        } else {
            format!("0x{:03X}", f.id)
        };
        *counts.entry(id).or_default() += 1;
    }
    let mut by_count: Vec<(String, u64)> = counts.into_iter().collect();
    by_count.sort_by(|a, b| b.1.cmp(&a.1).then_with(|| a.0.cmp(&b.0)));
    let mut shown: Vec<String> = by_count
        .iter()
        .take(5)
        .map(|(id, n)| format!("{id} ({n} frames)"))
        .collect();
    if by_count.len() > 5 {
        shown.push(format!("{} more", by_count.len() - 5));
    }
    shown.join(", ")
}

/// The first and last frame time of a log, as the log writes them.
fn log_times(bytes: &[u8]) -> String {
    let mut times = trailer_advisor::logs::candump::records(bytes)
        .flatten()
        .map(|r| r.timestamp_ns);
    let first = times.next();
    let last = times.last().or(first);
    match (first, last) {
        (Some(a), Some(b)) => format!("{}..{} s", log_seconds(a), log_seconds(b)),
        _ => "none".to_owned(),
    }
}

/// A log time as candump writes it.
fn log_seconds(ns: i64) -> String {
    format!(
        "{}.{:06}",
        ns.div_euclid(1_000_000_000),
        ns.rem_euclid(1_000_000_000) / 1000
    )
}

/// Frames that went back in time, said on the console; a large step back
/// is most likely two captures in one file.
fn time_warnings(log: &Path, stats: &ReplayStats, warnings: &mut Vec<String>) {
    let Some(step) = stats.largest_reversal else {
        return;
    };
    let mut text = format!(
        "{}: {} of {} frames go back in time (replayed in file order); the largest step is {:.6} s back at line {} ({} -> {})",
        log.display(),
        stats.time_reversals,
        stats.frames,
        step.seconds(),
        step.line,
        log_seconds(step.from_ns),
        log_seconds(step.to_ns)
    );
    if step.seconds() >= LIKELY_CONCATENATED_S {
        let _ = write!(
            text,
            ": this looks like two captures in one file; split it at line {l} (`head -n {b}`, `tail -n +{l}`), or, where their times do not overlap, replay one with --from/--to (log seconds, e.g. --to {})",
            log_seconds(step.from_ns),
            l = step.line,
            b = step.line - 1
        );
    }
    warnings.push(text);
}

/// A step back in time at least this long is taken for two captures.
const LIKELY_CONCATENATED_S: f64 = 1.0;

/// The plots, the animation, `summary.json` and `report.html`.
fn write_review(
    dir: &Path,
    log: &Path,
    inputs: &LogInputs,
    stats: &ReplayStats,
    mut sink: ReviewSink,
    warnings: &mut Vec<String>,
) -> Result<()> {
    let extras = PlotExtras {
        slot: inputs
            .scenario
            .as_ref()
            .and_then(|s| s.slot.as_ref().map(|slot| slot.corners())),
        true_trailer_path: inputs.truth.as_ref().map_or_else(Vec::new, |t| {
            t.rows
                .iter()
                .map(|r| (r.trailer_x_m, r.trailer_y_m))
                .collect()
        }),
        true_trailer_length: inputs.truth.as_ref().map_or_else(Vec::new, |t| {
            t.rows
                .iter()
                .filter_map(|r| r.trailer_length_m.map(|l| (r.time_s, l)))
                .collect()
        }),
    };
    sink.profiles.write(dir)?;
    let images = review::plots(dir, &sink.rows, &extras)?;
    let mut animation = None;
    let mut frames_summary = serde_json::Value::Null;
    if let Some(frames) = sink.frames.take() {
        frames_summary = write_frames(dir, log, &frames, &inputs.config, warnings)?;
        animation = Some("animation.png");
    }
    let truth_check = inputs
        .truth
        .as_ref()
        .map(|t| compare_with_truth(t, &sink.rows, warnings));
    let mut summary = summary_json(log, inputs, stats, &sink, truth_check);
    if let Some(map) = summary.as_object_mut() {
        map.insert("overlay_frames".into(), frames_summary);
    }
    let summary_text = serde_json::to_string_pretty(&summary)?;
    let summary_path = dir.join("summary.json");
    std::fs::write(&summary_path, format!("{summary_text}\n")).map_err(io_error(&summary_path))?;
    let html = review::report_html(
        &format!("trailer-advisor replay: {}", log.display()),
        &summary_text,
        &images,
        animation,
        &sink.events.events,
        &trailer_table(&summary["trailer"], &summary["truth"]),
    );
    let html_path = dir.join("report.html");
    std::fs::write(&html_path, html).map_err(io_error(&html_path))?;
    Ok(())
}

/// `animation.png` and `frames/hints.csv`; the summary's `overlay_frames`.
fn write_frames(
    dir: &Path,
    log: &Path,
    frames: &FrameWriter,
    config: &Config,
    warnings: &mut Vec<String>,
) -> Result<serde_json::Value> {
    if let Some(e) = &frames.error {
        bail!("{}: cannot draw the overlay frames: {e}", dir.display());
    }
    let (w, h) = frames.animation_size;
    let (num, den) = frames.animation_delay(config.daemon.cycle_hz);
    let bytes = png::encode_apng(w, h, &frames.animation, (num, den))?;
    let path = dir.join("animation.png");
    std::fs::write(&path, bytes).map_err(io_error(&path))?;
    let hints_path = frames.dir.join("hints.csv");
    std::fs::write(&hints_path, &frames.hints).map_err(io_error(&hints_path))?;
    if frames.capped > 0 {
        let asked = frames.written + frames.capped;
        let every = frames.index.div_ceil(MAX_FRAMES).max(frames.every + 1);
        warnings.push(format!(
            "{}: --frames-every {} asks for {asked} overlay frames; wrote the first {MAX_FRAMES} (the cap), up to cycle {}: --frames-every {every} covers the whole drive",
            log.display(),
            frames.every,
            (MAX_FRAMES - 1) * frames.every
        ));
    }
    Ok(serde_json::json!({
        "every_cycles": frames.every,
        "written": frames.written,
        "capped_at": (frames.capped > 0).then_some(MAX_FRAMES),
        "asked": frames.written + frames.capped,
        "animation_frames": frames.animation.len(),
        "animation_every_cycles": frames.animation_every,
        "animation_frame_delay_s": f64::from(num) / f64::from(den),
    }))
}

/// Largest differences between the replayed and the true hitch angle and
/// trailer heading, at the cycle times within the truth's time span
/// (nearest sample); a truth that covers less than the log is said.
fn compare_with_truth(
    truth: &Truth,
    rows: &[PlotRow],
    warnings: &mut Vec<String>,
) -> serde_json::Value {
    let t = &truth.rows;
    let (first, last) = (t[0].time_s, t[t.len() - 1].time_s);
    // Half the typical sample step either side of the span.
    let slack = if t.len() > 1 {
        (last - first) / (t.len() - 1) as f64 / 2.0
    } else {
        0.005
    };
    let mut max_hitch: f64 = 0.0;
    let mut max_heading: f64 = 0.0;
    let mut max_position: f64 = 0.0;
    let mut compared = 0usize;
    for r in rows {
        if r.time_s < first - slack || r.time_s > last + slack {
            continue;
        }
        let after = t.partition_point(|s| s.time_s < r.time_s);
        let nearest = [after.saturating_sub(1), after.min(t.len() - 1)]
            .into_iter()
            .min_by(|&a, &b| {
                (t[a].time_s - r.time_s)
                    .abs()
                    .total_cmp(&(t[b].time_s - r.time_s).abs())
            })
            .unwrap_or(0);
        let s = &t[nearest];
        compared += 1;
        if let Some(h) = r.hitch_deg {
            max_hitch = max_hitch.max((h - s.hitch_deg).abs());
        }
        max_heading = max_heading.max((r.trailer_yaw_deg - s.trailer_yaw_deg).abs());
        max_position = max_position
            .max((r.trailer_axle.0 - s.trailer_x_m).hypot(r.trailer_axle.1 - s.trailer_y_m));
    }
    let log_span = rows
        .first()
        .zip(rows.last())
        .map(|(a, b)| (a.time_s, b.time_s));
    if compared < rows.len() {
        let (a, b) = log_span.unwrap_or((0.0, 0.0));
        warnings.push(format!(
            "{}: covers {first:.2}..{last:.2} s of the log's {a:.2}..{b:.2} s: compared {compared} of {} cycles (those within its span)",
            truth.path.display(),
            rows.len()
        ));
    }
    let round = |v: f64| (compared > 0).then_some((v * 1e4).round() / 1e4);
    serde_json::json!({
        "file": truth.path.display().to_string(),
        "span_s": [first, last],
        "cycles_compared": compared,
        "cycles_outside_truth": rows.len() - compared,
        "max_hitch_error_deg": round(max_hitch),
        "max_trailer_heading_error_deg": round(max_heading),
        "max_trailer_axle_error_m": round(max_position),
        "true_trailer_length_m": t[t.len() - 1].trailer_length_m,
        "final_learned_length_error_m": final_length_error(truth, rows),
    })
}

/// The learned length at the log's last cycle less the truth's length at
/// its last sample, m (none without a tracker or a truth length column).
fn final_length_error(truth: &Truth, rows: &[PlotRow]) -> Option<f64> {
    let true_length = truth.rows.last()?.trailer_length_m?;
    let learned = rows.last()?.learned_length_m?;
    Some(((learned - true_length) * 1e4).round() / 1e4)
}

fn summary_json(
    log: &Path,
    inputs: &LogInputs,
    stats: &ReplayStats,
    sink: &ReviewSink,
    truth: Option<serde_json::Value>,
) -> serde_json::Value {
    let duration_s = match (stats.first_timestamp_ns, stats.last_timestamp_ns) {
        (Some(a), Some(b)) => (b - a) as f64 * 1e-9,
        _ => 0.0,
    };
    let round3 = |v: f64| (v * 1000.0).round() / 1000.0;
    serde_json::json!({
        "complete": true,
        "log": log.display().to_string(),
        "config": inputs.config.source.display().to_string(),
        "scenario": inputs.scenario.as_ref().map(|s| s.source.display().to_string()),
        "lines": stats.lines,
        "frames": stats.frames,
        "bad_lines": stats.bad_lines,
        "bad_line_examples": stats.bad_line_examples,
        "interfaces": stats.interfaces,
        "skipped_frames": stats.skipped_frames,
        "ignored_frames": stats.ignored_frames,
        "error_frames": stats.error_frames,
        "rejected_frames": stats.rejected_frames,
        "time_reversals": stats.time_reversals,
        "largest_time_reversal": stats.largest_reversal.map(|r| serde_json::json!({
            "line": r.line,
            "back_s": r.seconds(),
            "from": log_seconds(r.from_ns),
            "to": log_seconds(r.to_ns),
        })),
        "cycles": stats.cycles,
        "duration_s": round3(duration_s),
        "warning_cycles": {
            "none": sink.warning_cycles[0],
            "caution": sink.warning_cycles[1],
            "jackknife_imminent": sink.warning_cycles[2],
            "unavailable": sink.warning_cycles[3],
        },
        "max_abs_hitch_deg": sink.max_abs_hitch_deg.map(round3),
        "min_jackknife_margin_deg": sink.min_margin_deg.map(round3),
        "first_jackknife_imminent_s": sink.first_imminent_s,
        "events": sink.events.events.len(),
        "trailer": trailer_json(inputs, sink),
        "trailer_profiles": sink.profiles.json(),
        "truth": truth,
    })
}

/// The report's "Trailer and prediction" rows, from `summary.json`'s
/// `trailer` (and `truth`, for the true length): none without a tracker.
fn trailer_table(trailer: &serde_json::Value, truth: &serde_json::Value) -> Vec<(String, String)> {
    if trailer.is_null() {
        return Vec::new();
    }
    let num = |v: &serde_json::Value| {
        v.as_f64()
            .map_or_else(|| "-".to_owned(), |x| format!("{x}"))
    };
    // A percentile of nothing scored is null: said in words, not "-°".
    let deg = |v: &serde_json::Value| {
        v.as_f64()
            .map_or_else(|| "none scored".to_owned(), |x| format!("{x}°"))
    };
    let learned = &trailer["learned"];
    let in_use = &trailer["in_use"];
    let mut rows = vec![
        (
            "trailer".to_owned(),
            trailer["name"].as_str().unwrap_or("-").to_owned(),
        ),
        (
            "learning".to_owned(),
            format!(
                "{} (state {})",
                if trailer["learning"].as_bool() == Some(true) {
                    "on"
                } else {
                    "off"
                },
                trailer["state"].as_str().unwrap_or("-")
            ),
        ),
        (
            "learned length L_T".to_owned(),
            format!(
                "{} m ± {} m (1σ), over {} m",
                num(&learned["length_m"]),
                num(&learned["length_sigma_m"]),
                num(&learned["distance_m"])
            ),
        ),
        (
            "learned hitch offset L_H".to_owned(),
            format!(
                "{} m ± {} m",
                num(&learned["hitch_offset_m"]),
                num(&learned["hitch_offset_sigma_m"])
            ),
        ),
        (
            "learned sensor offset".to_owned(),
            format!(
                "{}° ± {}°",
                num(&learned["sensor_offset_deg"]),
                num(&learned["sensor_offset_sigma_deg"])
            ),
        ),
        (
            "used at the end".to_owned(),
            format!(
                "L_T {} m, L_H {} m, offset {}° ({})",
                num(&in_use["length_m"]),
                num(&in_use["hitch_offset_m"]),
                num(&in_use["sensor_offset_deg"]),
                if in_use["learned"].as_bool() == Some(true) {
                    "learned"
                } else {
                    "the config's"
                }
            ),
        ),
    ];
    if let Some(true_length) = truth["true_trailer_length_m"].as_f64() {
        rows.push((
            "true length (ground truth)".to_owned(),
            format!(
                "{true_length} m (learned − true: {} m)",
                num(&truth["final_learned_length_error_m"])
            ),
        ));
    }
    let faults = trailer["sensor_faults"]
        .as_array()
        .map_or(&[][..], Vec::as_slice);
    rows.push(("hitch-sensor faults".to_owned(), faults.len().to_string()));
    for fault in faults {
        rows.push((
            format!("fault at {} s", num(&fault["time_s"])),
            format!(
                "{} ({})",
                fault["reason"].as_str().unwrap_or("-"),
                fault["fault"].as_str().unwrap_or("-")
            ),
        ));
    }
    let e = &trailer["prediction_error"];
    rows.push((
        format!("heading prediction error ({} s ahead)", num(&e["horizon_s"])),
        if e.is_null() {
            "not scored".to_owned()
        } else {
            format!(
                "p50 {}, p90 {}, p95 {}, max {} over {} scored cycles ({} unscored); p90 before learning {}, after {}",
                deg(&e["p50_deg"]),
                deg(&e["p90_deg"]),
                deg(&e["p95_deg"]),
                deg(&e["max_deg"]),
                num(&e["scored"]),
                num(&e["unscored"]),
                deg(&e["before_learned"]["p90_deg"]),
                deg(&e["after_learned"]["p90_deg"])
            )
        },
    ));
    rows
}

/// `summary.json`'s `trailer`: what was learned (and what the advisory
/// used at the end), the sensor faults and the prediction errors.
fn trailer_json(inputs: &LogInputs, sink: &ReviewSink) -> serde_json::Value {
    let Some(t) = sink.trailer else {
        return serde_json::Value::Null;
    };
    let r4 = |v: f64| (v * 1e4).round() / 1e4;
    let deg4 = |v: f64| r4(v.to_degrees());
    let e = &t.estimate;
    let errors = sink.scores.map(|(split, _)| {
        // No error has no percentile: null, not 0.
        let deg_of = |count: u64, v: f64| (count > 0).then(|| deg4(v));
        let p = |x: &trailer_advisor::core::trailer::Percentiles| {
            serde_json::json!({
                "count": x.count,
                "p50_deg": deg_of(x.count, x.p50_rad),
                "p90_deg": deg_of(x.count, x.p90_rad),
                "p95_deg": deg_of(x.count, x.p95_rad),
            })
        };
        let a = &split.all;
        serde_json::json!({
            "horizon_s": inputs.config.prediction.horizon_s,
            "scored": a.scored,
            "unscored": a.unscored,
            "p50_deg": deg_of(a.scored, a.p50_rad),
            "p90_deg": deg_of(a.scored, a.p90_rad),
            "p95_deg": deg_of(a.scored, a.p95_rad),
            "max_deg": deg_of(a.scored, a.max_rad),
            "before_learned": p(&split.before_learned),
            "after_learned": p(&split.after_learned),
        })
    });
    serde_json::json!({
        "name": inputs.config.trailer.name,
        "learning": t.learning,
        "state": e.state.name(),
        "learned": {
            "length_m": r4(e.trailer_length_m),
            "length_sigma_m": r4(e.length_sigma_m()),
            "hitch_offset_m": r4(e.hitch_offset_m),
            "hitch_offset_sigma_m": r4(e.hitch_offset_sigma_m()),
            "sensor_offset_deg": deg4(e.sensor_offset_rad),
            "sensor_offset_sigma_deg": deg4(e.sensor_offset_sigma_rad()),
            "distance_m": r4(e.distance_m),
            "rows": e.rows,
        },
        "in_use": {
            "length_m": r4(t.in_use.trailer_length_m),
            "hitch_offset_m": r4(t.in_use.hitch_offset_m),
            "sensor_offset_deg": deg4(t.in_use.sensor_offset_rad),
            "learned": t.in_use.learned,
        },
        "reconnections": sink.scores.map(|(_, n)| n),
        "sensor_faults": sink.fault_onsets,
        "prediction_error": errors,
    })
}

/// What `--state` and `--trailer` give every log of a replay.
#[derive(Debug, Default)]
struct ProfileStart {
    trailer: Option<TrailerName>,
    /// The profile file and what it holds.
    state: Option<(PathBuf, Profile)>,
}

/// `--trailer` and `--state` read and checked, before any work: a state
/// file that is not a valid profile is refused naming it and why.
fn profile_start(args: &Args) -> Result<ProfileStart> {
    let trailer = super::run::trailer_arg(args.trailer.as_deref())?;
    let state = match &args.state {
        None => None,
        Some(path) => {
            let profile = trailer_advisor::profile::read_profile_file(path)
                .map_err(|e| anyhow::anyhow!("--state: {e}"))?;
            Some((path.clone(), profile))
        }
    };
    if let (Some(name), Some((path, profile))) = (&trailer, &state)
        && *name != profile.name
    {
        bail!(
            "--trailer {name} --state {}: the file is trailer {}'s profile; expected {name}'s (or leave out --trailer: the state file names the trailer)",
            path.display(),
            profile.name
        );
    }
    Ok(ProfileStart { trailer, state })
}

/// The state file fits the vehicle of `config` (its hitch offset, a rig
/// that can turn), or is refused naming it.
fn check_state_fits(start: &ProfileStart, config: &Config) -> Result<()> {
    if let Some((path, profile)) = &start.state {
        profile
            .check_for(&config.trailer_params())
            .map_err(|reason| {
                anyhow::anyhow!(
                    "--state: {}: {reason} (of {})",
                    path.display(),
                    config.source.display()
                )
            })?;
    }
    Ok(())
}

/// A `--state` file the config does not use (learning off), said.
fn warn_state_unused(
    log: &Path,
    start: &ProfileStart,
    config: &Config,
    warnings: &mut Vec<String>,
) {
    if let Some((path, _)) = &start.state
        && !config.learning.enabled
    {
        warnings.push(format!(
            "{}: --state {}: not used: {} has learning.enabled = false (the config's trailer as given)",
            log.display(),
            path.display(),
            config.source.display()
        ));
    }
}

/// One trailer of a replay: its name, why, the profile it started from
/// and, once it is done, what it learned.
#[derive(Debug, Clone)]
struct ReviewTrailer {
    selection: TrailerSelection,
    started_from: Option<String>,
    learned: Option<Profile>,
}

/// The trailer profiles of one replay: the selection as the daemon makes
/// it (`--trailer` or `--state`'s name, else the mapped CAN signal, else
/// the config's `trailer.profile`, else `default`; no state directory),
/// each trailer's tracker started from its prior (the `--state` profile,
/// one learned earlier in this replay, else the config), and at the end
/// `trailers/NAME.toml` for each, in the store's format.
#[derive(Debug)]
struct ReviewProfiles {
    selector: TrailerSelector,
    /// The config's tracker parameters (the prior without a profile).
    params: trailer_advisor::core::trailer::TrailerParams,
    learning: bool,
    state: Option<(PathBuf, Profile)>,
    /// `--state` alone named the trailer (no `--trailer`).
    named_by_state: bool,
    trailers: Vec<ReviewTrailer>,
    /// A change of trailer decided at a cycle, for after its frame.
    change: Option<TrailerSelection>,
    /// The latest cycle's time (the log's clock).
    last_time_ns: Option<i64>,
}

impl ReviewProfiles {
    fn start(
        start: &ProfileStart,
        config: &Config,
        pipeline: &mut trailer_advisor::core::pipeline::Pipeline,
    ) -> Self {
        let cli = start
            .trailer
            .clone()
            .or_else(|| start.state.as_ref().map(|(_, p)| p.name.clone()));
        let table = config
            .can
            .as_ref()
            .and_then(|c| c.trailer_select.as_ref())
            .and_then(|s| s.table(&config.source).ok())
            .unwrap_or_default();
        let selector = TrailerSelector::new(cli, table, config.trailer.profile.clone(), None);
        let mut profiles = Self {
            selector,
            params: config.trailer_params(),
            learning: config.learning.enabled,
            state: start.state.clone(),
            named_by_state: start.trailer.is_none() && start.state.is_some(),
            trailers: Vec::new(),
            change: None,
            last_time_ns: None,
        };
        let first = profiles.selector.current().clone();
        profiles.enter(first, pipeline);
        profiles
    }

    /// A new tracker for `selection`, from its prior.
    fn enter(
        &mut self,
        selection: TrailerSelection,
        pipeline: &mut trailer_advisor::core::pipeline::Pipeline,
    ) {
        let earlier = self
            .trailers
            .iter()
            .rev()
            .find(|t| t.selection.name == selection.name)
            .and_then(|t| t.learned.clone())
            .filter(|p| {
                matches!(
                    p.state,
                    LearnState::Learned | LearnState::DiffersFromProfile
                )
            })
            .map(|p| (format!("this replay's {} learned before", p.name), p));
        let from_state = self
            .state
            .as_ref()
            .filter(|(_, p)| p.name == selection.name)
            .map(|(path, p)| (path.display().to_string(), p.clone()));
        let prior = earlier.or(from_state).filter(|_| self.learning);
        let mut params = self.params.clone();
        if let Some((_, profile)) = &prior {
            profile.apply_to_trailer(&mut params);
        }
        pipeline.set_trailer(params);
        self.trailers.push(ReviewTrailer {
            selection,
            started_from: prior.map(|(from, _)| from),
            learned: None,
        });
    }

    fn cycle(&mut self, out: &CycleOutput) {
        self.last_time_ns = Some(out.advisory.time_ns);
        let reading = out.inputs.valid(trailer_advisor::can::Role::TrailerSelect);
        if let Some(selection) = self.selector.observe(out.advisory.time_ns, reading) {
            self.change = Some(selection);
        }
    }

    /// The trailer's estimate as of `last` (the last cycle's status) as
    /// its profile, stamped `at_ns` (the log's clock).
    fn record(&mut self, last: Option<&TrailerStatus>, at_ns: Option<i64>) {
        let (Some(current), Some(status)) = (self.trailers.last_mut(), last) else {
            return;
        };
        let profile = Profile::from_estimate(
            current.selection.name.clone(),
            &status.estimate,
            at_ns.map_or(0, |t| t.div_euclid(1_000_000_000).max(0)),
        );
        current.learned = Some(profile);
    }

    fn after_frame(
        &mut self,
        last: Option<&TrailerStatus>,
        pipeline: &mut trailer_advisor::core::pipeline::Pipeline,
    ) {
        if let Some(selection) = self.change.take() {
            self.record(last, self.last_time_ns);
            self.enter(selection, pipeline);
        }
    }

    /// The end of the log: the last trailer's profile.
    fn end(&mut self, last: Option<&TrailerStatus>, last_ns: Option<i64>) {
        self.record(last, last_ns);
    }

    /// `trailers/NAME.toml` for each trailer (the latest of one used
    /// twice), in the store's format: `replay --state` reads it back.
    fn write(&self, dir: &Path) -> Result<()> {
        if !self.learning {
            return Ok(());
        }
        let learned: Vec<&Profile> = self.latest().into_iter().collect();
        if learned.is_empty() {
            return Ok(());
        }
        let folder = dir.join("trailers");
        std::fs::create_dir(&folder).map_err(io_error(&folder))?;
        for profile in learned {
            let path = folder.join(format!("{}.toml", profile.name));
            let text = profile
                .to_toml()
                .map_err(|reason| anyhow::anyhow!("{}: not written: {reason}", path.display()))?;
            std::fs::write(&path, text).map_err(io_error(&path))?;
        }
        Ok(())
    }

    /// Each trailer's latest profile, in order of first use; none of a
    /// trailer that learned nothing (its estimate still the prior: a
    /// second before the CAN signal was read, a drive standing still).
    fn latest(&self) -> Vec<&Profile> {
        let mut out: Vec<&Profile> = Vec::new();
        for t in &self.trailers {
            if let Some(p) = t.learned.as_ref().filter(|p| p.state != LearnState::Prior) {
                match out.iter_mut().find(|q| q.name == p.name) {
                    Some(q) => *q = p,
                    None => out.push(p),
                }
            }
        }
        out
    }

    /// `summary.json`'s `trailer_profiles`.
    fn json(&self) -> serde_json::Value {
        let used: Vec<serde_json::Value> = self
            .trailers
            .iter()
            .map(|t| {
                serde_json::json!({
                    "name": t.selection.name.as_str(),
                    "chosen_by": match t.selection.source {
                        TrailerSource::Cli if self.named_by_state => "--state",
                        source => source.describe(),
                    },
                    "started_from": t.started_from.as_deref().unwrap_or("the config"),
                    "state": t.learned.as_ref().map(|p| p.state.name()),
                })
            })
            .collect();
        let written: Vec<String> = if self.learning {
            self.latest()
                .iter()
                .map(|p| format!("trailers/{}.toml", p.name))
                .collect()
        } else {
            Vec::new()
        };
        serde_json::json!({
            "started_from": self
                .state
                .as_ref()
                .filter(|_| self.learning)
                .map(|(path, _)| path.display().to_string()),
            "trailers": used,
            "written": written,
        })
    }
}
