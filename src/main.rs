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
    quiet_when_stdout_closes();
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
        Err(error) => report(&error),
    }
}

/// One `error:` line with the whole reason, then any details (a TOML
/// snippet, further problems) indented on the lines after it; exit 2. A
/// reader that closed stdout is no error: exit 0, nothing printed.
fn report(error: &anyhow::Error) -> ExitCode {
    if error.chain().any(|e| e.is::<cmd::StdoutClosed>()) {
        return ExitCode::SUCCESS;
    }
    let text = format!("{error:#}");
    let mut lines = text
        .lines()
        .map(str::trim_end)
        .filter(|l| !l.trim().is_empty());
    let first = lines.next().unwrap_or("failed");
    match cmd::missing_default_hint(first) {
        Some(hint) => eprintln!("error: {first}; {hint}"),
        None => eprintln!("error: {first}"),
    }
    for line in lines {
        eprintln!("  {line}");
    }
    ExitCode::from(2)
}

/// Commands print through [`cmd::print_stdout`], which reports a closed or
/// full stdout as an error; `println!` anywhere else would panic (exit 101)
/// instead. This hook turns that panic into the same outcome: a closed pipe
/// exits 0 quietly, any other write failure exits 2 with one `error:` line.
fn quiet_when_stdout_closes() {
    const PREFIX: &str = "failed printing to stdout: ";
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let payload = info.payload();
        let message = payload
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| payload.downcast_ref::<&str>().copied());
        match message.and_then(|m| m.strip_prefix(PREFIX)) {
            Some(reason) if reason.contains("(os error 32)") => std::process::exit(0),
            Some(reason) => {
                eprintln!("error: stdout: cannot write: {reason}");
                std::process::exit(2)
            }
            None => default_hook(info),
        }
    }));
}
