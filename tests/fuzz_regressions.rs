//! Every input a fuzz target once crashed on, replayed through the same
//! harness the fuzzer runs (`fuzz/harness`, included below), so plain
//! `cargo test` keeps them fixed without libFuzzer. The inputs live in
//! `tests/fuzz-regressions/<target>/`, one file each, named for the bug;
//! `scripts/fuzz` says where to copy a new one, and each target's count
//! below says how many there are, so one deleted fails. Then the committed
//! fuzz corpus is replayed too: a cheap check that no change broke what the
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

/// Runs `check` on every file of `dir`, naming the file that fails;
/// returns how many there were.
fn replay(dir: &str, check: fn(&[u8])) -> usize {
    let files = inputs(dir);
    let count = files.len();
    for (path, bytes) in files {
        let outcome = std::panic::catch_unwind(|| check(&bytes));
        assert!(outcome.is_ok(), "{} fails again", path.display());
    }
    count
}

/// Replays `tests/fuzz-regressions/TARGET/`, which must hold exactly
/// `saved` inputs: a crash input that goes missing is a fixed bug no longer
/// tested, so deleting one fails here as adding one without raising the
/// count does.
fn replay_saved_crashes(target: &str, check: fn(&[u8]), saved: usize) {
    let dir = format!("tests/fuzz-regressions/{target}");
    let count = replay(&dir, check);
    assert_eq!(
        count, saved,
        "{dir}: {count} saved crash inputs, this test expects {saved}; \
         change the count here when one is added (and never delete one)"
    );
}

/// Replays the fuzz corpus, which `scripts/fuzz` merges and minimises, so
/// its size changes; `at_least` only catches an emptied corpus.
fn replay_corpus(target: &str, check: fn(&[u8]), at_least: usize) {
    let dir = format!("fuzz/corpus/{target}");
    let count = replay(&dir, check);
    assert!(
        count >= at_least,
        "{dir}: {count} inputs, expected at least {at_least}"
    );
}

// One count per target: the files in tests/fuzz-regressions/TARGET/.
const CANDUMP_LINE_CRASHES: usize = 1;
const DECODER_CRASHES: usize = 2;
const DBC_CONFIG_CRASHES: usize = 2;
const PREDICT_CRASHES: usize = 4;

#[test]
fn candump_line_crashes_stay_fixed() {
    replay_saved_crashes(
        "candump_line",
        harness::candump_line::check,
        CANDUMP_LINE_CRASHES,
    );
}

#[test]
fn decoder_crashes_stay_fixed() {
    replay_saved_crashes("decoder", harness::decoder::check, DECODER_CRASHES);
}

#[test]
fn dbc_config_crashes_stay_fixed() {
    replay_saved_crashes("dbc_config", harness::dbc_config::check, DBC_CONFIG_CRASHES);
}

#[test]
fn predict_crashes_stay_fixed() {
    replay_saved_crashes("predict", harness::predict::check, PREDICT_CRASHES);
}

#[test]
fn candump_line_corpus_replays() {
    replay_corpus("candump_line", harness::candump_line::check, 10);
}

#[test]
fn decoder_corpus_replays() {
    replay_corpus("decoder", harness::decoder::check, 3);
}

#[test]
fn dbc_config_corpus_replays() {
    replay_corpus("dbc_config", harness::dbc_config::check, 5);
}

#[test]
fn predict_corpus_replays() {
    replay_corpus("predict", harness::predict::check, 5);
}
