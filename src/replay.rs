//! Replay of recorded drives: a candump log through the same [`Pipeline`]
//! as the live daemon, on the recorded clock.
//!
//! Reads the whole log from memory, line by line; a line it cannot read is
//! counted (with its number, for the report) or, in strict mode, stops the
//! replay with an error naming it. What each cycle produced goes to a
//! [`ReplaySink`]; the `replay` command's sink writes the review folder.

use crate::can::IngestOutcome;
use crate::core::pipeline::{CycleOutput, Pipeline};
use crate::logs::candump;
use std::collections::BTreeMap;

/// Receives every cycle of a replay, in order.
pub trait ReplaySink {
    fn cycle(&mut self, output: &CycleOutput);
}

impl<F: FnMut(&CycleOutput)> ReplaySink for F {
    fn cycle(&mut self, output: &CycleOutput) {
        self(output);
    }
}

/// A line that could not be read.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct BadLine {
    pub line: usize,
    pub error: String,
}

/// How many bad lines the report lists one by one.
pub const BAD_LINES_LISTED: usize = 20;

/// Counts over one replay, for `summary.json`.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct ReplayStats {
    pub lines: usize,
    pub frames: u64,
    pub bad_lines: usize,
    /// The first [`BAD_LINES_LISTED`] bad lines.
    pub bad_line_examples: Vec<BadLine>,
    pub ignored_frames: u64,
    pub error_frames: u64,
    /// Frames refused, whole or for one role's value, by reason
    /// ([`crate::can::Decoder::refusals_by_reason`]).
    pub rejected_frames: BTreeMap<String, u64>,
    pub cycles: u64,
    pub first_timestamp_ns: Option<i64>,
    pub last_timestamp_ns: Option<i64>,
    /// Frames whose timestamp went backwards (kept, in file order).
    pub time_reversals: u64,
}

/// Why a replay stopped.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// `--strict` and an unreadable line.
    #[error("line {line}: {error}")]
    BadLine { line: usize, error: String },
}

/// Replays `log` (the bytes of a candump file) through `pipeline`.
/// `progress` is told the fraction of bytes done, now and then.
pub fn replay(
    log: &[u8],
    pipeline: &mut Pipeline,
    strict: bool,
    sink: &mut impl ReplaySink,
    mut progress: impl FnMut(f64),
) -> Result<ReplayStats, ReplayError> {
    let mut stats = ReplayStats::default();
    let mut cycles = 0u64;
    let mut forward = |out: CycleOutput| {
        cycles += 1;
        sink.cycle(&out);
    };
    let total = log.len().max(1) as f64;
    let mut offset = 0usize;
    let mut next_progress = 0usize;
    let mut last_ns = i64::MIN;
    for (index, line) in log.split(|&b| b == b'\n').enumerate() {
        offset += line.len() + 1;
        if offset >= next_progress {
            progress(offset as f64 / total);
            next_progress = offset + log.len() / 100 + 1;
        }
        let line_no = index + 1;
        if line.is_empty() && offset > log.len() {
            break; // the final newline
        }
        stats.lines += 1;
        let record = match candump::parse_line(line) {
            Ok(Some(record)) => record,
            Ok(None) => continue, // blank or comment
            Err(e) => {
                let error = e.to_string();
                if strict {
                    return Err(ReplayError::BadLine {
                        line: line_no,
                        error,
                    });
                }
                stats.bad_lines += 1;
                if stats.bad_line_examples.len() < BAD_LINES_LISTED {
                    stats.bad_line_examples.push(BadLine {
                        line: line_no,
                        error,
                    });
                }
                continue;
            }
        };
        let timed = record.timed();
        stats.frames += 1;
        stats.first_timestamp_ns.get_or_insert(timed.timestamp_ns);
        if timed.timestamp_ns < last_ns {
            stats.time_reversals += 1;
        }
        last_ns = last_ns.max(timed.timestamp_ns);
        match pipeline.feed(&timed, &mut forward) {
            IngestOutcome::Ignored(_) => stats.ignored_frames += 1,
            IngestOutcome::ErrorFrame { .. } => stats.error_frames += 1,
            IngestOutcome::Rejected { .. } | IngestOutcome::Decoded { .. } => {}
        }
    }
    if last_ns > i64::MIN {
        stats.last_timestamp_ns = Some(last_ns);
        pipeline.finish(last_ns, &mut forward);
    }
    stats.rejected_frames = pipeline
        .decoder
        .refusals_by_reason()
        .into_iter()
        .map(|(reason, count)| (reason.to_owned(), count))
        .collect();
    stats.cycles = cycles;
    progress(1.0);
    Ok(stats)
}
