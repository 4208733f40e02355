//! The CAN bus as the daemon and the simulator use it: SocketCAN through
//! the socketcan crate. Nothing outside this module touches socketcan types.

pub mod socketcan;
