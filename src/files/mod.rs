//! Input files read with a size cap, and output files written whole.
//!
//! Every file the commands read is small when sane (a configuration is a few
//! KiB, a DBC at most a few MiB) except candump logs. [`read_capped`] refuses
//! a file over its limit from its size alone, before reading it, and reads
//! at most one byte past the limit from anything without a size (a FIFO,
//! `/dev/zero`): a mistyped path never fills the memory.
//!
//! [`write_atomically`] writes a regular file under a temporary name beside
//! it and renames it into place, so a reader never sees a truncated file; on
//! any error the temporary file is removed. A target that exists and is not
//! a regular file (`/dev/stdout`, `/dev/null`, `/dev/full`, a FIFO) is
//! written in place: renaming over a device node would replace it.
//! [`write_durably`] also syncs the directory, so the rename survives a
//! power loss (state, not outputs), and [`remove_stale_temps`] clears the
//! temporary files a killed writer left.
//!
//! [`outputs`] is the rule every command follows before it writes (what
//! may be replaced, what is refused), and [`staged`] the folder built
//! under a temporary name and moved into place whole (and the file written
//! as it is produced, renamed into place once complete).

pub mod outputs;
pub mod staged;

use std::io::{Read, Write};
use std::path::{Path, PathBuf};

/// Largest configuration file read: the shipped ones are under 4 KiB.
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;
/// Largest DBC file read: opendbc's largest is under 1 MiB, a full J1939
/// DBC about 10 MiB.
pub const MAX_DBC_BYTES: u64 = 32 << 20;
/// Largest candump log `replay` reads (it holds the log in memory).
pub const MAX_LOG_BYTES: u64 = 4 << 30;

/// `1 MiB`, `32 MiB`, `4 GiB`: a limit as the messages give it.
pub fn human_bytes(bytes: u64) -> String {
    const UNITS: [(&str, u64); 3] = [("GiB", 1 << 30), ("MiB", 1 << 20), ("KiB", 1 << 10)];
    for (unit, size) in UNITS {
        if bytes >= size && bytes.is_multiple_of(size) {
            return format!("{} {unit}", bytes / size);
        }
    }
    format!("{bytes} bytes")
}

/// A file could not be read, or is larger than its limit.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    // `error`, not `source`: the message already holds it, and a `source`
    // would print it twice in an error chain (`{:#}`).
    #[error("{}: cannot read: {error}", path.display())]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error(
        "{}: {}: expected at most {max} bytes ({}) for {what}",
        path.display(),
        size.map_or_else(|| format!("more than {max} bytes"), |s| format!("{s} bytes")),
        human_bytes(*max)
    )]
    TooLarge {
        path: PathBuf,
        /// The file's size when it has one; `None` for a stream that went on
        /// past the limit.
        size: Option<u64>,
        max: u64,
        /// What the file is: "a configuration", "a DBC", "a candump log".
        what: &'static str,
    },
}

/// Reads `path` whole if it holds at most `max` bytes. `what` names the kind
/// of file in the message.
pub fn read_capped(path: &Path, max: u64, what: &'static str) -> Result<Vec<u8>, ReadError> {
    let io = |error| ReadError::Io {
        path: path.to_owned(),
        error,
    };
    let too_large = |size| ReadError::TooLarge {
        path: path.to_owned(),
        size,
        max,
        what,
    };
    let file = std::fs::File::open(path).map_err(io)?;
    let metadata = file.metadata().map_err(io)?;
    let known = metadata.is_file().then_some(metadata.len());
    if let Some(size) = known
        && size > max
    {
        return Err(too_large(Some(size)));
    }
    let capacity = known.unwrap_or(0).min(max);
    let mut bytes = Vec::with_capacity(usize::try_from(capacity).unwrap_or(0));
    file.take(max.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(io)?;
    if bytes.len() as u64 > max {
        // Grew while being read, or a stream without a size.
        return Err(too_large(known.filter(|s| *s > max)));
    }
    Ok(bytes)
}

/// [`read_capped`] for text: the bytes must be UTF-8.
pub fn read_capped_to_string(
    path: &Path,
    max: u64,
    what: &'static str,
) -> Result<String, ReadError> {
    let bytes = read_capped(path, max, what)?;
    String::from_utf8(bytes).map_err(|_| ReadError::Io {
        path: path.to_owned(),
        error: std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            "stream did not contain valid UTF-8",
        ),
    })
}

/// An output file could not be written; the OS reason is the source.
#[derive(Debug, thiserror::Error)]
#[error("{}: cannot write", path.display())]
pub struct WriteError {
    pub path: PathBuf,
    #[source]
    pub source: std::io::Error,
}

/// Writes `bytes` to `path` whole or not at all: a regular file through a
/// temporary file in the same directory (synced, then renamed); a device or
/// FIFO that exists in place. On an error no temporary file is left.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    let error = |source| WriteError {
        path: path.to_owned(),
        source,
    };
    if let Ok(metadata) = std::fs::metadata(path) {
        if metadata.is_dir() {
            return Err(error(std::io::Error::from(
                std::io::ErrorKind::IsADirectory,
            )));
        }
        if !metadata.is_file() {
            let mut file = std::fs::OpenOptions::new()
                .write(true)
                .open(path)
                .map_err(error)?;
            return file
                .write_all(bytes)
                .and_then(|()| file.flush())
                .map_err(error);
        }
    }
    let tmp = temp_path(path, std::process::id());
    let result = (|| {
        let mut file = std::fs::File::create(&tmp)?;
        file.write_all(bytes)?;
        file.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(error)
}

/// The temporary file [`write_atomically`] writes `path` under in process
/// `pid`: `.NAME.tmp-PID` beside it.
fn temp_path(path: &Path, pid: u32) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp-{pid}"))
}

/// The writer's PID if `name` is a temporary file of [`write_atomically`].
fn temp_pid(name: &str) -> Option<u32> {
    let (_, digits) = name.strip_prefix('.')?.rsplit_once(".tmp-")?;
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    digits.parse().ok()
}

/// Whether `name` is the name of a temporary file of [`write_atomically`]
/// (finished or not): a reader of the folder skips it.
pub fn is_temp_name(name: &str) -> bool {
    temp_pid(name).is_some()
}

/// [`write_atomically`], then the directory synced too, so the rename
/// itself survives a power loss: once this returns, the new file is what
/// a reboot finds. Without the directory's sync the rename may still be in
/// the page cache when the power goes (the file would be the old one,
/// whole: atomic, not durable). For state that must persist, where
/// `write_atomically` is enough for outputs a command writes again anyway.
pub fn write_durably(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    write_atomically(path, bytes)?;
    sync_dir(parent_dir(path)).map_err(|source| WriteError {
        path: path.to_owned(),
        source,
    })
}

fn parent_dir(path: &Path) -> &Path {
    path.parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

/// Syncs a directory's entries (a rename, a new or removed file) to the
/// disk.
pub fn sync_dir(dir: &Path) -> std::io::Result<()> {
    std::fs::File::open(dir)?.sync_all()
}

/// Removes the temporary files of [`write_atomically`] in `dir` left by
/// processes that are gone (killed mid-write, a power cut); returns how
/// many. A live writer's file is left alone, and so is every temporary
/// file where `/proc` cannot tell a live process from a dead one.
pub fn remove_stale_temps(dir: &Path) -> usize {
    if !Path::new("/proc/self").exists() {
        return 0;
    }
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    let own = std::process::id();
    let mut removed = 0;
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let Some(pid) = temp_pid(&name) else {
            continue;
        };
        let gone = pid != own && !Path::new(&format!("/proc/{pid}")).exists();
        let is_file = entry.file_type().is_ok_and(|t| t.is_file());
        if gone && is_file && std::fs::remove_file(entry.path()).is_ok() {
            removed += 1;
        }
    }
    removed
}

/// An error and its sources, `: `-separated, as anyhow's `{:#}` prints
/// them: for messages that must carry the OS reason (`No space left on
/// device`) under an error that only names the file.
pub fn error_chain(error: &dyn std::error::Error) -> String {
    let mut text = error.to_string();
    let mut source = error.source();
    while let Some(e) = source {
        text.push_str(": ");
        text.push_str(&e.to_string());
        source = e.source();
    }
    text
}

#[cfg(test)]
mod tests {
    use super::{human_bytes, is_temp_name, temp_path, temp_pid};
    use std::path::Path;

    #[test]
    fn temp_names_carry_the_writer_pid() {
        let tmp = temp_path(Path::new("state/trailers/boat.toml"), 4242);
        assert_eq!(tmp, Path::new("state/trailers/.boat.toml.tmp-4242"));
        assert_eq!(temp_pid(".boat.toml.tmp-4242"), Some(4242));
        assert_eq!(temp_pid(".a.tmp-b.tmp-7"), Some(7));
        for not_temp in [
            "boat.toml",
            ".boat.toml.tmp-",
            ".boat.toml.tmp-12x",
            "boat.tmp-12",
        ] {
            assert!(!is_temp_name(not_temp), "{not_temp}");
        }
    }

    #[test]
    fn limits_read_as_units() {
        assert_eq!(human_bytes(1 << 20), "1 MiB");
        assert_eq!(human_bytes(32 << 20), "32 MiB");
        assert_eq!(human_bytes(4 << 30), "4 GiB");
        assert_eq!(human_bytes(1536), "1536 bytes");
    }
}
