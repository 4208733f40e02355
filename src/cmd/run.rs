//! `trailer-advisor run`: the daemon on a SocketCAN interface.

use anyhow::{Context, Result};
use std::path::PathBuf;
use trailer_advisor::bus::{SocketCanBus, TokioClock};
use trailer_advisor::config::Config;
use trailer_advisor::daemon::{self, Io, RunOptions, Systemd, UnixSignals};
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
}

pub fn run(args: &Args) -> Result<()> {
    let config = Config::load(&args.config)?;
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
        daemon::run(config, options, io).await?;
        Ok(())
    })
}
