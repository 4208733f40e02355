//! PNG encoding of a [`Framebuffer`]: 8-bit RGB in the panel's physical
//! orientation (what the device scans out), fast compression. An 800x480
//! overlay encodes in well under a millisecond, noisy images take several,
//! so the daemon encodes on the dumper thread, never on
//! the render path.
//!
//! Files are written atomically: into a temporary file in the same
//! directory, synced, then renamed, so a reader never sees a truncated PNG;
//! a failed write removes the temporary file.

use crate::overlay::framebuffer::Framebuffer;
use std::path::{Path, PathBuf};

/// A PNG could not be made or written.
#[derive(Debug, thiserror::Error)]
pub enum PngError {
    #[error("cannot encode the PNG")]
    Encode(#[from] ::png::EncodingError),
    #[error("{path}: cannot write")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// The frame as PNG bytes.
pub fn encode(frame: &Framebuffer) -> Result<Vec<u8>, PngError> {
    let rgb = frame.to_rgb8();
    encode_rgb8(frame.width(), frame.height(), &rgb)
}

/// Packed 8-bit RGB rows as PNG bytes.
pub fn encode_rgb8(width: u32, height: u32, rgb: &[u8]) -> Result<Vec<u8>, PngError> {
    encode_rgb8_with_text(width, height, rgb, &[])
}

/// [`encode_rgb8`] with more text chunks, `(keyword, text)`, as iTXt (UTF-8).
pub fn encode_rgb8_with_text(
    width: u32,
    height: u32,
    rgb: &[u8],
    texts: &[(&str, &str)],
) -> Result<Vec<u8>, PngError> {
    let mut out = Vec::with_capacity(rgb.len() / 8);
    {
        let mut encoder = ::png::Encoder::new(&mut out, width, height);
        encoder.set_color(::png::ColorType::Rgb);
        encoder.set_depth(::png::BitDepth::Eight);
        // fdeflate's fast mode with adaptive filtering: a fixed Up or Sub
        // filter saves a third of the time but doubles the size here.
        encoder.set_compression(::png::Compression::Fast);
        // How the output rule knows a PNG as ours (files::outputs).
        encoder.add_text_chunk("Software".into(), crate::files::outputs::WRITTEN_BY.into())?;
        for (keyword, text) in texts {
            encoder.add_itxt_chunk((*keyword).to_owned(), (*text).to_owned())?;
        }
        let mut writer = encoder.write_header()?;
        writer.write_image_data(rgb)?;
        writer.finish()?;
    }
    Ok(out)
}

/// Writes `bytes` to `path` atomically (temporary file + rename; a device
/// in place), see [`crate::files::write_atomically`].
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), PngError> {
    crate::files::write_atomically(path, bytes).map_err(|e| PngError::Io {
        path: e.path,
        source: e.source,
    })
}

/// Encodes the frame and writes it atomically to `path`.
pub fn save(frame: &Framebuffer, path: &Path) -> Result<(), PngError> {
    write_atomically(path, &encode(frame)?)
}

/// An animated PNG (APNG) of equally sized packed RGB8 frames shown
/// `delay_num / delay_den` s each, looping forever. Browsers show it as an `<img>`.
pub fn encode_apng(
    width: u32,
    height: u32,
    frames: &[Vec<u8>],
    (delay_num, delay_den): (u16, u16),
) -> Result<Vec<u8>, PngError> {
    let mut out = Vec::new();
    {
        let mut encoder = ::png::Encoder::new(&mut out, width, height);
        encoder.set_color(::png::ColorType::Rgb);
        encoder.set_depth(::png::BitDepth::Eight);
        encoder.set_compression(::png::Compression::Fast);
        let count = u32::try_from(frames.len().max(1)).unwrap_or(u32::MAX);
        encoder.set_animated(count, 0)?;
        encoder.set_frame_delay(delay_num, delay_den.max(1))?;
        encoder.add_text_chunk("Software".into(), crate::files::outputs::WRITTEN_BY.into())?;
        let mut writer = encoder.write_header()?;
        for frame in frames {
            writer.write_image_data(frame)?;
        }
        writer.finish()?;
    }
    Ok(out)
}

/// Halves packed RGB8 by averaging 2x2 blocks (odd edges dropped).
pub fn half_size(width: u32, height: u32, rgb: &[u8]) -> (u32, u32, Vec<u8>) {
    let (w, h) = ((width / 2) as usize, (height / 2) as usize);
    let stride = width as usize * 3;
    let mut out = Vec::with_capacity(w * h * 3);
    for y in 0..h {
        for x in 0..w {
            for c in 0..3 {
                let at = |dx: usize, dy: usize| {
                    u16::from(rgb[(2 * y + dy) * stride + (2 * x + dx) * 3 + c])
                };
                out.push(((at(0, 0) + at(1, 0) + at(0, 1) + at(1, 1) + 2) / 4) as u8);
            }
        }
    }
    (w as u32, h as u32, out)
}
