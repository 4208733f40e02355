//! `trailer-advisor render`: one overlay frame from a given state, as a PNG
//! (`--out`), as the raw bytes the framebuffer would hold (`--raw`), or
//! drawn on a framebuffer device (`--fb`). For reviews, the golden tests and
//! the framebuffer test in the VM.

use super::check_arg;
use anyhow::{Context, Result, bail};
use embedded_graphics::Drawable;
use std::path::{Path, PathBuf};
use trailer_advisor::config::Config;
use trailer_advisor::config::display::DisplayConfig;
use trailer_advisor::config::display::{MAX_PANEL_SIDE_PX, MIN_SHORT_SIDE_PX};
use trailer_advisor::files::outputs::{self, FileKind, OutputError};
use trailer_advisor::overlay::StillState;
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
    /// Draw the trailer tracker's state as the daemon shows it before it
    /// has learned anything: `prior` (the config's trailer, the learning
    /// mark and the prior's uncertainty band; `[learning] enabled = false`
    /// draws LEARNING OFF). Without it: the advisor alone, no mark.
    #[arg(long, value_enum)]
    learn_state: Option<LearnStateArg>,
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
}

/// The still state, with the tracker's status when `--learn-state` asks.
fn still(config: &Config, args: &Args, hitch: Option<f64>, steer: f64, speed: f64) -> StillState {
    let state = StillState::new(hitch, steer, speed);
    match args.learn_state {
        None => state,
        Some(LearnStateArg::Prior) => {
            let learn = config.trailer_params().learn;
            state.with_trailer(trailer_advisor::overlay::scene_builder::StillTrailer {
                state: trailer_advisor::core::learn::LearnState::Prior,
                trailer_length_m: None,
                length_sigma_m: learn.length_sigma_share * learn.trailer_length_m,
                sensor_offset_sigma_rad: learn.sensor_offset_sigma_rad,
                learning: config.learning.enabled,
                fault: None,
            })
        }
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
    let mut scene = match args.hitch_deg {
        Some(hitch) => {
            let hitch = Some(state.hitch_deg(hitch)?);
            config.still_scene(still(&config, args, hitch, steer, speed))?
        }
        None => {
            let mut scene = config.still_scene(still(&config, args, None, steer, speed))?;
            scene.status.push("HITCH SENSOR LOST".into());
            scene
        }
    };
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
