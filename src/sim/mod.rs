//! The simulator: drives produced the way the paper does (piecewise-constant
//! speed and steering through the kinematic model), and the paper's studies.

pub mod interactive;
pub mod scenario;
pub mod study;
