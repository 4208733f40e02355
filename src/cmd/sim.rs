//! `trailer-advisor sim`: drives through the model, and the paper's studies.

use anyhow::{Context, Result};
use plotters::style::RGBColor;
use std::path::{Path, PathBuf};
use trailer_advisor::config::Config;
use trailer_advisor::files::outputs::{self, FileKind, FolderKind, OutputError};
use trailer_advisor::overlay::StillState;
use trailer_advisor::review::plots::{Panel, Series, figure};
use trailer_advisor::sim::{scenario, study};

#[derive(Debug, clap::Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct Args {
    #[command(subcommand)]
    study: Option<StudyCommand>,
    /// Scenario file (drives/*.toml).
    scenario: Option<PathBuf>,
    /// Output candump log; the ground-truth CSV (X.truth.csv) and the
    /// scenario (X.toml, what `replay X.log` reads) go beside it.
    /// With --interactive: the folder for the overlay PNGs and the scenario
    /// of the inputs chosen (default `interactive`).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Play the drive onto this SocketCAN interface in real time instead.
    #[arg(long, conflicts_with = "out")]
    to: Option<String>,
    /// As in the paper: pause every second and ask for speed and road-wheel
    /// angle. The vehicle is the SCENARIO's or --config's (not both).
    #[arg(long)]
    interactive: bool,
    /// Vehicle config for --interactive without a scenario (a scenario
    /// names its own: giving both is refused).
    #[arg(
        long,
        default_value = "firmware-config/default.toml",
        conflicts_with = "scenario"
    )]
    config: PathBuf,
}

#[derive(Debug, clap::Subcommand)]
enum StudyCommand {
    /// Reproduce the paper's studies.
    Study {
        #[command(subcommand)]
        which: Study,
    },
    /// The soak test: hours of simulated driving at full bus load with
    /// random faults through the daemon's pipeline, as fast as the CPU goes;
    /// exits nonzero on a panic, an inconsistent output or growing memory.
    Soak(SoakArgs),
}

#[derive(Debug, clap::Args)]
struct SoakArgs {
    /// Simulated hours of driving.
    #[arg(long, default_value_t = 1.0)]
    hours: f64,
    /// Seed of the drive, the faults and the filler traffic.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Overlay frames per simulated second, drawn into an in-memory 800x480
    /// framebuffer (0: none; the daemon draws 30).
    #[arg(long, default_value_t = 1.0)]
    render_fps: f64,
    /// Also write the report as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Vehicle config; its [can] section is the bus.
    #[arg(long, default_value = "firmware-config/default.toml")]
    config: PathBuf,
    /// For the test that the checker can fail: degrees added to the true
    /// hitch angle it compares with.
    #[arg(long, default_value_t = 0.0, hide = true)]
    check_offset_deg: f64,
}

#[derive(Debug, clap::Subcommand)]
enum Study {
    /// Figs. 6 and 7: desired against actual virtual steer angle (eq. 13),
    /// hitch behind and in front of the rear axle, forward and reverse.
    VirtualSteer {
        /// Config with the hitch behind the rear axle.
        #[arg(long, default_value = BEHIND_DEFAULT)]
        behind: PathBuf,
        /// Config with the hitch in front of the rear axle.
        #[arg(long, default_value = IN_FRONT_DEFAULT)]
        in_front: PathBuf,
        /// Output folder.
        #[arg(long, default_value = "study/virtual-steer")]
        out: PathBuf,
    },
}

pub fn run(args: &Args) -> Result<()> {
    match &args.study {
        Some(StudyCommand::Study {
            which:
                Study::VirtualSteer {
                    behind,
                    in_front,
                    out,
                },
        }) => virtual_steer(behind, in_front, out),
        Some(StudyCommand::Soak(soak_args)) => soak(soak_args),
        None if args.interactive => interactive(args),
        None => match &args.scenario {
            Some(path) => drive(path, args.out.as_deref(), args.to.as_deref()),
            None => anyhow::bail!("sim: give a scenario file or `study virtual-steer`"),
        },
    }
}

const DESIRED: RGBColor = RGBColor(30, 30, 30);
const ACTUAL: RGBColor = RGBColor(214, 39, 40);
const STEER: RGBColor = RGBColor(31, 119, 180);

/// The default `--behind` of `sim study virtual-steer`.
const BEHIND_DEFAULT: &str = super::CLONE_CONFIG;
/// The default `--in-front` of `sim study virtual-steer`.
const IN_FRONT_DEFAULT: &str = "firmware-config/semi-tractor.toml";

/// An error whose message already says how to give the missing default
/// configuration: `main` adds no `--config` hint of its own.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct HintGiven(String);

/// `Config::load` of a study's config; a missing default gets the hint
/// that names the flag setting it (`--behind`, `--in-front`: the study
/// has no `--config`).
fn load_study_config(path: &Path, flag: &str, default: &str) -> Result<Config> {
    Config::load(path).map_err(|e| {
        let e = anyhow::Error::from(e);
        if path != Path::new(default) || path.exists() {
            return e;
        }
        let message = format!("{e:#}");
        let hint = match super::missing_default_hint(&message) {
            Some(hint) => hint
                .replace(
                    "the default configuration",
                    &format!("the default {flag} configuration"),
                )
                .replace("--config", flag),
            None => format!(
                "the default {flag} configuration is {default} in the current folder (a clone), \
                 which does not exist: pass {flag} FILE"
            ),
        };
        HintGiven(format!("{message}; {hint}")).into()
    })
}

/// The study into `out` by the output rule: built in a staging folder and
/// moved into place whole; `out` must be new, empty or an earlier study,
/// and hold neither config.
fn virtual_steer(behind: &Path, in_front: &Path, out: &Path) -> Result<()> {
    let inputs = [
        load_study_config(behind, "--behind", BEHIND_DEFAULT)?,
        load_study_config(in_front, "--in-front", IN_FRONT_DEFAULT)?,
    ]
    .iter()
    .flat_map(super::outputs::config_inputs)
    .collect::<Vec<_>>();
    outputs::refuse_inputs("--out", out, true, &inputs).map_err(left_as_it_was)?;
    let staged = trailer_advisor::files::staged::StagedDir::new(out, FolderKind::VirtualSteerStudy)
        .map_err(|e| match e {
            OutputError::Io { path, cause } => super::outputs::with_outcome(
                &anyhow::anyhow!("{}: cannot create output folder: {cause}", path.display()),
                out,
            ),
            refused => left_as_it_was(refused),
        })?;
    // Messages name the files by their final path, not the staging one's,
    // and say what became of it.
    let staging = staged.path().display().to_string();
    let final_name = |e: anyhow::Error| {
        let named = anyhow::anyhow!(
            "{}",
            format!("{e:#}").replace(&staging, &out.display().to_string())
        );
        super::outputs::with_outcome(&named, out)
    };
    let written = study_files(behind, in_front, staged.path()).map_err(final_name)?;
    staged.commit().map_err(|e| final_name(e.into()))?;
    for name in written {
        println!("wrote {}", out.join(name).display());
    }
    Ok(())
}

/// Writes the study's PNGs and CSV into `out`; returns their names.
fn study_files(behind: &Path, in_front: &Path, out: &Path) -> Result<Vec<String>> {
    let mut written = Vec::new();
    let mut csv = String::from(
        "figure,direction,time_s,desired_virtual_steer_deg,actual_virtual_steer_deg,road_wheel_deg,hitch_deg,clamped\n",
    );
    for (figure_name, config_path) in [
        ("fig6-hitch-behind", behind),
        ("fig7-hitch-in-front", in_front),
    ] {
        let config = Config::load(config_path)?;
        let geometry = config.geometry();
        let mut panels = Vec::new();
        for (direction, speed) in [("forward", 1.0), ("reverse", -1.0)] {
            let samples = study::run(&geometry, speed, 20.0, 0.01, study::desired_profile_deg);
            for s in &samples {
                csv.push_str(&format!(
                    "{figure_name},{direction},{:.2},{:.4},{:.4},{:.4},{:.4},{}\n",
                    s.time_s,
                    s.desired_virtual_steer_deg,
                    s.actual_virtual_steer_deg,
                    s.road_wheel_deg,
                    s.hitch_deg,
                    s.clamped
                ));
            }
            panels.extend(direction_panels(&config, direction, &samples));
        }
        let name = format!("{figure_name}.png");
        figure(&out.join(&name), 1400, 800, 2, &panels)?;
        written.push(name);
    }
    let name = "virtual-steer.csv".to_owned();
    write_whole(&out.join(&name), csv.as_bytes())?;
    written.push(name);
    Ok(written)
}

fn soak(args: &SoakArgs) -> Result<()> {
    use trailer_advisor::soak::{SoakOptions, run};
    let options = SoakOptions {
        hours: super::check_arg("--hours", args.hours, 1e-3, 24.0, "h")?,
        seed: args.seed,
        render_fps: super::check_arg("--render-fps", args.render_fps, 0.0, 120.0, "frames/s")?,
        check_offset_deg: super::check_arg(
            "--check-offset-deg",
            args.check_offset_deg,
            -10.0,
            10.0,
            "deg",
        )?,
    };
    let config = Config::load(&args.config)?;
    if let Some(path) = &args.json {
        let kind = FileKind::Text {
            prefix: "{\n  \"seed\": ",
            what: "a soak report",
        };
        let inputs = super::outputs::config_inputs(&config);
        outputs::refuse_inputs("--json", path, false, &inputs).map_err(left_as_it_was)?;
        outputs::check_file("--json", path, &kind).map_err(left_as_it_was)?;
    }
    let report = run(&config, &options)?;
    print!("{}", report.summary());
    if let Some(path) = &args.json {
        let json = serde_json::to_vec_pretty(&report)?;
        write_whole(path, &json)?;
        println!("wrote {}", path.display());
    }
    if !report.ok {
        anyhow::bail!("soak failed: {}", report.failures.join("; "));
    }
    Ok(())
}

/// The two panels of one direction: desired against actual, and the inputs.
fn direction_panels(
    config: &Config,
    direction: &str,
    samples: &[study::StudySample],
) -> [Panel; 2] {
    let geometry = config.geometry();
    let series = |label: &str, color, f: &dyn Fn(&study::StudySample) -> f64, dashed| Series {
        label: label.to_owned(),
        color,
        points: samples.iter().map(|s| (s.time_s, f(s))).collect(),
        dashed,
    };
    [
        Panel {
            title: format!(
                "{} ({direction}, L_H = {} m)",
                config.vehicle.name, geometry.hitch_offset_m
            ),
            x_label: "time [s]".into(),
            y_label: "virtual steer angle [deg]".into(),
            series: vec![
                series(
                    "desired delta_T",
                    DESIRED,
                    &|s| s.desired_virtual_steer_deg,
                    true,
                ),
                series(
                    "actual delta_T (eq. 13)",
                    ACTUAL,
                    &|s| s.actual_virtual_steer_deg.clamp(-40.0, 40.0),
                    false,
                ),
            ],
            shading: Vec::new(),
            equal_aspect: false,
        },
        Panel {
            title: format!("inputs ({direction})"),
            x_label: "time [s]".into(),
            y_label: "angle [deg]".into(),
            series: vec![
                series(
                    "road-wheel angle (eq. 10 [IV], clamped)",
                    STEER,
                    &|s| s.road_wheel_deg,
                    false,
                ),
                series(
                    "hitch angle",
                    ACTUAL,
                    &|s| s.hitch_deg.clamp(-90.0, 90.0),
                    false,
                ),
            ],
            shading: Vec::new(),
            equal_aspect: false,
        },
    ]
}

/// The first line of the ground-truth CSV (the replay reads it back).
pub const TRUTH_CSV_HEADER: &str = "time_s,rear_x_m,rear_y_m,vehicle_yaw_deg,trailer_yaw_deg,hitch_deg,trailer_x_m,trailer_y_m,speed_mps,road_wheel_deg\n";

/// The columns added after [`TRUTH_CSV_HEADER`]'s when the scenario has a
/// `[plant]` or a `[[trailer_swap]]`: the true geometry in force and the
/// road-wheel angle commanded (what the steering-wheel sensor reads; the
/// true one, `road_wheel_deg`, lags it by `plant.steering_lag_ms`).
/// `hitch_deg` is the true hitch angle either way, not the sensor's.
pub const TRUTH_PLANT_COLUMNS: &str =
    "true_trailer_length_m,true_hitch_offset_m,commanded_road_wheel_deg";

/// What every ground-truth CSV opens with, with or without the plant's
/// columns: how the output rule knows one.
fn truth_csv_prefix() -> &'static str {
    TRUTH_CSV_HEADER.trim_end()
}

/// The header of this scenario's ground-truth CSV.
fn truth_header(scenario: &scenario::Scenario) -> String {
    if plant_columns(scenario) {
        format!("{},{TRUTH_PLANT_COLUMNS}\n", truth_csv_prefix())
    } else {
        TRUTH_CSV_HEADER.to_owned()
    }
}

/// A scenario whose plant is not the config's model gets the plant's
/// columns; one without is written as before.
fn plant_columns(scenario: &scenario::Scenario) -> bool {
    !scenario.plant.is_default() || !scenario.trailer_swaps.is_empty()
}

/// One line of the ground-truth CSV `X.truth.csv`, after its header: the
/// key points from the true geometry in force.
fn push_truth_line(csv: &mut String, s: &scenario::TruthSample, plant_columns: bool) {
    use std::fmt::Write as _;
    let k = s.geometry.key_points(&s.state);
    let _ = write!(
        csv,
        "{:.2},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.3},{:.3}",
        s.time_s,
        k.rear_axle.x,
        k.rear_axle.y,
        s.state.vehicle_yaw_rad().to_degrees(),
        s.state.trailer_yaw_rad().to_degrees(),
        s.state.hitch_angle_rad().to_degrees(),
        k.trailer_axle.x,
        k.trailer_axle.y,
        s.controls.speed_mps,
        s.controls.road_wheel_angle_rad.to_degrees()
    );
    if plant_columns {
        let _ = write!(
            csv,
            ",{:.4},{:.4},{:.3}",
            s.geometry.trailer_length_m,
            s.geometry.hitch_offset_m,
            s.commanded_road_wheel_rad.to_degrees()
        );
    }
    csv.push('\n');
}

/// `sim SCENARIO [--out X.log | --to IFACE]`. The drive is streamed as it
/// is simulated (bounded memory, whatever its length up to
/// [`scenario::MAX_DRIVE_S`]): into staged files renamed into place once
/// complete, onto the bus in real time, or, with neither, to its last
/// ground-truth line, under the truth's header, on stdout.
fn drive(path: &Path, out: Option<&Path>, to: Option<&str>) -> Result<()> {
    let (scenario, config) = scenario::Scenario::load(path)?;
    let outputs = out
        .map(|out| DriveOutputs::check(out, path, &config))
        .transpose()?;
    if let Some(iface) = to {
        return play(iface, &scenario, &config);
    }
    let Some(outputs) = outputs else {
        let mut last = None;
        trailer_advisor::sim::simulate_with(&scenario, &config, |sample, _| {
            last = Some(*sample);
            Ok::<(), anyhow::Error>(())
        })?;
        if let Some(last) = last {
            let mut line = truth_header(&scenario);
            push_truth_line(&mut line, &last, plant_columns(&scenario));
            print!("{line}");
        }
        return Ok(());
    };
    let beside = match &outputs.scenario {
        Some(toml) => Some((toml, scenario_beside(path, &config.source, toml)?)),
        None => None,
    };
    let frames = write_drive(&scenario, &config, &outputs, beside.as_ref())?;
    let beside = match &outputs.scenario {
        Some(toml) => toml.display().to_string(),
        None => format!("{} (the scenario itself)", path.display()),
    };
    println!(
        "wrote {} ({frames} frames, {:.1} s), {} and {beside}",
        outputs.log.display(),
        scenario.duration_s(),
        outputs.truth.display()
    );
    Ok(())
}

/// Simulates the drive into `X.log` and `X.truth.csv` (and `X.toml`) as
/// staged files, a sample at a time, and renames them into place once all
/// are complete; returns the number of frames.
fn write_drive(
    scenario: &scenario::Scenario,
    config: &Config,
    outputs: &DriveOutputs,
    beside: Option<&(&PathBuf, String)>,
) -> Result<usize> {
    use trailer_advisor::files::staged::{StagedFile, commit_files};
    let mut log = StagedFile::create(&outputs.log)?;
    let mut truth = StagedFile::create(&outputs.truth)?;
    let with_plant = plant_columns(scenario);
    truth.write_all(truth_header(scenario).as_bytes())?;
    let (mut lines, mut csv, mut frames) = (Vec::new(), String::new(), 0usize);
    trailer_advisor::sim::simulate_with(scenario, config, |sample, due| {
        lines.clear();
        for f in due {
            trailer_advisor::logs::candump::write_line(
                &mut lines,
                f.timestamp_ns,
                "can0",
                &f.frame,
            )?;
        }
        log.write_all(&lines)?;
        csv.clear();
        push_truth_line(&mut csv, sample, with_plant);
        truth.write_all(csv.as_bytes())?;
        frames += due.len();
        Ok::<(), anyhow::Error>(())
    })?;
    let mut files = vec![log, truth];
    if let Some((toml, text)) = beside {
        let mut file = StagedFile::create(toml)?;
        file.write_all(text.as_bytes())?;
        files.push(file);
    }
    commit_files(files)?;
    Ok(frames)
}

/// The first line of the scenario `sim --out X.log` writes as `X.toml`:
/// how the output rule knows the file as ours.
pub const SIM_SCENARIO_MARKER: &str = "# Written by trailer-advisor sim";

/// `sim SCENARIO --out X.log`'s three files, checked by the output rule
/// before anything is simulated: none may be an input; `X.log` is replaced
/// only when its `X.truth.csv` is one `sim` wrote, `X.truth.csv` only when
/// it opens with the truth header, `X.toml` only when it opens with
/// [`SIM_SCENARIO_MARKER`]. When `X.toml` is the scenario given, it is
/// left as it is (`scenario` is `None`).
struct DriveOutputs {
    log: PathBuf,
    truth: PathBuf,
    scenario: Option<PathBuf>,
}

impl DriveOutputs {
    fn check(out: &Path, scenario: &Path, config: &Config) -> Result<Self> {
        let mut inputs = super::outputs::config_inputs(config);
        inputs.push(("the scenario", scenario.to_owned()));
        let truth = out.with_extension("truth.csv");
        let toml = out.with_extension("toml");
        // `--out x.toml` names the log as the scenario beside it: the two
        // would overwrite each other (the scenario given itself is refused
        // below as an input).
        if out == toml && !trailer_advisor::files::outputs::same_file(out, scenario) {
            anyhow::bail!(
                "--out {}: the log would be its own scenario X.toml (X.log, X.truth.csv and X.toml are written): expected a log name such as {}; nothing written",
                out.display(),
                out.with_extension("log").display()
            );
        }
        let toml_is_the_scenario = trailer_advisor::files::outputs::same_file(&toml, scenario);
        let kinds = [
            (
                out.to_owned(),
                FileKind::Beside {
                    beside: truth.clone(),
                    prefix: truth_csv_prefix(),
                    what: "a drive log written by sim (with sim's ground-truth CSV beside it)",
                },
            ),
            (
                truth.clone(),
                FileKind::Text {
                    prefix: truth_csv_prefix(),
                    what: "a ground-truth CSV sim wrote",
                },
            ),
            (
                toml.clone(),
                FileKind::Text {
                    prefix: SIM_SCENARIO_MARKER,
                    what: "a scenario sim wrote (the scenario replay reads beside the log)",
                },
            ),
        ];
        for (i, (path, kind)) in kinds.iter().enumerate() {
            if i == 2 && toml_is_the_scenario {
                continue;
            }
            outputs::refuse_inputs("--out", path, false, &inputs).map_err(left_as_it_was)?;
            outputs::check_file("--out", path, kind).map_err(left_as_it_was)?;
        }
        Ok(Self {
            log: out.to_owned(),
            truth,
            scenario: (!toml_is_the_scenario).then_some(toml),
        })
    }
}

/// The scenario as `X.toml` beside the log: the same TOML with `config`
/// pointing at the same file from the new folder.
fn scenario_beside(scenario: &Path, config: &Path, toml: &Path) -> Result<String> {
    let text = trailer_advisor::files::read_capped_to_string(
        scenario,
        trailer_advisor::files::MAX_CONFIG_BYTES,
        "a scenario",
    )?;
    let mut table: toml::Table =
        toml::from_str(&text).with_context(|| format!("{}", scenario.display()))?;
    let folder = toml.parent().filter(|p| !p.as_os_str().is_empty());
    let relative = outputs::relative_to(config, folder.unwrap_or(Path::new(".")));
    let Some(relative) = relative.to_str() else {
        anyhow::bail!(
            "{}: cannot name the configuration in {}: its path is not UTF-8",
            config.display(),
            toml.display()
        );
    };
    table.insert("config".into(), toml::Value::String(relative.to_owned()));
    Ok(format!(
        "{SIM_SCENARIO_MARKER} from {}: the scenario of the log beside it.\n{}",
        scenario.display(),
        toml::to_string(&table)?
    ))
}

/// `error: PATH: reason; PATH left as it was`.
fn left_as_it_was(e: OutputError) -> anyhow::Error {
    let path = match &e {
        OutputError::Refused { path, .. } | OutputError::Io { path, .. } => path.clone(),
    };
    if std::fs::symlink_metadata(&path).is_ok() {
        anyhow::anyhow!("{e}; {} left as it was", path.display())
    } else {
        anyhow::anyhow!("{e}")
    }
}

/// Writes a file under a temporary name and renames it into place, so a
/// failure never leaves a truncated file that looks whole.
/// Whole or not at all (no temporary file left on an error).
fn write_whole(path: &Path, bytes: &[u8]) -> Result<()> {
    trailer_advisor::files::write_atomically(path, bytes)?;
    Ok(())
}

/// Plays the drive onto a SocketCAN interface in real time, as it is
/// simulated (the simulation runs far ahead of the clock).
fn play(iface: &str, scenario: &scenario::Scenario, config: &Config) -> Result<()> {
    use socketcan::{CanFdSocket, Socket};
    let socket =
        CanFdSocket::open(iface).with_context(|| format!("{iface}: cannot open CAN socket"))?;
    let start = std::time::Instant::now();
    let mut first = None;
    let mut sent = 0usize;
    trailer_advisor::sim::simulate_with(scenario, config, |_, due| {
        for f in due {
            let first = *first.get_or_insert(f.timestamp_ns);
            let due = std::time::Duration::from_nanos((f.timestamp_ns - first).max(0) as u64);
            if let Some(wait) = due.checked_sub(start.elapsed()) {
                std::thread::sleep(wait);
            }
            let any =
                socketcan::CanAnyFrame::try_from(&f.frame).map_err(|e| anyhow::anyhow!("{e}"))?;
            match socket.write_frame(&any) {
                Ok(()) => sent += 1,
                // A full queue (ENOBUFS) drops the frame as a real bus would; go on.
                Err(e) if e.raw_os_error() == Some(105) => {}
                Err(e) => {
                    return Err(e)
                        .with_context(|| format!("{iface}: write failed after {sent} frames"));
                }
            }
        }
        Ok(())
    })?;
    println!(
        "sent {sent} frames on {iface} in {:.1} s",
        start.elapsed().as_secs_f64()
    );
    Ok(())
}

/// Where `sim --interactive` writes without `--out`.
pub const INTERACTIVE_DIR: &str = "interactive";

fn interactive(args: &Args) -> Result<()> {
    let (config, start, slot, scenario_path) = match &args.scenario {
        Some(path) => {
            let (scenario, config) = scenario::Scenario::load(path)?;
            let slot = scenario.slot.clone();
            (config, scenario.start_state(), slot, Some(path.clone()))
        }
        None => (
            Config::load(&args.config)?,
            trailer_advisor::core::model::RigState::at_origin(0.0),
            None,
            None,
        ),
    };
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(INTERACTIVE_DIR));
    let mut inputs = super::outputs::config_inputs(&config);
    inputs.extend(scenario_path.map(|p| ("the scenario", p)));
    let mut session = trailer_advisor::sim::interactive::SessionFolder::open(&out, &inputs)
        .map_err(left_as_it_was)?;
    let stdin = std::io::stdin();
    let mut input = stdin.lock();
    let mut output = std::io::stdout();
    let mut display = config.display.clone();
    display.dump_dir = None;
    let mut renderer = trailer_advisor::sink::renderer::Renderer::offscreen(&display)?;
    let geometry = config.geometry();
    let mut trail = Vec::new();
    let mut step_no = 0usize;
    let segments =
        trailer_advisor::sim::interactive::run(&config, start, &mut input, &mut output, |step| {
            use trailer_advisor::overlay::scene::RigPose;
            let to_io = |e: String| std::io::Error::other(e);
            let mut scene = config
                .still_scene(StillState::new(
                    Some(step.state.hitch_angle_rad().to_degrees()),
                    step.controls.road_wheel_angle_rad.to_degrees(),
                    step.controls.speed_mps,
                ))
                .map_err(|e| to_io(e.to_string()))?;
            scene.pose = Some(RigPose {
                rear_axle: step.state.rear_axle(),
                vehicle_yaw_rad: step.state.vehicle_yaw_rad(),
                trailer_yaw_rad: Some(step.state.trailer_yaw_rad()),
            });
            trail.push(geometry.key_points(&step.state).trailer_axle);
            scene.trail = trail.clone();
            let frame = renderer.render(&scene).map_err(|e| to_io(e.to_string()))?;
            let name = format!("step-{step_no:03}.png");
            let path = session.path().join(&name);
            trailer_advisor::sink::png::save(frame, &path).map_err(|e| to_io(e.to_string()))?;
            session.wrote(&name).map_err(|e| to_io(e.to_string()))?;
            println!("  overlay: {}", path.display());
            step_no += 1;
            Ok(())
        })?;
    if segments.is_empty() {
        // A scenario needs a segment: a session quit before its first step
        // has no drive to replay.
        println!(
            "no steps taken: {} not written",
            out.join("interactive.toml").display()
        );
        return Ok(());
    }
    let config_ref = outputs::relative_to(&config.source, &out);
    let toml = trailer_advisor::sim::interactive::scenario_toml(
        &config_ref,
        &start,
        slot.as_ref(),
        &segments,
    );
    let path = out.join("interactive.toml");
    write_whole(&path, toml.as_bytes())?;
    session.wrote("interactive.toml")?;
    println!("wrote {} ({} steps)", path.display(), segments.len());
    Ok(())
}
