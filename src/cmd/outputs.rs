//! The inputs of each command, for the output rule of
//! [`trailer_advisor::files::outputs`]: no output may be one, or hold one.

use anyhow::{Result, anyhow};
use std::path::{Path, PathBuf};
use trailer_advisor::config::Config;
use trailer_advisor::files::outputs::{self, Input};

/// The configuration and the DBCs it names.
pub fn config_inputs(config: &Config) -> Vec<Input> {
    let mut inputs = vec![("the configuration", config.source.clone())];
    if let Some(can) = &config.can {
        if let Ok(dbc) = can.dbc_path(&config.source) {
            inputs.push(("the DBC", dbc));
        }
        for extra in &can.extra_dbc {
            if let Ok(dbc) = trailer_advisor::config::can::resolve_path(
                extra.get_ref(),
                "can.extra_dbc",
                &config.source,
                |var| std::env::var(var).ok(),
            ) {
                inputs.push(("the DBC", dbc));
            }
        }
    }
    inputs
}

/// The review folder of each log for `replay LOG... --out OUT`: `OUT`
/// itself for one log, `OUT/STEM` each for several (`OUT` then a folder of
/// reviews). Refused, before any work, when `OUT` is or holds an input (a
/// log, its scenario or ground truth, the configuration, a DBC), when a
/// log's name gives no folder name, or when `OUT` is not new, empty or a
/// folder of reviews.
pub fn review_targets(
    logs: &[PathBuf],
    out: &Path,
    mut inputs: Vec<Input>,
    dbc: Option<&Path>,
) -> Result<Vec<(PathBuf, PathBuf)>> {
    inputs.extend(dbc.map(|d| ("the DBC", d.to_owned())));
    for log in logs {
        inputs.push(("the log", log.clone()));
        inputs.push(("the scenario", log.with_extension("toml")));
        inputs.push(("the ground truth", log.with_extension("truth.csv")));
    }
    // "left as it was" only of what is there.
    let kept = if std::fs::symlink_metadata(out).is_ok() {
        format!("; {} left as it was", out.display())
    } else {
        String::new()
    };
    let left = |e: outputs::OutputError| anyhow!("{e}{kept}");
    let names = outputs::review_names(logs).map_err(left)?;
    if let [log] = logs {
        outputs::refuse_inputs("--out", out, true, &inputs)
            .map_err(|e| anyhow!("{}: {e}{kept}", log.display()))?;
        return Ok(vec![(log.clone(), out.to_owned())]);
    }
    outputs::refuse_inputs("--out", out, true, &inputs).map_err(left)?;
    let folders = outputs::prepare_reviews(out, &names).map_err(left)?;
    Ok(logs.iter().cloned().zip(folders).collect())
}

/// `error` with what became of `out` after its first line: `; OUT left as
/// it was` when something is there (the staging folder is never `out`),
/// `; OUT not written` when nothing is. Details after the first line (a
/// TOML excerpt) stay after it.
pub fn with_outcome(error: &anyhow::Error, out: &Path) -> anyhow::Error {
    let text = format!("{error:#}");
    let (first, details) = text.split_once('\n').unwrap_or((&text, ""));
    let what = if std::fs::symlink_metadata(out).is_ok() {
        "left as it was"
    } else {
        "not written"
    };
    let mut text = format!("{first}; {} {what}", out.display());
    if !details.is_empty() {
        text.push('\n');
        text.push_str(details);
    }
    anyhow!("{text}")
}
