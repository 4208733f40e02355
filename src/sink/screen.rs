//! The head unit's screen: the renderer on the framebuffer device (or in
//! memory only), fed with scenes built from the latest advisory at the
//! display rate. The daemon draws through the [`Display`] trait, and hands
//! it each configuration a SIGHUP brings, so the rig drawn is the rig
//! configured.

use super::renderer::{RenderError, Renderer};
use crate::config::{Config, ConfigError};
use crate::core::advisor::Advisory;
use crate::overlay::framebuffer::Framebuffer;
use crate::overlay::scene_builder::SceneBuilder;

/// Receives the latest advisory for drawing, at the display rate.
pub trait Display {
    /// Draw the advisory (the renderer keeps its own state).
    fn render(&mut self, latest: &Advisory, status: &[String]);
    /// Write the next frame as a PNG dump (SIGUSR1).
    fn request_dump(&mut self);
    /// Frames per second to call `render` at.
    fn fps(&self) -> f64;
    /// Draws the rig of a new configuration from the next frame on (the
    /// display's device, size and rate stay as they started). An error
    /// leaves the old rig drawn.
    fn reconfigure(&mut self, config: &Config) -> Result<(), ConfigError>;
}

/// The daemon's display: the renderer on the framebuffer device, fed with
/// scenes built from the latest advisory.
#[derive(Debug)]
pub struct LiveDisplay {
    renderer: Renderer,
    builder: SceneBuilder,
    fps: f64,
    errors: u64,
}

impl LiveDisplay {
    pub fn new(config: &Config) -> Result<Self, LiveDisplayError> {
        Self::with_renderer(config, Renderer::for_device(&config.display)?)
    }

    /// Draws in memory only (dumps as configured): a head unit whose panel
    /// is driven by something else, and the live-budget benchmark.
    pub fn offscreen(config: &Config) -> Result<Self, LiveDisplayError> {
        Self::with_renderer(config, Renderer::offscreen(&config.display)?)
    }

    fn with_renderer(config: &Config, renderer: Renderer) -> Result<Self, LiveDisplayError> {
        Ok(Self {
            renderer,
            builder: config.scene_builder()?,
            fps: f64::from(config.display.fps),
            errors: 0,
        })
    }

    /// Frames that could not be drawn or presented.
    pub fn errors(&self) -> u64 {
        self.errors
    }

    /// The frame as last drawn.
    pub fn frame(&self) -> &Framebuffer {
        self.renderer.frame()
    }

    /// The physical rows the last frame changed (and presented).
    pub fn presented_rows(&self) -> &[std::ops::Range<u32>] {
        self.renderer.presented_rows()
    }
}

/// Why the display could not start.
#[derive(Debug, thiserror::Error)]
pub enum LiveDisplayError {
    #[error(transparent)]
    Render(#[from] RenderError),
    #[error(transparent)]
    Config(#[from] ConfigError),
}

impl Display for LiveDisplay {
    fn render(&mut self, latest: &Advisory, status: &[String]) {
        self.builder.observe(latest);
        let scene = self.builder.scene(latest, status);
        if let Err(e) = self.renderer.render(&scene) {
            self.errors += 1;
            // Log the first and then every 2^n-th: a broken panel must not
            // flood the journal at 30 fps.
            if self.errors.is_power_of_two() {
                tracing::warn!(error = %e, count = self.errors, "cannot present a frame");
            }
        }
    }

    fn request_dump(&mut self) {
        if let Some(trigger) = self.renderer.dump_trigger() {
            trigger.request();
        } else {
            tracing::warn!("SIGUSR1: display.dump_dir is not set, nothing to dump");
        }
    }

    fn fps(&self) -> f64 {
        self.fps
    }

    /// A new scene builder: the new rig's outline and jackknife zones. The
    /// trail starts afresh, as it was drawn for the old rig's geometry.
    fn reconfigure(&mut self, config: &Config) -> Result<(), ConfigError> {
        self.builder = config.scene_builder()?;
        Ok(())
    }
}
