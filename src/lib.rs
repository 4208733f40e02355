//! trailer-advisor: a trailer-reversing advisory service for a head-unit ECU.
//!
//! The library is a pure core (model, prediction, configuration) with thin
//! shells around it; the `trailer-advisor` binary wires them to the command
//! line.

pub mod advisor;
pub mod advisory;
pub mod can;
pub mod candump;
pub mod config;
pub mod daemon;
pub mod files;
pub mod model;
pub mod overlay;
pub mod pipeline;
pub mod plots;
pub mod predict;
pub mod replay;
pub mod review;
pub mod sim;
pub mod steering;
