//! Where overlay frames go: the Linux fbdev device, PNG files, the dumper
//! thread, and the renderer that draws a scene into a frame buffer and
//! hands it to them. The overlay itself knows none of these.

pub mod dump;
pub mod fbdev;
pub mod png;
pub mod renderer;
pub mod screen;

pub use renderer::Renderer;
