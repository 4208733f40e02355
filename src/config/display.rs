//! The `[display]` section of a vehicle configuration: panel size, rotation,
//! pixel format and frame rate for the framebuffer, and where and when PNG
//! dumps of the overlay are written. Every key has a default, so a file
//! without the section drives an 800x480 RGB565 panel on `/dev/fb0`.

use crate::config::ConfigError;
use crate::overlay::framebuffer::Rotation;
use crate::overlay::pixel::PixelFormat;
use serde::Deserialize;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DisplayConfig {
    /// Physical panel width in pixels (before rotation).
    pub width: u32,
    /// Physical panel height in pixels.
    pub height: u32,
    /// Clockwise rotation of the drawing on the panel: 0, 90, 180 or 270.
    /// At 90/270 the layout is portrait (top view above the hitch view).
    pub rotation_deg: u32,
    /// The format asked of the device. The fbdev sink uses what the device
    /// reports after the mode is set (a driver may only offer the BGR twin).
    pub pixel_format: PixelFormat,
    /// Frames per second `run` renders at.
    pub fps: u32,
    /// The fbdev device.
    pub device: PathBuf,
    /// Whether the sink may change the device's mode (FBIOPUT_VSCREENINFO)
    /// when it differs from width/height/pixel_format. When false, a
    /// different mode is refused.
    pub set_mode: bool,
    /// Directory for PNG dumps; none = dumps off (SIGUSR1 is then ignored).
    pub dump_dir: Option<PathBuf>,
    /// At most this many dump files are kept; the oldest are removed.
    pub dump_max_count: u32,
    /// At most this many bytes of dump files are kept; the oldest are removed.
    pub dump_max_bytes: u64,
    /// Dump every N-th rendered frame; 0 = off.
    pub dump_every_n_frames: u32,
    /// Dump the first frame after every change of warning level.
    pub dump_on_warning_change: bool,
}

impl Default for DisplayConfig {
    fn default() -> Self {
        Self {
            width: 800,
            height: 480,
            rotation_deg: 0,
            pixel_format: PixelFormat::Rgb565,
            fps: 30,
            device: PathBuf::from("/dev/fb0"),
            set_mode: true,
            dump_dir: None,
            dump_max_count: 200,
            dump_max_bytes: 64 << 20,
            dump_every_n_frames: 0,
            dump_on_warning_change: true,
        }
    }
}

/// Smallest panel the layout is designed for: 320x240 either way round.
pub const MIN_SHORT_SIDE_PX: u32 = 240;
pub const MIN_LONG_SIDE_PX: u32 = 320;
pub const MAX_SIDE_PX: u32 = crate::overlay::framebuffer::MAX_SIDE_PX;
/// Largest side of a configured panel: 4K UHD (3840x2160) and DCI 4K
/// (4096x2160) fit; a head unit's panel is far smaller, and a larger frame
/// (8192x8192 is 64 Mpixel) would make every drawn frame and every replay
/// crawl.
pub const MAX_PANEL_SIDE_PX: u32 = 4096;

impl DisplayConfig {
    /// The rotation; validation has checked the degrees.
    pub fn rotation(&self) -> Rotation {
        Rotation::from_degrees(self.rotation_deg).unwrap_or_default()
    }

    /// Checks every value; `path` names the file in the error.
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let invalid = |key: &str, value: String, expected: &str| ConfigError::Invalid {
            path: path.to_owned(),
            line: None,
            key: format!("display.{key}"),
            value,
            expected: expected.to_owned(),
        };
        // Portrait panels are fine: the limits apply to the shorter and the
        // longer side, whichever is the width.
        for (key, value) in [("width", self.width), ("height", self.height)] {
            if !(MIN_SHORT_SIDE_PX..=MAX_PANEL_SIDE_PX).contains(&value) {
                return Err(invalid(
                    key,
                    value.to_string(),
                    &format!("{MIN_SHORT_SIDE_PX}..={MAX_PANEL_SIDE_PX} pixels"),
                ));
            }
        }
        if self.width.max(self.height) < MIN_LONG_SIDE_PX {
            return Err(invalid(
                "width",
                self.width.to_string(),
                &format!("a longer side of at least {MIN_LONG_SIDE_PX} pixels"),
            ));
        }
        if Rotation::from_degrees(self.rotation_deg).is_none() {
            return Err(invalid(
                "rotation_deg",
                self.rotation_deg.to_string(),
                "0, 90, 180 or 270",
            ));
        }
        if !(1..=120).contains(&self.fps) {
            return Err(invalid("fps", self.fps.to_string(), "1..=120 frames/s"));
        }
        if self.device.as_os_str().is_empty() {
            return Err(invalid("device", "\"\"".into(), "a device path"));
        }
        if self
            .dump_dir
            .as_ref()
            .is_some_and(|d| d.as_os_str().is_empty())
        {
            return Err(invalid(
                "dump_dir",
                "\"\"".into(),
                "a directory path (or leave the key out: no dumps)",
            ));
        }
        if !(1..=100_000).contains(&self.dump_max_count) {
            return Err(invalid(
                "dump_max_count",
                self.dump_max_count.to_string(),
                "1..=100000 files",
            ));
        }
        if !((1 << 20)..=(1 << 40)).contains(&self.dump_max_bytes) {
            return Err(invalid(
                "dump_max_bytes",
                self.dump_max_bytes.to_string(),
                "1048576..=1099511627776 bytes (1 MiB to 1 TiB)",
            ));
        }
        Ok(())
    }
}
