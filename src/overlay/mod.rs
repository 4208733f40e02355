//! The overlay: what the driver sees, drawn with embedded-graphics.
//!
//! *What* to draw is a [`Scene`] (plain data, built from each advisory by
//! the [`SceneBuilder`], or from a still state by [`StillState`]) and the
//! [`Overlay`] `Drawable` that paints it: the top view on the left
//! ([`topview`]), the hitch-angle view on the right ([`hitchview`]) and the
//! status line ([`widgets::StatusLine`], texts from [`status`]).
//! *Where* the pixels go is any `DrawTarget<Color = Rgb888>`: the in-memory
//! [`Framebuffer`] that holds the device's bytes, which the sinks
//! ([`crate::sink`]) write to `/dev/fb0` or encode as PNG, or a
//! `MockDisplay` in the tests. Nothing here knows which.
//!
//! ```
//! use embedded_graphics::prelude::*;
//! use trailer_advisor::config::Config;
//! use trailer_advisor::overlay::{Framebuffer, Overlay, PixelFormat, Rotation, StillState};
//!
//! let config = Config::load("firmware-config/default.toml".as_ref())?;
//! let scene = config.still_scene(StillState::new(Some(20.0), 5.0, -1.0))?;
//! let mut frame = Framebuffer::new(800, 480, PixelFormat::Rgb565, Rotation::Deg0)?;
//! Overlay::new(&scene).draw(&mut frame)?;
//! assert_eq!(frame.bytes().len(), 800 * 480 * 2);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod damage;
pub mod font;
pub mod framebuffer;
pub mod hitchview;
pub mod layout;
pub mod palette;
pub mod pixel;
pub mod scene;
pub mod scene_builder;
pub mod status;
pub mod topview;
pub mod widgets;

pub use framebuffer::{Framebuffer, FramebufferError, Rotation};
pub use layout::{Layout, TopViewCamera};
pub use pixel::PixelFormat;
pub use scene::{
    Direction, JackknifeZones, LearnMark, Readouts, RigOutline, RigPose, Scene, SteeringHint,
    UncertaintyBand,
};
pub use scene_builder::{SceneBuilder, SceneParams, StillState, StillTrailer};

use embedded_graphics::pixelcolor::Rgb888;
use embedded_graphics::prelude::*;
use embedded_graphics::primitives::Rectangle;
use hitchview::HitchView;
use topview::TopView;
use widgets::StatusLine;

/// One frame of the advisory: a [`Scene`] laid out for the target's size.
///
/// Stateless: the top view's camera is fitted to the scene unless one is
/// given with [`Overlay::with_camera`] (the daemon keeps one across frames
/// and calls [`TopViewCamera::follow`], so the view does not jump).
#[derive(Debug, Clone, Copy)]
pub struct Overlay<'a> {
    pub scene: &'a Scene,
    pub camera: Option<TopViewCamera>,
}

impl<'a> Overlay<'a> {
    pub fn new(scene: &'a Scene) -> Self {
        Self {
            scene,
            camera: None,
        }
    }

    pub fn with_camera(scene: &'a Scene, camera: TopViewCamera) -> Self {
        Self {
            scene,
            camera: Some(camera),
        }
    }
}

/// Fills what none of `panels` covers with `color`, band by band between
/// the panels' top and bottom edges.
fn fill_outside<D>(target: &mut D, panels: &[Rectangle], color: Rgb888) -> Result<(), D::Error>
where
    D: DrawTarget<Color = Rgb888>,
{
    let frame = target.bounding_box();
    let (left, top) = (frame.top_left.x, frame.top_left.y);
    let (right, bottom) = (
        left + frame.size.width as i32,
        top + frame.size.height as i32,
    );
    let mut edges = vec![top, bottom];
    for p in panels {
        edges.push(p.top_left.y.clamp(top, bottom));
        edges.push((p.top_left.y + p.size.height as i32).clamp(top, bottom));
    }
    edges.sort_unstable();
    edges.dedup();
    for band in edges.windows(2) {
        let (y0, y1) = (band[0], band[1]);
        let mut covered: Vec<(i32, i32)> = panels
            .iter()
            .filter(|p| p.top_left.y <= y0 && p.top_left.y + p.size.height as i32 >= y1)
            .map(|p| (p.top_left.x, p.top_left.x + p.size.width as i32))
            .collect();
        covered.sort_unstable();
        let mut x = left;
        let mut fill = |x0: i32, x1: i32| {
            let area = Rectangle::new(
                Point::new(x0, y0),
                Size::new((x1 - x0) as u32, (y1 - y0) as u32),
            );
            target.fill_solid(&area, color)
        };
        for (a, b) in covered {
            if a > x {
                fill(x, a.min(right))?;
            }
            x = x.max(b);
        }
        if x < right {
            fill(x, right)?;
        }
    }
    Ok(())
}

impl Drawable for Overlay<'_> {
    type Color = Rgb888;
    type Output = ();

    fn draw<D>(&self, target: &mut D) -> Result<(), D::Error>
    where
        D: DrawTarget<Color = Rgb888>,
    {
        let layout = Layout::for_size(target.bounding_box().size);
        // Each panel fills its own area: only the rest needs the background
        // (a whole-frame clear would write most pixels twice per frame).
        fill_outside(
            target,
            &[layout.top_view, layout.hitch_view, layout.status_line],
            palette::BACKGROUND,
        )?;
        let camera = self
            .camera
            .unwrap_or_else(|| TopViewCamera::fit(self.scene, &layout.top_view));
        TopView {
            scene: self.scene,
            panel: layout.top_view,
            camera,
            fonts: layout.fonts,
        }
        .draw(target)?;
        HitchView {
            scene: self.scene,
            panel: layout.hitch_view,
            fonts: layout.fonts,
        }
        .draw(target)?;
        let font = layout.fonts.value;
        let block_width = widgets::text_width("NO ADVICE", font) + 28;
        let (level, style) = status::status_block(self.scene.warning, &self.scene.status);
        let mark_text = self.scene.learn_mark.map(scene::LearnMark::text);
        StatusLine {
            area: layout.status_line,
            block_width,
            level,
            messages: &self.scene.status,
            quiet_text: &self.scene.rig_name,
            font,
            small_font: Some(layout.fonts.small),
            style,
            mark: mark_text
                .as_deref()
                .zip(self.scene.learn_mark)
                .map(|(text, m)| {
                    let (color, fill) = palette::learn_mark(m);
                    widgets::StatusMark { text, color, fill }
                }),
        }
        .draw(target)
    }
}
