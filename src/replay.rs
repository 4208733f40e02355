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

    /// After each frame (and the cycles it ran) and at the end: what the
    /// sink decided from those cycles may change the pipeline (another
    /// trailer's tracker, as the daemon changes it after a cycle).
    fn after_frame(&mut self, _pipeline: &mut Pipeline) {}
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
    /// The largest step back in time, when a frame went backwards.
    pub largest_reversal: Option<TimeReversal>,
    /// Frames of an id the configuration maps (decoded or rejected).
    pub mapped_frames: u64,
    /// Every interface of the log, in order of first appearance.
    pub interfaces: Vec<InterfaceStats>,
    /// Frames left out by [`ReplayOptions::iface`], `from_ns` or `to_ns`.
    pub skipped_frames: u64,
    /// The first bad line's text (cut at 60 bytes), to say what the log
    /// looks like when no line is a frame.
    pub first_bad_line_text: Option<String>,
}

/// Frames of one interface.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct InterfaceStats {
    pub name: String,
    pub frames: u64,
    /// Frames of a mapped id, of those replayed (`--iface` leaves the others
    /// out unread).
    pub mapped_frames: u64,
}

/// Where the log's clock went back the most.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct TimeReversal {
    /// The line of the first frame after the step.
    pub line: usize,
    /// The latest time before it and the frame's own time.
    pub from_ns: i64,
    pub to_ns: i64,
}

impl TimeReversal {
    pub fn seconds(&self) -> f64 {
        (self.from_ns - self.to_ns) as f64 * 1e-9
    }
}

/// Which frames of a log a replay uses.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ReplayOptions {
    /// Stop at the first unreadable line.
    pub strict: bool,
    /// Only frames of this interface.
    pub iface: Option<String>,
    /// Only frames at or after this log time (ns, as written in the log).
    pub from_ns: Option<i64>,
    /// Only frames at or before this log time.
    pub to_ns: Option<i64>,
}

impl ReplayOptions {
    fn wants(&self, timestamp_ns: i64, interface: &[u8]) -> bool {
        self.from_ns.is_none_or(|t| timestamp_ns >= t)
            && self.to_ns.is_none_or(|t| timestamp_ns <= t)
            && self
                .iface
                .as_ref()
                .is_none_or(|name| name.as_bytes() == interface)
    }
}

impl ReplayStats {
    /// The interface's entry, added on its first frame.
    fn interface(&mut self, name: &[u8]) -> &mut InterfaceStats {
        // Few interfaces, and the same one frame after frame: the last
        // entry used is tried first.
        let index = match self
            .interfaces
            .iter()
            .rposition(|i| i.name.as_bytes() == name)
        {
            Some(i) => i,
            None => {
                self.interfaces.push(InterfaceStats {
                    name: String::from_utf8_lossy(name).into_owned(),
                    ..InterfaceStats::default()
                });
                self.interfaces.len() - 1
            }
        };
        &mut self.interfaces[index]
    }

    /// The interfaces that carried mapped frames.
    pub fn mapped_interfaces(&self) -> Vec<&InterfaceStats> {
        self.interfaces
            .iter()
            .filter(|i| i.mapped_frames > 0)
            .collect()
    }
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
    options: &ReplayOptions,
    sink: &mut impl ReplaySink,
    mut progress: impl FnMut(f64),
) -> Result<ReplayStats, ReplayError> {
    let mut stats = ReplayStats::default();
    let mut cycles = 0u64;
    let total = log.len().max(1) as f64;
    // A byte-order mark costs no line: the offsets still count its bytes.
    let body = candump::strip_bom(log);
    let mut offset = log.len() - body.len();
    let mut next_progress = 0usize;
    let mut last_ns = i64::MIN;
    for (index, line) in body.split(|&b| b == b'\n').enumerate() {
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
                if options.strict {
                    return Err(ReplayError::BadLine {
                        line: line_no,
                        error: e.to_string(),
                    });
                }
                count_bad_line(&mut stats, line_no, line, &e);
                continue;
            }
        };
        stats.interface(record.interface).frames += 1;
        let timed = record.timed();
        if !options.wants(timed.timestamp_ns, record.interface) {
            stats.skipped_frames += 1;
            continue;
        }
        stats.frames += 1;
        stats.first_timestamp_ns.get_or_insert(timed.timestamp_ns);
        if timed.timestamp_ns < last_ns {
            count_reversal(&mut stats, line_no, last_ns, timed.timestamp_ns);
        }
        last_ns = last_ns.max(timed.timestamp_ns);
        let outcome = pipeline.feed(&timed, &mut |out: CycleOutput| {
            cycles += 1;
            sink.cycle(&out);
        });
        sink.after_frame(pipeline);
        count_outcome(&mut stats, record.interface, outcome);
    }
    if last_ns > i64::MIN {
        stats.last_timestamp_ns = Some(last_ns);
        pipeline.finish(last_ns, &mut |out: CycleOutput| {
            cycles += 1;
            sink.cycle(&out);
        });
        sink.after_frame(pipeline);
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

fn count_bad_line(stats: &mut ReplayStats, line_no: usize, line: &[u8], error: &impl ToString) {
    stats.bad_lines += 1;
    if stats.bad_line_examples.len() < BAD_LINES_LISTED {
        stats.bad_line_examples.push(BadLine {
            line: line_no,
            error: error.to_string(),
        });
    }
    stats.first_bad_line_text.get_or_insert_with(|| {
        let text = String::from_utf8_lossy(&line[..line.len().min(60)]);
        text.trim_end_matches(['\r', ' ', '\t']).to_owned()
    });
}

fn count_reversal(stats: &mut ReplayStats, line: usize, from_ns: i64, to_ns: i64) {
    stats.time_reversals += 1;
    let step = TimeReversal {
        line,
        from_ns,
        to_ns,
    };
    if stats
        .largest_reversal
        .is_none_or(|r| r.from_ns.saturating_sub(r.to_ns) < from_ns.saturating_sub(to_ns))
    {
        stats.largest_reversal = Some(step);
    }
}

fn count_outcome(stats: &mut ReplayStats, interface: &[u8], outcome: IngestOutcome) {
    match outcome {
        IngestOutcome::Ignored(_) => {
            stats.ignored_frames += 1;
            return;
        }
        IngestOutcome::ErrorFrame { .. } => {
            stats.error_frames += 1;
            return;
        }
        // Refusals are counted by reason from the decoder's counters at the
        // end, which also hold the refusals of one role's value.
        IngestOutcome::Rejected { .. } | IngestOutcome::Decoded { .. } => {}
    }
    stats.mapped_frames += 1;
    stats.interface(interface).mapped_frames += 1;
}
