//! Shared test helpers: an independent reference simulation of the rig.
#![allow(dead_code)]

pub mod plant;
pub mod reference;
