//! The left panel: the rig seen from above in the local world frame, with
//! the paper's predicted trailer heading line, the predicted wheel tracks
//! and trailer path, the swept envelope of the trailer corners, the fading
//! trail, the parking slot and a scale bar.
//!
//! The prediction comes in the rig frame of its instant (rear axle at the
//! origin, vehicle along +x) and is placed with the scene's pose.

use super::layout::{
    Fonts, TopViewCamera, drawn_pose, heading_line, key_points, rig_to_world, trailer_corners,
    vehicle_corners,
};
use super::palette;
use super::scene::{RigPose, Scene};
use super::widgets::{self, Px, ScaleBar};
use crate::core::warning::WarningLevel;
use embedded_graphics::pixelcolor::Rgb888;
use embedded_graphics::prelude::*;
use embedded_graphics::primitives::Rectangle;
use embedded_graphics::text::Alignment;
use nalgebra::{Point2, Rotation2, Vector2};

/// The top view of one scene in `panel`.
#[derive(Debug, Clone, Copy)]
pub struct TopView<'a> {
    pub scene: &'a Scene,
    pub panel: Rectangle,
    pub camera: TopViewCamera,
    pub fonts: Fonts,
}

/// Largest corner movement between the trailer boxes that fill the swept
/// envelope, pixels. The hull of two boxes misses what a corner sweeps
/// outside its chord, the sagitta `step^2 / 8R`: under a pixel for a corner
/// path of radius 72 px or more, and the corner traces (drawn in 3 px chords
/// along the path) cover the sliver of a tighter turn's outer edge.
const ENVELOPE_STEP_PX: f64 = 24.0;

/// The uncertainty band's hatch: stripes `ON` pixels wide every `PERIOD`
/// pixels along a row.
pub const BAND_HATCH_PERIOD_PX: u32 = 5;
pub const BAND_HATCH_ON_PX: u32 = 2;

impl TopView<'_> {
    fn px(&self, world: Point2<f64>) -> Px {
        self.camera.to_screen(world, &self.panel)
    }

    fn rig_px(&self, pose: &RigPose, rig: Point2<f64>) -> Px {
        self.px(rig_to_world(pose, rig))
    }

    fn grid<D: DrawTarget<Color = Rgb888>>(
        &self,
        target: &mut D,
        step_m: f64,
    ) -> Result<(), D::Error> {
        // World-fixed lines, so the ground visibly moves under a moving rig.
        let s = self.camera.px_per_m;
        let half_w = f64::from(self.panel.size.width) / 2.0 / s;
        let half_h = f64::from(self.panel.size.height) / 2.0 / s;
        let c = self.camera.centre;
        let mut x = ((c.x - half_w) / step_m).floor() * step_m;
        while x <= c.x + half_w {
            let a = self.px(Point2::new(x, c.y - half_h));
            let b = self.px(Point2::new(x, c.y + half_h));
            widgets::segment(target, a, b, palette::GRID, 1)?;
            x += step_m;
        }
        let mut y = ((c.y - half_h) / step_m).floor() * step_m;
        while y <= c.y + half_h {
            let a = self.px(Point2::new(c.x - half_w, y));
            let b = self.px(Point2::new(c.x + half_w, y));
            widgets::segment(target, a, b, palette::GRID, 1)?;
            y += step_m;
        }
        Ok(())
    }

    fn slot<D: DrawTarget<Color = Rgb888>>(&self, target: &mut D) -> Result<(), D::Error> {
        if let Some(slot) = &self.scene.parking_slot {
            for (i, &a) in slot.iter().enumerate() {
                let b = slot[(i + 1) % slot.len()];
                widgets::dashed(target, self.px(a), self.px(b), palette::SLOT, 2, 10.0, 6.0)?;
            }
        }
        Ok(())
    }

    fn trail<D: DrawTarget<Color = Rgb888>>(&self, target: &mut D) -> Result<(), D::Error> {
        let trail = &self.scene.trail;
        let n = trail.len();
        // Chords of at least `PATH_STEP_PX`, as `widgets::path` draws, each
        // in the colour of its newer end.
        let Some(&first) = trail.first() else {
            return Ok(());
        };
        let mut from = self.px(first);
        for (i, &point) in trail.iter().enumerate().skip(1) {
            let to = self.px(point);
            if (to - from).norm() < widgets::PATH_STEP_PX && i + 1 != n {
                continue;
            }
            // Oldest first: the newest segment is full colour.
            let age = 1.0 - i as f64 / (n.max(2) - 1) as f64;
            let color = palette::mix(palette::TRAIL, palette::PANEL, 0.7 * age);
            widgets::segment(target, from, to, color, 3)?;
            from = to;
        }
        Ok(())
    }

    fn path_px(&self, pose: &RigPose, path: &[Point2<f64>]) -> Vec<Px> {
        path.iter().map(|&q| self.rig_px(pose, q)).collect()
    }

    fn envelope<D: DrawTarget<Color = Rgb888>>(
        &self,
        target: &mut D,
        pose: &RigPose,
    ) -> Result<(), D::Error> {
        let Some(p) = &self.scene.prediction else {
            return Ok(());
        };
        // Swept envelope: the hulls of trailer boxes along the path, each
        // with the one before, filled as one union, then the corner traces
        // as its edges. A box is taken each time a corner has moved
        // ENVELOPE_STEP_PX since the last one; the hull of two boxes covers
        // what the trailer sweeps between them (to within the sagitta of
        // the step, see ENVELOPE_STEP_PX), so the step can be long and the fill
        // costs what the area costs, not what the number of path points
        // costs (a 16 m box drawn every 5 cm was a third of the frame).
        let traces = p
            .paths
            .trailer_corners
            .each_ref()
            .map(|c| self.path_px(pose, c));
        let samples = traces.iter().map(Vec::len).min().unwrap_or(0);
        let footprint = |i: usize| [traces[0][i], traces[1][i], traces[3][i], traces[2][i]];
        let mut last: Option<usize> = None;
        let mut sweeps: Vec<Vec<Px>> = Vec::new();
        for i in 0..samples {
            let due = match last {
                None => true,
                Some(l) => {
                    i + 1 == samples
                        || traces
                            .iter()
                            .any(|t| (t[i] - t[l]).norm() >= ENVELOPE_STEP_PX)
                }
            };
            if due {
                let mut both = footprint(i).to_vec();
                if let Some(l) = last {
                    both.extend(footprint(l));
                }
                sweeps.push(widgets::convex_hull(&both));
                last = Some(i);
            }
        }
        widgets::fill_convex_union(target, &sweeps, palette::ENVELOPE_FILL)?;
        for trace in &traces {
            widgets::path(target, trace, palette::ENVELOPE_EDGE, 1)?;
        }
        Ok(())
    }

    /// The uncertainty band: the region between the nominal trailer-axle
    /// path and each of the paths of the shortest and the longest trailer
    /// the estimate allows, hatched, with those two paths as its thin
    /// edges. Points of equal travel correspond (the paths are sampled
    /// evenly in travel): the band is the union of the hulls of
    /// corresponding chords, which starts along the trailer axis, where
    /// the three axles are, and ends on the chord between the paths' ends.
    /// A union, not one polygon, so paths that cross (a short trailer
    /// folding) leave no even-odd holes. The nominal path is drawn over it.
    fn band<D: DrawTarget<Color = Rgb888>>(
        &self,
        target: &mut D,
        pose: &RigPose,
    ) -> Result<(), D::Error> {
        let (Some(band), Some(p)) = (&self.scene.band, &self.scene.prediction) else {
            return Ok(());
        };
        let nominal = self.path_px(pose, &p.paths.trailer_axle);
        let long = self.path_px(pose, &band.long_path);
        let short = self.path_px(pose, &band.short_path);
        let mut hulls: Vec<Vec<Px>> = Vec::new();
        for edge in [&long, &short] {
            band_hulls(&nominal, edge, &mut hulls);
        }
        widgets::fill_convex_union(
            &mut widgets::Hatch::new(target, BAND_HATCH_PERIOD_PX, BAND_HATCH_ON_PX),
            &hulls,
            palette::BAND_HATCH,
        )?;
        widgets::path(target, &long, palette::BAND_EDGE, 1)?;
        widgets::path(target, &short, palette::BAND_EDGE, 1)?;
        Ok(())
    }

    fn predicted_lines<D: DrawTarget<Color = Rgb888>>(
        &self,
        target: &mut D,
        pose: &RigPose,
        trailer_yaw: f64,
    ) -> Result<(), D::Error> {
        let Some(p) = &self.scene.prediction else {
            return Ok(());
        };
        let to_px = |path: &[Point2<f64>]| self.path_px(pose, path);
        widgets::path(
            target,
            &to_px(&p.paths.left_rear_wheel),
            palette::WHEEL_TRACK,
            3,
        )?;
        widgets::path(
            target,
            &to_px(&p.paths.right_rear_wheel),
            palette::WHEEL_TRACK,
            3,
        )?;
        widgets::path(
            target,
            &to_px(&p.paths.trailer_axle),
            palette::TRAILER_PATH,
            3,
        )?;

        // The paper's advisory line: the trailer axis as it will point after
        // the horizon (1 s at 1 m/s), drawn from the trailer axle backwards.
        let (axle, end) = heading_line(self.scene, pose, trailer_yaw, p.trailer_heading_change_rad);
        widgets::dashed(
            target,
            self.px(axle),
            self.px(end),
            palette::HEADING,
            3,
            12.0,
            6.0,
        )?;
        Ok(())
    }

    fn trailer<D: DrawTarget<Color = Rgb888>>(
        &self,
        target: &mut D,
        pose: &RigPose,
        trailer_yaw: f64,
        fill: bool,
    ) -> Result<(), D::Error> {
        let Some(corners) = trailer_corners(self.scene, pose) else {
            return Ok(());
        };
        let box_px = corners.map(|c| self.px(c));
        if fill {
            widgets::fill_convex(target, &box_px, palette::TRAILER_FILL)?;
            return Ok(());
        }
        let r = &self.scene.rig;
        let k = key_points(self.scene, pose, trailer_yaw);
        let (hitch, axle, e2) = (k.hitch, k.trailer_axle, k.trailer_heading);
        let n2 = Vector2::new(-e2.y, e2.x);
        // Wheels: 0.7 m x 0.25 m at the ends of the axle.
        for side in [-1.0, 1.0] {
            let c = axle + n2 * (side * r.trailer_track_m / 2.0);
            self.wheel(target, c, e2, 0.7, 0.25)?;
        }
        // Drawbar from the hitch to the body, when the body starts behind it.
        if r.trailer_body_front_m > 0.0 {
            let front = hitch - e2 * r.trailer_body_front_m;
            widgets::segment(
                target,
                self.px(hitch),
                self.px(front),
                palette::TRAILER_EDGE,
                3,
            )?;
        }
        let edge = match self.scene.warning {
            WarningLevel::Caution | WarningLevel::JackknifeImminent => {
                palette::warning(self.scene.warning)
            }
            _ => palette::TRAILER_EDGE,
        };
        widgets::outline(target, &box_px, edge, 2)?;
        Ok(())
    }

    fn wheel<D: DrawTarget<Color = Rgb888>>(
        &self,
        target: &mut D,
        centre: Point2<f64>,
        along: Vector2<f64>,
        length_m: f64,
        width_m: f64,
    ) -> Result<(), D::Error> {
        let across = Vector2::new(-along.y, along.x);
        let a = along * (length_m / 2.0);
        let b = across * (width_m / 2.0);
        let quad = [
            centre + a + b,
            centre + a - b,
            centre - a - b,
            centre - a + b,
        ]
        .map(|c| self.px(c));
        widgets::fill_convex(target, &quad, palette::WHEEL)
    }

    fn vehicle<D: DrawTarget<Color = Rgb888>>(
        &self,
        target: &mut D,
        pose: &RigPose,
    ) -> Result<(), D::Error> {
        let r = &self.scene.rig;
        let g = &r.geometry;
        let body = vehicle_corners(self.scene, pose).map(|c| self.px(c));
        widgets::fill_convex(target, &body, palette::VEHICLE_FILL)?;
        let k = key_points(self.scene, pose, pose.vehicle_yaw_rad);
        let (e, front_axle) = (k.vehicle_heading, k.front_axle);
        let n = Vector2::new(-e.y, e.x);
        let wheel_len = (g.wheelbase_m * 0.25).clamp(0.5, 1.1);
        for side in [-1.0, 1.0] {
            let rear = pose.rear_axle + n * (side * r.vehicle_track_m / 2.0);
            self.wheel(target, rear, e, wheel_len, 0.25)?;
            // Front wheels turned by the road-wheel angle, when it is known.
            let steer = self
                .scene
                .readouts
                .road_wheel_deg
                .unwrap_or(0.0)
                .to_radians();
            let front = front_axle + n * (side * r.vehicle_track_m / 2.0);
            let dir = Rotation2::new(steer) * e;
            self.wheel(target, front, dir, wheel_len, 0.25)?;
        }
        widgets::outline(target, &body, palette::VEHICLE_EDGE, 2)?;
        // Windscreen: a bar across the body a third of the way back from the
        // front bumper, so the heading reads at a glance.
        let front = pose.rear_axle + e * (g.wheelbase_m + r.front_overhang_m);
        let length = g.wheelbase_m + r.front_overhang_m + r.rear_overhang_m;
        let screen = front - e * (length * 0.3);
        let half = n * (r.vehicle_width_m * 0.42);
        widgets::segment(
            target,
            self.px(screen + half),
            self.px(screen - half),
            palette::VEHICLE_EDGE,
            2,
        )?;
        Ok(())
    }
}

/// Pushes the hulls between `nominal` and `edge` onto `hulls`: one per
/// pair of corresponding chords, a chord where either path has moved
/// [`BAND_STEP_PX`] (and the last). Points correspond by their share of
/// the travel, as the two paths may hold different numbers of points (the
/// step is finer for a shorter trailer).
fn band_hulls(nominal: &[Px], edge: &[Px], hulls: &mut Vec<Vec<Px>>) {
    let (n, m) = (nominal.len(), edge.len());
    if n < 2 || m < 2 {
        return;
    }
    let at = |i: usize| edge[(i * (m - 1) + (n - 1) / 2) / (n - 1)];
    let mut last = 0;
    for i in 1..n {
        let due = i + 1 == n
            || (nominal[i] - nominal[last]).norm() >= BAND_STEP_PX
            || (at(i) - at(last)).norm() >= BAND_STEP_PX;
        if due {
            let quad = [nominal[last], nominal[i], at(i), at(last)];
            hulls.push(widgets::convex_hull(&quad));
            last = i;
        }
    }
}

/// The longest chord of the band's hulls, pixels: short enough that the
/// hulls of a curving band's chords stay within a pixel of its edges.
const BAND_STEP_PX: f64 = 6.0;

impl Drawable for TopView<'_> {
    type Color = Rgb888;
    type Output = ();

    fn draw<D>(&self, target: &mut D) -> Result<(), D::Error>
    where
        D: DrawTarget<Color = Rgb888>,
    {
        let mut target = widgets::Clip::new(target, &self.panel);
        let target = &mut target;
        target.fill_solid(&self.panel, palette::PANEL)?;
        let bar_max = f64::from(self.panel.size.width) * 0.28;
        let bar_m = ScaleBar::nice_length_m(self.camera.px_per_m, bar_max);
        self.grid(target, bar_m)?;

        let pose = drawn_pose(self.scene);
        // World items need a world pose.
        let in_world = self.scene.pose.is_some();
        if in_world {
            self.slot(target)?;
        }
        if pose.trailer_yaw_rad.is_some() {
            self.envelope(target, &pose)?;
            self.band(target, &pose)?;
        }
        if in_world {
            self.trail(target)?;
        }
        if let Some(trailer_yaw) = pose.trailer_yaw_rad {
            self.trailer(target, &pose, trailer_yaw, true)?;
            self.predicted_lines(target, &pose, trailer_yaw)?;
        }
        // The vehicle over the paths that start under it; then the trailer's
        // outline over the vehicle, as a semi-trailer's box sits over the
        // tractor.
        self.vehicle(target, &pose)?;
        if let Some(trailer_yaw) = pose.trailer_yaw_rad {
            self.trailer(target, &pose, trailer_yaw, false)?;
        }
        let hitch = key_points(self.scene, &pose, pose.vehicle_yaw_rad).hitch;
        widgets::disc(target, self.px(hitch), 3.5, palette::HITCH)?;

        // Title and scale bar, on the panel's edges.
        let pad = 8;
        let tl = self.panel.top_left;
        widgets::label(
            target,
            "TOP VIEW",
            Point::new(tl.x + pad, tl.y + pad),
            self.fonts.small,
            palette::TEXT_DIM,
            Alignment::Left,
        )?;
        let bar_text = if bar_m < 1.0 {
            format!("{:.1} m", bar_m)
        } else {
            format!("{bar_m:.0} m")
        };
        let bottom = tl.y + self.panel.size.height as i32 - pad - 2;
        ScaleBar {
            origin: Point::new(tl.x + pad + 2, bottom),
            length_px: (bar_m * self.camera.px_per_m).round() as u32,
            thickness_px: 3,
            tick_px: 6,
            color: palette::TEXT,
            label: Some((&bar_text, self.fonts.small)),
        }
        .draw(target)?;
        Ok(())
    }
}
