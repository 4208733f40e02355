//! `trailer-advisor run`: the daemon on a SocketCAN interface.

use anyhow::{Context, Result};
use std::path::PathBuf;
use trailer_advisor::daemon::{self, RunOptions};
use trailer_advisor::sink::screen::LiveDisplay;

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
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("cannot start the async runtime")?;
    let options = RunOptions {
        config_path: args.config.clone(),
        iface: args.iface.clone(),
        dbc_override: args.dbc.clone(),
    };
    let display: Option<Box<dyn trailer_advisor::sink::screen::Display + Send>> = if args.no_display
    {
        None
    } else {
        let config = trailer_advisor::config::Config::load(&args.config)?;
        match LiveDisplay::new(&config) {
            Ok(d) => Some(Box::new(d)),
            Err(e) => {
                // The advisory on CAN is worth having without a panel.
                tracing::error!(device = %config.display.device.display(), error = %e, "display unavailable; running without it");
                None
            }
        }
    };
    runtime.block_on(daemon::run(options, display, std::future::pending()))?;
    Ok(())
}
