//! The Linux fbdev sink: whole frames written to `/dev/fbN`.
//!
//! [`FbSink::open`] reads the mode with `FBIOGET_VSCREENINFO` and
//! `FBIOGET_FSCREENINFO`, and, when `[display]` asks for a different
//! resolution or pixel format and allows it (`set_mode`), sets one with
//! `FBIOPUT_VSCREENINFO` and reads it back: the driver has the last word on
//! the channel order (QEMU's `vfb` starts at 640x480x8 and only offers red
//! at bit 0, so `rgb565` becomes `bgr565`). The sink then drives the format
//! and line length the device reports, and refuses, naming device and mode,
//! what it cannot drive (palette modes, unknown channel layouts, a
//! resolution other than the configured one).
//!
//! Frames are drawn into a [`Framebuffer`] made by [`FbSink::framebuffer`]
//! (same format, stride and rotation) and written with one `pwrite` per
//! frame at the visible page's offset; the device is never read or mapped.

use crate::config::display::DisplayConfig;
use crate::overlay::framebuffer::{Framebuffer, FramebufferError};
use crate::overlay::pixel::{ChannelBits, PixelFormat};
use std::fs::{File, OpenOptions};
use std::os::fd::AsRawFd;
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};

// linux/fb.h
const FBIOGET_VSCREENINFO: u64 = 0x4600;
const FBIOPUT_VSCREENINFO: u64 = 0x4601;
const FBIOGET_FSCREENINFO: u64 = 0x4602;
const FB_TYPE_PACKED_PIXELS: u32 = 0;
const FB_VISUAL_TRUECOLOR: u32 = 2;
const FB_VISUAL_DIRECTCOLOR: u32 = 4;
const FB_ACTIVATE_NOW: u32 = 0;

/// `struct fb_bitfield`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FbBitfield {
    pub offset: u32,
    pub length: u32,
    pub msb_right: u32,
}

/// `struct fb_var_screeninfo` (160 bytes).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FbVarScreeninfo {
    pub xres: u32,
    pub yres: u32,
    pub xres_virtual: u32,
    pub yres_virtual: u32,
    pub xoffset: u32,
    pub yoffset: u32,
    pub bits_per_pixel: u32,
    pub grayscale: u32,
    pub red: FbBitfield,
    pub green: FbBitfield,
    pub blue: FbBitfield,
    pub transp: FbBitfield,
    pub nonstd: u32,
    pub activate: u32,
    pub height: u32,
    pub width: u32,
    pub accel_flags: u32,
    pub pixclock: u32,
    pub left_margin: u32,
    pub right_margin: u32,
    pub upper_margin: u32,
    pub lower_margin: u32,
    pub hsync_len: u32,
    pub vsync_len: u32,
    pub sync: u32,
    pub vmode: u32,
    pub rotate: u32,
    pub colorspace: u32,
    pub reserved: [u32; 4],
}

/// `struct fb_fix_screeninfo` (80 bytes on 64-bit).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FbFixScreeninfo {
    pub id: [u8; 16],
    pub smem_start: libc::c_ulong,
    pub smem_len: u32,
    pub type_: u32,
    pub type_aux: u32,
    pub visual: u32,
    pub xpanstep: u16,
    pub ypanstep: u16,
    pub ywrapstep: u16,
    pub line_length: u32,
    pub mmio_start: libc::c_ulong,
    pub mmio_len: u32,
    pub accel: u32,
    pub capabilities: u16,
    pub reserved: [u16; 2],
}

/// The mode a device is in, as far as drawing is concerned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FbMode {
    pub width: u32,
    pub height: u32,
    pub bits_per_pixel: u32,
    pub rgb: [ChannelBits; 3],
    /// Bytes per line (`line_length`): the stride.
    pub line_length: u32,
    /// The visible page's offset in the virtual screen (panning).
    pub xoffset: u32,
    pub yoffset: u32,
    /// Size of the device memory.
    pub memory_len: u32,
    pub visual: u32,
    pub type_: u32,
}

impl FbMode {
    fn from_infos(var: &FbVarScreeninfo, fix: &FbFixScreeninfo) -> Self {
        let bits = |b: &FbBitfield| ChannelBits {
            offset: b.offset,
            length: b.length,
        };
        Self {
            width: var.xres,
            height: var.yres,
            bits_per_pixel: var.bits_per_pixel,
            rgb: [bits(&var.red), bits(&var.green), bits(&var.blue)],
            line_length: fix.line_length,
            xoffset: var.xoffset,
            yoffset: var.yoffset,
            memory_len: fix.smem_len,
            visual: fix.visual,
            type_: fix.type_,
        }
    }

    /// The pixel format, if the overlay can draw it.
    pub fn pixel_format(&self) -> Option<PixelFormat> {
        let packed = self.type_ == FB_TYPE_PACKED_PIXELS;
        let true_color = matches!(self.visual, FB_VISUAL_TRUECOLOR | FB_VISUAL_DIRECTCOLOR);
        if !packed || !true_color {
            return None;
        }
        PixelFormat::from_fb_mode(self.bits_per_pixel, self.rgb)
    }
}

impl std::fmt::Display for FbMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let [r, g, b] = self.rgb;
        write!(
            f,
            "{}x{}x{} (rgb {}/{},{}/{},{}/{}, line {} bytes, visual {})",
            self.width,
            self.height,
            self.bits_per_pixel,
            r.length,
            r.offset,
            g.length,
            g.offset,
            b.length,
            b.offset,
            self.line_length,
            self.visual
        )
    }
}

/// What went wrong with the device, naming it.
#[derive(Debug, thiserror::Error)]
pub enum FbError {
    #[error("{device}: cannot open")]
    Open {
        device: PathBuf,
        source: std::io::Error,
    },
    #[error("{device}: {call} failed")]
    Ioctl {
        device: PathBuf,
        call: &'static str,
        source: std::io::Error,
    },
    #[error("{device}: cannot drive mode {mode}: {reason}")]
    Unsupported {
        device: PathBuf,
        mode: FbMode,
        reason: String,
    },
    #[error("{device}: mode {mode}")]
    Buffer {
        device: PathBuf,
        mode: FbMode,
        source: FramebufferError,
    },
    #[error("{device}: cannot write the frame")]
    Write {
        device: PathBuf,
        source: std::io::Error,
    },
    #[error("{device}: frame is {frame}, the device mode is {mode}")]
    Mismatch {
        device: PathBuf,
        frame: String,
        mode: FbMode,
    },
}

/// An open framebuffer device in a mode the overlay can drive.
#[derive(Debug)]
pub struct FbSink {
    file: File,
    device: PathBuf,
    mode: FbMode,
    format: PixelFormat,
    config: DisplayConfig,
    /// The mode before a change, for [`FbSink::restore_mode`]. Not restored
    /// on drop: `render --fb` leaves its frame on screen in its mode.
    original: Option<FbVarScreeninfo>,
}

#[allow(unsafe_code)]
fn get_var(file: &File) -> std::io::Result<FbVarScreeninfo> {
    let mut var = FbVarScreeninfo::default();
    // SAFETY: FBIOGET_VSCREENINFO writes one `struct fb_var_screeninfo`,
    // whose layout `FbVarScreeninfo` reproduces (`repr(C)`, same field
    // types), into the pointed-to value, which lives for the whole call.
    let rc = unsafe {
        libc::ioctl(
            file.as_raw_fd(),
            FBIOGET_VSCREENINFO as libc::Ioctl,
            &raw mut var,
        )
    };
    if rc < 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(var)
}

#[allow(unsafe_code)]
fn put_var(file: &File, var: &mut FbVarScreeninfo) -> std::io::Result<()> {
    // SAFETY: FBIOPUT_VSCREENINFO reads one `struct fb_var_screeninfo` and
    // writes the mode actually set back into it; `var` is a valid, exclusive
    // `FbVarScreeninfo` with the kernel's layout for the whole call.
    let rc = unsafe {
        libc::ioctl(
            file.as_raw_fd(),
            FBIOPUT_VSCREENINFO as libc::Ioctl,
            std::ptr::from_mut(var),
        )
    };
    if rc < 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

#[allow(unsafe_code)]
fn get_fix(file: &File) -> std::io::Result<FbFixScreeninfo> {
    let mut fix = FbFixScreeninfo::default();
    // SAFETY: FBIOGET_FSCREENINFO writes one `struct fb_fix_screeninfo`,
    // whose layout `FbFixScreeninfo` reproduces (`repr(C)`, `unsigned long`
    // as `c_ulong`), into the pointed-to value, alive for the whole call.
    let rc = unsafe {
        libc::ioctl(
            file.as_raw_fd(),
            FBIOGET_FSCREENINFO as libc::Ioctl,
            &raw mut fix,
        )
    };
    if rc < 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(fix)
}

impl FbSink {
    /// Opens `config.device` and brings it to (or checks it is in) the
    /// configured mode.
    pub fn open(config: &DisplayConfig) -> Result<Self, FbError> {
        let device = config.device.clone();
        // Write-only: frames go out, nothing is ever read back; the ioctls
        // work on any open descriptor.
        let file = OpenOptions::new()
            .write(true)
            .open(&device)
            .map_err(|source| FbError::Open {
                device: device.clone(),
                source,
            })?;
        let ioctl_err = |call: &'static str| {
            let device = device.clone();
            move |source| FbError::Ioctl {
                device,
                call,
                source,
            }
        };
        let var = get_var(&file).map_err(ioctl_err("FBIOGET_VSCREENINFO"))?;
        let fix = get_fix(&file).map_err(ioctl_err("FBIOGET_FSCREENINFO"))?;
        let mut mode = FbMode::from_infos(&var, &fix);
        let wanted = config.pixel_format;
        let size_ok = mode.width == config.width && mode.height == config.height;
        let format_ok = mode.pixel_format() == Some(wanted);
        let mut original = None;
        if !(size_ok && format_ok) {
            if !config.set_mode {
                return Err(FbError::Unsupported {
                    device,
                    mode,
                    reason: format!(
                        "the configuration asks for {}x{} {wanted} and display.set_mode = false",
                        config.width, config.height
                    ),
                });
            }
            let mut request = var;
            request.xres = config.width;
            request.yres = config.height;
            request.xres_virtual = var.xres_virtual.max(config.width);
            request.yres_virtual = config.height;
            request.xoffset = 0;
            request.yoffset = 0;
            request.bits_per_pixel = wanted.bits_per_pixel();
            let [r, g, b] = wanted.channels();
            let field = |c: ChannelBits| FbBitfield {
                offset: c.offset,
                length: c.length,
                msb_right: 0,
            };
            request.red = field(r);
            request.green = field(g);
            request.blue = field(b);
            request.transp = FbBitfield::default();
            request.grayscale = 0;
            request.nonstd = 0;
            request.activate = FB_ACTIVATE_NOW;
            put_var(&file, &mut request).map_err(|source| FbError::Unsupported {
                device: device.clone(),
                mode,
                reason: format!(
                    "FBIOPUT_VSCREENINFO to {}x{} {wanted} failed: {source}",
                    config.width, config.height
                ),
            })?;
            original = Some(var);
            let var = get_var(&file).map_err(ioctl_err("FBIOGET_VSCREENINFO"))?;
            let fix = get_fix(&file).map_err(ioctl_err("FBIOGET_FSCREENINFO"))?;
            let before = mode;
            mode = FbMode::from_infos(&var, &fix);
            tracing::info!(device = %device.display(), %before, after = %mode, "framebuffer mode set");
        }
        let mut sink = Self {
            file,
            device,
            mode,
            format: PixelFormat::Rgb565,
            config: config.clone(),
            original,
        };
        sink.format = sink.check_mode()?;
        if sink.format != wanted {
            tracing::warn!(
                device = %sink.device.display(),
                wanted = %wanted,
                got = %sink.format,
                "the device offers another channel order; drawing in its format"
            );
        }
        Ok(sink)
    }

    fn unsupported(&self, reason: String) -> FbError {
        FbError::Unsupported {
            device: self.device.clone(),
            mode: self.mode,
            reason,
        }
    }

    fn check_mode(&self) -> Result<PixelFormat, FbError> {
        let m = &self.mode;
        if m.width != self.config.width || m.height != self.config.height {
            return Err(self.unsupported(format!(
                "the configuration asks for {}x{} and the device stays at {}x{}",
                self.config.width, self.config.height, m.width, m.height
            )));
        }
        let Some(format) = m.pixel_format() else {
            return Err(self.unsupported(
                "not a packed true-colour mode in one of rgb565, bgr565, xrgb8888, xbgr8888, rgb888, bgr888".into(),
            ));
        };
        let row = m.width as usize * format.bytes_per_pixel();
        if (m.line_length as usize) < row {
            return Err(self.unsupported(format!("line length below {row} bytes")));
        }
        let end = self.frame_offset() + u64::from(m.line_length) * u64::from(m.height);
        if m.memory_len != 0 && end > u64::from(m.memory_len) {
            return Err(self.unsupported(format!(
                "the visible page ends at byte {end}, beyond the {} bytes of video memory",
                m.memory_len
            )));
        }
        Ok(format)
    }

    /// Byte offset of the visible page in the device.
    fn frame_offset(&self) -> u64 {
        let m = &self.mode;
        u64::from(m.yoffset) * u64::from(m.line_length)
            + u64::from(m.xoffset) * (u64::from(m.bits_per_pixel) / 8)
    }

    pub fn device(&self) -> &Path {
        &self.device
    }

    pub fn mode(&self) -> FbMode {
        self.mode
    }

    /// The format frames are drawn in (the device's).
    pub fn pixel_format(&self) -> PixelFormat {
        self.format
    }

    /// A black frame in the device's layout and the configured rotation.
    pub fn framebuffer(&self) -> Result<Framebuffer, FbError> {
        Framebuffer::with_stride(
            self.mode.width,
            self.mode.height,
            self.mode.line_length as usize,
            self.format,
            self.config.rotation(),
        )
        .map_err(|source| FbError::Buffer {
            device: self.device.clone(),
            mode: self.mode,
            source,
        })
    }

    /// Writes a whole frame to the visible page.
    pub fn present(&self, frame: &Framebuffer) -> Result<(), FbError> {
        self.present_rows(frame, std::slice::from_ref(&(0..frame.height())))
    }

    /// Writes the physical `rows` of a frame (ranges in order, inside the
    /// frame) to the visible page: the rest of the page keeps what it has.
    pub fn present_rows(
        &self,
        frame: &Framebuffer,
        rows: &[std::ops::Range<u32>],
    ) -> Result<(), FbError> {
        let m = &self.mode;
        if frame.width() != m.width
            || frame.height() != m.height
            || frame.stride() != m.line_length as usize
            || frame.format() != self.format
        {
            return Err(FbError::Mismatch {
                device: self.device.clone(),
                frame: format!(
                    "{}x{} {} stride {}",
                    frame.width(),
                    frame.height(),
                    frame.format(),
                    frame.stride()
                ),
                mode: *m,
            });
        }
        let stride = frame.stride() as u64;
        for r in rows {
            let end = u64::from(r.end.min(frame.height()));
            let start = u64::from(r.start).min(end);
            let bytes = frame
                .bytes()
                .get((start * stride) as usize..(end * stride) as usize)
                .unwrap_or_default();
            self.file
                .write_all_at(bytes, self.frame_offset() + start * stride)
                .map_err(|source| FbError::Write {
                    device: self.device.clone(),
                    source,
                })?;
        }
        Ok(())
    }

    /// Puts the device back in the mode it had before [`FbSink::open`]
    /// changed it (the daemon does this on shutdown, for the console).
    pub fn restore_mode(&mut self) {
        if let Some(mut var) = self.original.take() {
            var.activate = FB_ACTIVATE_NOW;
            if let Err(error) = put_var(&self.file, &mut var) {
                tracing::warn!(device = %self.device.display(), %error, "cannot restore the framebuffer mode");
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn struct_layouts_match_linux_fb_h() {
        assert_eq!(std::mem::size_of::<FbVarScreeninfo>(), 160);
        #[cfg(target_pointer_width = "64")]
        {
            assert_eq!(std::mem::size_of::<FbFixScreeninfo>(), 80);
            assert_eq!(std::mem::offset_of!(FbFixScreeninfo, line_length), 48);
            assert_eq!(std::mem::offset_of!(FbFixScreeninfo, mmio_start), 56);
        }
        #[cfg(target_pointer_width = "32")]
        assert_eq!(std::mem::size_of::<FbFixScreeninfo>(), 68);
        assert_eq!(std::mem::offset_of!(FbVarScreeninfo, red), 32);
        assert_eq!(std::mem::offset_of!(FbVarScreeninfo, nonstd), 80);
        assert_eq!(std::mem::offset_of!(FbVarScreeninfo, rotate), 136);
    }

    #[test]
    fn palette_modes_are_refused() {
        let mode = FbMode {
            width: 640,
            height: 480,
            bits_per_pixel: 8,
            rgb: [ChannelBits {
                offset: 0,
                length: 8,
            }; 3],
            line_length: 640,
            xoffset: 0,
            yoffset: 0,
            memory_len: 1 << 20,
            visual: 3,
            type_: 0,
        };
        assert_eq!(mode.pixel_format(), None);
        let bgr565 = FbMode {
            bits_per_pixel: 16,
            rgb: PixelFormat::Bgr565.channels(),
            visual: FB_VISUAL_TRUECOLOR,
            ..mode
        };
        assert_eq!(bgr565.pixel_format(), Some(PixelFormat::Bgr565));
    }
}
