//! The profiles on disk: `<state-dir>/trailers/<name>.toml` and
//! `<state-dir>/active`.

use super::{Profile, TrailerName};
use crate::files::{self, ReadError};
use std::path::{Path, PathBuf};

/// Largest profile file read: one is under 1 KiB.
pub const MAX_PROFILE_BYTES: u64 = 64 << 10;

/// A state file that cannot be used, or a state directory that cannot be
/// written. Every message names the file and what is wrong with it
/// (`state/trailers/boat.toml: trailer_length_m = -3: expected 0.3..=30 m`).
///
/// What the caller does with a refused profile: logs this line and starts
/// from the config's geometry, as if the trailer had no profile. The file
/// is left as it is (for the user to look at); the next save of that
/// trailer replaces it. A refused `active` file is the same: no last
/// trailer.
#[derive(Debug, thiserror::Error)]
pub enum ProfileError {
    /// The file is there but is not a valid profile (or `active` file).
    #[error("{}: {reason}", path.display())]
    Invalid { path: PathBuf, reason: String },
    /// The file could not be read, or is larger than [`MAX_PROFILE_BYTES`].
    #[error(transparent)]
    Read(#[from] ReadError),
    /// A path of the store exists and is not a directory.
    #[error("{}: not a directory (the state directory and its trailers/ must be folders)", path.display())]
    NotADirectory { path: PathBuf },
    // `error`, not `source`: the message holds it (see files::ReadError).
    #[error("{}: cannot {action}: {error}", path.display())]
    Io {
        path: PathBuf,
        /// "create", "list", "write".
        action: &'static str,
        error: std::io::Error,
    },
}

/// The profile in `path`, which must be trailer `name`'s; `None` if there
/// is no such file. A file that is there but unreadable, too large or
/// invalid is an error naming it.
pub fn load_file(path: &Path, name: &TrailerName) -> Result<Option<Profile>, ProfileError> {
    match files::read_capped(path, MAX_PROFILE_BYTES, "a trailer profile") {
        Ok(bytes) => parse_file(path, &bytes, name).map(Some),
        Err(ReadError::Io { error, .. }) if error.kind() == std::io::ErrorKind::NotFound => {
            Ok(None)
        }
        Err(e) => Err(e.into()),
    }
}

fn parse_file(path: &Path, bytes: &[u8], name: &TrailerName) -> Result<Profile, ProfileError> {
    let invalid = |reason| ProfileError::Invalid {
        path: path.to_owned(),
        reason,
    };
    let text = std::str::from_utf8(bytes)
        .map_err(|_| invalid("not UTF-8 text: not a trailer profile".into()))?;
    Profile::from_toml(text, name).map_err(invalid)
}

/// A profile file given by path (`replay --state FILE`): `NAME.toml`
/// holding trailer `NAME`'s profile, as the store keeps them and a review
/// writes them (`trailers/NAME.toml`). Refused, naming the file, when it
/// cannot be read, is not named after a trailer, or is not a valid
/// profile of that trailer.
pub fn read_profile_file(path: &Path) -> Result<Profile, ProfileError> {
    let invalid = |reason: String| ProfileError::Invalid {
        path: path.to_owned(),
        reason,
    };
    let stem = path
        .file_name()
        .and_then(|n| n.to_str())
        .and_then(|n| n.strip_suffix(".toml"))
        .ok_or_else(|| {
            invalid(
                "expected a profile file NAME.toml (as trailers/NAME.toml in a state directory or a review)"
                    .into(),
            )
        })?;
    let name = TrailerName::new(stem).map_err(|e| {
        invalid(format!(
            "expected a profile file NAME.toml, NAME a trailer name ({e})"
        ))
    })?;
    let bytes = files::read_capped(path, MAX_PROFILE_BYTES, "a trailer profile")?;
    parse_file(path, &bytes, &name)
}

/// The trailer profiles of one state directory.
///
/// One process writes a store (the daemon, under systemd's
/// `StateDirectory`); the writes take `&mut self`, so one `ProfileStore`
/// is one writer. Reads may come from anywhere: a file is only ever
/// replaced whole.
#[derive(Debug)]
pub struct ProfileStore {
    dir: PathBuf,
    trailers: PathBuf,
}

fn io<'a>(
    path: &'a Path,
    action: &'static str,
) -> impl FnOnce(std::io::Error) -> ProfileError + 'a {
    move |error| ProfileError::Io {
        path: path.to_owned(),
        action,
        error,
    }
}

/// Creates `dir` (and its parents) unless it is there; refuses a path that
/// is something other than a folder, naming it.
fn ensure_dir(dir: &Path) -> Result<(), ProfileError> {
    match std::fs::metadata(dir) {
        Ok(m) if m.is_dir() => Ok(()),
        Ok(_) => Err(ProfileError::NotADirectory {
            path: dir.to_owned(),
        }),
        // A parent that is a file.
        Err(e) if e.kind() == std::io::ErrorKind::NotADirectory => {
            Err(ProfileError::NotADirectory {
                path: dir.to_owned(),
            })
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            std::fs::create_dir_all(dir).map_err(|error| {
                if error.kind() == std::io::ErrorKind::NotADirectory {
                    // A parent is a file: name the path asked for.
                    ProfileError::NotADirectory {
                        path: dir.to_owned(),
                    }
                } else {
                    io(dir, "create")(error)
                }
            })?;
            // The new folder's entry, durable like the files in it.
            if let Some(parent) = dir.parent().filter(|p| !p.as_os_str().is_empty()) {
                files::sync_dir(parent).map_err(io(dir, "create"))?;
            }
            Ok(())
        }
        Err(e) => Err(io(dir, "create")(e)),
    }
}

impl ProfileStore {
    /// The store in `dir`, creating `dir` and `dir/trailers` if missing.
    /// Refuses either path if it is not a folder, naming it.
    pub fn open(dir: &Path) -> Result<Self, ProfileError> {
        ensure_dir(dir)?;
        let trailers = dir.join("trailers");
        ensure_dir(&trailers)?;
        Ok(Self {
            dir: dir.to_owned(),
            trailers,
        })
    }

    /// The state directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Where trailer `name`'s profile is (or would be).
    pub fn path_of(&self, name: &TrailerName) -> PathBuf {
        self.trailers.join(format!("{name}.toml"))
    }

    /// The file naming the last active trailer.
    pub fn active_path(&self) -> PathBuf {
        self.dir.join("active")
    }

    /// The trailers with a profile file, sorted. Only `NAME.toml` with a
    /// valid [`TrailerName`] counts: a killed write's temporary file
    /// (`.NAME.toml.tmp-PID`) and anything else in the folder are not
    /// listed. Listed is not loadable: [`ProfileStore::load`] checks.
    pub fn list(&self) -> Result<Vec<TrailerName>, ProfileError> {
        let entries = std::fs::read_dir(&self.trailers).map_err(io(&self.trailers, "list"))?;
        let mut names = Vec::new();
        for entry in entries {
            let entry = entry.map_err(io(&self.trailers, "list"))?;
            let file_name = entry.file_name();
            let Some(file_name) = file_name.to_str() else {
                continue;
            };
            if files::is_temp_name(file_name) {
                continue;
            }
            let Some(stem) = file_name.strip_suffix(".toml") else {
                continue;
            };
            if let Ok(name) = TrailerName::new(stem) {
                names.push(name);
            }
        }
        names.sort();
        Ok(names)
    }

    /// Trailer `name`'s profile; `None` if it has none. A file that is
    /// there but unreadable, too large or invalid is an error naming it
    /// (the caller then uses the config). Temporary files of a killed
    /// write are never read.
    pub fn load(&self, name: &TrailerName) -> Result<Option<Profile>, ProfileError> {
        load_file(&self.path_of(name), name)
    }

    /// Writes `profile` to its file: a temporary file in the same folder,
    /// synced, renamed over the old one, the folder synced. A kill or a
    /// power loss at any point leaves the old file or the new one, whole.
    /// First removes the temporary files that killed writers left. A
    /// profile [`Profile::check`] refuses is not written. Returns the path.
    pub fn save(&mut self, profile: &Profile) -> Result<PathBuf, ProfileError> {
        let path = self.path_of(&profile.name);
        let text = profile.to_toml().map_err(|reason| ProfileError::Invalid {
            path: path.clone(),
            reason: format!("not saved: {reason}"),
        })?;
        files::remove_stale_temps(&self.trailers);
        files::write_durably(&path, text.as_bytes()).map_err(|e| ProfileError::Io {
            path: path.clone(),
            action: "write",
            error: e.source,
        })?;
        Ok(path)
    }

    /// The trailer used last ([`ProfileStore::set_active`]); `None` if no
    /// `active` file. One that does not hold a trailer name is an error
    /// naming it.
    pub fn active(&self) -> Result<Option<TrailerName>, ProfileError> {
        let path = self.active_path();
        let bytes = match files::read_capped(&path, 1024, "the active trailer's name") {
            Ok(bytes) => bytes,
            Err(ReadError::Io { error, .. }) if error.kind() == std::io::ErrorKind::NotFound => {
                return Ok(None);
            }
            Err(e) => return Err(e.into()),
        };
        let invalid = |reason: String| ProfileError::Invalid {
            path: path.clone(),
            reason,
        };
        let text = std::str::from_utf8(&bytes)
            .map_err(|_| invalid("not UTF-8 text: expected a trailer name".into()))?;
        let line = text.strip_suffix('\n').unwrap_or(text);
        TrailerName::new(line)
            .map(Some)
            .map_err(|e| invalid(e.to_string()))
    }

    /// Records `name` as the trailer used last, durably (as [`ProfileStore::save`]).
    pub fn set_active(&mut self, name: &TrailerName) -> Result<(), ProfileError> {
        let path = self.active_path();
        files::remove_stale_temps(&self.dir);
        files::write_durably(&path, format!("{name}\n").as_bytes()).map_err(|e| ProfileError::Io {
            path: path.clone(),
            action: "write",
            error: e.source,
        })
    }
}
