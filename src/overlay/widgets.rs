//! Drawing primitives and small widgets the panels are built from, each
//! usable on any [`DrawTarget`] (the tests paint them on a `MockDisplay`).
//!
//! Coordinates here are screen pixels as `f64` (x right, y down), so shapes
//! computed from metres keep their sub-pixel position until they are
//! rasterised. Thick paths are drawn as individual `Line` segments, never a
//! thick `Polyline` (which costs about 40x more per frame), and
//! clipped to the target first, so a path far off screen costs nothing.
//! Filled shapes are scanline polygons drawn with `fill_solid` rows.

use super::font::Font;
use super::framebuffer::clip_edges;
use super::palette;
use crate::core::warning::WarningLevel;
use embedded_graphics::pixelcolor::Rgb888;
use embedded_graphics::prelude::*;
use embedded_graphics::primitives::Rectangle;
use embedded_graphics::text::Alignment;
use nalgebra::{Point2, Vector2};

/// A point in screen pixels.
pub type Px = Point2<f64>;

/// A target drawn only inside an area, as embedded-graphics' `Clipped`,
/// but with `fill_solid` clipped in integers: it runs for every span of
/// every polygon and glyph, and `Rectangle::intersection` there was a
/// tenth of a frame.
#[derive(Debug)]
pub struct Clip<'a, D> {
    parent: &'a mut D,
    area: Rectangle,
    /// `area`'s edges, right and bottom exclusive.
    edges: [i64; 4],
}

impl<'a, D: DrawTarget> Clip<'a, D> {
    pub fn new(parent: &'a mut D, area: &Rectangle) -> Self {
        let area = area.intersection(&parent.bounding_box());
        let (x, y) = (i64::from(area.top_left.x), i64::from(area.top_left.y));
        let edges = [
            x,
            y,
            x + i64::from(area.size.width),
            y + i64::from(area.size.height),
        ];
        Self {
            parent,
            area,
            edges,
        }
    }

    fn contains(&self, p: Point) -> bool {
        inside_edges(self.edges, p)
    }
}

/// Whether `p` is inside the box with edges `[left, top, right, bottom]`
/// (right and bottom exclusive).
#[inline]
fn inside_edges([x0, y0, x1, y1]: [i64; 4], p: Point) -> bool {
    let (x, y) = (i64::from(p.x), i64::from(p.y));
    x >= x0 && x < x1 && y >= y0 && y < y1
}

impl<D: DrawTarget> Dimensions for Clip<'_, D> {
    fn bounding_box(&self) -> Rectangle {
        self.area
    }
}

impl<D: DrawTarget> DrawTarget for Clip<'_, D> {
    type Color = D::Color;
    type Error = D::Error;

    fn draw_iter<I>(&mut self, pixels: I) -> Result<(), Self::Error>
    where
        I: IntoIterator<Item = Pixel<Self::Color>>,
    {
        let edges = self.edges;
        self.parent
            .draw_iter(pixels.into_iter().filter(move |p| inside_edges(edges, p.0)))
    }

    fn fill_contiguous<I>(&mut self, area: &Rectangle, colors: I) -> Result<(), Self::Error>
    where
        I: IntoIterator<Item = Self::Color>,
    {
        let inside = area.is_zero_sized()
            || (self.contains(area.top_left)
                && area.bottom_right().is_some_and(|p| self.contains(p)));
        if inside {
            self.parent.fill_contiguous(area, colors)
        } else {
            let pixels = area.points().zip(colors).map(|(p, c)| Pixel(p, c));
            self.draw_iter(pixels)
        }
    }

    fn fill_solid(&mut self, area: &Rectangle, color: Self::Color) -> Result<(), Self::Error> {
        let Some([x0, y0, x1, y1]) = clip_edges(area, self.edges) else {
            return Ok(());
        };
        // Inside `area`, which is inside the parent: in range of i32.
        self.parent.fill_solid(
            &Rectangle::new(
                Point::new(x0 as i32, y0 as i32),
                Size::new((x1 - x0) as u32, (y1 - y0) as u32),
            ),
            color,
        )
    }
}

/// A target that draws only the pixels of diagonal stripes: `on` pixels
/// of every `period` along each row, the stripes running up to the right,
/// so a shape filled through it is hatched and what lies under it shows
/// between the stripes.
#[derive(Debug)]
pub struct Hatch<'a, D> {
    parent: &'a mut D,
    period: i32,
    on: i32,
}

impl<'a, D: DrawTarget> Hatch<'a, D> {
    pub fn new(parent: &'a mut D, period: u32, on: u32) -> Self {
        let period = period.clamp(1, 64) as i32;
        Self {
            parent,
            period,
            on: (on as i32).clamp(1, period),
        }
    }

    fn lit(&self, p: Point) -> bool {
        (p.x + p.y).rem_euclid(self.period) < self.on
    }
}

impl<D: DrawTarget> Dimensions for Hatch<'_, D> {
    fn bounding_box(&self) -> Rectangle {
        self.parent.bounding_box()
    }
}

impl<D: DrawTarget> DrawTarget for Hatch<'_, D> {
    type Color = D::Color;
    type Error = D::Error;

    fn draw_iter<I>(&mut self, pixels: I) -> Result<(), Self::Error>
    where
        I: IntoIterator<Item = Pixel<Self::Color>>,
    {
        let (period, on) = (self.period, self.on);
        self.parent.draw_iter(
            pixels
                .into_iter()
                .filter(move |p| (p.0.x + p.0.y).rem_euclid(period) < on),
        )
    }

    fn fill_solid(&mut self, area: &Rectangle, color: Self::Color) -> Result<(), Self::Error> {
        let (x0, w) = (area.top_left.x, area.size.width as i32);
        for row in 0..area.size.height as i32 {
            let y = area.top_left.y + row;
            // The first stripe that reaches into the row at or before x0.
            let phase = (x0 + y).rem_euclid(self.period);
            let mut x = x0 - phase;
            while x < x0 + w {
                let from = x.max(x0);
                let to = (x + self.on).min(x0 + w);
                if to > from {
                    self.parent.fill_solid(
                        &Rectangle::new(Point::new(from, y), Size::new((to - from) as u32, 1)),
                        color,
                    )?;
                }
                x += self.period;
            }
        }
        Ok(())
    }

    fn fill_contiguous<I>(&mut self, area: &Rectangle, colors: I) -> Result<(), Self::Error>
    where
        I: IntoIterator<Item = Self::Color>,
    {
        let pixels = area.points().zip(colors).map(|(p, c)| Pixel(p, c));
        let lit: Vec<_> = pixels.filter(|p| self.lit(p.0)).collect();
        self.parent.draw_iter(lit)
    }
}

/// Clips segment `a`-`b` to `rect` grown by `margin` (Liang-Barsky); `None`
/// when nothing of it is inside.
pub fn clip_segment(a: Px, b: Px, rect: &Rectangle, margin: f64) -> Option<(Px, Px)> {
    if !(a.x.is_finite() && a.y.is_finite() && b.x.is_finite() && b.y.is_finite()) {
        return None;
    }
    let x0 = f64::from(rect.top_left.x) - margin;
    let y0 = f64::from(rect.top_left.y) - margin;
    let x1 = f64::from(rect.top_left.x) + f64::from(rect.size.width) + margin;
    let y1 = f64::from(rect.top_left.y) + f64::from(rect.size.height) + margin;
    let (dx, dy) = (b.x - a.x, b.y - a.y);
    let mut t0 = 0.0f64;
    let mut t1 = 1.0f64;
    for (p, q) in [
        (-dx, a.x - x0),
        (dx, x1 - a.x),
        (-dy, a.y - y0),
        (dy, y1 - a.y),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
        }
    }
    (t0 <= t1).then(|| {
        (
            Px::new(a.x + t0 * dx, a.y + t0 * dy),
            Px::new(a.x + t1 * dx, a.y + t1 * dy),
        )
    })
}

/// One straight segment `width` pixels wide: the band around `a`-`b`,
/// half a pixel longer at each end so both end pixels are in it, filled by
/// scanlines as [`fill_convex`] fills (a pixel whose centre is inside).
/// Here, unlike for fills, a pixel's centre is its integer coordinate (as
/// rounding a point to a pixel has it). An axis-aligned segment (the grid)
/// is one rectangle.
pub fn segment<D>(target: &mut D, a: Px, b: Px, color: Rgb888, width: u32) -> Result<(), D::Error>
where
    D: DrawTarget<Color = Rgb888>,
{
    let area = target.bounding_box();
    let Some((a, b)) = clip_segment(a, b, &area, f64::from(width) + 2.0) else {
        return Ok(());
    };
    let centre = Vector2::new(0.5, 0.5);
    let (a, b) = (a + centre, b + centre);
    let half_width = f64::from(width.max(1)) / 2.0;
    let d = b - a;
    let length = d.norm();
    let along = if length > 1e-9 {
        d / length * 0.5
    } else {
        Vector2::new(0.5, 0.0)
    };
    let across = Vector2::new(-along.y, along.x) * (2.0 * half_width);
    let (a, b) = (a - along, b + along);
    if d.x == 0.0 || d.y == 0.0 || length <= 1e-9 {
        let (x0, x1) = (a.x.min(b.x) - across.x.abs(), a.x.max(b.x) + across.x.abs());
        let (y0, y1) = (a.y.min(b.y) - across.y.abs(), a.y.max(b.y) + across.y.abs());
        let (x0, x1) = (ceil_fast(x0 - 0.5), ceil_fast(x1 - 0.5));
        let (y0, y1) = (ceil_fast(y0 - 0.5), ceil_fast(y1 - 0.5));
        if x1 > x0 && y1 > y0 {
            target.fill_solid(
                &Rectangle::new(
                    Point::new(x0 as i32, y0 as i32),
                    Size::new((x1 - x0) as u32, (y1 - y0) as u32),
                ),
                color,
            )?;
        }
        return Ok(());
    }
    fill_convex(
        target,
        &[a + across, b + across, b - across, a - across],
        color,
    )
}

/// A path as consecutive segments. Points closer than [`PATH_STEP_PX`] to
/// the last drawn one are skipped: the predicted paths have a point every
/// 5 cm, and shorter chords of a smooth curve look the same.
pub fn path<D>(target: &mut D, points: &[Px], color: Rgb888, width: u32) -> Result<(), D::Error>
where
    D: DrawTarget<Color = Rgb888>,
{
    let Some((&first, rest)) = points.split_first() else {
        return Ok(());
    };
    let mut from = first;
    let last = rest.len().saturating_sub(1);
    for (i, &p) in rest.iter().enumerate() {
        if (p - from).norm() < PATH_STEP_PX && i != last {
            continue;
        }
        segment(target, from, p, color, width)?;
        from = p;
    }
    Ok(())
}

/// The points [`path`] draws chords between: each at least
/// [`PATH_STEP_PX`] from the one before, and the last.
pub fn thinned(points: &[Px]) -> Vec<Px> {
    let Some((&first, rest)) = points.split_first() else {
        return Vec::new();
    };
    let mut kept = vec![first];
    let last = rest.len().saturating_sub(1);
    let mut from = first;
    for (i, &p) in rest.iter().enumerate() {
        if (p - from).norm() < PATH_STEP_PX && i != last {
            continue;
        }
        kept.push(p);
        from = p;
    }
    kept
}

/// The shortest chord [`path`] draws, pixels.
pub const PATH_STEP_PX: f64 = 3.0;

/// A dashed segment: `dash` pixels drawn, `gap` pixels left out.
pub fn dashed<D>(
    target: &mut D,
    a: Px,
    b: Px,
    color: Rgb888,
    width: u32,
    dash: f64,
    gap: f64,
) -> Result<(), D::Error>
where
    D: DrawTarget<Color = Rgb888>,
{
    let area = target.bounding_box();
    let length = (b - a).norm();
    if length < 0.5 || dash <= 0.0 {
        return segment(target, a, b, color, width);
    }
    // Dashes start at `a` whatever the clipping, so they do not crawl.
    let Some((ca, cb)) = clip_segment(a, b, &area, f64::from(width) + 2.0) else {
        return Ok(());
    };
    let unit = (b - a) / length;
    let (s_from, s_to) = ((ca - a).norm(), (cb - a).norm());
    let period = dash + gap;
    let mut s = (s_from / period).floor() * period;
    while s < s_to {
        let d0 = s.max(s_from);
        let d1 = (s + dash).min(s_to);
        if d1 > d0 {
            segment(target, a + unit * d0, a + unit * d1, color, width)?;
        }
        s += period;
    }
    Ok(())
}

/// `ceil` by integer conversion: `f64::ceil` is a libm call on baseline
/// x86-64 (no SSE4.1), and this runs twice per polygon span. Exact for the
/// magnitudes here (clamped far inside `i64`).
fn ceil_fast(v: f64) -> f64 {
    let t = v as i64 as f64;
    if t < v { t + 1.0 } else { t }
}

/// A polygon edge oriented top to bottom, so an edge shared by two
/// polygons gives bit-identical crossings in both.
#[derive(Debug, Clone, Copy)]
struct Edge {
    y_top: f64,
    y_bottom: f64,
    x_top: f64,
    dx_dy: f64,
}

/// Fills a simple polygon (convex or not) by scanlines: a pixel is filled
/// when its centre is inside (even-odd rule), left edges inclusive, right
/// edges exclusive, so polygons sharing an edge neither overlap nor leave a
/// gap. Only the edges crossing a row are looked at (active edge list).
pub fn fill_polygon<D>(target: &mut D, points: &[Px], color: Rgb888) -> Result<(), D::Error>
where
    D: DrawTarget<Color = Rgb888>,
{
    if points.len() < 3 || points.iter().any(|p| !p.x.is_finite() || !p.y.is_finite()) {
        return Ok(());
    }
    let area = target.bounding_box();
    let mut edges: Vec<Edge> = points
        .iter()
        .zip(points.iter().cycle().skip(1))
        .filter(|(a, b)| a.y != b.y)
        .map(|(a, b)| {
            let (t, u) = if a.y < b.y { (a, b) } else { (b, a) };
            Edge {
                y_top: t.y,
                y_bottom: u.y,
                x_top: t.x,
                dx_dy: (u.x - t.x) / (u.y - t.y),
            }
        })
        .collect();
    edges.sort_by(|a, b| a.y_top.total_cmp(&b.y_top));
    let (Some(first), Some(ymax)) = (
        edges.first(),
        edges.iter().map(|e| e.y_bottom).max_by(f64::total_cmp),
    ) else {
        return Ok(());
    };
    let top = f64::from(area.top_left.y);
    let bottom = top + f64::from(area.size.height);
    let left = f64::from(area.top_left.x);
    let right = left + f64::from(area.size.width);
    let row_from = (first.y_top - 0.5).ceil().max(top) as i32;
    let row_to = ((ymax - 0.5).floor().min(bottom - 1.0)) as i32;
    let mut next = 0;
    let mut active: Vec<Edge> = Vec::with_capacity(8);
    let mut crossings: Vec<f64> = Vec::with_capacity(8);
    for row in row_from..=row_to {
        // Half-open in y (top inclusive) so a vertex on the scanline counts
        // once.
        let y = f64::from(row) + 0.5;
        while next < edges.len() && edges[next].y_top <= y {
            active.push(edges[next]);
            next += 1;
        }
        active.retain(|e| e.y_bottom > y);
        crossings.clear();
        crossings.extend(active.iter().map(|e| e.x_top + (y - e.y_top) * e.dx_dy));
        crossings.sort_by(f64::total_cmp);
        for pair in crossings.chunks_exact(2) {
            let x0 = ceil_fast(pair[0].max(left - 1.0) - 0.5).max(left);
            let x1 = ceil_fast(pair[1].min(right + 1.0) - 0.5).min(right);
            if x1 > x0 {
                target.fill_solid(
                    &Rectangle::new(Point::new(x0 as i32, row), Size::new((x1 - x0) as u32, 1)),
                    color,
                )?;
            }
        }
    }
    Ok(())
}

/// Fills a convex polygon of at most [`CONVEX_MAX_POINTS`] points with the
/// pixels [`fill_polygon`] would fill, without its edge lists: each row
/// spans from the leftmost to the rightmost edge crossing. A longer polygon
/// goes to [`fill_polygon`].
pub fn fill_convex<D>(target: &mut D, points: &[Px], color: Rgb888) -> Result<(), D::Error>
where
    D: DrawTarget<Color = Rgb888>,
{
    if points.len() > CONVEX_MAX_POINTS {
        return fill_polygon(target, points, color);
    }
    let area = target.bounding_box();
    let mut result = Ok(());
    convex_spans(points, &area, |row, x0, x1| {
        if result.is_ok() {
            result = target.fill_solid(&span(row, x0, x1), color);
        }
    });
    result
}

/// Fills the union of convex polygons in one colour: the pixels of
/// [`fill_convex`] for each, but each row's overlapping spans merged first,
/// so a pixel covered by many (the envelope's trailer footprints overlap
/// one another most of their length) is written once.
pub fn fill_convex_union<D, S>(target: &mut D, shapes: &[S], color: Rgb888) -> Result<(), D::Error>
where
    D: DrawTarget<Color = Rgb888>,
    S: AsRef<[Px]>,
{
    let area = target.bounding_box();
    let mut spans: Vec<(i32, i32, i32)> = Vec::with_capacity(shapes.len() * 64);
    for shape in shapes {
        convex_spans(shape.as_ref(), &area, |row, x0, x1| {
            spans.push((row, x0, x1))
        });
    }
    spans.sort_unstable();
    let mut spans = spans.into_iter();
    let Some(mut open) = spans.next() else {
        return Ok(());
    };
    let mut fill = |(row, x0, x1): (i32, i32, i32)| target.fill_solid(&span(row, x0, x1), color);
    for span in spans {
        if span.0 == open.0 && span.1 <= open.2 {
            open.2 = open.2.max(span.2);
        } else {
            fill(open)?;
            open = span;
        }
    }
    fill(open)
}

/// Row `row` from `x0` to `x1` (exclusive) as a rectangle.
fn span(row: i32, x0: i32, x1: i32) -> Rectangle {
    Rectangle::new(Point::new(x0, row), Size::new((x1 - x0) as u32, 1))
}

/// The pixel spans `(row, first x, end x)` of a convex polygon of at most
/// [`CONVEX_MAX_POINTS`] points inside `area`, top to bottom: the pixels
/// whose centres are inside, as [`fill_polygon`] decides.
fn convex_spans(points: &[Px], area: &Rectangle, mut emit: impl FnMut(i32, i32, i32)) {
    if points.len() < 3
        || points.len() > CONVEX_MAX_POINTS
        || points.iter().any(|p| !p.x.is_finite() || !p.y.is_finite())
    {
        return;
    }
    let mut edges = [Edge {
        y_top: 0.0,
        y_bottom: 0.0,
        x_top: 0.0,
        dx_dy: 0.0,
    }; CONVEX_MAX_POINTS];
    let mut n = 0;
    let (mut ymin, mut ymax) = (f64::INFINITY, f64::NEG_INFINITY);
    for (a, b) in points.iter().zip(points.iter().cycle().skip(1)) {
        if a.y == b.y {
            continue;
        }
        let (t, u) = if a.y < b.y { (a, b) } else { (b, a) };
        edges[n] = Edge {
            y_top: t.y,
            y_bottom: u.y,
            x_top: t.x,
            dx_dy: (u.x - t.x) / (u.y - t.y),
        };
        n += 1;
        ymin = ymin.min(t.y);
        ymax = ymax.max(u.y);
    }
    let edges = &edges[..n];
    if edges.is_empty() {
        return;
    }
    let top = f64::from(area.top_left.y);
    let bottom = top + f64::from(area.size.height);
    let left = f64::from(area.top_left.x);
    let right = left + f64::from(area.size.width);
    let row_from = (ymin - 0.5).ceil().max(top) as i32;
    let row_to = ((ymax - 0.5).floor().min(bottom - 1.0)) as i32;
    for row in row_from..=row_to {
        let y = f64::from(row) + 0.5;
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for e in edges {
            if e.y_top <= y && y < e.y_bottom {
                let x = e.x_top + (y - e.y_top) * e.dx_dy;
                lo = lo.min(x);
                hi = hi.max(x);
            }
        }
        if lo < hi {
            let x0 = ceil_fast(lo.max(left - 1.0) - 0.5).max(left);
            let x1 = ceil_fast(hi.min(right + 1.0) - 0.5).min(right);
            if x1 > x0 {
                emit(row, x0 as i32, x1 as i32);
            }
        }
    }
}

/// The convex hull of `points` (Andrew's monotone chain), its corners in
/// order around it; points that are not finite are left out.
pub fn convex_hull(points: &[Px]) -> Vec<Px> {
    let mut sorted: Vec<Px> = points
        .iter()
        .copied()
        .filter(|p| p.x.is_finite() && p.y.is_finite())
        .collect();
    sorted.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    sorted.dedup();
    if sorted.len() < 3 {
        return sorted;
    }
    let cross = |o: Px, a: Px, b: Px| (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x);
    // The lower chain left to right, then the upper one back; each ends
    // where the other starts, so that point is dropped from both.
    let mut hull: Vec<Px> = Vec::with_capacity(sorted.len() + 1);
    for chain in [sorted.clone(), sorted.iter().rev().copied().collect()] {
        let start = hull.len();
        for p in chain {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0
            {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

/// The most points [`fill_convex`] fills itself.
pub const CONVEX_MAX_POINTS: usize = 16;

/// A closed outline through `points`.
pub fn outline<D>(target: &mut D, points: &[Px], color: Rgb888, width: u32) -> Result<(), D::Error>
where
    D: DrawTarget<Color = Rgb888>,
{
    for (i, &a) in points.iter().enumerate() {
        segment(target, a, points[(i + 1) % points.len()], color, width)?;
    }
    Ok(())
}

/// A filled disc of radius `r` pixels around `c`.
pub fn disc<D>(target: &mut D, c: Px, r: f64, color: Rgb888) -> Result<(), D::Error>
where
    D: DrawTarget<Color = Rgb888>,
{
    let pts: [Px; 16] = std::array::from_fn(|i| {
        let a = std::f64::consts::TAU * i as f64 / 16.0;
        Px::new(c.x + r * a.cos(), c.y + r * a.sin())
    });
    fill_convex(target, &pts, color)
}

/// The point at `radius` from `centre` in the direction of hitch-view angle
/// `angle_deg`: 0 = straight down the screen (a trailer in line), positive
/// towards screen left (a positive, leftward hitch angle).
pub fn polar_down(centre: Px, radius: f64, angle_deg: f64) -> Px {
    let (s, c) = angle_deg.to_radians().sin_cos();
    Px::new(centre.x - radius * s, centre.y + radius * c)
}

/// Angular step of arcs built from chords, degrees.
const ARC_STEP_DEG: f64 = 3.0;

/// A band of the hitch view's zones: the annulus between two radii over an
/// angle range (hitch-view angles, see [`polar_down`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ZoneBand {
    pub centre: Px,
    pub inner_radius: f64,
    pub outer_radius: f64,
    pub from_deg: f64,
    pub to_deg: f64,
    pub color: Rgb888,
}

impl Drawable for ZoneBand {
    type Color = Rgb888;
    type Output = ();

    fn draw<D>(&self, target: &mut D) -> Result<(), D::Error>
    where
        D: DrawTarget<Color = Rgb888>,
    {
        let span = self.to_deg - self.from_deg;
        if span <= 0.0 || self.outer_radius <= self.inner_radius {
            return Ok(());
        }
        let steps = (span / ARC_STEP_DEG).ceil().max(1.0) as usize;
        let angle = |i: usize| self.from_deg + span * i as f64 / steps as f64;
        let mut pts = Vec::with_capacity(2 * steps + 2);
        pts.extend((0..=steps).map(|i| polar_down(self.centre, self.outer_radius, angle(i))));
        pts.extend(
            (0..=steps)
                .rev()
                .map(|i| polar_down(self.centre, self.inner_radius, angle(i))),
        );
        fill_polygon(target, &pts, self.color)
    }
}

/// A scale bar: a horizontal bar with end ticks and an optional label to
/// its right.
#[derive(Debug, Clone, Copy)]
pub struct ScaleBar<'a> {
    /// Left end of the bar's bottom edge.
    pub origin: Point,
    pub length_px: u32,
    pub thickness_px: u32,
    /// Tick height above the bar.
    pub tick_px: u32,
    pub color: Rgb888,
    pub label: Option<(&'a str, Font)>,
}

impl ScaleBar<'_> {
    /// The bar length in metres for a scale: the longest of 0.5, 1, 2, 5,
    /// 10, 20, 50 m that spans at most `max_px`.
    pub fn nice_length_m(px_per_m: f64, max_px: f64) -> f64 {
        const STEPS: [f64; 7] = [0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0];
        STEPS
            .iter()
            .copied()
            .rev()
            .find(|m| m * px_per_m <= max_px)
            .unwrap_or(STEPS[0])
    }
}

impl Drawable for ScaleBar<'_> {
    type Color = Rgb888;
    type Output = ();

    fn draw<D>(&self, target: &mut D) -> Result<(), D::Error>
    where
        D: DrawTarget<Color = Rgb888>,
    {
        let t = self.thickness_px.max(1);
        let bar_top = self.origin.y - t as i32 + 1;
        target.fill_solid(
            &Rectangle::new(
                Point::new(self.origin.x, bar_top),
                Size::new(self.length_px + 1, t),
            ),
            self.color,
        )?;
        for x in [
            self.origin.x,
            self.origin.x + self.length_px as i32 - t as i32 + 1,
        ] {
            target.fill_solid(
                &Rectangle::new(
                    Point::new(x, bar_top - self.tick_px as i32),
                    Size::new(t, self.tick_px),
                ),
                self.color,
            )?;
        }
        if let Some((text, font)) = self.label {
            // Its bottom row on the bar's bottom row plus one.
            let top = self.origin.y + 1 - (font.character_size.height as i32 - 1);
            label(
                target,
                text,
                Point::new(self.origin.x + self.length_px as i32 + 8, top),
                font,
                self.color,
                Alignment::Left,
            )?;
        }
        Ok(())
    }
}

/// Text that fits `max_px` in a monospace font: cut with ".." if it is
/// longer.
pub fn fit_text(text: &str, font: Font, max_px: u32) -> String {
    let advance = font.character_size.width + font.character_spacing;
    let max_chars = (max_px / advance.max(1)) as usize;
    let count = text.chars().count();
    if count <= max_chars {
        text.to_owned()
    } else if max_chars <= 2 {
        text.chars().take(max_chars).collect()
    } else {
        let mut cut: String = text.chars().take(max_chars - 2).collect();
        cut.push_str("..");
        cut
    }
}

/// Width of `text` in pixels in a monospace font.
pub fn text_width(text: &str, font: Font) -> u32 {
    text.chars().count() as u32 * font.advance()
}

/// Draws text with its top at `anchor.y`, aligned about `anchor.x`.
pub use super::font::draw_text as label;

/// Colours of the status line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StatusStyle {
    pub background: Rgb888,
    pub block: Rgb888,
    pub block_text: Rgb888,
    pub message: Rgb888,
    /// For the rig name when there is nothing to report.
    pub quiet: Rgb888,
}

impl StatusStyle {
    pub fn for_level(level: WarningLevel) -> Self {
        Self {
            background: palette::BACKGROUND,
            block: palette::warning(level),
            block_text: palette::on_warning(level),
            message: palette::MESSAGE,
            quiet: palette::TEXT_DIM,
        }
    }
}

/// What a warning level is called in the status block.
pub fn level_text(level: WarningLevel) -> &'static str {
    match level {
        WarningLevel::None => "OK",
        WarningLevel::Caution => "CAUTION",
        WarningLevel::JackknifeImminent => "JACKKNIFE",
        WarningLevel::Unavailable => "NO ADVICE",
    }
}

/// The status line: a block in the warning's colour naming the level, then
/// the messages (what is missing or invalid), or the rig's name when there
/// are none. Messages that do not fit are counted ("+2") instead of cut.
#[derive(Debug, Clone, Copy)]
pub struct StatusLine<'a> {
    pub area: Rectangle,
    pub block_width: u32,
    pub level: &'a str,
    pub messages: &'a [String],
    pub quiet_text: &'a str,
    pub font: Font,
    /// Used for text too long for `font`.
    pub small_font: Option<Font>,
    pub style: StatusStyle,
    /// At the line's right end, always (the messages get the room left):
    /// the trailer's learning mark.
    pub mark: Option<StatusMark<'a>>,
}

/// A short text at the status line's right end, on a tag when `fill` is
/// given.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StatusMark<'a> {
    pub text: &'a str,
    pub color: Rgb888,
    pub fill: Option<Rgb888>,
}

/// Padding either side of a status mark's text on its tag, pixels.
const MARK_PAD_PX: u32 = 8;

impl StatusLine<'_> {
    /// Draws the mark, returning the width it takes from the line's right.
    fn draw_mark<D>(&self, target: &mut D, pad: u32) -> Result<u32, D::Error>
    where
        D: DrawTarget<Color = Rgb888>,
    {
        let Some(mark) = self.mark else {
            return Ok(0);
        };
        let a = self.area;
        let text_w = text_width(mark.text, self.font);
        let tag_w = text_w + 2 * MARK_PAD_PX;
        let right = a.top_left.x + a.size.width as i32 - pad as i32;
        let left = right - tag_w as i32;
        if let Some(fill) = mark.fill {
            let inset = 4u32.min(a.size.height / 4);
            target.fill_solid(
                &Rectangle::new(
                    Point::new(left, a.top_left.y + inset as i32),
                    Size::new(tag_w, a.size.height.saturating_sub(2 * inset)),
                ),
                fill,
            )?;
        }
        let font_h = self.font.character_size.height as i32;
        label(
            target,
            mark.text,
            Point::new(
                left + MARK_PAD_PX as i32,
                a.top_left.y + (a.size.height as i32 - font_h) / 2,
            ),
            self.font,
            mark.color,
            Alignment::Left,
        )?;
        Ok(tag_w + pad)
    }
}

impl Drawable for StatusLine<'_> {
    type Color = Rgb888;
    type Output = ();

    fn draw<D>(&self, target: &mut D) -> Result<(), D::Error>
    where
        D: DrawTarget<Color = Rgb888>,
    {
        let a = self.area;
        target.fill_solid(&a, self.style.background)?;
        let block_w = self.block_width.min(a.size.width);
        let block = Rectangle::new(a.top_left, Size::new(block_w, a.size.height));
        target.fill_solid(&block, self.style.block)?;
        let font_h = self.font.character_size.height as i32;
        let text_y = a.top_left.y + (a.size.height as i32 - font_h) / 2;
        let pad = 10u32;
        if !self.level.is_empty() {
            let text = fit_text(self.level, self.font, block_w.saturating_sub(2 * pad));
            label(
                target,
                &text,
                Point::new(a.top_left.x + block_w as i32 / 2, text_y),
                self.font,
                self.style.block_text,
                Alignment::Center,
            )?;
        }
        let x = a.top_left.x + (block_w + pad) as i32;
        let mark_w = self.draw_mark(target, pad)?;
        let room = a.size.width.saturating_sub(block_w + 2 * pad + mark_w);
        let (whole, color) = if self.messages.is_empty() {
            (self.quiet_text.to_owned(), self.style.quiet)
        } else {
            (
                join_fitting(self.messages, self.font, u32::MAX),
                self.style.message,
            )
        };
        // What does not fit steps down to the smaller font before anything
        // is cut.
        let font = match self.small_font {
            Some(small) if text_width(&whole, self.font) > room => small,
            _ => self.font,
        };
        let text = if self.messages.is_empty() {
            fit_text(&whole, font, room)
        } else {
            join_fitting(self.messages, font, room)
        };
        if !text.is_empty() {
            let y = a.top_left.y + (a.size.height as i32 - font.character_size.height as i32) / 2;
            label(
                target,
                &text,
                Point::new(x, y),
                font,
                color,
                Alignment::Left,
            )?;
        }
        Ok(())
    }
}

/// As many whole messages as fit `room` pixels, joined with " · ", then
/// " +N" for the ones left out; the first message is cut if even it does
/// not fit.
pub fn join_fitting(messages: &[String], font: Font, room: u32) -> String {
    const SEP: &str = " \u{b7} ";
    let more = |left: usize| {
        if left > 0 {
            format!(" +{left}")
        } else {
            String::new()
        }
    };
    for shown in (1..=messages.len()).rev() {
        let text = messages[..shown].join(SEP) + &more(messages.len() - shown);
        if text_width(&text, font) <= room {
            return text;
        }
    }
    let Some(first) = messages.first() else {
        return String::new();
    };
    let tail = more(messages.len() - 1);
    fit_text(first, font, room.saturating_sub(text_width(&tail, font))) + &tail
}

/// A block arrow pointing left (`-1`) or right (`+1`), filling `area`.
pub fn block_arrow<D>(
    target: &mut D,
    area: Rectangle,
    direction: i32,
    color: Rgb888,
) -> Result<(), D::Error>
where
    D: DrawTarget<Color = Rgb888>,
{
    let w = f64::from(area.size.width);
    let h = f64::from(area.size.height);
    let x0 = f64::from(area.top_left.x);
    let y0 = f64::from(area.top_left.y);
    let s = if direction < 0 { -1.0 } else { 1.0 };
    // Drawn pointing right in unit coordinates, mirrored for left.
    let unit = [
        (0.0, 0.32),
        (0.52, 0.32),
        (0.52, 0.0),
        (1.0, 0.5),
        (0.52, 1.0),
        (0.52, 0.68),
        (0.0, 0.68),
    ];
    let pts: Vec<Px> = unit
        .iter()
        .map(|&(u, v)| {
            let u = if s < 0.0 { 1.0 - u } else { u };
            Px::new(x0 + u * w, y0 + v * h)
        })
        .collect();
    fill_polygon(target, &pts, color)
}
