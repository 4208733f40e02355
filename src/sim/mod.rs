//! The simulator: drives produced the way the paper does (piecewise-constant
//! speed and steering through the kinematic model), and the paper's studies.

pub mod bus;
pub mod interactive;
pub mod plant;
pub mod rng;
pub mod scenario;
pub mod study;

use crate::can::TimedFrame;
use crate::config::Config;
use scenario::{Scenario, TruthSample};

/// The bus epoch of simulated drives: a fixed wall-clock time so that logs
/// are reproducible byte for byte (2025-12-06 05:46:40 UTC).
pub const EPOCH_NS: i64 = 1_765_000_000_000_000_000;

/// Runs a scenario in bounded memory: `visit` gets each ground-truth sample
/// (every 10 ms) with the bus frames due at it, in time order, as they are
/// simulated. The first error `visit` returns ends the drive and is returned.
pub fn simulate_with<E: From<bus::BusError>>(
    scenario: &Scenario,
    config: &Config,
    mut visit: impl FnMut(&TruthSample, &[TimedFrame]) -> Result<(), E>,
) -> Result<(), E> {
    let mut bus = bus::BusEncoder::new(config, &scenario.noise)?;
    let period_s = bus.base_period_ns() as f64 * 1e-9;
    let mut frames = Vec::new();
    scenario::drive(scenario, config, 0.001, period_s, |sample| {
        frames.clear();
        bus.frames_at(sample, scenario, EPOCH_NS, &mut frames);
        visit(sample, &frames)
    })
}
