//! `trailer-advisor render`: one overlay frame from a given state, as a PNG
//! (`--out`), as the raw bytes the framebuffer would hold (`--raw`), or
//! drawn on a framebuffer device (`--fb`). For reviews, the golden tests and
//! the framebuffer test in the VM.

use super::check_arg;
use anyhow::{Context, Result, bail};
use clap::ValueEnum as _;
use embedded_graphics::Drawable;
use std::path::{Path, PathBuf};
use trailer_advisor::config::Config;
use trailer_advisor::config::display::DisplayConfig;
use trailer_advisor::config::display::{MAX_PANEL_SIDE_PX, MIN_SHORT_SIDE_PX};
use trailer_advisor::core::learn::LearnState;
use trailer_advisor::core::monitor::SensorFault;
use trailer_advisor::files::outputs::{self, FileKind, OutputError};
use trailer_advisor::overlay::{StillState, StillTrailer};
use trailer_advisor::sink::fbdev::FbSink;
use trailer_advisor::{
    overlay::Framebuffer, overlay::Overlay, overlay::PixelFormat, overlay::Rotation, sink::png,
};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Vehicle configuration (TOML); its [display] section gives the
    /// defaults for size, rotation and pixel format.
    #[arg(long, default_value = "firmware-config/default.toml")]
    config: PathBuf,
    /// Hitch angle phi = vehicle yaw - trailer yaw, degrees, left positive.
    #[arg(
        long,
        allow_hyphen_values = true,
        required_unless_present = "hitch_lost"
    )]
    hitch_deg: Option<f64>,
    /// Draw the state without a valid hitch angle (sensor lost): no trailer,
    /// no prediction, "HITCH SENSOR LOST" in the status line.
    #[arg(long, conflicts_with = "hitch_deg")]
    hitch_lost: bool,
    /// Front road-wheel angle, degrees, left positive (as in `predict`).
    #[arg(long, allow_hyphen_values = true)]
    steer_deg: f64,
    /// Signed rear-axle speed, m/s (negative = reversing).
    #[arg(long, default_value_t = -1.0, allow_hyphen_values = true)]
    speed: f64,
    /// Draw the trailer tracker's state as the daemon shows it, with the
    /// learning mark and the uncertainty band: `prior` (nothing learned
    /// yet: the config's trailer and its `[learning]` σ), `learning` (the
    /// estimate so far: --learned-length, --length-sigma,
    /// --offset-sigma-deg), `learned` or `differs` (pinned and in use:
    /// --learned-length, --length-sigma; `differs` from the config's
    /// trailer). `[learning] enabled = false` draws LEARNING OFF and keeps
    /// the config's trailer in use. Without it or --sensor-fault: the
    /// advisor alone, no mark.
    #[arg(long, value_enum)]
    learn_state: Option<LearnStateArg>,
    /// The estimate's trailer length L_T, m.
    #[arg(long, value_name = "M")]
    learned_length: Option<f64>,
    /// The estimate's standard deviation of L_T, m.
    #[arg(long, value_name = "M")]
    length_sigma: Option<f64>,
    /// The estimate's standard deviation of the sensor offset, deg (with
    /// `learned` and `differs` at most the 0.1° that learned needs, which
    /// it defaults to).
    #[arg(long, value_name = "DEG")]
    offset_sigma_deg: Option<f64>,
    /// A hitch-sensor fault the monitor found: the advice withdrawn and the
    /// status line saying why. The tracker is back at the config's trailer
    /// then: `--learn-state prior` unless another is given.
    #[arg(long, value_enum)]
    sensor_fault: Option<SensorFaultArg>,
    /// The fault's angle, deg: how far a `stuck` sensor should have moved,
    /// a `bias-step`'s size, the equilibrium an `off-equilibrium` reading
    /// (--hitch-deg) should sit at.
    #[arg(long, value_name = "DEG", allow_hyphen_values = true)]
    fault_deg: Option<f64>,
    /// The scale a `wrong-scale` fault reports.
    #[arg(long, value_name = "K")]
    fault_scale: Option<f64>,
    /// A status-line message (repeatable), e.g. "CRC ERRORS: STEERING".
    #[arg(long = "status", value_name = "TEXT")]
    status: Vec<String>,
    /// Pixel format (rgb565, bgr565, xrgb8888, xbgr8888, rgb888, bgr888).
    #[arg(long)]
    pixel_format: Option<PixelFormat>,
    /// Physical width, pixels.
    #[arg(long)]
    width: Option<u32>,
    /// Physical height, pixels.
    #[arg(long)]
    height: Option<u32>,
    /// Clockwise rotation on the panel: 0, 90, 180, 270.
    #[arg(long)]
    rotation: Option<u32>,
    /// Write the frame as PNG (8-bit RGB, physical orientation).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Write the raw framebuffer bytes, as the device would hold them.
    #[arg(long)]
    raw: Option<PathBuf>,
    /// Draw the frame on this framebuffer device (e.g. /dev/fb0), setting
    /// its mode if it differs and [display] set_mode allows. --raw and --out
    /// then hold the frame as presented, in the device's format.
    #[arg(long)]
    fb: Option<PathBuf>,
}

/// `render --learn-state`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum LearnStateArg {
    Prior,
    Learning,
    Learned,
    Differs,
}

impl LearnStateArg {
    fn state(self) -> LearnState {
        match self {
            Self::Prior => LearnState::Prior,
            Self::Learning => LearnState::Learning,
            Self::Learned => LearnState::Learned,
            Self::Differs => LearnState::DiffersFromProfile,
        }
    }

    fn name(self) -> &'static str {
        match self {
            Self::Prior => "prior",
            Self::Learning => "learning",
            Self::Learned => "learned",
            Self::Differs => "differs",
        }
    }
}

/// `render --sensor-fault`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SensorFaultArg {
    Stuck,
    #[value(alias = "bias")]
    BiasStep,
    WrongSign,
    WrongScale,
    OffEquilibrium,
}

/// The tracker's status `--learn-state` and `--sensor-fault` ask for
/// (`None`: neither), refusing values that do not fit together: a state
/// the tracker would not report with them, or one missing what it draws.
fn tracker_status(
    config: &Config,
    args: &Args,
    hitch: Option<f64>,
) -> Result<Option<StillTrailer>> {
    let flag_set = [
        ("--learned-length", args.learned_length),
        ("--length-sigma", args.length_sigma),
        ("--offset-sigma-deg", args.offset_sigma_deg),
    ];
    let fault = sensor_fault(args, hitch)?;
    let arg = match (args.learn_state, fault) {
        (Some(arg), _) => arg,
        // A fault resets the estimate: the config's trailer again.
        (None, Some(_)) => LearnStateArg::Prior,
        (None, None) => {
            if let Some((flag, _)) = flag_set.iter().find(|(_, v)| v.is_some()) {
                bail!("{flag} needs --learn-state learning, learned or differs");
            }
            return Ok(None);
        }
    };
    let learn = config.trailer_params().learn;
    let state = arg.name();
    if arg == LearnStateArg::Prior {
        if let Some((flag, _)) = flag_set.iter().find(|(_, v)| v.is_some()) {
            bail!(
                "{flag} with --learn-state prior: the prior is the config's trailer and its [learning] σ; give --learn-state learning, learned or differs"
            );
        }
        return Ok(Some(StillTrailer {
            state: LearnState::Prior,
            trailer_length_m: None,
            length_sigma_m: learn.length_sigma_share * learn.trailer_length_m,
            sensor_offset_sigma_rad: learn.sensor_offset_sigma_rad,
            learning: config.learning.enabled,
            fault,
        }));
    }
    let needed = |flag: &str, value: Option<f64>| {
        value.ok_or_else(|| anyhow::anyhow!("--learn-state {state} needs {flag}"))
    };
    let length = check_arg(
        "--learned-length",
        needed("--learned-length", args.learned_length)?,
        0.5,
        20.0,
        "m",
    )?;
    let sigma = check_arg(
        "--length-sigma",
        needed("--length-sigma", args.length_sigma)?,
        0.001,
        length,
        "m (at most --learned-length)",
    )?;
    let learned_offset_deg = learn.offset_learned_rad.to_degrees();
    let offset_sigma_deg = match (arg, args.offset_sigma_deg) {
        (LearnStateArg::Learning, v) => check_arg(
            "--offset-sigma-deg",
            needed("--offset-sigma-deg", v)?,
            0.001,
            20.0,
            "deg",
        )?,
        (_, None) => learned_offset_deg,
        (_, Some(v)) => check_arg(
            "--offset-sigma-deg",
            v,
            0.001,
            learned_offset_deg,
            &format!(
                "deg (--learn-state {state}: pinned, at most the {learned_offset_deg}° learned needs)"
            ),
        )?,
    };
    if arg != LearnStateArg::Learning {
        // Pinned: the tracker says learned once σ is at most this share.
        let most = learn.length_learned_share * length;
        if sigma > most {
            bail!(
                "--length-sigma {sigma} with --learn-state {state}: a length counts as learned \
                 once its σ is at most {} % of it ({most:.3} m); give --learn-state learning",
                learn.length_learned_share * 100.0
            );
        }
    }
    let off_share = (length - learn.trailer_length_m).abs() / learn.trailer_length_m;
    if arg == LearnStateArg::Learned && off_share > learn.length_differs_share {
        bail!(
            "--learned-length {length} with --learn-state learned: {:.0} % off the config's \
             trailer.length_m = {}, which the tracker reports as differs (more than {} %)",
            off_share * 100.0,
            learn.trailer_length_m,
            learn.length_differs_share * 100.0
        );
    }
    Ok(Some(StillTrailer {
        state: arg.state(),
        trailer_length_m: Some(length),
        length_sigma_m: sigma,
        sensor_offset_sigma_rad: offset_sigma_deg.to_radians(),
        learning: config.learning.enabled,
        fault,
    }))
}

/// The fault `--sensor-fault` names, with the values its reason quotes.
fn sensor_fault(args: &Args, hitch: Option<f64>) -> Result<Option<SensorFault>> {
    let Some(kind) = args.sensor_fault else {
        for (flag, value) in [
            ("--fault-deg", args.fault_deg),
            ("--fault-scale", args.fault_scale),
        ] {
            if value.is_some() {
                bail!("{flag} needs --sensor-fault");
            }
        }
        return Ok(None);
    };
    if hitch.is_none() {
        bail!("--sensor-fault with --hitch-lost: a fault is found on a reading; give --hitch-deg");
    }
    let name = kind
        .to_possible_value()
        .map_or_else(String::new, |v| v.get_name().to_owned());
    let degrees = |what: &str| -> Result<f64> {
        if args.fault_scale.is_some() {
            bail!("--fault-scale with --sensor-fault {name}: only wrong-scale has a scale");
        }
        let deg = args
            .fault_deg
            .ok_or_else(|| anyhow::anyhow!("--sensor-fault {name} needs --fault-deg ({what})"))?;
        Ok(check_arg("--fault-deg", deg, -90.0, 90.0, "deg")?.to_radians())
    };
    let no_degrees = || {
        if args.fault_deg.is_some() {
            bail!("--fault-deg with --sensor-fault {name}: it quotes no angle");
        }
        Ok(())
    };
    Ok(Some(match kind {
        SensorFaultArg::Stuck => SensorFault::Stuck {
            expected_rad: degrees("how far it should have moved")?,
        },
        SensorFaultArg::BiasStep => SensorFault::BiasStep {
            step_rad: degrees("the step")?,
        },
        SensorFaultArg::OffEquilibrium => SensorFault::OffEquilibrium {
            expected_rad: degrees("the equilibrium the reading should sit at")?,
            measured_rad: hitch.unwrap_or(0.0).to_radians(),
        },
        SensorFaultArg::WrongSign => {
            no_degrees()?;
            if args.fault_scale.is_some() {
                bail!("--fault-scale with --sensor-fault {name}: only wrong-scale has a scale");
            }
            SensorFault::WrongSign
        }
        SensorFaultArg::WrongScale => {
            no_degrees()?;
            let scale = args.fault_scale.ok_or_else(|| {
                anyhow::anyhow!("--sensor-fault {name} needs --fault-scale (the scale it reports)")
            })?;
            SensorFault::WrongScale {
                scale: check_arg("--fault-scale", scale, 0.1, 10.0, "")?,
            }
        }
    }))
}

/// The still state, with the tracker's status when the flags ask.
fn still(trailer: Option<StillTrailer>, hitch: Option<f64>, steer: f64, speed: f64) -> StillState {
    let state = StillState::new(hitch, steer, speed);
    match trailer {
        None => state,
        Some(t) => state.with_trailer(t),
    }
}

pub fn run(args: &Args) -> Result<()> {
    if args.out.is_none() && args.raw.is_none() && args.fb.is_none() {
        bail!("nothing to write: give --out FILE.png, --raw FILE or --fb DEVICE");
    }
    let config = Config::load(&args.config)?;
    let display = display_of(args, &config)?;
    let state = super::StateArgs::of(&config);
    let steer = state.steer_deg(args.steer_deg)?;
    let speed = state.speed(args.speed)?;
    let hitch = args.hitch_deg.map(|h| state.hitch_deg(h)).transpose()?;
    let trailer = tracker_status(&config, args, hitch)?;
    let mut scene = config.still_scene(still(trailer, hitch, steer, speed))?;
    if hitch.is_none() {
        scene.status.push("HITCH SENSOR LOST".into());
    }
    scene.status.extend(status_texts(&args.status)?);

    let sink = args
        .fb
        .as_ref()
        .map(|_| FbSink::open(&display))
        .transpose()?;
    let mut frame = match &sink {
        Some(sink) => sink.framebuffer()?,
        None => Framebuffer::new(
            display.width,
            display.height,
            display.pixel_format,
            display.rotation(),
        )?,
    };
    check_outputs(args, &config, frame.bytes().len())?;
    let Ok(()) = Overlay::new(&scene).draw(&mut frame);
    if let Some(sink) = &sink {
        sink.present(&frame)?;
        eprintln!(
            "drew on {}: {} ({})",
            sink.device().display(),
            sink.mode(),
            sink.pixel_format()
        );
    }
    if let Some(raw) = &args.raw {
        png::write_atomically(raw, frame.bytes())?;
    }
    if let Some(out) = &args.out {
        png::save(&frame, out)?;
    }
    Ok(())
}

/// The config's `[display]` with the flags' size, rotation, format and
/// device.
fn display_of(args: &Args, config: &Config) -> Result<DisplayConfig> {
    let mut display = config.display.clone();
    if let Some(format) = args.pixel_format {
        display.pixel_format = format;
    }
    let side = |flag: &str, v: u32| {
        check_arg(
            flag,
            f64::from(v),
            f64::from(MIN_SHORT_SIDE_PX),
            f64::from(MAX_PANEL_SIDE_PX),
            "pixels",
        )
        .map(|_| v)
    };
    if let Some(w) = args.width {
        display.width = side("--width", w)?;
    }
    if let Some(h) = args.height {
        display.height = side("--height", h)?;
    }
    if let Some(r) = args.rotation {
        if Rotation::from_degrees(r).is_none() {
            bail!("--rotation {r}: expected 0, 90, 180 or 270");
        }
        display.rotation_deg = r;
    }
    if let Some(device) = &args.fb {
        display.device = device.clone();
    }
    display
        .validate(&args.config)
        .context("--width / --height / --rotation give an invalid display")?;
    Ok(display)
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

/// The output rule (`files::outputs`) for `--out` and `--raw`: neither may
/// be an input (the configuration, its DBCs), and an existing file is
/// replaced only when it is a PNG we wrote (`--out`) or a raw frame of this
/// size (`--raw`).
fn check_outputs(args: &Args, config: &Config, frame_bytes: usize) -> Result<()> {
    let flags = [
        ("--out", &args.out),
        ("--raw", &args.raw),
        ("--fb", &args.fb),
    ];
    let given: Vec<(&str, &Path)> = flags
        .iter()
        .filter_map(|(flag, path)| path.as_deref().map(|p| (*flag, p)))
        .collect();
    outputs::refuse_same_outputs(&given).map_err(left_as_it_was)?;
    let inputs = super::outputs::config_inputs(config);
    let raw = FileKind::RawFrame {
        bytes: frame_bytes as u64,
    };
    for (flag, path, kind) in [
        ("--out", &args.out, FileKind::OverlayPng),
        ("--raw", &args.raw, raw),
    ] {
        if let Some(path) = path {
            outputs::refuse_inputs(flag, path, false, &inputs).map_err(left_as_it_was)?;
            outputs::check_file(flag, path, &kind).map_err(left_as_it_was)?;
        }
    }
    Ok(())
}

/// The `--status` texts, each drawn as one message of the one status line:
/// a newline or another control character (which would draw a clipped
/// second line) is refused, naming the text.
fn status_texts(texts: &[String]) -> Result<Vec<String>> {
    for text in texts {
        if text.chars().any(char::is_control) {
            bail!(
                "--status {text:?}: expected one line of text without control characters; \
                 give --status once per message"
            );
        }
    }
    Ok(texts.to_vec())
}
