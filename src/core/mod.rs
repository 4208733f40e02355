//! The core: the kinematic vehicle-trailer model (paper eqs. 1-13), the
//! preview, the steering table, the advisor with its warning rules, and
//! the pipeline from timestamped frames to one advisory per cycle. Every
//! type here is a plain value built from parameter structs; the clock is
//! passed in, and nothing here reads a file or a socket.

pub mod advisor;
pub mod learn;
pub mod model;
pub mod monitor;
pub mod pipeline;
pub mod predict;
pub mod score;
pub mod steering;
pub mod trailer;
pub mod trailer_name;
pub mod warning;
