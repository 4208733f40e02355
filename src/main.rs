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
    /// Simulate drives through the model; reproduce the paper's studies.
    Sim(cmd::sim::Args),
    /// The daemon: read the CAN bus, publish TRAILER_ADVISORY, draw the overlay.
    Run(cmd::run::Args),
    /// Replay candump logs through the advisor into a review folder (no
    /// arguments: the bundled drive).
    Replay(cmd::replay::Args),
    /// Load a configuration and its DBC and print the resolved CAN decoding
    /// plan; on a problem, name the file, the line and the reason.
    Check(cmd::check::Args),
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
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
    let result = match cli.command {
        Command::Predict(args) => cmd::predict::run(&args),
        Command::Sim(args) => cmd::sim::run(&args),
        Command::Replay(args) => cmd::replay::run(&args),
        Command::Run(args) => cmd::run::run(&args),
        Command::Check(args) => cmd::check::run(&args),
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
