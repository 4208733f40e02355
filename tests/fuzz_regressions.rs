//! Every input a fuzz target once crashed on, replayed through the same
//! harness the fuzzer runs (`fuzz/harness`, included below), so plain
//! `cargo test` keeps them fixed without libFuzzer. The inputs live in
//! `tests/fuzz-regressions/<target>/`, one file each, named for the bug;
//! `scripts/fuzz` says where to copy a new one. Then the committed fuzz
//! corpus is replayed too: a cheap check that no change broke what the
//! fuzzer had already explored.

#[path = "../fuzz/harness/mod.rs"]
mod harness;

use std::path::{Path, PathBuf};

fn inputs(dir: &str) -> Vec<(PathBuf, Vec<u8>)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join(dir);
    let mut files: Vec<PathBuf> = match std::fs::read_dir(&dir) {
        Ok(entries) => entries
            .map(|e| {
                e.unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
                    .path()
            })
            .filter(|p| {
                p.is_file()
                    && !p
                        .file_name()
                        .is_some_and(|n| n.to_string_lossy().starts_with('.'))
            })
            .collect(),
        Err(e) => panic!("{}: {e}", dir.display()),
    };
    files.sort();
    files
        .into_iter()
        .map(|p| {
            let bytes = std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            (p, bytes)
        })
        .collect()
}

/// Runs `check` on every file of `dir`, naming the file that fails.
fn replay(dir: &str, check: fn(&[u8]), at_least: usize) {
    let files = inputs(dir);
    assert!(
        files.len() >= at_least,
        "{dir}: {} inputs, expected at least {at_least}",
        files.len()
    );
    for (path, bytes) in files {
        let outcome = std::panic::catch_unwind(|| check(&bytes));
        assert!(outcome.is_ok(), "{} fails again", path.display());
    }
}

#[test]
fn candump_line_crashes_stay_fixed() {
    replay(
        "tests/fuzz-regressions/candump_line",
        harness::candump_line::check,
        1,
    );
}

#[test]
fn decoder_crashes_stay_fixed() {
    replay("tests/fuzz-regressions/decoder", harness::decoder::check, 1);
}

#[test]
fn dbc_config_crashes_stay_fixed() {
    replay(
        "tests/fuzz-regressions/dbc_config",
        harness::dbc_config::check,
        0,
    );
}

#[test]
fn predict_crashes_stay_fixed() {
    replay("tests/fuzz-regressions/predict", harness::predict::check, 1);
}

#[test]
fn candump_line_corpus_replays() {
    replay("fuzz/corpus/candump_line", harness::candump_line::check, 10);
}

#[test]
fn decoder_corpus_replays() {
    replay("fuzz/corpus/decoder", harness::decoder::check, 3);
}

#[test]
fn dbc_config_corpus_replays() {
    replay("fuzz/corpus/dbc_config", harness::dbc_config::check, 5);
}

#[test]
fn predict_corpus_replays() {
    replay("fuzz/corpus/predict", harness::predict::check, 5);
}
