//! The `trailer-advisor` binary: argument parsing, logging set-up, and one
//! module per subcommand under `cmd/`. All the work is in the library.

mod cmd;

use clap::{Parser, Subcommand};
use std::io::Write as _;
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
        .with_writer(|| LossyStderr)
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
    if error.chain().any(|e| e.is::<cmd::Reported>()) {
        return ExitCode::from(2);
    }
    let text = format!("{error:#}");
    let mut lines = text
        .lines()
        .map(str::trim_end)
        .filter(|l| !l.trim().is_empty());
    let first = lines.next().unwrap_or("failed");
    let hint = if error.chain().any(|e| e.is::<cmd::sim::HintGiven>()) {
        None
    } else {
        cmd::missing_default_hint(first)
    };
    let mut text = match hint {
        Some(hint) => format!("error: {first}; {hint}\n"),
        None => format!("error: {first}\n"),
    };
    for line in lines {
        text.push_str(&format!("  {line}\n"));
    }
    // Into a closed stderr the message is lost; the exit status still says.
    let _ = std::io::stderr().lock().write_all(text.as_bytes());
    ExitCode::from(2)
}

/// Stderr for the log lines, dropping what cannot be written: a daemon
/// whose stderr was closed (`2>&1 | head -1`) goes on with its logs lost,
/// where `std::io::stderr` would make tracing's own report of the failure
/// (`eprintln!`) panic, exit 101.
struct LossyStderr;

impl std::io::Write for LossyStderr {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let _ = std::io::stderr().write_all(buf);
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        let _ = std::io::stderr().flush();
        Ok(())
    }
}

/// Commands print through [`cmd::print_stdout`], which reports a closed or
/// full stdout as an error; `println!` anywhere else would panic (exit 101)
/// instead. This hook turns that panic into the same outcome: a closed pipe
/// exits 0 quietly, any other write failure exits 2 with one `error:` line.
/// Likewise an `eprintln!` into a closed or failing stderr: exit 2, the
/// message (which could not be written) lost, never a panic's 101.
fn quiet_when_stdout_closes() {
    const PREFIX: &str = "failed printing to stdout: ";
    const STDERR_PREFIX: &str = "failed printing to stderr: ";
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let payload = info.payload();
        let message = payload
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| payload.downcast_ref::<&str>().copied());
        if message.is_some_and(|m| m.starts_with(STDERR_PREFIX)) {
            std::process::exit(2)
        }
        match message.and_then(|m| m.strip_prefix(PREFIX)) {
            Some(reason) if reason.contains("(os error 32)") => std::process::exit(0),
            Some(reason) => {
                // Not eprintln!: a failing stderr would panic in the hook.
                let _ = writeln!(std::io::stderr(), "error: stdout: cannot write: {reason}");
                std::process::exit(2)
            }
            None => default_hook(info),
        }
    }));
}
