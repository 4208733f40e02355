//! trailer-advisor: a trailer-reversing advisory service for a head-unit ECU.
//!
//! The folders are the layers (README, "Module map"); a module may import
//! only from the layers below it, and `scripts/check-layers` enforces it:
//!
//! 1. [`files`]: capped reads and atomic writes, used by every layer.
//! 2. [`can`]: frames, DBC signals, the decoding plan and the decoder.
//! 3. [`core`]: the kinematic model, the prediction, the steering table,
//!    the advisor, the warning rules and the pipeline. Plain values and
//!    parameter structs, no clock, no I/O.
//! 4. [`overlay`]: drawing only, a `Drawable` tree from a scene.
//! 5. [`config`]: the only reader of configuration TOML; builds every
//!    parameter struct.
//! 6. [`profile`]: the trailer profiles in the state directory, written
//!    atomically and durably; which trailer a run uses.
//! 7. Shells: [`bus`] (SocketCAN), [`sink`] (framebuffer device, PNG,
//!    dumps), [`logs`] (recorded drives), [`replay`], [`review`],
//!    [`daemon`], [`sim`], [`soak`].

pub mod bus;
pub mod can;
pub mod config;
pub mod core;
pub mod daemon;
pub mod files;
pub mod logs;
pub mod overlay;
pub mod profile;
pub mod replay;
pub mod review;
pub mod sim;
pub mod sink;
pub mod soak;
