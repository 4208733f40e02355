//! An in-memory framebuffer: the [`DrawTarget`] every frame is painted into,
//! holding the bytes exactly as the fbdev device holds them (pixel format,
//! stride, rotation), so presenting a frame is one `pwrite` and a PNG dump is
//! a copy of the same bytes.
//!
//! Drawing happens in *logical* coordinates (what the layout sees: 480x800 for
//! a 800x480 panel mounted at 90 degrees); the target maps them to the
//! *physical* rows of the device. Solid fills are row fills (`memset`-like:
//! embedded-graphics' default per-pixel clear is about 30x slower).

use super::pixel::PixelFormat;
use embedded_graphics::Pixel;
use embedded_graphics::pixelcolor::Rgb888;
use embedded_graphics::prelude::*;
use embedded_graphics::primitives::Rectangle;
use serde::Deserialize;
use std::convert::Infallible;

/// Clockwise rotation of the drawn image on the physical panel (as fbcon's
/// `rotate=1` is 90 degrees clockwise).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Deserialize)]
pub enum Rotation {
    #[default]
    Deg0,
    Deg90,
    Deg180,
    Deg270,
}

impl Rotation {
    pub fn from_degrees(deg: u32) -> Option<Self> {
        match deg {
            0 => Some(Self::Deg0),
            90 => Some(Self::Deg90),
            180 => Some(Self::Deg180),
            270 => Some(Self::Deg270),
            _ => None,
        }
    }

    pub fn degrees(self) -> u32 {
        match self {
            Self::Deg0 => 0,
            Self::Deg90 => 90,
            Self::Deg180 => 180,
            Self::Deg270 => 270,
        }
    }

    /// Whether logical width and height are the physical ones swapped.
    pub fn swaps_axes(self) -> bool {
        matches!(self, Self::Deg90 | Self::Deg270)
    }
}

/// Why a framebuffer could not be made.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FramebufferError {
    #[error("a {width}x{height} framebuffer is empty or too large")]
    BadSize { width: u32, height: u32 },
    #[error("stride {stride} bytes is less than a row of {width} {format} pixels ({row} bytes)")]
    StrideTooShort {
        stride: usize,
        width: u32,
        format: PixelFormat,
        row: usize,
    },
}

/// Largest side accepted; also keeps every coordinate well inside `i32`.
pub const MAX_SIDE_PX: u32 = 8192;

/// Pixels in the device's byte layout.
#[derive(Clone, PartialEq, Eq)]
pub struct Framebuffer {
    format: PixelFormat,
    rotation: Rotation,
    /// Physical size, as the device scans it out.
    width: u32,
    height: u32,
    /// Bytes from one physical row to the next (`fb_fix_screeninfo.line_length`).
    stride: usize,
    bytes: Vec<u8>,
}

impl std::fmt::Debug for Framebuffer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Framebuffer")
            .field("format", &self.format)
            .field("rotation", &self.rotation)
            .field("width", &self.width)
            .field("height", &self.height)
            .field("stride", &self.stride)
            .finish_non_exhaustive()
    }
}

impl Framebuffer {
    /// A black framebuffer with rows packed (stride = width x bytes per pixel).
    /// `width` and `height` are physical.
    pub fn new(
        width: u32,
        height: u32,
        format: PixelFormat,
        rotation: Rotation,
    ) -> Result<Self, FramebufferError> {
        Self::with_stride(
            width,
            height,
            width as usize * format.bytes_per_pixel(),
            format,
            rotation,
        )
    }

    /// A black framebuffer whose rows are `stride` bytes apart, as a device
    /// with padded lines has them. The padding is left zero and never drawn.
    pub fn with_stride(
        width: u32,
        height: u32,
        stride: usize,
        format: PixelFormat,
        rotation: Rotation,
    ) -> Result<Self, FramebufferError> {
        if width == 0 || height == 0 || width > MAX_SIDE_PX || height > MAX_SIDE_PX {
            return Err(FramebufferError::BadSize { width, height });
        }
        let row = width as usize * format.bytes_per_pixel();
        if stride < row || stride > 4 * MAX_SIDE_PX as usize * 4 {
            return Err(FramebufferError::StrideTooShort {
                stride,
                width,
                format,
                row,
            });
        }
        Ok(Self {
            format,
            rotation,
            width,
            height,
            stride,
            bytes: vec![0; stride * height as usize],
        })
    }

    pub fn format(&self) -> PixelFormat {
        self.format
    }
    pub fn rotation(&self) -> Rotation {
        self.rotation
    }
    /// Physical width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }
    /// Physical height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }
    pub fn stride(&self) -> usize {
        self.stride
    }
    /// The whole frame as the device holds it, padding included.
    pub fn bytes(&self) -> &[u8] {
        &self.bytes
    }

    /// The logical size drawing code sees.
    pub fn logical_size(&self) -> Size {
        if self.rotation.swaps_axes() {
            Size::new(self.height, self.width)
        } else {
            Size::new(self.width, self.height)
        }
    }

    /// The colour stored at a physical pixel.
    pub fn physical_pixel(&self, x: u32, y: u32) -> Option<Rgb888> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let bpp = self.format.bytes_per_pixel();
        let at = y as usize * self.stride + x as usize * bpp;
        self.bytes.get(at..at + bpp).map(|b| self.format.decode(b))
    }

    /// Packed 8-bit RGB rows in physical orientation (what the panel shows),
    /// for PNG encoding.
    pub fn to_rgb8(&self) -> Vec<u8> {
        let row = self.width as usize * self.format.bytes_per_pixel();
        let rgb_row = self.width as usize * 3;
        let mut out = vec![0u8; rgb_row * self.height as usize];
        for (line, rgb) in self
            .bytes
            .chunks_exact(self.stride)
            .zip(out.chunks_exact_mut(rgb_row))
        {
            self.format.row_to_rgb8(&line[..row], rgb);
        }
        out
    }

    /// Maps a logical point (already known to be inside) to its physical one.
    fn to_physical(&self, x: u32, y: u32) -> (u32, u32) {
        match self.rotation {
            Rotation::Deg0 => (x, y),
            Rotation::Deg90 => (self.width - 1 - y, x),
            Rotation::Deg180 => (self.width - 1 - x, self.height - 1 - y),
            Rotation::Deg270 => (y, self.height - 1 - x),
        }
    }

    /// The logical area clipped to the frame, as `(x, y, w, h)` in logical
    /// pixels; `None` when nothing is left.
    #[inline]
    fn clip(&self, area: &Rectangle) -> Option<(u32, u32, u32, u32)> {
        let size = self.logical_size();
        let [x0, y0, x1, y1] =
            clip_edges(area, [0, 0, i64::from(size.width), i64::from(size.height)])?;
        // Inside the frame, so non-negative and below MAX_SIDE_PX.
        Some((x0 as u32, y0 as u32, (x1 - x0) as u32, (y1 - y0) as u32))
    }

    /// Fills a physical rectangle with one colour, row by row.
    fn fill_physical(&mut self, x: u32, y: u32, w: u32, h: u32, color: Rgb888) {
        match self.format.bytes_per_pixel() {
            2 => self.fill_physical_n::<2>(x, y, w, h, color),
            3 => self.fill_physical_n::<3>(x, y, w, h, color),
            _ => self.fill_physical_n::<4>(x, y, w, h, color),
        }
    }

    /// With the pixel size a constant, every pixel copy below is a fixed-size
    /// store instead of a `memcpy` call (which dominated short polygon spans).
    fn fill_physical_n<const N: usize>(&mut self, x: u32, y: u32, w: u32, h: u32, color: Rgb888) {
        let pixel = self.encode_n::<N>(color);
        let len = w as usize * N;
        let first = y as usize * self.stride + x as usize * N;
        if h == 1 || len < 256 {
            for row in 0..h as usize {
                let start = first + row * self.stride;
                fill_pattern(&mut self.bytes[start..start + len], pixel);
            }
            return;
        }
        fill_pattern(&mut self.bytes[first..first + len], pixel);
        for row in 1..h as usize {
            let start = first + row * self.stride;
            self.bytes.copy_within(first..first + len, start);
        }
    }

    fn encode_n<const N: usize>(&self, color: Rgb888) -> [u8; N] {
        let encoded = self.format.encode(color);
        let mut pixel = [0u8; N];
        pixel.copy_from_slice(&encoded[..N]);
        pixel
    }

    fn put<const N: usize>(&mut self, x: u32, y: u32, pixel: [u8; N]) {
        let (px, py) = self.to_physical(x, y);
        let at = py as usize * self.stride + px as usize * N;
        if let Some(dst) = self.bytes.get_mut(at..at + N) {
            dst.copy_from_slice(&pixel);
        }
    }

    fn draw_pixels<const N: usize, I>(&mut self, pixels: I)
    where
        I: IntoIterator<Item = Pixel<Rgb888>>,
    {
        let size = self.logical_size();
        for Pixel(p, color) in pixels {
            if p.x >= 0 && p.y >= 0 && (p.x as u32) < size.width && (p.y as u32) < size.height {
                let pixel = self.encode_n::<N>(color);
                self.put(p.x as u32, p.y as u32, pixel);
            }
        }
    }

    fn fill_colors<const N: usize, I>(&mut self, area: &Rectangle, colors: I)
    where
        I: IntoIterator<Item = Rgb888>,
    {
        let Some((cx, cy, cw, ch)) = self.clip(area) else {
            return;
        };
        // The colours run over the whole (unclipped) area, row by row.
        let (ax, ay) = (area.top_left.x, area.top_left.y);
        let (x_end, y_end) = ((cx + cw) as i32, (cy + ch) as i32);
        let mut colors = colors.into_iter();
        for y in ay..ay + area.size.height as i32 {
            for x in ax..ax + area.size.width as i32 {
                let Some(color) = colors.next() else {
                    return;
                };
                if y >= cy as i32 && y < y_end && x >= cx as i32 && x < x_end {
                    let pixel = self.encode_n::<N>(color);
                    self.put(x as u32, y as u32, pixel);
                }
            }
        }
    }
}

/// Bytes in a fill block: whole pixels of every size, copied with a
/// constant-size copy the compiler turns into a few vector stores.
const BLOCK_PIXELS: usize = 32;

/// Fills `dst` (a whole number of pixels) with copies of `pixel`: a plain
/// `memset` when all its bytes are equal, else fixed-size stores, in blocks
/// for long rows.
/// `area` clipped to the box with edges `[left, top, right, bottom]`
/// (right and bottom exclusive), in `i64` so that no coordinate or size
/// overflows: the clipped edges, or `None` when nothing is left. Every fill
/// goes through it (thousands a frame), so it stays in integers
/// (`Rectangle::intersection` was most of a fill's cost).
#[inline]
pub(crate) fn clip_edges(
    area: &Rectangle,
    [left, top, right, bottom]: [i64; 4],
) -> Option<[i64; 4]> {
    let (x, y) = (i64::from(area.top_left.x), i64::from(area.top_left.y));
    let x0 = x.max(left);
    let y0 = y.max(top);
    let x1 = (x + i64::from(area.size.width)).min(right);
    let y1 = (y + i64::from(area.size.height)).min(bottom);
    (x1 > x0 && y1 > y0).then_some([x0, y0, x1, y1])
}

fn fill_pattern<const N: usize>(dst: &mut [u8], pixel: [u8; N]) {
    if pixel.iter().all(|&b| b == pixel[0]) {
        dst.fill(pixel[0]);
        return;
    }
    if dst.len() < BLOCK_PIXELS * N * 2 {
        for chunk in dst.chunks_exact_mut(N) {
            chunk.copy_from_slice(&pixel);
        }
        return;
    }
    let mut block = [[0u8; N]; BLOCK_PIXELS];
    block.fill(pixel);
    let block = block.as_flattened();
    let mut chunks = dst.chunks_exact_mut(block.len());
    for chunk in &mut chunks {
        chunk.copy_from_slice(block);
    }
    for chunk in chunks.into_remainder().chunks_exact_mut(N) {
        chunk.copy_from_slice(&pixel);
    }
}

impl OriginDimensions for Framebuffer {
    fn size(&self) -> Size {
        self.logical_size()
    }
}

impl DrawTarget for Framebuffer {
    type Color = Rgb888;
    type Error = Infallible;

    fn draw_iter<I>(&mut self, pixels: I) -> Result<(), Self::Error>
    where
        I: IntoIterator<Item = Pixel<Self::Color>>,
    {
        match self.format.bytes_per_pixel() {
            2 => self.draw_pixels::<2, _>(pixels),
            3 => self.draw_pixels::<3, _>(pixels),
            _ => self.draw_pixels::<4, _>(pixels),
        }
        Ok(())
    }

    fn fill_contiguous<I>(&mut self, area: &Rectangle, colors: I) -> Result<(), Self::Error>
    where
        I: IntoIterator<Item = Self::Color>,
    {
        match self.format.bytes_per_pixel() {
            2 => self.fill_colors::<2, _>(area, colors),
            3 => self.fill_colors::<3, _>(area, colors),
            _ => self.fill_colors::<4, _>(area, colors),
        }
        Ok(())
    }

    fn fill_solid(&mut self, area: &Rectangle, color: Self::Color) -> Result<(), Self::Error> {
        let Some((x, y, w, h)) = self.clip(area) else {
            return Ok(());
        };
        // A logical rectangle is a physical one in every rotation.
        let (px, py, pw, ph) = match self.rotation {
            Rotation::Deg0 => (x, y, w, h),
            Rotation::Deg90 => (self.width - y - h, x, h, w),
            Rotation::Deg180 => (self.width - x - w, self.height - y - h, w, h),
            Rotation::Deg270 => (y, self.height - x - w, h, w),
        };
        self.fill_physical(px, py, pw, ph, color);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fill_pattern_repeats_a_pixel_across_any_length() {
        for len in [3usize, 6, 9, 30, 3 * 64, 3 * 257] {
            let mut row = vec![0u8; len];
            fill_pattern(&mut row, [1, 2, 3]);
            assert!(row.chunks_exact(3).all(|c| c == [1, 2, 3]), "len {len}");
        }
    }

    #[test]
    fn rotated_fill_solid_matches_per_pixel_drawing() {
        for rotation in [
            Rotation::Deg0,
            Rotation::Deg90,
            Rotation::Deg180,
            Rotation::Deg270,
        ] {
            let mut fast = Framebuffer::new(7, 5, PixelFormat::Rgb888, rotation).unwrap();
            let mut slow = fast.clone();
            let area = Rectangle::new(Point::new(1, 2), Size::new(3, 2));
            fast.fill_solid(&area, Rgb888::new(9, 8, 7)).unwrap();
            slow.draw_iter(area.points().map(|p| Pixel(p, Rgb888::new(9, 8, 7))))
                .unwrap();
            assert_eq!(fast.bytes(), slow.bytes(), "{rotation:?}");
        }
    }
}
