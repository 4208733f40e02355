//! Redrawing only what changed. A live frame is first drawn into a
//! [`DisplayList`]: every fill the overlay makes, clipped to the frame, in
//! order, and no pixel. Each 16x16 tile of the frame gets a hash of the
//! fills that touch it; a tile whose hash is the last frame's shows the same
//! pixels (every pixel is filled afresh each frame, by the background or a
//! panel, so a tile's pixels follow from its fills alone), and only the
//! other tiles are painted and presented.
//!
//! Why: on a head unit (and far more in a VM) memory the loop has not
//! touched since its last wake-up is slow, and an 800x480 frame is 768 KB
//! written, then copied to the device. Drawing costs instructions; touching
//! the frame costs cache misses, which dominate a live frame (the
//! README's live budget). Reversing at walking pace changes a fraction of
//! the tiles from one frame to the next.

use super::framebuffer::{Framebuffer, Rotation, clip_edges};
use embedded_graphics::Pixel;
use embedded_graphics::pixelcolor::Rgb888;
use embedded_graphics::prelude::*;
use embedded_graphics::primitives::Rectangle;
use std::convert::Infallible;

/// Tile side, pixels.
pub const TILE_PX: u32 = 16;

/// One fill, inside the frame (whose sides are at most
/// [`super::framebuffer::MAX_SIDE_PX`], so `u16` holds them): 12 bytes, as
/// a frame has thousands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Fill {
    x: u16,
    y: u16,
    w: u16,
    h: u16,
    color: Rgb888,
}

impl Fill {
    fn wide(self) -> WideFill {
        WideFill {
            x: u32::from(self.x),
            y: u32::from(self.y),
            w: u32::from(self.w),
            h: u32::from(self.h),
            color: self.color,
        }
    }
}

/// A [`Fill`] in `u32`, for the arithmetic.
#[derive(Debug, Clone, Copy)]
struct WideFill {
    x: u32,
    y: u32,
    w: u32,
    h: u32,
    color: Rgb888,
}

/// The fills of one frame, in drawing order: a [`DrawTarget`] of the
/// frame's logical size that records instead of painting.
#[derive(Debug, Clone)]
pub struct DisplayList {
    size: Size,
    fills: Vec<Fill>,
}

impl DisplayList {
    /// A list for a frame of `size` (each side at most
    /// [`super::framebuffer::MAX_SIDE_PX`]; beyond it nothing is kept).
    pub fn new(size: Size) -> Self {
        let side = super::framebuffer::MAX_SIDE_PX;
        Self {
            size: Size::new(size.width.min(side), size.height.min(side)),
            fills: Vec::new(),
        }
    }

    /// Empties the list for the next frame, keeping its memory.
    pub fn clear(&mut self) {
        self.fills.clear();
    }

    pub fn len(&self) -> usize {
        self.fills.len()
    }

    pub fn is_empty(&self) -> bool {
        self.fills.is_empty()
    }

    fn push(&mut self, area: &Rectangle, color: Rgb888) {
        let frame = [
            0,
            0,
            i64::from(self.size.width),
            i64::from(self.size.height),
        ];
        if let Some([x0, y0, x1, y1]) = clip_edges(area, frame) {
            // Inside the frame: non-negative and below its size.
            self.fills.push(Fill {
                x: x0 as u16,
                y: y0 as u16,
                w: (x1 - x0) as u16,
                h: (y1 - y0) as u16,
                color,
            });
        }
    }
}

impl OriginDimensions for DisplayList {
    fn size(&self) -> Size {
        self.size
    }
}

impl DrawTarget for DisplayList {
    type Color = Rgb888;
    type Error = Infallible;

    fn draw_iter<I>(&mut self, pixels: I) -> Result<(), Self::Error>
    where
        I: IntoIterator<Item = Pixel<Self::Color>>,
    {
        // The overlay's primitives all fill; a pixel is a 1x1 fill.
        for Pixel(p, color) in pixels {
            self.push(&Rectangle::new(p, Size::new(1, 1)), color);
        }
        Ok(())
    }

    fn fill_solid(&mut self, area: &Rectangle, color: Self::Color) -> Result<(), Self::Error> {
        self.push(area, color);
        Ok(())
    }
}

/// Which tiles changed between frames, from their fills' hashes.
#[derive(Debug, Clone)]
pub struct Damage {
    size: Size,
    columns: u32,
    rows: u32,
    /// This frame's tile hashes and the last frame's (kept, not
    /// reallocated: they are touched every frame).
    hashes: Vec<u64>,
    previous: Vec<u64>,
    /// Whether `previous` holds a frame yet.
    primed: bool,
    /// How many fills the list [`Damage::update`] last saw had.
    fills_seen: usize,
    dirty: Vec<bool>,
    dirty_count: usize,
    /// Per tile row, the fills that touch it (indices into the list), so
    /// painting looks only at the rows with dirty tiles.
    by_row: Vec<Vec<u32>>,
}

/// FxHash's step: fast, and plenty for telling a tile's fills from the
/// last frame's (a stale tile would also be repainted by the next full
/// frame, see [`Damage::mark_all`]).
fn mix(hash: u64, word: u64) -> u64 {
    (hash.rotate_left(5) ^ word).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95)
}

impl Damage {
    pub fn new(size: Size) -> Self {
        let columns = size.width.div_ceil(TILE_PX);
        let rows = size.height.div_ceil(TILE_PX);
        let tiles = (columns * rows) as usize;
        Self {
            size,
            columns,
            rows,
            hashes: vec![0; tiles],
            previous: vec![0; tiles],
            primed: false,
            fills_seen: 0,
            dirty: vec![true; tiles],
            dirty_count: tiles,
            by_row: vec![Vec::new(); rows as usize],
        }
    }

    /// Hashes the tiles of `list` and marks the ones that differ from the
    /// last frame's (all of them on the first frame).
    pub fn update(&mut self, list: &DisplayList) -> usize {
        if list.size != self.size {
            // Another frame size: nothing of the last frame carries over.
            *self = Self::new(list.size);
        }
        self.fills_seen = list.fills.len();
        std::mem::swap(&mut self.hashes, &mut self.previous);
        let hashes = &mut self.hashes;
        hashes.fill(0x9E37_79B9_7F4A_7C15);
        self.by_row.iter_mut().for_each(Vec::clear);
        for (index, f) in list.fills.iter().enumerate() {
            let f = f.wide();
            let word = (u64::from(f.color.r()) << 16)
                | (u64::from(f.color.g()) << 8)
                | u64::from(f.color.b());
            let (c0, c1) = (f.x / TILE_PX, (f.x + f.w - 1) / TILE_PX);
            let (r0, r1) = (f.y / TILE_PX, (f.y + f.h - 1) / TILE_PX);
            for row in r0..=r1 {
                self.by_row[row as usize].push(index as u32);
                let (ty0, ty1) = (row * TILE_PX, row * TILE_PX + TILE_PX);
                let (y0, y1) = (f.y.max(ty0), (f.y + f.h).min(ty1));
                for column in c0..=c1 {
                    let (tx0, tx1) = (column * TILE_PX, column * TILE_PX + TILE_PX);
                    let (x0, x1) = (f.x.max(tx0), (f.x + f.w).min(tx1));
                    // The part inside this tile, relative to it: 0..=16, 5 bits each.
                    let shape = u64::from(x0 - tx0)
                        | u64::from(x1 - tx0) << 5
                        | u64::from(y0 - ty0) << 10
                        | u64::from(y1 - ty0) << 15;
                    let tile = (row * self.columns + column) as usize;
                    hashes[tile] = mix(hashes[tile], shape << 24 | word);
                }
            }
        }
        self.dirty_count = 0;
        for ((dirty, new), old) in self.dirty.iter_mut().zip(&self.hashes).zip(&self.previous) {
            *dirty = !self.primed || new != old;
            self.dirty_count += usize::from(*dirty);
        }
        self.primed = true;
        self.dirty_count
    }

    /// Marks every tile for painting (a frame presented whole).
    pub fn mark_all(&mut self) {
        self.dirty.fill(true);
        self.dirty_count = self.dirty.len();
    }

    /// Tiles to paint.
    pub fn dirty_count(&self) -> usize {
        self.dirty_count
    }

    pub fn tile_count(&self) -> usize {
        self.dirty.len()
    }

    /// Paints the fills of `list` into `frame`, inside the dirty tiles only
    /// (the list [`Damage::update`] was last given; any other list is
    /// painted whole).
    pub fn paint(&self, list: &DisplayList, frame: &mut Framebuffer) {
        let rect = |x: u32, y: u32, w: u32, h: u32| {
            Rectangle::new(Point::new(x as i32, y as i32), Size::new(w, h))
        };
        let same_list = list.size == self.size && list.fills.len() == self.fills_seen;
        if !same_list || self.dirty_count == self.dirty.len() {
            for f in &list.fills {
                let f = f.wide();
                let Ok(()) = frame.fill_solid(&rect(f.x, f.y, f.w, f.h), f.color);
            }
            return;
        }
        for (row, fills) in self.by_row.iter().enumerate() {
            let line = row * self.columns as usize;
            let dirty = &self.dirty[line..line + self.columns as usize];
            if !dirty.contains(&true) {
                continue;
            }
            let (ty0, ty1) = (row as u32 * TILE_PX, row as u32 * TILE_PX + TILE_PX);
            for &index in fills {
                let f = list.fills[index as usize].wide();
                let (y0, y1) = (f.y.max(ty0), (f.y + f.h).min(ty1));
                // Runs of dirty tiles under the fill, one fill each.
                let (c0, c1) = (
                    (f.x / TILE_PX) as usize,
                    ((f.x + f.w - 1) / TILE_PX) as usize,
                );
                let mut column = c0;
                while column <= c1 {
                    if !dirty[column] {
                        column += 1;
                        continue;
                    }
                    let start = column;
                    while column <= c1 && dirty[column] {
                        column += 1;
                    }
                    let x0 = f.x.max(start as u32 * TILE_PX);
                    let x1 = (f.x + f.w).min(column as u32 * TILE_PX);
                    let Ok(()) = frame.fill_solid(&rect(x0, y0, x1 - x0, y1 - y0), f.color);
                }
            }
        }
    }

    /// The physical rows holding dirty tiles, as `start..end` ranges in
    /// order, merged: what to present to a device. `rotation` and the
    /// physical height are the frame's.
    pub fn physical_rows(&self, rotation: Rotation) -> Vec<std::ops::Range<u32>> {
        let (w, h) = (self.size.width, self.size.height);
        let physical_height = if rotation.swaps_axes() { w } else { h };
        let mut marked = vec![false; physical_height as usize];
        for row in 0..self.rows {
            for column in 0..self.columns {
                if !self.dirty[(row * self.columns + column) as usize] {
                    continue;
                }
                let (x0, x1) = (column * TILE_PX, ((column + 1) * TILE_PX).min(w));
                let (y0, y1) = (row * TILE_PX, ((row + 1) * TILE_PX).min(h));
                // The tile's physical rows, as `Framebuffer` maps them.
                let (p0, p1) = match rotation {
                    Rotation::Deg0 => (y0, y1),
                    Rotation::Deg90 => (x0, x1),
                    Rotation::Deg180 => (h - y1, h - y0),
                    Rotation::Deg270 => (w - x1, w - x0),
                };
                marked[p0 as usize..p1 as usize].fill(true);
            }
        }
        let mut ranges: Vec<std::ops::Range<u32>> = Vec::new();
        for (y, &m) in marked.iter().enumerate() {
            let y = y as u32;
            match ranges.last_mut() {
                Some(r) if m && r.end == y => r.end = y + 1,
                _ if m => ranges.push(y..y + 1),
                _ => {}
            }
        }
        ranges
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::overlay::PixelFormat;

    fn fills(list: &mut DisplayList, rects: &[(i32, i32, u32, u32, Rgb888)]) {
        list.clear();
        for &(x, y, w, h, c) in rects {
            let Ok(()) = list.fill_solid(&Rectangle::new(Point::new(x, y), Size::new(w, h)), c);
        }
    }

    #[test]
    fn only_tiles_whose_fills_changed_are_dirty() {
        let size = Size::new(64, 48); // 4 x 3 tiles
        let mut list = DisplayList::new(size);
        let mut damage = Damage::new(size);
        let bg = Rgb888::new(1, 2, 3);
        fills(
            &mut list,
            &[(0, 0, 64, 48, bg), (20, 20, 5, 1, Rgb888::RED)],
        );
        assert_eq!(damage.update(&list), 12, "the first frame is all new");
        fills(
            &mut list,
            &[(0, 0, 64, 48, bg), (20, 20, 5, 1, Rgb888::RED)],
        );
        assert_eq!(damage.update(&list), 0);
        // The span moves one pixel within tile (1, 1): that tile only.
        fills(
            &mut list,
            &[(0, 0, 64, 48, bg), (21, 20, 5, 1, Rgb888::RED)],
        );
        assert_eq!(damage.update(&list), 1);
        // Across the tile edge at x = 32: tiles (1, 1) and (2, 1).
        fills(
            &mut list,
            &[(0, 0, 64, 48, bg), (30, 20, 5, 1, Rgb888::RED)],
        );
        assert_eq!(damage.update(&list), 2);
        // Same shape, another colour.
        fills(
            &mut list,
            &[(0, 0, 64, 48, bg), (30, 20, 5, 1, Rgb888::BLUE)],
        );
        assert_eq!(damage.update(&list), 2);
        // The same fills in another order paint other pixels where they
        // overlap: dirty.
        fills(
            &mut list,
            &[
                (0, 0, 64, 48, bg),
                (30, 20, 5, 1, Rgb888::BLUE),
                (30, 20, 1, 1, Rgb888::RED),
            ],
        );
        damage.update(&list);
        fills(
            &mut list,
            &[
                (0, 0, 64, 48, bg),
                (30, 20, 1, 1, Rgb888::RED),
                (30, 20, 5, 1, Rgb888::BLUE),
            ],
        );
        assert_eq!(damage.update(&list), 1);
    }

    #[test]
    fn painting_dirty_tiles_gives_the_whole_frame_in_every_rotation() {
        for rotation in [
            Rotation::Deg0,
            Rotation::Deg90,
            Rotation::Deg180,
            Rotation::Deg270,
        ] {
            let mut frame = Framebuffer::new(50, 40, PixelFormat::Rgb565, rotation).unwrap();
            let size = frame.size();
            let mut list = DisplayList::new(size);
            let mut damage = Damage::new(size);
            let bg = Rgb888::new(10, 20, 30);
            let mut whole = frame.clone();
            for step in 0..12i32 {
                let s = step;
                let rects = [
                    (0, 0, size.width, size.height, bg),
                    (3 * s - 5, 7, 9, 3, Rgb888::RED),
                    (s, 2 * s, 1, 20, Rgb888::GREEN),
                    (30, 30, 6, 6, Rgb888::new(0, 0, (step % 3) as u8 * 100)),
                ];
                fills(&mut list, &rects);
                damage.update(&list);
                let before = frame.clone();
                damage.paint(&list, &mut frame);
                for &(x, y, w, h, c) in &rects {
                    let Ok(()) =
                        whole.fill_solid(&Rectangle::new(Point::new(x, y), Size::new(w, h)), c);
                }
                assert!(frame == whole, "{rotation:?} step {step}");
                // The rows to present hold every row that changed.
                let rows = damage.physical_rows(rotation);
                assert!(rows.windows(2).all(|r| r[0].end < r[1].start));
                let stride = frame.stride();
                for y in 0..frame.height() {
                    let line = y as usize * stride..(y as usize + 1) * stride;
                    if before.bytes()[line.clone()] != frame.bytes()[line] {
                        assert!(
                            rows.iter().any(|r| r.contains(&y)),
                            "{rotation:?} step {step}: row {y} changed, not presented"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn a_list_other_than_the_one_seen_is_painted_whole() {
        let size = Size::new(64, 48);
        let mut frame = Framebuffer::new(64, 48, PixelFormat::Rgb565, Rotation::Deg0).unwrap();
        let mut damage = Damage::new(size);
        let mut list = DisplayList::new(size);
        fills(&mut list, &[(0, 0, 64, 48, Rgb888::BLACK)]);
        damage.update(&list);
        damage.update(&list);
        assert_eq!(damage.dirty_count(), 0);
        // Not the list `update` saw (one fill more): painted whole, not
        // indexed by the old list's rows.
        fills(
            &mut list,
            &[(0, 0, 64, 48, Rgb888::BLACK), (40, 30, 3, 3, Rgb888::WHITE)],
        );
        damage.paint(&list, &mut frame);
        let mut whole = Framebuffer::new(64, 48, PixelFormat::Rgb565, Rotation::Deg0).unwrap();
        let Ok(()) = whole.fill_solid(
            &Rectangle::new(Point::new(40, 30), Size::new(3, 3)),
            Rgb888::WHITE,
        );
        assert!(frame == whole);
        // A list of another size: the tracker starts afresh at that size.
        let mut large = DisplayList::new(Size::new(100, 100));
        fills(&mut large, &[(90, 90, 10, 10, Rgb888::RED)]);
        assert_eq!(damage.update(&large), 49);
        assert_eq!(damage.tile_count(), 49);
    }

    #[test]
    fn rows_to_present_follow_the_rotation() {
        let size = Size::new(64, 32); // logical
        let mut damage = Damage::new(size);
        let mut list = DisplayList::new(size);
        fills(&mut list, &[(0, 0, 64, 32, Rgb888::BLACK)]);
        damage.update(&list);
        // One pixel changes at logical (40, 5): tile (2, 0).
        fills(
            &mut list,
            &[(0, 0, 64, 32, Rgb888::BLACK), (40, 5, 1, 1, Rgb888::WHITE)],
        );
        assert_eq!(damage.update(&list), 1);
        assert_eq!(damage.physical_rows(Rotation::Deg0), vec![0..16]);
        assert_eq!(damage.physical_rows(Rotation::Deg180), vec![16..32]);
        // Portrait panels: logical x runs down (90) or up (270) the device.
        assert_eq!(damage.physical_rows(Rotation::Deg90), vec![32..48]);
        assert_eq!(damage.physical_rows(Rotation::Deg270), vec![16..32]);
    }
}
