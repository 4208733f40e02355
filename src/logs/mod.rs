//! Recorded drives: readers (and a writer) for CAN log files, yielding the
//! same timestamped frames as a live bus.

pub mod candump;
