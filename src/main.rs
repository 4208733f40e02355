//! The `trailer-advisor` binary: argument parsing, logging set-up, and one
//! module per subcommand under `cmd/`. All the work is in the library.

mod cmd;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Debug, Parser)]
#[command(
    name = "trailer-advisor",
    version,
    about = "Trailer-reversing advisory: model, CAN daemon, overlay, replay"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Ask the model about one instant: expected trailer heading, jackknife
    /// limits, steering advice.
    Predict(cmd::predict::Args),
    /// Draw one overlay frame from a given state: PNG, raw framebuffer bytes,
    /// or straight onto a framebuffer device.
    Render(cmd::render::Args),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
    let result = match cli.command {
        Command::Predict(args) => cmd::predict::run(&args),
        Command::Render(args) => cmd::render::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("error: {error:#}");
            ExitCode::from(2)
        }
    }
}
