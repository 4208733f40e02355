//! Pixel formats and the framebuffer's byte layout: known colours give the
//! exact bytes a Linux framebuffer of that format holds (worked out by hand
//! from the channel offsets in linux/fb.h terms, little-endian words), rows
//! honour the stride, rotation maps to the right physical pixel, and the
//! fast fills give the same bytes as drawing pixel by pixel.

// Helpers outside #[test] functions are test code too: a panic is the report.
#![allow(clippy::unwrap_used)]

use embedded_graphics::Pixel;
use embedded_graphics::pixelcolor::Rgb888;
use embedded_graphics::prelude::*;
use embedded_graphics::primitives::Rectangle;
use trailer_advisor::overlay::pixel::ChannelBits;
use trailer_advisor::overlay::{Framebuffer, PixelFormat, Rotation};

fn bytes_of(format: PixelFormat, color: Rgb888) -> Vec<u8> {
    format.encode(color)[..format.bytes_per_pixel()].to_vec()
}

#[test]
fn known_colours_give_exact_bytes() {
    let red = Rgb888::new(255, 0, 0);
    let green = Rgb888::new(0, 255, 0);
    let blue = Rgb888::new(0, 0, 255);
    // 0x12 0x34 0x56: 565 fields r=0x12>>3=2, g=0x34>>2=13, b=0x56>>3=10,
    // word (2<<11)|(13<<5)|10 = 0x11AA.
    let odd = Rgb888::new(0x12, 0x34, 0x56);
    let cases: [(PixelFormat, Rgb888, &[u8]); 18] = [
        (PixelFormat::Rgb565, red, &[0x00, 0xF8]),
        (PixelFormat::Rgb565, green, &[0xE0, 0x07]),
        (PixelFormat::Rgb565, blue, &[0x1F, 0x00]),
        (PixelFormat::Rgb565, odd, &[0xAA, 0x11]),
        (PixelFormat::Bgr565, red, &[0x1F, 0x00]),
        (PixelFormat::Bgr565, blue, &[0x00, 0xF8]),
        // b=0x56>>3=10 in 15..11, g=13, r=0x12>>3=2: (10<<11)|(13<<5)|2 = 0x51A2.
        (PixelFormat::Bgr565, odd, &[0xA2, 0x51]),
        (PixelFormat::Xrgb8888, red, &[0x00, 0x00, 0xFF, 0xFF]),
        (PixelFormat::Xrgb8888, blue, &[0xFF, 0x00, 0x00, 0xFF]),
        (PixelFormat::Xrgb8888, odd, &[0x56, 0x34, 0x12, 0xFF]),
        (PixelFormat::Xbgr8888, red, &[0xFF, 0x00, 0x00, 0xFF]),
        (PixelFormat::Xbgr8888, odd, &[0x12, 0x34, 0x56, 0xFF]),
        (PixelFormat::Rgb888, red, &[0x00, 0x00, 0xFF]),
        (PixelFormat::Rgb888, green, &[0x00, 0xFF, 0x00]),
        (PixelFormat::Rgb888, odd, &[0x56, 0x34, 0x12]),
        (PixelFormat::Bgr888, red, &[0xFF, 0x00, 0x00]),
        (PixelFormat::Bgr888, blue, &[0x00, 0x00, 0xFF]),
        (PixelFormat::Bgr888, odd, &[0x12, 0x34, 0x56]),
    ];
    for (format, color, expected) in cases {
        assert_eq!(bytes_of(format, color), expected, "{format} {color:?}");
    }
}

#[test]
fn decoding_inverts_encoding_and_565_widens_by_replication() {
    for format in PixelFormat::ALL {
        for c in [Rgb888::WHITE, Rgb888::BLACK, Rgb888::new(255, 0, 0)] {
            assert_eq!(format.quantize(c), c, "{format} {c:?}");
        }
    }
    // 0x12 -> 5 bits 2 -> (2<<3)|(2>>2) = 0x10; 0x34 -> 6 bits 13 -> (13<<2)|(13>>4) = 0x34;
    // 0x56 -> 5 bits 10 -> (10<<3)|(10>>2) = 0x52.
    let odd = Rgb888::new(0x12, 0x34, 0x56);
    assert_eq!(
        PixelFormat::Rgb565.quantize(odd),
        Rgb888::new(0x10, 0x34, 0x52)
    );
    assert_eq!(
        PixelFormat::Bgr565.quantize(odd),
        Rgb888::new(0x10, 0x34, 0x52)
    );
    for format in [
        PixelFormat::Xrgb8888,
        PixelFormat::Rgb888,
        PixelFormat::Bgr888,
    ] {
        assert_eq!(format.quantize(odd), odd, "{format}");
    }
}

#[test]
fn formats_are_found_from_fbdev_bitfields() {
    let c = |offset, length| ChannelBits { offset, length };
    // What QEMU's vfb reports at 16, 24 and 32 bpp (fbset: rgba 5/0,6/5,5/11 ...).
    assert_eq!(
        PixelFormat::from_fb_mode(16, [c(0, 5), c(5, 6), c(11, 5)]),
        Some(PixelFormat::Bgr565)
    );
    assert_eq!(
        PixelFormat::from_fb_mode(24, [c(0, 8), c(8, 8), c(16, 8)]),
        Some(PixelFormat::Bgr888)
    );
    assert_eq!(
        PixelFormat::from_fb_mode(32, [c(0, 8), c(8, 8), c(16, 8)]),
        Some(PixelFormat::Xbgr8888)
    );
    assert_eq!(
        PixelFormat::from_fb_mode(16, [c(11, 5), c(5, 6), c(0, 5)]),
        Some(PixelFormat::Rgb565)
    );
    assert_eq!(
        PixelFormat::from_fb_mode(32, [c(16, 8), c(8, 8), c(0, 8)]),
        Some(PixelFormat::Xrgb8888)
    );
    // RGB555 and 8-bit palette modes are not ours.
    assert_eq!(
        PixelFormat::from_fb_mode(16, [c(10, 5), c(5, 5), c(0, 5)]),
        None
    );
    assert_eq!(PixelFormat::from_fb_mode(8, [c(0, 8); 3]), None);
    for f in PixelFormat::ALL {
        assert_eq!(f.name().parse::<PixelFormat>(), Ok(f));
    }
    assert!("rgb555".parse::<PixelFormat>().is_err());
}

#[test]
fn rows_honour_the_stride_and_padding_stays_untouched() {
    // 3 pixels of RGB565 = 6 bytes per row, in 16-byte lines.
    let mut fb = Framebuffer::with_stride(3, 2, 16, PixelFormat::Rgb565, Rotation::Deg0).unwrap();
    fb.clear(Rgb888::new(255, 0, 0)).unwrap();
    let mut row = vec![0x00, 0xF8, 0x00, 0xF8, 0x00, 0xF8];
    row.resize(16, 0);
    let expected: Vec<u8> = row.iter().chain(row.iter()).copied().collect();
    assert_eq!(fb.bytes(), expected.as_slice());

    // One pixel at (2, 1): bytes 16 + 2*2 = 20..22.
    fb.draw_iter([Pixel(Point::new(2, 1), Rgb888::new(0, 0, 255))])
        .unwrap();
    assert_eq!(&fb.bytes()[20..22], &[0x1F, 0x00]);
    assert_eq!(&fb.bytes()[22..32], &[0; 10]);
    // Out of bounds is ignored, not wrapped into the padding.
    fb.draw_iter([Pixel(Point::new(3, 0), Rgb888::WHITE)])
        .unwrap();
    assert_eq!(&fb.bytes()[6..16], &[0; 10]);

    assert!(Framebuffer::with_stride(3, 2, 5, PixelFormat::Rgb565, Rotation::Deg0).is_err());
}

#[test]
fn rotation_maps_logical_to_physical_pixels() {
    // Physical 3x2; at 90 and 270 degrees the drawing is 2 wide, 3 high.
    let cases = [
        (Rotation::Deg0, (3, 2), (0, 0)),
        (Rotation::Deg90, (2, 3), (2, 0)),
        (Rotation::Deg180, (3, 2), (2, 1)),
        (Rotation::Deg270, (2, 3), (0, 1)),
    ];
    for (rotation, logical, physical_of_origin) in cases {
        let mut fb = Framebuffer::new(3, 2, PixelFormat::Rgb888, rotation).unwrap();
        assert_eq!(fb.size(), Size::new(logical.0, logical.1), "{rotation:?}");
        fb.draw_iter([Pixel(Point::zero(), Rgb888::WHITE)]).unwrap();
        let (x, y) = physical_of_origin;
        assert_eq!(fb.physical_pixel(x, y), Some(Rgb888::WHITE), "{rotation:?}");
        let lit = (0..2)
            .flat_map(|y| (0..3).map(move |x| (x, y)))
            .filter(|&(x, y)| fb.physical_pixel(x, y) == Some(Rgb888::WHITE))
            .count();
        assert_eq!(lit, 1, "{rotation:?}");
    }
}

#[test]
fn fast_fills_match_pixel_by_pixel_drawing_in_every_format_and_rotation() {
    let colors = [
        Rgb888::new(10, 12, 16),
        Rgb888::new(0x12, 0x34, 0x56),
        Rgb888::new(7, 7, 7),
    ];
    // Partly outside, to exercise the clipping.
    let area = Rectangle::new(Point::new(-2, 3), Size::new(9, 4));
    for format in PixelFormat::ALL {
        for rotation in [
            Rotation::Deg0,
            Rotation::Deg90,
            Rotation::Deg180,
            Rotation::Deg270,
        ] {
            let blank = Framebuffer::with_stride(
                11,
                7,
                11 * format.bytes_per_pixel() + 4,
                format,
                rotation,
            )
            .unwrap();
            for color in colors {
                let mut fast = blank.clone();
                let mut slow = blank.clone();
                fast.fill_solid(&area, color).unwrap();
                slow.draw_iter(area.points().map(|p| Pixel(p, color)))
                    .unwrap();
                assert_eq!(
                    fast.bytes(),
                    slow.bytes(),
                    "fill_solid {format} {rotation:?}"
                );
            }
            let mut fast = blank.clone();
            let mut slow = blank.clone();
            let gradient = |i: usize| Rgb888::new(i as u8, (3 * i) as u8, (7 * i) as u8);
            fast.fill_contiguous(&area, (0..).map(gradient)).unwrap();
            slow.draw_iter(
                area.points()
                    .enumerate()
                    .map(|(i, p)| Pixel(p, gradient(i))),
            )
            .unwrap();
            assert_eq!(
                fast.bytes(),
                slow.bytes(),
                "fill_contiguous {format} {rotation:?}"
            );
        }
    }
}

#[test]
fn rgb8_export_is_physical_and_drops_the_padding() {
    let mut fb = Framebuffer::with_stride(2, 2, 12, PixelFormat::Xrgb8888, Rotation::Deg0).unwrap();
    fb.draw_iter([
        Pixel(Point::new(0, 0), Rgb888::new(1, 2, 3)),
        Pixel(Point::new(1, 1), Rgb888::new(4, 5, 6)),
    ])
    .unwrap();
    assert_eq!(fb.to_rgb8(), vec![1, 2, 3, 0, 0, 0, 0, 0, 0, 4, 5, 6]);
}
