//! CAN input and output as plain values, shared by the daemon, the replay
//! and the simulator:
//!
//! - [`frame`]: the frame every source yields ([`CanFrame`], [`TimedFrame`]).
//! - [`dbc`], [`signal`]: a DBC file loaded with can-dbc, signal bit layouts.
//! - [`plan`]: the compiled decoding plan ([`DecodePlan`]);
//!   [`crate::config::plan`] builds it from a configuration.
//! - [`decoder`]: the [`Decoder`]: frames in, per-role readings with validity
//!   out, at a time the caller passes in.
//! - [`encode`]: frames out ([`MessageEncoder`]), counter and CRC filled.
//! - [`e2e`]: the CRC-8 and counter conventions.

pub mod dbc;
pub mod decoder;
pub mod e2e;
pub mod encode;
pub mod frame;
pub mod plan;
pub mod signal;

pub use dbc::DbcFile;
pub use decoder::{Decoder, IngestOutcome, InputSnapshot, InvalidReason, Reading, Validity};
pub use e2e::E2eKind;
pub use encode::{MessageEncoder, SignalId};
pub use frame::{CanFrame, FrameKind, TimedFrame};
pub use plan::{DecodePlan, Gear, PlanError, PlanErrorKind, PlanErrors, Role};
