//! Pixel formats of Linux framebuffers, and the conversion from the overlay's
//! drawing colour ([`Rgb888`]) to the bytes the device holds.
//!
//! Names follow the DRM fourcc convention, as fbdev describes them with
//! `bits_per_pixel` and the red/green/blue bit offsets in
//! `fb_var_screeninfo`: the pixel is one little-endian word whose most
//! significant channel is named first. So `xrgb8888` (red at bit 16) is stored
//! as the bytes B, G, R, X, and `rgb888` (24 bits, red at bit 16) as B, G, R.
//! The `bgr` variants have red at bit 0; QEMU's `vfb` offers only those.

use embedded_graphics::pixelcolor::Rgb888;
use embedded_graphics::prelude::RgbColor;
use serde::Deserialize;

/// A framebuffer pixel layout the overlay can drive.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PixelFormat {
    /// 16 bits: red 15..11, green 10..5, blue 4..0.
    Rgb565,
    /// 16 bits: blue 15..11, green 10..5, red 4..0 (`vfb` at 16 bpp).
    Bgr565,
    /// 32 bits: X 31..24, red 23..16, green 15..8, blue 7..0. X is written 0xFF
    /// so a device that reads it as alpha shows the frame opaque.
    Xrgb8888,
    /// 32 bits with red at bit 0 (`vfb` at 32 bpp).
    Xbgr8888,
    /// 24 bits: red 23..16, green 15..8, blue 7..0, stored B, G, R.
    Rgb888,
    /// 24 bits with red at bit 0, stored R, G, B (`vfb` at 24 bpp).
    Bgr888,
}

/// One channel as `fb_var_screeninfo` gives it: bit offset and length.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChannelBits {
    pub offset: u32,
    pub length: u32,
}

impl PixelFormat {
    pub const ALL: [PixelFormat; 6] = [
        Self::Rgb565,
        Self::Bgr565,
        Self::Xrgb8888,
        Self::Xbgr8888,
        Self::Rgb888,
        Self::Bgr888,
    ];

    /// The name used in the configuration and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Rgb565 => "rgb565",
            Self::Bgr565 => "bgr565",
            Self::Xrgb8888 => "xrgb8888",
            Self::Xbgr8888 => "xbgr8888",
            Self::Rgb888 => "rgb888",
            Self::Bgr888 => "bgr888",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|f| f.name() == name)
    }

    pub fn bytes_per_pixel(self) -> usize {
        match self {
            Self::Rgb565 | Self::Bgr565 => 2,
            Self::Rgb888 | Self::Bgr888 => 3,
            Self::Xrgb8888 | Self::Xbgr8888 => 4,
        }
    }

    pub fn bits_per_pixel(self) -> u32 {
        8 * self.bytes_per_pixel() as u32
    }

    /// Red, green and blue bit fields, as `fb_var_screeninfo` describes them.
    pub fn channels(self) -> [ChannelBits; 3] {
        let c = |offset, length| ChannelBits { offset, length };
        match self {
            Self::Rgb565 => [c(11, 5), c(5, 6), c(0, 5)],
            Self::Bgr565 => [c(0, 5), c(5, 6), c(11, 5)],
            Self::Xrgb8888 | Self::Rgb888 => [c(16, 8), c(8, 8), c(0, 8)],
            Self::Xbgr8888 | Self::Bgr888 => [c(0, 8), c(8, 8), c(16, 8)],
        }
    }

    /// The format a framebuffer mode describes, if it is one of ours.
    pub fn from_fb_mode(bits_per_pixel: u32, rgb: [ChannelBits; 3]) -> Option<Self> {
        Self::ALL
            .into_iter()
            .find(|f| f.bits_per_pixel() == bits_per_pixel && f.channels() == rgb)
    }

    /// The bytes of one pixel, in memory order; only the first
    /// [`bytes_per_pixel`](Self::bytes_per_pixel) are meaningful.
    pub fn encode(self, color: Rgb888) -> [u8; 4] {
        let (r, g, b) = (color.r(), color.g(), color.b());
        match self {
            Self::Rgb565 => pack565(r, g, b),
            Self::Bgr565 => pack565(b, g, r),
            Self::Xrgb8888 => [b, g, r, 0xFF],
            Self::Xbgr8888 => [r, g, b, 0xFF],
            Self::Rgb888 => [b, g, r, 0],
            Self::Bgr888 => [r, g, b, 0],
        }
    }

    /// The colour one stored pixel shows; 5- and 6-bit channels are widened
    /// by bit replication, so white stays 255.
    pub fn decode(self, bytes: &[u8]) -> Rgb888 {
        let byte = |i: usize| bytes.get(i).copied().unwrap_or(0);
        match self {
            Self::Rgb565 => {
                let [r, g, b] = unpack565(byte(0), byte(1));
                Rgb888::new(r, g, b)
            }
            Self::Bgr565 => {
                let [b, g, r] = unpack565(byte(0), byte(1));
                Rgb888::new(r, g, b)
            }
            Self::Xrgb8888 | Self::Rgb888 => Rgb888::new(byte(2), byte(1), byte(0)),
            Self::Xbgr8888 | Self::Bgr888 => Rgb888::new(byte(0), byte(1), byte(2)),
        }
    }

    /// Converts one row of stored pixels to packed 8-bit RGB (`rgb` is three
    /// bytes per pixel of `stored`). One loop per format, so the PNG path
    /// does not branch per pixel.
    pub fn row_to_rgb8(self, stored: &[u8], rgb: &mut [u8]) {
        fn each<const N: usize>(stored: &[u8], rgb: &mut [u8], f: impl Fn(&[u8]) -> [u8; 3]) {
            for (px, out) in stored.chunks_exact(N).zip(rgb.chunks_exact_mut(3)) {
                let [r, g, b] = f(px);
                out[0] = r;
                out[1] = g;
                out[2] = b;
            }
        }
        match self {
            Self::Rgb565 => each::<2>(stored, rgb, |p| unpack565(p[0], p[1])),
            Self::Bgr565 => each::<2>(stored, rgb, |p| {
                let [b, g, r] = unpack565(p[0], p[1]);
                [r, g, b]
            }),
            Self::Xrgb8888 => each::<4>(stored, rgb, |p| [p[2], p[1], p[0]]),
            Self::Xbgr8888 => each::<4>(stored, rgb, |p| [p[0], p[1], p[2]]),
            Self::Rgb888 => each::<3>(stored, rgb, |p| [p[2], p[1], p[0]]),
            Self::Bgr888 => each::<3>(stored, rgb, |p| [p[0], p[1], p[2]]),
        }
    }

    /// The colour after a round trip through this format: what a reviewer of
    /// the device would see.
    pub fn quantize(self, color: Rgb888) -> Rgb888 {
        self.decode(&self.encode(color))
    }
}

impl std::fmt::Display for PixelFormat {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for PixelFormat {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::from_name(s).ok_or_else(|| {
            let names: Vec<_> = Self::ALL.iter().map(|f| f.name()).collect();
            format!(
                "unknown pixel format {s:?}: expected one of {}",
                names.join(", ")
            )
        })
    }
}

/// `hi` into bits 15..11, `g` into 10..5, `lo` into 4..0, little-endian.
fn pack565(hi: u8, g: u8, lo: u8) -> [u8; 4] {
    let v = (u16::from(hi >> 3) << 11) | (u16::from(g >> 2) << 5) | u16::from(lo >> 3);
    let [a, b] = v.to_le_bytes();
    [a, b, 0, 0]
}

/// The three fields of a little-endian 5-6-5 word, widened to 8 bits, high
/// field first.
fn unpack565(b0: u8, b1: u8) -> [u8; 3] {
    let v = u16::from_le_bytes([b0, b1]);
    let hi = ((v >> 11) & 0x1F) as u8;
    let g = ((v >> 5) & 0x3F) as u8;
    let lo = (v & 0x1F) as u8;
    [
        (hi << 3) | (hi >> 2),
        (g << 2) | (g >> 4),
        (lo << 3) | (lo >> 2),
    ]
}
