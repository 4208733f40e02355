//! The overlay's bitmap fonts (ProFont, Latin-1, so the degree sign and the
//! middle dot are real glyphs) and the text drawn with them.
//!
//! embedded-graphics draws a glyph pixel by pixel through its whole cell,
//! set or not; that was a quarter of a live frame. Here each glyph is read
//! once from the font's image into runs of set pixels, and text is drawn
//! as one `fill_solid` row per run: the same pixels (a test compares every
//! glyph of every font with embedded-graphics' own `Text`), a few times
//! faster.

use embedded_graphics::image::GetPixel;
use embedded_graphics::mono_font::MonoFont;
use embedded_graphics::pixelcolor::{BinaryColor, Rgb888};
use embedded_graphics::prelude::*;
use embedded_graphics::primitives::Rectangle;
use embedded_graphics::text::Alignment;
use std::sync::OnceLock;

/// A font the overlay draws with. It dereferences to its [`MonoFont`] for
/// the metrics (`character_size`, `character_spacing`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Font {
    ProFont7,
    ProFont10,
    ProFont12,
    ProFont14,
    ProFont18,
    ProFont24,
}

const FONTS: usize = 6;

impl Font {
    pub fn mono(self) -> &'static MonoFont<'static> {
        match self {
            Self::ProFont7 => &profont::PROFONT_7_POINT,
            Self::ProFont10 => &profont::PROFONT_10_POINT,
            Self::ProFont12 => &profont::PROFONT_12_POINT,
            Self::ProFont14 => &profont::PROFONT_14_POINT,
            Self::ProFont18 => &profont::PROFONT_18_POINT,
            Self::ProFont24 => &profont::PROFONT_24_POINT,
        }
    }

    /// The glyphs' runs, read from the font image on first use.
    fn runs(self) -> &'static GlyphRuns {
        static RUNS: [OnceLock<GlyphRuns>; FONTS] = [const { OnceLock::new() }; FONTS];
        RUNS[self as usize].get_or_init(|| GlyphRuns::of(self.mono()))
    }

    /// Pixels from one character's left edge to the next one's.
    pub fn advance(self) -> u32 {
        let m = self.mono();
        m.character_size.width + m.character_spacing
    }
}

impl std::ops::Deref for Font {
    type Target = MonoFont<'static>;

    fn deref(&self) -> &Self::Target {
        self.mono()
    }
}

/// A horizontal run of set pixels in a glyph cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Run {
    dx: u16,
    dy: u16,
    len: u16,
}

/// Every glyph of a font as runs: glyph `i`'s are
/// `runs[starts[i]..starts[i + 1]]`.
#[derive(Debug)]
struct GlyphRuns {
    runs: Vec<Run>,
    starts: Vec<usize>,
}

impl GlyphRuns {
    /// Reads the glyphs as embedded-graphics lays them out in the font
    /// image: cells of `character_size`, row by row.
    fn of(font: &MonoFont<'_>) -> Self {
        let cell = font.character_size;
        let image = font.image.size();
        let (per_row, rows) = if cell.width == 0 || cell.height == 0 {
            (0, 0)
        } else {
            (image.width / cell.width, image.height / cell.height)
        };
        let on = |x: u32, y: u32| {
            font.image.pixel(Point::new(x as i32, y as i32)) == Some(BinaryColor::On)
        };
        let mut runs = Vec::new();
        let mut starts = vec![0];
        for glyph in 0..per_row * rows {
            let gx = (glyph % per_row) * cell.width;
            let gy = (glyph / per_row) * cell.height;
            for dy in 0..cell.height {
                let mut dx = 0;
                while dx < cell.width {
                    if on(gx + dx, gy + dy) {
                        let start = dx;
                        while dx < cell.width && on(gx + dx, gy + dy) {
                            dx += 1;
                        }
                        runs.push(Run {
                            dx: start as u16,
                            dy: dy as u16,
                            len: (dx - start) as u16,
                        });
                    } else {
                        dx += 1;
                    }
                }
            }
            starts.push(runs.len());
        }
        Self { runs, starts }
    }

    /// The runs of glyph `index`; none for an index past the image (as
    /// embedded-graphics draws nothing there either).
    fn glyph(&self, index: usize) -> &[Run] {
        match (self.starts.get(index), self.starts.get(index + 1)) {
            (Some(&a), Some(&b)) => &self.runs[a..b],
            _ => &[],
        }
    }
}

/// Draws `text` in `font` and `color`, its top at `anchor.y`, aligned about
/// `anchor.x`, with a transparent background: the pixels of
/// embedded-graphics' `Text` with `Baseline::Top` and `alignment` (lines
/// split at `\n`, one cell height apart).
pub fn draw_text<D>(
    target: &mut D,
    text: &str,
    anchor: Point,
    font: Font,
    color: Rgb888,
    alignment: Alignment,
) -> Result<(), D::Error>
where
    D: DrawTarget<Color = Rgb888>,
{
    let mono = font.mono();
    let runs = font.runs();
    let advance = font.advance() as i32;
    let cell = mono.character_size;
    let area = target.bounding_box();
    let mut top = anchor.y;
    for line in text.split('\n') {
        // As embedded-graphics measures a line: no spacing after the last
        // character, and a `\r` before the `\n` counted, though not drawn.
        let n = line.chars().count() as i32;
        let width = (n * advance - mono.character_spacing as i32).max(0);
        let line = line.strip_suffix('\r').unwrap_or(line);
        let mut left = match alignment {
            Alignment::Left => anchor.x,
            Alignment::Right => anchor.x - (width - 1),
            Alignment::Center => anchor.x - (width - 1) / 2,
        };
        let line_box = Rectangle::new(Point::new(left, top), Size::new(width as u32, cell.height));
        if !line_box.intersection(&area).is_zero_sized() {
            for c in line.chars() {
                for run in runs.glyph(mono.glyph_mapping.index(c)) {
                    target.fill_solid(
                        &Rectangle::new(
                            Point::new(left + i32::from(run.dx), top + i32::from(run.dy)),
                            Size::new(u32::from(run.len), 1),
                        ),
                        color,
                    )?;
                }
                left += advance;
            }
        }
        top += cell.height as i32;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::overlay::{Framebuffer, PixelFormat, Rotation};
    use embedded_graphics::mono_font::MonoTextStyle;
    use embedded_graphics::text::{Baseline, Text, TextStyleBuilder};

    const ALL: [Font; FONTS] = [
        Font::ProFont7,
        Font::ProFont10,
        Font::ProFont12,
        Font::ProFont14,
        Font::ProFont18,
        Font::ProFont24,
    ];

    /// Every printable Latin-1 character, in lines short enough to fit.
    fn specimen() -> Vec<String> {
        let chars: Vec<char> = (0x20u32..0x7F)
            .chain(0xA0..=0xFF)
            .filter_map(char::from_u32)
            .chain(['\u{b0}', '\u{b7}', '\u{2192}', '?'])
            .collect();
        chars.chunks(24).map(|c| c.iter().collect()).collect()
    }

    #[test]
    fn text_has_embedded_graphics_pixels_in_every_font_and_alignment() {
        for font in ALL {
            for alignment in [Alignment::Left, Alignment::Center, Alignment::Right] {
                let mut ours =
                    Framebuffer::new(640, 64, PixelFormat::Rgb888, Rotation::Deg0).unwrap();
                let mut theirs = ours.clone();
                for (i, line) in specimen().iter().enumerate() {
                    // Partly off the frame at both sides and the bottom too.
                    let anchor = Point::new(320 + 7 * i as i32 - 40, 3 + 5 * i as i32);
                    ours.clear(Rgb888::BLACK).unwrap();
                    theirs.clear(Rgb888::BLACK).unwrap();
                    draw_text(&mut ours, line, anchor, font, Rgb888::WHITE, alignment).unwrap();
                    let style = TextStyleBuilder::new()
                        .alignment(alignment)
                        .baseline(Baseline::Top)
                        .build();
                    Text::with_text_style(
                        line,
                        anchor,
                        MonoTextStyle::new(font.mono(), Rgb888::WHITE),
                        style,
                    )
                    .draw(&mut theirs)
                    .unwrap();
                    assert!(
                        ours.bytes().iter().any(|&b| b != 0),
                        "{font:?}: nothing drawn"
                    );
                    assert!(
                        ours == theirs,
                        "{font:?} {alignment:?}: {line:?} differs from embedded-graphics"
                    );
                }
            }
        }
    }

    #[test]
    fn two_lines_are_one_cell_apart_as_in_embedded_graphics() {
        let font = Font::ProFont12;
        let mut ours = Framebuffer::new(200, 80, PixelFormat::Rgb888, Rotation::Deg0).unwrap();
        let mut theirs = ours.clone();
        let anchor = Point::new(100, 5);
        draw_text(
            &mut ours,
            "AB\r\nc",
            anchor,
            font,
            Rgb888::RED,
            Alignment::Center,
        )
        .unwrap();
        let style = TextStyleBuilder::new()
            .alignment(Alignment::Center)
            .baseline(Baseline::Top)
            .build();
        Text::with_text_style(
            "AB\r\nc",
            anchor,
            MonoTextStyle::new(font.mono(), Rgb888::RED),
            style,
        )
        .draw(&mut theirs)
        .unwrap();
        assert!(ours == theirs);
    }
}
