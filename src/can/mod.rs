//! CAN input and output: the pure core the daemon, the replay and the
//! simulator share.
//!
//! - [`frame`]: the frame every source yields ([`CanFrame`], [`TimedFrame`]);
//!   [`socket`] converts to and from socketcan's types.
//! - [`dbc`], [`signal`]: a DBC file loaded with can-dbc, signal bit layouts.
//! - [`config`]: the `[can]` section (which signal is which role).
//! - [`plan`]: the two resolved against each other at start ([`DecodePlan`]).
//! - [`health`]: the [`Decoder`]: frames in, per-role readings with validity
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
pub use decoder::{Decoder, IngestOutcome, Inputs, InvalidReason, Reading, Validity};
pub use e2e::E2eKind;
pub use encode::{MessageEncoder, SignalId};
pub use frame::{CanFrame, FrameKind, TimedFrame};
pub use plan::{DecodePlan, Gear, PlanError, PlanErrorKind, PlanErrors, Role};

use crate::config::Config;
use std::path::Path;

/// The DBC the daemon's own messages come from: `can.output.dbc`, else
/// `dbc_override`, else `can.dbc`. `None` without a `[can]` section.
pub fn output_dbc_path(
    config: &Config,
    dbc_override: Option<&Path>,
) -> Result<Option<std::path::PathBuf>, crate::config::ConfigError> {
    let Some(can) = &config.can else {
        return Ok(None);
    };
    let output_dbc = can.output.as_ref().and_then(|o| o.dbc.as_ref());
    match (output_dbc, dbc_override) {
        (Some(dbc), _) => {
            crate::config::can::resolve_path(dbc.get_ref(), "can.output.dbc", &config.source, |v| {
                std::env::var(v).ok()
            })
        }
        (None, Some(p)) => Ok(p.to_owned()),
        (None, None) => can.dbc_path(&config.source),
    }
    .map(Some)
}

fn plan_error(kind: PlanErrorKind, reason: String) -> PlanErrors {
    PlanErrors(vec![PlanError {
        kind,
        location: String::new(),
        reason,
    }])
}

/// The encoder for the config's `[can.output]` message (`None` without
/// one), from [`output_dbc_path`]'s DBC.
pub fn output_encoder(
    config: &Config,
    dbc_override: Option<&Path>,
) -> Result<Option<MessageEncoder>, PlanErrors> {
    let Some(output) = config.can.as_ref().and_then(|c| c.output.as_ref()) else {
        return Ok(None);
    };
    let Some(path) = output_dbc_path(config, dbc_override)
        .map_err(|e| plan_error(PlanErrorKind::Config, e.to_string()))?
    else {
        return Ok(None);
    };
    let dbc = DbcFile::load(&path).map_err(|e| plan_error(PlanErrorKind::Dbc, e.to_string()))?;
    let locator = crate::config::can::ConfigLocator::new(&config.source);
    MessageEncoder::new(
        &dbc,
        output.message.get_ref(),
        output.e2e,
        output.counter.as_ref().map(|s| s.get_ref().as_str()),
        output.crc.as_ref().map(|s| s.get_ref().as_str()),
        output.data_id.unwrap_or(0),
    )
    .map(Some)
    .map_err(|mut e| {
        e.location = locator.at(&output.message);
        e.reason = format!("can.output: {}", e.reason);
        PlanErrors(vec![e])
    })
}
