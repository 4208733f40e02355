//! A folder built under a temporary name beside its target and moved into
//! place whole, so a reader never sees half of one and a failure leaves the
//! previous one as it was.
//!
//! The staging folder is `.NAME~HASH.partial-PID` (NAME cut so the whole is
//! at most 255 bytes, HASH of the full name, PID in ten digits: the length
//! never depends on the PID). It is removed when the build fails, when the
//! process gets SIGINT, SIGTERM or SIGHUP (a thread waits for them while any
//! staging folder exists, removes them and exits with status 2), and by the
//! next build of the same target when the process that made it is gone.
//!
//! [`StagedFile`] is the same for one file written as it is produced (a
//! simulated drive's log): `.NAME~HASH.partial-PID` beside it, renamed into
//! place by [`commit_files`] once complete, removed on an error, a signal or
//! by the next write of the same target.

use super::WriteError;
use super::outputs::{
    ENOTDIR, FolderKind, Manifest, OutputError, check_folder, create_folders, io_error,
};
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard, OnceLock};

/// Longest file name on the file systems we write to (ext4, tmpfs, xfs).
const NAME_MAX: usize = 255;

/// Builds a folder under a temporary name and moves it into place whole.
///
/// Only an absent target, an empty folder or one of ours of the same kind
/// (see [`check_folder`]) is replaced; anything else is refused before any
/// work. Until [`StagedDir::commit`] the target is left as it was; dropping
/// the `StagedDir` removes the staging folder. The commit writes the
/// folder's [`Manifest`].
#[derive(Debug)]
pub struct StagedDir {
    target: PathBuf,
    staging: PathBuf,
    kind: FolderKind,
}

/// The staging folders and files in progress, removed on a signal. Held across a
/// commit, so a signal never lands between its two renames.
static ACTIVE: Mutex<Vec<(PathBuf, PathBuf)>> = Mutex::new(Vec::new());

/// The (staging, target) pairs in progress.
fn active() -> MutexGuard<'static, Vec<(PathBuf, PathBuf)>> {
    ACTIVE
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn parent(target: &Path) -> &Path {
    target
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

fn name_of(target: &Path) -> String {
    target
        .file_name()
        .map_or_else(|| "review".into(), |n| n.to_string_lossy().into_owned())
}

/// FNV-1a of the name: tells apart two long names cut to the same prefix.
fn name_hash(name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// `.NAME~HASH.` with NAME cut to leave room for the longest tag and PID.
fn sibling_prefix(target: &Path) -> String {
    let name = name_of(target);
    // `.` + `~` + 16 hex + `.` + "replaced" + `-` + 10 digits.
    let budget = NAME_MAX - (1 + 1 + 16 + 1 + 8 + 1 + 10);
    let mut cut = name.len().min(budget);
    while !name.is_char_boundary(cut) {
        cut -= 1;
    }
    format!(".{}~{:016x}.", &name[..cut], name_hash(&name))
}

fn sibling(target: &Path, tag: &str, pid: u32) -> PathBuf {
    parent(target).join(format!("{}{tag}-{pid:010}", sibling_prefix(target)))
}

impl StagedDir {
    /// The staging folder for `target` in this process.
    pub fn staging_path(target: &Path) -> PathBuf {
        sibling(target, "partial", std::process::id())
    }

    pub fn new(target: &Path, kind: FolderKind) -> Result<Self, OutputError> {
        check_folder(target, kind)?;
        let parent = parent(target);
        create_folders(parent).map_err(|e| {
            // Through a regular file: the target cannot be made.
            let named = if e.raw_os_error() == Some(ENOTDIR) {
                target
            } else {
                parent
            };
            io_error(named)(e)
        })?;
        remove_stale(target);
        listen_for_signals();
        let staging = Self::staging_path(target);
        let mut active = active();
        if staging.exists() {
            std::fs::remove_dir_all(&staging).map_err(io_error(&staging))?;
        }
        // Named by the target: the staging name means nothing to the user.
        std::fs::create_dir(&staging).map_err(io_error(target))?;
        active.push((staging.clone(), target.to_owned()));
        Ok(Self {
            target: target.to_owned(),
            staging,
            kind,
        })
    }

    pub fn path(&self) -> &Path {
        &self.staging
    }

    /// Writes the manifest and replaces the target with the finished
    /// folder. Should the final rename fail, the previous one is put back.
    pub fn commit(self) -> Result<PathBuf, OutputError> {
        Manifest::of_folder(self.kind, &self.staging)?.write(&self.staging)?;
        let mut active = active();
        if self.target.exists() {
            check_folder(&self.target, self.kind)?;
            let old = sibling(&self.target, "replaced", std::process::id());
            std::fs::rename(&self.target, &old).map_err(io_error(&self.target))?;
            if let Err(e) = std::fs::rename(&self.staging, &self.target) {
                let _ = std::fs::rename(&old, &self.target);
                return Err(io_error(&self.target)(e));
            }
            active.retain(|(s, _)| s != &self.staging);
            drop(active);
            std::fs::remove_dir_all(&old).map_err(io_error(&old))?;
        } else {
            std::fs::rename(&self.staging, &self.target).map_err(io_error(&self.target))?;
            active.retain(|(s, _)| s != &self.staging);
        }
        Ok(self.target.clone())
    }
}

impl Drop for StagedDir {
    fn drop(&mut self) {
        // Not committed (an error on the way): leave nothing half-written.
        let mut active = active();
        if self.staging.exists() {
            let _ = std::fs::remove_dir_all(&self.staging);
        }
        active.retain(|(s, _)| s != &self.staging);
    }
}

/// A file written under a temporary name beside its target as it is
/// produced, in bounded memory, and renamed into place only when
/// [`commit_files`] is given it complete: a failed or interrupted writer
/// never leaves a partial file under the target's name, and the target is
/// left as it was until then.
///
/// Every error names the target (not the staging name). As with
/// [`super::write_atomically`], a target that exists and is not a regular
/// file (`/dev/null`, a FIFO) is written in place: renaming over a device
/// node would replace it.
#[derive(Debug)]
pub struct StagedFile {
    target: PathBuf,
    /// The staging file; `None` when writing a device in place.
    staging: Option<PathBuf>,
    writer: Option<std::io::BufWriter<std::fs::File>>,
}

/// How much a [`StagedFile`] holds before writing (bounded memory). Large
/// enough that of a drive's log and ground truth, written side by side, the
/// log (which fills its buffer first: it grows about twice as fast) is the
/// first to reach a small or full disk, and the one an error names.
const STAGED_BUFFER_BYTES: usize = 256 << 10;

impl StagedFile {
    pub fn create(target: &Path) -> Result<Self, WriteError> {
        let error = |source| WriteError {
            path: target.to_owned(),
            source,
        };
        let buffered = |file| Some(std::io::BufWriter::with_capacity(STAGED_BUFFER_BYTES, file));
        if let Ok(metadata) = std::fs::metadata(target) {
            if metadata.is_dir() {
                return Err(error(std::io::ErrorKind::IsADirectory.into()));
            }
            if !metadata.is_file() {
                let file = std::fs::OpenOptions::new()
                    .write(true)
                    .open(target)
                    .map_err(error)?;
                return Ok(Self {
                    target: target.to_owned(),
                    staging: None,
                    writer: buffered(file),
                });
            }
        }
        remove_stale(target);
        listen_for_signals();
        let staging = StagedDir::staging_path(target);
        let mut active = active();
        let file = std::fs::File::create(&staging).map_err(error)?;
        active.push((staging.clone(), target.to_owned()));
        Ok(Self {
            target: target.to_owned(),
            staging: Some(staging),
            writer: buffered(file),
        })
    }

    /// The path the file will have once committed.
    pub fn target(&self) -> &Path {
        &self.target
    }

    pub fn write_all(&mut self, bytes: &[u8]) -> Result<(), WriteError> {
        let Some(writer) = self.writer.as_mut() else {
            return Err(self.error(std::io::ErrorKind::BrokenPipe.into()));
        };
        writer.write_all(bytes).map_err(|e| self.error(e))
    }

    fn error(&self, source: std::io::Error) -> WriteError {
        WriteError {
            path: self.target.clone(),
            source,
        }
    }

    /// Writes out what is buffered and syncs it to the disk.
    fn finish(&mut self) -> Result<(), WriteError> {
        let Some(writer) = self.writer.take() else {
            return Err(self.error(std::io::ErrorKind::BrokenPipe.into()));
        };
        let synced = writer
            .into_inner()
            .map_err(std::io::IntoInnerError::into_error)
            .and_then(|file| match self.staging {
                Some(_) => file.sync_all(),
                None => Ok(()),
            });
        synced.map_err(|e| self.error(e))
    }
}

impl Drop for StagedFile {
    fn drop(&mut self) {
        // Not committed: leave nothing half-written.
        let mut active = active();
        drop(self.writer.take());
        if let Some(staging) = self.staging.take() {
            let _ = std::fs::remove_file(&staging);
            active.retain(|(s, _)| s != &staging);
        }
    }
}

/// Finishes the files (everything written out and synced), then renames
/// each into place, in order, with no signal handled in between: a signal
/// either leaves every target as it was or comes after all of them are in
/// place. On an error before the renames, no target is touched and no
/// staging file is left.
pub fn commit_files(mut files: Vec<StagedFile>) -> Result<(), WriteError> {
    for file in &mut files {
        file.finish()?;
    }
    let mut active = active();
    for file in &mut files {
        if let Some(staging) = file.staging.take() {
            let renamed = std::fs::rename(&staging, &file.target);
            if let Err(e) = renamed {
                let _ = std::fs::remove_file(&staging);
                active.retain(|(s, _)| s != &staging);
                return Err(file.error(e));
            }
            active.retain(|(s, _)| s != &staging);
        }
    }
    Ok(())
}

/// The PID at the end of a staging name from `prefix`, if it is one.
fn staging_pid(name: &str, prefixes: &[String]) -> Option<u32> {
    prefixes.iter().find_map(|prefix| {
        let rest = name.strip_prefix(prefix.as_str())?;
        let rest = rest.strip_suffix(".old").unwrap_or(rest);
        let digits = rest
            .strip_prefix("partial-")
            .or_else(|| rest.strip_prefix("replaced-"))?;
        if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
            return None;
        }
        digits.parse().ok()
    })
}

/// Removes the staging folders of `target` left by processes that are gone
/// (killed with SIGKILL, a power cut), this format's and the earlier
/// `.NAME.partial-PID`. A previous folder caught between the two renames of
/// a commit (`...replaced-PID` with no target) is put back instead.
fn remove_stale(target: &Path) {
    if !Path::new("/proc/self").exists() {
        return; // No way to tell a live process from a dead one.
    }
    let prefixes = [sibling_prefix(target), format!(".{}.", name_of(target))];
    let Ok(entries) = std::fs::read_dir(parent(target)) else {
        return;
    };
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let Some(pid) = staging_pid(&name, &prefixes) else {
            continue;
        };
        if Path::new(&format!("/proc/{pid}")).exists() && pid != std::process::id() {
            continue;
        }
        let path = entry.path();
        let file_type = entry.file_type();
        if name.contains(".replaced-") && !target.exists() {
            let _ = std::fs::rename(&path, target);
        } else if file_type.as_ref().is_ok_and(|t| t.is_dir()) {
            let _ = std::fs::remove_dir_all(&path);
        } else if name.contains(".partial-") && file_type.is_ok_and(|t| t.is_file()) {
            // A [`StagedFile`]'s.
            let _ = std::fs::remove_file(&path);
        }
    }
}

/// From the first staging folder or file on, SIGINT, SIGTERM and SIGHUP remove the
/// staging folders and files in progress and end the process with status 2. The
/// handlers are in place when this returns.
fn listen_for_signals() {
    static LISTENING: OnceLock<()> = OnceLock::new();
    LISTENING.get_or_init(|| {
        use tokio::signal::unix::{SignalKind, signal};
        let Ok(runtime) = tokio::runtime::Builder::new_current_thread()
            .enable_io()
            .build()
        else {
            return;
        };
        let signals = {
            let _entered = runtime.enter();
            (
                signal(SignalKind::interrupt()),
                signal(SignalKind::terminate()),
                signal(SignalKind::hangup()),
            )
        };
        let (Ok(mut int), Ok(mut term), Ok(mut hup)) = signals else {
            return;
        };
        let _ = std::thread::Builder::new()
            .name("staging-cleanup".into())
            .spawn(move || {
                let name = runtime.block_on(async {
                    tokio::select! {
                        _ = int.recv() => "SIGINT",
                        _ = term.recv() => "SIGTERM",
                        _ = hup.recv() => "SIGHUP",
                    }
                });
                remove_active_and_exit(name);
            });
    });
}

/// Removes a staging folder (or file) that other threads may still be
/// writing into: a replay's workers draw frames into it until the process
/// exits. The folder is first moved aside (`...partial-PID.old`, which the
/// next build of the target also recognises), so that nothing more lands in
/// it by its name (a file created or renamed there after the move fails),
/// then removed until it is gone: a file created between the listing and the
/// last `rmdir` of one pass makes that `rmdir` fail and is removed by the
/// next pass.
fn remove_while_written(staging: &Path) {
    if !std::fs::symlink_metadata(staging).is_ok_and(|m| m.is_dir()) {
        let _ = std::fs::remove_file(staging);
        return;
    }
    let mut aside = staging.as_os_str().to_owned();
    aside.push(".old");
    let aside = PathBuf::from(aside);
    let doomed = if std::fs::rename(staging, &aside).is_ok() {
        aside
    } else {
        staging.to_owned()
    };
    for _ in 0..500 {
        match std::fs::remove_dir_all(&doomed) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                std::thread::sleep(std::time::Duration::from_millis(2));
            }
            _ => return,
        }
    }
}

fn remove_active_and_exit(signal: &str) -> ! {
    // Held to the end: no commit starts after this.
    let active = active();
    let mut said = String::new();
    for (staging, target) in active.iter() {
        remove_while_written(staging);
        let what = if target.exists() {
            "left as it was"
        } else {
            "not written"
        };
        said.push_str(&format!("; {} {what}", target.display()));
    }
    eprintln!("error: interrupted by {signal}{said}");
    std::process::exit(2);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn staging_names_fit_in_255_bytes_whatever_the_pid() {
        let long = "r".repeat(250);
        let target = Path::new("/tmp").join(&long);
        for pid in [1, 4_194_304, u32::MAX] {
            let name = sibling(&target, "partial", pid);
            let name = name.file_name().map_or(0, |n| n.len());
            assert!(name <= NAME_MAX, "{name}");
            assert_eq!(
                name,
                sibling(&target, "partial", 7)
                    .file_name()
                    .map_or(0, |n| n.len())
            );
        }
        let prefixes = [sibling_prefix(&target)];
        let name = sibling(&target, "partial", 42);
        let name = name.file_name().map(|n| n.to_string_lossy().into_owned());
        assert_eq!(staging_pid(&name.unwrap_or_default(), &prefixes), Some(42));
    }
}
