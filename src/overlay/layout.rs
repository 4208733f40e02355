//! Where things go on the screen: the two panels and the status line for a
//! given (logical) size, the fonts for that size, and the top view's camera,
//! which picks a scale from the rig's size and follows the rig without
//! letting it leave the panel.

use super::font::Font;
use super::scene::{RigPose, Scene};
use super::widgets::Px;
use crate::core::model::{KeyPoints, RigState, heading_unit};
use embedded_graphics::prelude::*;
use embedded_graphics::primitives::Rectangle;
use nalgebra::{Point2, Vector2};

/// The fonts of one layout.
#[derive(Debug, Clone, Copy)]
pub struct Fonts {
    /// The hitch angle, the largest number on screen.
    pub big: Font,
    /// Readout values, the steering hint and the status line.
    pub value: Font,
    /// Labels and legends.
    pub small: Font,
}

impl Fonts {
    /// 29/22/17 px tall glyph cells from a 440 px short side (800x480),
    /// smaller below.
    pub fn for_short_side(short_px: u32) -> Self {
        if short_px >= 440 {
            Self {
                big: Font::ProFont24,
                value: Font::ProFont18,
                small: Font::ProFont14,
            }
        } else if short_px >= 300 {
            Self {
                big: Font::ProFont18,
                value: Font::ProFont14,
                small: Font::ProFont12,
            }
        } else {
            Self {
                big: Font::ProFont14,
                value: Font::ProFont12,
                small: Font::ProFont10,
            }
        }
    }
}

/// Gap between panels, pixels.
pub const GAP_PX: u32 = 4;

/// The screen's regions in logical pixels.
#[derive(Debug, Clone, Copy)]
pub struct Layout {
    pub size: Size,
    pub top_view: Rectangle,
    pub hitch_view: Rectangle,
    pub status_line: Rectangle,
    pub fonts: Fonts,
    /// Side by side (landscape) or stacked (portrait).
    pub landscape: bool,
}

impl Layout {
    pub fn for_size(size: Size) -> Self {
        let (w, h) = (size.width, size.height);
        let fonts = Fonts::for_short_side(w.min(h));
        let status_h = fonts.value.character_size.height + 14;
        let body_h = h.saturating_sub(status_h + GAP_PX);
        let status_line =
            Rectangle::new(Point::new(0, (h - status_h) as i32), Size::new(w, status_h));
        let landscape = w >= h;
        let (top_view, hitch_view) = if landscape {
            // The hitch view needs about 330 px for its readouts; below
            // 640 px the panels share the width equally.
            let share = if w >= 640 { 58 } else { 50 };
            let left_w = (w * share / 100).saturating_sub(GAP_PX / 2);
            let right_x = left_w + GAP_PX;
            (
                Rectangle::new(Point::zero(), Size::new(left_w, body_h)),
                Rectangle::new(
                    Point::new(right_x as i32, 0),
                    Size::new(w.saturating_sub(right_x), body_h),
                ),
            )
        } else {
            let top_h = (body_h * 52 / 100).saturating_sub(GAP_PX / 2);
            let bottom_y = top_h + GAP_PX;
            (
                Rectangle::new(Point::zero(), Size::new(w, top_h)),
                Rectangle::new(
                    Point::new(0, bottom_y as i32),
                    Size::new(w, body_h.saturating_sub(bottom_y)),
                ),
            )
        };
        Self {
            size,
            top_view,
            hitch_view,
            status_line,
            fonts,
            landscape,
        }
    }
}

/// How the top view maps the world frame (metres, y up) to the panel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TopViewCamera {
    /// World point shown at the panel's centre.
    pub centre: Point2<f64>,
    pub px_per_m: f64,
}

/// Fraction of the panel's shorter side the rig plus its predicted path
/// span: the rest is room to move before the view has to follow.
pub const RIG_FILL: f64 = 0.76;
/// The rig is recentred when a point comes this close (fraction of the
/// panel's size) to an edge.
pub const EDGE_MARGIN: f64 = 0.03;

impl TopViewCamera {
    /// The scale for a rig: its straight length plus the predicted path fit
    /// [`RIG_FILL`] of the panel's shorter side, whatever its heading.
    pub fn scale_for(scene: &Scene, panel: &Rectangle) -> f64 {
        let short = f64::from(panel.size.width.min(panel.size.height));
        let length = scene.rig.drawn_length_m().max(1.0);
        (short * RIG_FILL / length).max(0.5)
    }

    /// A camera centred on the rig and its prediction (and the parking
    /// slot, when both fit).
    pub fn fit(scene: &Scene, panel: &Rectangle) -> Self {
        let px_per_m = Self::scale_for(scene, panel);
        let points = framed_points(scene, px_per_m, panel);
        Self {
            centre: bounding_centre(&points).unwrap_or_else(Point2::origin),
            px_per_m,
        }
    }

    /// Keeps following the rig: the scale is the rig's, and the view is
    /// recentred only when part of the rig or its prediction comes near an
    /// edge, so the picture stays still while the rig moves inside it.
    /// Returns whether it recentred.
    pub fn follow(&mut self, scene: &Scene, panel: &Rectangle) -> bool {
        self.px_per_m = Self::scale_for(scene, panel);
        let points = world_extent(scene);
        let mx = f64::from(panel.size.width) * EDGE_MARGIN;
        let my = f64::from(panel.size.height) * EDGE_MARGIN;
        let x0 = f64::from(panel.top_left.x) + mx;
        let y0 = f64::from(panel.top_left.y) + my;
        let x1 = f64::from(panel.top_left.x) + f64::from(panel.size.width) - mx;
        let y1 = f64::from(panel.top_left.y) + f64::from(panel.size.height) - my;
        let outside = points.iter().any(|&p| {
            let s = self.to_screen(p, panel);
            s.x < x0 || s.x > x1 || s.y < y0 || s.y > y1
        });
        if outside
            && let Some(centre) = bounding_centre(&framed_points(scene, self.px_per_m, panel))
        {
            self.centre = centre;
            return true;
        }
        false
    }

    /// World point to screen pixel.
    pub fn to_screen(&self, world: Point2<f64>, panel: &Rectangle) -> Px {
        let cx = f64::from(panel.top_left.x) + f64::from(panel.size.width) / 2.0;
        let cy = f64::from(panel.top_left.y) + f64::from(panel.size.height) / 2.0;
        Px::new(
            cx + (world.x - self.centre.x) * self.px_per_m,
            cy - (world.y - self.centre.y) * self.px_per_m,
        )
    }
}

/// The pose the top view draws: the scene's, or upright at the origin.
pub fn drawn_pose(scene: &Scene) -> RigPose {
    scene
        .pose
        .unwrap_or_else(|| RigPose::upright(scene.readouts.hitch_angle_deg.map(f64::to_radians)))
}

/// Maps a point in the rig frame of the prediction instant (rear axle at the
/// origin, vehicle along +x) to the world frame.
pub fn rig_to_world(pose: &RigPose, p: Point2<f64>) -> Point2<f64> {
    let e = heading_unit(pose.vehicle_yaw_rad);
    let n = Vector2::new(-e.y, e.x);
    pose.rear_axle + e * p.x + n * p.y
}

/// The world points the top view must keep inside: the rig's corners and
/// the ends of its predicted paths.
pub fn world_extent(scene: &Scene) -> Vec<Point2<f64>> {
    let pose = drawn_pose(scene);
    let mut points: Vec<Point2<f64>> = Vec::with_capacity(16);
    points.extend(vehicle_corners(scene, &pose));
    if let Some(corners) = trailer_corners(scene, &pose) {
        points.extend(corners);
    }
    if let Some(trailer_yaw) = pose.trailer_yaw_rad
        && let Some(p) = &scene.prediction
    {
        points.push(heading_line(scene, &pose, trailer_yaw, p.trailer_heading_change_rad).1);
        for path in [&p.paths.left_rear_wheel, &p.paths.right_rear_wheel]
            .into_iter()
            .chain(p.paths.trailer_corners.iter())
        {
            if let Some(&end) = path.last() {
                points.push(rig_to_world(&pose, end));
            }
        }
    }
    points
}

/// The paper's advisory line in the world: from the trailer axle, backwards
/// along the trailer axis as it will point after the preview horizon, as
/// long as the predicted path.
pub fn heading_line(
    scene: &Scene,
    pose: &RigPose,
    trailer_yaw_rad: f64,
    heading_change_rad: f64,
) -> (Point2<f64>, Point2<f64>) {
    let g = &scene.rig.geometry;
    let axle = key_points(scene, pose, trailer_yaw_rad).trailer_axle;
    let ahead = heading_unit(trailer_yaw_rad + heading_change_rad);
    let length = scene.rig.predicted_path_m.max(g.trailer_length_m.min(4.0));
    (axle, axle - ahead * length)
}

/// The rig's key points (eq. 1) at the drawn pose, the trailer at
/// `trailer_yaw_rad`. The vehicle's points and the hitch do not depend on
/// the trailer's yaw: without one, pass the vehicle's.
pub fn key_points(scene: &Scene, pose: &RigPose, trailer_yaw_rad: f64) -> KeyPoints {
    let state = RigState::new(pose.rear_axle, pose.vehicle_yaw_rad, trailer_yaw_rad);
    scene.rig.geometry.key_points(&state)
}

/// Vehicle body corners in the world: rear-left, rear-right, front-right,
/// front-left.
pub fn vehicle_corners(scene: &Scene, pose: &RigPose) -> [Point2<f64>; 4] {
    let r = &scene.rig;
    let e = heading_unit(pose.vehicle_yaw_rad);
    let n = Vector2::new(-e.y, e.x);
    let rear = pose.rear_axle - e * r.rear_overhang_m;
    let front = pose.rear_axle + e * (r.geometry.wheelbase_m + r.front_overhang_m);
    let half = n * (r.vehicle_width_m / 2.0);
    [rear + half, rear - half, front - half, front + half]
}

/// Trailer body corners in the world (front-left, front-right, rear-right,
/// rear-left), when the trailer's yaw is known.
pub fn trailer_corners(scene: &Scene, pose: &RigPose) -> Option<[Point2<f64>; 4]> {
    let yaw = pose.trailer_yaw_rad?;
    let r = &scene.rig;
    let k = key_points(scene, pose, yaw);
    let (hitch, e2) = (k.hitch, k.trailer_heading);
    let n2 = Vector2::new(-e2.y, e2.x);
    let front = hitch - e2 * r.trailer_body_front_m;
    let rear = hitch - e2 * r.trailer_body_rear_m;
    let half = n2 * (r.trailer_width_m / 2.0);
    Some([front + half, front - half, rear - half, rear + half])
}

/// What the view is centred on: the rig and its prediction, plus the
/// parking slot if all of it fits the panel at this scale (the rig must
/// never be pushed out for the slot's sake).
fn framed_points(scene: &Scene, px_per_m: f64, panel: &Rectangle) -> Vec<Point2<f64>> {
    let mut points = world_extent(scene);
    if scene.pose.is_some()
        && let Some(slot) = &scene.parking_slot
    {
        let mut with_slot = points.clone();
        with_slot.extend_from_slice(slot);
        let (lo, hi) = bounds(&with_slot);
        let fits = (hi.x - lo.x) * px_per_m
            <= f64::from(panel.size.width) * (1.0 - 2.0 * EDGE_MARGIN)
            && (hi.y - lo.y) * px_per_m <= f64::from(panel.size.height) * (1.0 - 2.0 * EDGE_MARGIN);
        if fits {
            points = with_slot;
        }
    }
    points
}

fn bounds(points: &[Point2<f64>]) -> (Point2<f64>, Point2<f64>) {
    let mut lo = Point2::new(f64::INFINITY, f64::INFINITY);
    let mut hi = Point2::new(f64::NEG_INFINITY, f64::NEG_INFINITY);
    for p in points {
        lo = Point2::new(lo.x.min(p.x), lo.y.min(p.y));
        hi = Point2::new(hi.x.max(p.x), hi.y.max(p.y));
    }
    (lo, hi)
}

fn bounding_centre(points: &[Point2<f64>]) -> Option<Point2<f64>> {
    if points.is_empty() {
        return None;
    }
    let (lo, hi) = bounds(points);
    Some(nalgebra::center(&lo, &hi))
}
