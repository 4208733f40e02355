//! `trailer-advisor check`: loads a configuration and its DBC and prints the
//! resolved decoding plan, or every problem found, each naming the file, the
//! line and the reason (exit status non-zero).

use anyhow::{Result, anyhow};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use trailer_advisor::config::{Config, ConfigError};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Vehicle configuration (TOML) with a [can] section.
    #[arg(long)]
    config: PathBuf,
    /// Use this DBC instead of the config's `can.dbc`.
    #[arg(long)]
    dbc: Option<PathBuf>,
}

/// `path:line` of the setting a validation error names, found by its last
/// key component in the file (`name =` or `[..name]`).
fn locate(path: &Path, key: &str) -> Option<String> {
    let text = std::fs::read_to_string(path).ok()?;
    let last = key.rsplit('.').next()?;
    let line = text.lines().position(|l| {
        let t = l.trim_start();
        t.strip_prefix(last)
            .is_some_and(|rest| rest.trim_start().starts_with('='))
            || (t.starts_with('[') && t.trim_end().ends_with(&format!("{last}]")))
    })?;
    Some(format!("{}:{}", path.display(), line + 1))
}

fn load_config(path: &Path) -> Result<Config> {
    Config::load(path).map_err(|e| match &e {
        ConfigError::Invalid {
            key,
            value,
            expected,
            ..
        } => match locate(path, key) {
            Some(at) => anyhow!("{at}: {key} = {value}: expected {expected}"),
            None => anyhow!(e),
        },
        _ => anyhow!(e),
    })
}

pub fn run(args: &Args) -> Result<()> {
    let config = load_config(&args.config)?;
    let plan = config
        .decode_plan(args.dbc.as_deref())
        .map_err(|e| anyhow!("{e}"))?;
    let mut out = plan.describe();
    if let Some(encoder) = config
        .output_encoder(args.dbc.as_deref())
        .map_err(|e| anyhow!("{e}"))?
    {
        let e2e = encoder.e2e();
        let _ = writeln!(
            out,
            "\noutput: {} id 0x{:X}{} len {} {} cycle {} e2e {} (data id 0x{:04X})",
            encoder.name,
            encoder.id,
            if encoder.extended { " (extended)" } else { "" },
            encoder.len,
            if encoder.fd { "CAN FD" } else { "classical" },
            encoder
                .cycle_ms
                .map_or("unset".to_owned(), |ms| format!("{ms} ms")),
            e2e.kind.name(),
            e2e.data_id,
        );
        for s in &encoder.signals {
            let l = &s.layout;
            let _ = writeln!(
                out,
                "  {:<26} {:>4}|{:<2} {:<8} {:<8} x{} +{}{}",
                s.name,
                l.start_bit,
                l.length,
                l.byte_order,
                if l.signed { "signed" } else { "unsigned" },
                l.factor,
                l.offset,
                s.sna.map_or(String::new(), |v| format!(" sna={v}")),
            );
        }
    }
    print!("{out}");
    Ok(())
}
