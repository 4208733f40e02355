//! `trailer-advisor run`: the daemon on a SocketCAN interface.

use anyhow::{Context, Result};
use std::path::PathBuf;
use trailer_advisor::daemon::{self, RunOptions};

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
    runtime.block_on(daemon::run(options, None, std::future::pending()))?;
    Ok(())
}
