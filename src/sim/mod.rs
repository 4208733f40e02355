//! The simulator: drives produced the way the paper does (piecewise-constant
//! speed and steering through the kinematic model), and the paper's studies.

pub mod bus;
pub mod interactive;
pub mod rng;
pub mod scenario;
pub mod study;

use crate::can::TimedFrame;
use crate::config::Config;
use scenario::{Scenario, TruthSample};

/// The bus epoch of simulated drives: a fixed wall-clock time so that logs
/// are reproducible byte for byte (2025-12-06 05:46:40 UTC).
pub const EPOCH_NS: i64 = 1_765_000_000_000_000_000;

/// Runs a scenario and returns its ground truth (every 10 ms) and its bus
/// frames in time order.
pub fn simulate(
    scenario: &Scenario,
    config: &Config,
) -> Result<(Vec<TruthSample>, Vec<TimedFrame>), bus::BusError> {
    let mut bus = bus::BusEncoder::new(config, &scenario.noise)?;
    let period_s = bus.base_period_ns() as f64 * 1e-9;
    let mut truth = Vec::new();
    let mut frames = Vec::new();
    scenario::drive(scenario, config, 0.001, period_s, |sample| {
        bus.frames_at(sample, scenario, EPOCH_NS, &mut frames);
        truth.push(*sample);
    });
    Ok((truth, frames))
}
