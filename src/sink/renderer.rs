//! The render loop's state, for `run` and `replay`: one frame buffer reused
//! every frame, the top view's camera kept across frames (so the view
//! follows the rig instead of jumping), the frame counter, and the optional
//! fbdev sink and PNG dumper. The caller owns the clock: it calls
//! [`Renderer::render`] at `display.fps` with the latest [`Scene`].

use super::dump::{DumpError, DumpStats, DumpTrigger, Dumper};
use super::fbdev::{FbError, FbSink};
use crate::config::display::DisplayConfig;
use crate::overlay::damage::{Damage, DisplayList};
use crate::overlay::framebuffer::{Framebuffer, FramebufferError};
use crate::overlay::layout::{Layout, TopViewCamera};
use crate::overlay::{Overlay, Scene};
use embedded_graphics::Drawable;
use embedded_graphics::prelude::OriginDimensions;
use std::sync::Arc;

#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error(transparent)]
    Fb(#[from] FbError),
    #[error(transparent)]
    Dump(#[from] DumpError),
    #[error(transparent)]
    Buffer(#[from] FramebufferError),
}

/// What the top view's camera framed: when it changes, the view is fitted
/// afresh.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Framing {
    trailer: bool,
    prediction: bool,
}

impl Framing {
    fn of(scene: &Scene) -> Self {
        Self {
            trailer: scene.pose.is_some_and(|p| p.trailer_yaw_rad.is_some()),
            prediction: scene.prediction.is_some(),
        }
    }
}

#[derive(Debug)]
pub struct Renderer {
    frame: Framebuffer,
    camera: Option<TopViewCamera>,
    /// What the last frame's camera framed.
    framed: Option<Framing>,
    /// The scene last drawn, and how many frames since showed it unchanged.
    last_scene: Option<Scene>,
    unchanged_frames: u32,
    /// This frame's fills, and the tiles they changed.
    list: DisplayList,
    damage: Damage,
    /// Frames since the whole frame was painted and presented.
    since_whole: u32,
    /// The physical rows the last frame changed (and presented).
    presented: Vec<std::ops::Range<u32>>,
    frame_index: u64,
    sink: Option<FbSink>,
    dumper: Option<Dumper>,
}

impl Renderer {
    /// An unchanged frame is presented again after this many frames, and
    /// the whole frame is painted and presented at least this often (in
    /// case something else drew on the device).
    const REPRESENT_EVERY: u32 = 30;

    fn with_frame(frame: Framebuffer, sink: Option<FbSink>, dumper: Option<Dumper>) -> Self {
        let size = frame.size();
        Self {
            frame,
            camera: None,
            framed: None,
            last_scene: None,
            unchanged_frames: 0,
            list: DisplayList::new(size),
            damage: Damage::new(size),
            since_whole: Self::REPRESENT_EVERY,
            presented: Vec::new(),
            frame_index: 0,
            sink,
            dumper,
        }
    }

    /// Draws to `display.device` (mode set as [`FbSink::open`] says) and
    /// dumps as `[display]` says.
    pub fn for_device(config: &DisplayConfig) -> Result<Self, RenderError> {
        let sink = FbSink::open(config)?;
        let frame = sink.framebuffer()?;
        Ok(Self::with_frame(frame, Some(sink), Dumper::spawn(config)?))
    }

    /// Draws in memory only (replay, or a head unit without a display):
    /// the configured size, format and rotation, dumps as configured.
    pub fn offscreen(config: &DisplayConfig) -> Result<Self, RenderError> {
        let frame = Framebuffer::new(
            config.width,
            config.height,
            config.pixel_format,
            config.rotation(),
        )?;
        Ok(Self::with_frame(frame, None, Dumper::spawn(config)?))
    }

    /// For SIGUSR1: the next frame is dumped. `None` without a dump dir.
    pub fn dump_trigger(&self) -> Option<DumpTrigger> {
        self.dumper.as_ref().map(Dumper::trigger)
    }

    pub fn dump_stats(&self) -> Option<&DumpStats> {
        self.dumper.as_ref().map(Dumper::stats)
    }

    /// The physical rows the last [`Renderer::render`] presented (or would
    /// have, without a device): all of them for a whole frame, none for an
    /// unchanged one.
    pub fn presented_rows(&self) -> &[std::ops::Range<u32>] {
        &self.presented
    }

    /// The frame as last drawn.
    pub fn frame(&self) -> &Framebuffer {
        &self.frame
    }

    /// The top view's camera of the last frame drawn.
    pub fn camera(&self) -> Option<TopViewCamera> {
        self.camera
    }

    pub fn frame_index(&self) -> u64 {
        self.frame_index
    }

    /// Draws one frame, presents it on the device if there is one, and
    /// offers it to the dumper. Returns the frame (e.g. for `replay`'s
    /// animation).
    pub fn render(&mut self, scene: &Scene) -> Result<&Framebuffer, RenderError> {
        // The same scene as the last frame (a standing rig, steady inputs):
        // the frame is the same, so neither draw nor present it; present it
        // again once a second all the same, in case something else drew on
        // the device.
        if self.last_scene.as_ref() == Some(scene) && self.unchanged_frames < Self::REPRESENT_EVERY
        {
            self.unchanged_frames += 1;
            self.since_whole += 1;
            self.presented.clear();
            if let Some(dumper) = &mut self.dumper {
                dumper.offer(self.frame_index, scene.warning, &self.frame);
            }
            self.frame_index += 1;
            return Ok(&self.frame);
        }
        self.unchanged_frames = 0;
        let panel = Layout::for_size(self.frame.size()).top_view;
        // What the view frames changed (the trailer or the prediction came
        // or went): fit it afresh, as a still frame of the scene would be.
        let framed = Framing::of(scene);
        if self.framed != Some(framed) {
            self.camera = None;
            self.framed = Some(framed);
        }
        let camera = match &mut self.camera {
            Some(camera) => {
                camera.follow(scene, &panel);
                *camera
            }
            None => *self.camera.insert(TopViewCamera::fit(scene, &panel)),
        };
        // Drawn as a list of fills; only the tiles whose fills changed are
        // painted and presented (`damage`), the whole frame every
        // `REPRESENT_EVERY` frames (once a second at 30 fps).
        self.list.clear();
        let Ok(()) = Overlay::with_camera(scene, camera).draw(&mut self.list);
        self.damage.update(&self.list);
        let whole = self.since_whole >= Self::REPRESENT_EVERY;
        if whole {
            self.damage.mark_all();
            self.since_whole = 0;
        }
        self.since_whole += 1;
        self.damage.paint(&self.list, &mut self.frame);
        self.presented = if whole {
            std::iter::once(0..self.frame.height()).collect()
        } else {
            self.damage.physical_rows(self.frame.rotation())
        };
        if let Some(sink) = &self.sink
            && let Err(e) = sink.present_rows(&self.frame, &self.presented)
        {
            // The device may hold any part of this frame: present the next
            // one whole, or its unchanged tiles would stay wrong.
            self.since_whole = Self::REPRESENT_EVERY;
            return Err(e.into());
        }
        if let Some(dumper) = &mut self.dumper {
            dumper.offer(self.frame_index, scene.warning, &self.frame);
        }
        self.frame_index += 1;
        self.last_scene = Some(scene.clone());
        Ok(&self.frame)
    }

    /// Writes the queued dumps and stops the dumper; with `restore_mode`,
    /// puts the device back in the mode it had (for a console). Without it
    /// the last frame stays on screen.
    pub fn finish(mut self, restore_mode: bool) -> Option<Arc<DumpStats>> {
        if restore_mode && let Some(sink) = &mut self.sink {
            sink.restore_mode();
        }
        self.dumper.take().map(Dumper::finish)
    }
}
