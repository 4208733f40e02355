//! trailer-advisor: a trailer-reversing advisory service for a head-unit ECU.
//!
//! The library is a pure core (model, prediction, configuration) with thin
//! shells around it; the `trailer-advisor` binary wires them to the command
//! line.

pub mod advisory;
pub mod config;
pub mod model;
pub mod overlay;
pub mod predict;
pub mod steering;
