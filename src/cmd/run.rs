//! `trailer-advisor run`: the daemon on a SocketCAN interface.

use anyhow::{Context, Result};
use std::path::PathBuf;
use trailer_advisor::bus::{SocketCanBus, TokioClock};
use trailer_advisor::config::Config;
use trailer_advisor::daemon::{self, Io, ProfileOptions, RunOptions, Systemd, UnixSignals};
use trailer_advisor::sink::screen::{Display, LiveDisplay};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Vehicle configuration (TOML) with [can] and [display] sections.
    #[arg(long)]
    config: PathBuf,
    /// SocketCAN interface.
    #[arg(long, default_value = "can0")]
    iface: String,
    /// DBC overriding the config's `can.dbc`.
    #[arg(long)]
    dbc: Option<PathBuf>,
    /// Run without drawing (CAN output only).
    #[arg(long)]
    no_display: bool,
    /// Where the learned trailer profiles are kept (`trailers/NAME.toml`,
    /// `active`); created if missing. Default: `$STATE_DIRECTORY`, which
    /// systemd sets from the unit's `StateDirectory=`; with neither,
    /// nothing is kept.
    #[arg(long, value_name = "DIR")]
    state_dir: Option<PathBuf>,
    /// The trailer hitched (its profile's name), overriding a mapped CAN
    /// signal, the config's `trailer.profile` and the last active one.
    #[arg(long, value_name = "NAME")]
    trailer: Option<String>,
}

/// `--trailer NAME` checked: a trailer name, or an error saying what one is.
pub fn trailer_arg(name: Option<&str>) -> Result<Option<trailer_advisor::profile::TrailerName>> {
    name.map(|n| {
        trailer_advisor::profile::TrailerName::new(n).map_err(|e| {
            anyhow::anyhow!(
                "--trailer {:?}: expected a trailer name, the name its profile is kept under: 1 to 64 of A-Z a-z 0-9 _ -",
                e.name
            )
        })
    })
    .transpose()
}

/// `--state-dir`, else systemd's `$STATE_DIRECTORY` (the first of a
/// colon-separated list, as systemd gives several `StateDirectory=`).
fn state_dir(arg: Option<&PathBuf>) -> Option<PathBuf> {
    arg.cloned().or_else(|| {
        std::env::var_os("STATE_DIRECTORY")
            .and_then(|v| {
                v.to_str()
                    .map(|s| s.split(':').next().unwrap_or("").to_owned())
            })
            .filter(|s| !s.is_empty())
            .map(PathBuf::from)
    })
}

pub fn run(args: &Args) -> Result<()> {
    let trailer = trailer_arg(args.trailer.as_deref())?;
    if args
        .state_dir
        .as_ref()
        .is_some_and(|d| d.as_os_str().is_empty())
    {
        anyhow::bail!("--state-dir \"\": expected a folder (created if missing)");
    }
    let profiles = ProfileOptions {
        state_dir: state_dir(args.state_dir.as_ref()),
        trailer,
    };
    let config = Config::load(&args.config)?;
    // The DBC and the decoding plan before the display: a bad one is the
    // first (and only) line, not after a display's error.
    config.pipeline(args.dbc.as_deref())?;
    let display: Option<Box<dyn Display + Send>> = if args.no_display {
        None
    } else {
        match LiveDisplay::new(&config) {
            Ok(d) => Some(Box::new(d)),
            Err(e) => {
                // The advisory on CAN is worth having without a panel.
                tracing::error!(device = %config.display.device.display(), error = %trailer_advisor::files::error_chain(&e), "display unavailable; running without it");
                None
            }
        }
    };
    let options = RunOptions {
        config_path: args.config.clone(),
        dbc_override: args.dbc.clone(),
    };
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("cannot start the async runtime")?;
    runtime.block_on(async {
        let signals = UnixSignals::install().context("cannot install signal handlers")?;
        let clock = TokioClock::start();
        let io = Io {
            bus: SocketCanBus::new(args.iface.clone(), clock),
            clock,
            signals,
            notifier: Systemd,
            display,
        };
        daemon::run_with_profiles(config, options, profiles, io).await?;
        Ok(())
    })
}
