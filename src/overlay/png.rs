//! PNG encoding of a [`Framebuffer`]: 8-bit RGB in the panel's physical
//! orientation (what the device scans out), fast compression. An 800x480
//! overlay encodes in well under a millisecond, noisy images take several
//! (NOTES section 4), so the daemon encodes on the dumper thread, never on
//! the render path.
//!
//! Files are written atomically: into a temporary file in the same
//! directory, synced, then renamed, so a reader never sees a truncated PNG.

use super::framebuffer::Framebuffer;
use std::io::Write;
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
    let mut out = Vec::with_capacity(rgb.len() / 8);
    {
        let mut encoder = ::png::Encoder::new(&mut out, width, height);
        encoder.set_color(::png::ColorType::Rgb);
        encoder.set_depth(::png::BitDepth::Eight);
        // fdeflate's fast mode with adaptive filtering: a fixed Up or Sub
        // filter saves a third of the time but doubles the size here.
        encoder.set_compression(::png::Compression::Fast);
        let mut writer = encoder.write_header()?;
        writer.write_image_data(rgb)?;
        writer.finish()?;
    }
    Ok(out)
}

/// Writes `bytes` to `path` atomically (temporary file + rename).
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), PngError> {
    let io = |source| PngError::Io {
        path: path.to_owned(),
        source,
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.tmp-{}", std::process::id()));
    let result = (|| {
        let mut file = std::fs::File::create(&tmp)?;
        file.write_all(bytes)?;
        file.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(io)
}

/// Encodes the frame and writes it atomically to `path`.
pub fn save(frame: &Framebuffer, path: &Path) -> Result<(), PngError> {
    write_atomically(path, &encode(frame)?)
}
