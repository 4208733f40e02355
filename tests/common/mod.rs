//! Shared test helpers: an independent reference simulation of the rig,
//! and the readers of a drive's truth and its review's files.
#![allow(dead_code)]

pub mod drive_files;
pub mod plant;
pub mod reference;
