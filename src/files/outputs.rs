//! The one rule for every command that writes: nothing it did not write is
//! ever replaced.
//!
//! A **folder** output (a review, a folder of reviews, the virtual-steer
//! study, an interactive session) is written only where the folder is new,
//! empty, or one of our own outputs of the same kind. Ours is known by the
//! [`MANIFEST`] it wrote (`manifest.json`: who wrote it, the kind, every file
//! and folder it wrote), not by any one file in it. A folder whose manifest
//! does not list everything in it is refused naming the first file it does
//! not list, so a file a user put there is never deleted.
//!
//! A **file** output is written only where there is nothing, an empty
//! file, a device or FIFO (written in place), or a file of the kind the
//! command writes that we wrote ([`FileKind`]): a PNG carrying our
//! `Software` text chunk, a raw frame of exactly the frame's size, a text
//! file opening with the line we open it with.
//!
//! And no output may be, or hold, one of the command's inputs
//! ([`refuse_inputs`]).

use std::io::Read;
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};

/// The file in each output folder that lists what we wrote there.
pub const MANIFEST: &str = "manifest.json";
/// `written_by` of every manifest, and the `Software` text of every PNG we
/// write.
pub const WRITTEN_BY: &str = "trailer-advisor";

/// What a folder output holds; a folder is replaced only by one of its kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FolderKind {
    /// One log's review (`replay LOG`).
    Review,
    /// One subfolder per log, each a [`FolderKind::Review`] (`replay A B`).
    Reviews,
    /// `sim study virtual-steer`.
    VirtualSteerStudy,
    /// `sim --interactive`.
    InteractiveSession,
}

impl FolderKind {
    /// The manifest's `kind`.
    pub fn tag(self) -> &'static str {
        match self {
            Self::Review => "review",
            Self::Reviews => "reviews",
            Self::VirtualSteerStudy => "virtual-steer study",
            Self::InteractiveSession => "interactive session",
        }
    }

    fn of_tag(tag: &str) -> Option<Self> {
        [
            Self::Review,
            Self::Reviews,
            Self::VirtualSteerStudy,
            Self::InteractiveSession,
        ]
        .into_iter()
        .find(|k| k.tag() == tag)
    }

    /// The folder as a message names it.
    pub fn describe(self) -> &'static str {
        match self {
            Self::Review => "a review folder",
            Self::Reviews => "a folder of reviews (one per log)",
            Self::VirtualSteerStudy => "a virtual-steer study folder",
            Self::InteractiveSession => "an interactive session folder",
        }
    }
}

/// What an output folder holds, as its [`MANIFEST`] says.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Manifest {
    pub written_by: String,
    pub kind: String,
    /// Paths relative to the folder, `/`-separated, sorted; folders end in
    /// `/`.
    pub files: Vec<String>,
}

/// An output that may not be written, or could not be inspected.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// The output holds something that is not ours, or an input.
    #[error("{}: {reason}", path.display())]
    Refused { path: PathBuf, reason: String },
    #[error("{}: {cause}", path.display())]
    Io {
        path: PathBuf,
        // Not `source`: the message holds it already (anyhow's `{:#}`
        // would print it twice).
        cause: std::io::Error,
    },
}

pub fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> OutputError + '_ {
    move |cause| OutputError::Io {
        path: path.to_owned(),
        cause,
    }
}

/// `ENOTDIR`: "Not a directory (os error 20)", as opening a file through a
/// regular file says it.
pub const ENOTDIR: i32 = libc::ENOTDIR;

/// [`std::fs::create_dir_all`], but a path through something that is not a
/// folder (`keep.txt/review`, keep.txt a regular file) is `Not a directory`,
/// as opening a file there says, rather than `File exists`.
pub fn create_folders(path: &Path) -> std::io::Result<()> {
    match std::fs::create_dir_all(path) {
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
            Err(std::io::Error::from_raw_os_error(ENOTDIR))
        }
        other => other,
    }
}

fn refused(path: &Path, reason: String) -> OutputError {
    OutputError::Refused {
        path: path.to_owned(),
        reason,
    }
}

impl Manifest {
    pub fn new(kind: FolderKind, mut files: Vec<String>) -> Self {
        files.sort();
        files.dedup();
        Self {
            written_by: WRITTEN_BY.to_owned(),
            kind: kind.tag().to_owned(),
            files,
        }
    }

    /// Everything under `folder` (but the manifest itself).
    pub fn of_folder(kind: FolderKind, folder: &Path) -> Result<Self, OutputError> {
        Ok(Self::new(kind, walk(folder)?))
    }

    /// The manifest in `folder` if there is one of ours.
    pub fn read(folder: &Path) -> Option<Self> {
        let path = folder.join(MANIFEST);
        let bytes = super::read_capped(&path, 64 << 20, "a manifest").ok()?;
        let manifest: Self = serde_json::from_slice(&bytes).ok()?;
        (manifest.written_by == WRITTEN_BY).then_some(manifest)
    }

    pub fn kind(&self) -> Option<FolderKind> {
        FolderKind::of_tag(&self.kind)
    }

    /// Writes `folder/manifest.json` whole.
    pub fn write(&self, folder: &Path) -> Result<(), OutputError> {
        let path = folder.join(MANIFEST);
        let mut text = serde_json::to_string_pretty(self).map_err(|e| OutputError::Io {
            path: path.clone(),
            cause: std::io::Error::other(e),
        })?;
        text.push('\n');
        super::write_atomically(&path, text.as_bytes()).map_err(|e| OutputError::Io {
            path: e.path,
            cause: e.source,
        })
    }

    fn lists(&self, relative: &str, is_dir: bool) -> bool {
        if is_dir {
            let prefix = format!("{relative}/");
            self.files.iter().any(|f| f.starts_with(&prefix))
        } else {
            self.files.iter().any(|f| f == relative)
        }
    }
}

/// Every file and folder under `folder`, relative, folders with a
/// trailing `/`; the manifest itself left out.
fn walk(folder: &Path) -> Result<Vec<String>, OutputError> {
    let mut out = Vec::new();
    let mut pending = vec![(folder.to_owned(), String::new())];
    while let Some((dir, prefix)) = pending.pop() {
        for entry in std::fs::read_dir(&dir).map_err(io_error(&dir))? {
            let entry = entry.map_err(io_error(&dir))?;
            let name = entry.file_name().to_string_lossy().into_owned();
            let relative = format!("{prefix}{name}");
            if relative == MANIFEST {
                continue;
            }
            let file_type = entry.file_type().map_err(io_error(&entry.path()))?;
            if file_type.is_dir() {
                out.push(format!("{relative}/"));
                pending.push((entry.path(), format!("{relative}/")));
            } else {
                out.push(relative);
            }
        }
    }
    out.sort();
    Ok(out)
}

/// The first entry under `folder` that `manifest` does not list.
fn first_unlisted(folder: &Path, manifest: &Manifest) -> Result<Option<String>, OutputError> {
    Ok(walk(folder)?.into_iter().find(|entry| {
        let (name, is_dir) = match entry.strip_suffix('/') {
            Some(dir) => (dir, true),
            None => (entry.as_str(), false),
        };
        !manifest.lists(name, is_dir)
    }))
}

/// Whether `target` may receive an output folder of `kind`: absent, empty,
/// or ours of that kind with nothing in it that its manifest does not list
/// (for [`FolderKind::Reviews`], whose subfolders are checked one by one,
/// other entries are kept and allowed). Returns the manifest found.
pub fn check_folder(target: &Path, kind: FolderKind) -> Result<Option<Manifest>, OutputError> {
    let Ok(metadata) = std::fs::metadata(target) else {
        // Absent (or not even stat-able: creating it will say why).
        return Ok(None);
    };
    if !metadata.is_dir() {
        return Err(refused(
            target,
            "exists and is not a folder: give --out a folder path".into(),
        ));
    }
    let empty = std::fs::read_dir(target)
        .map_err(io_error(target))?
        .next()
        .is_none();
    if empty {
        return Ok(None);
    }
    let Some(manifest) = Manifest::read(target) else {
        return Err(refused(
            target,
            format!(
                "exists and is not {} (no {MANIFEST} of ours listing its files): choose another --out or remove it",
                kind.describe()
            ),
        ));
    };
    match manifest.kind() {
        Some(k) if k == kind => {}
        other => {
            let holds = other.map_or("another kind of output", FolderKind::describe);
            return Err(refused(
                target,
                format!(
                    "holds {holds} (its {MANIFEST}), not {}: choose another --out or remove it",
                    kind.describe()
                ),
            ));
        }
    }
    if kind != FolderKind::Reviews
        && let Some(foreign) = first_unlisted(target, &manifest)?
    {
        return Err(refused(
            target,
            format!(
                "holds {foreign}, which is not one of the files its {MANIFEST} lists \
                 (not written by trailer-advisor): move it out or choose another --out"
            ),
        ));
    }
    Ok(Some(manifest))
}

/// What a file output must be for us to replace it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum FileKind {
    /// A PNG with our `Software` text chunk (every PNG we encode has one).
    OverlayPng,
    /// Raw framebuffer bytes: an existing file is replaced only when it is
    /// exactly this long (a frame of the same size and format).
    RawFrame { bytes: u64 },
    /// A text file that opens with `prefix`.
    Text {
        prefix: &'static str,
        what: &'static str,
    },
    /// A file whose companion `beside` opens with `prefix` (a drive log is
    /// `sim`'s when its ground-truth CSV is).
    Beside {
        beside: PathBuf,
        prefix: &'static str,
        what: &'static str,
    },
}

impl FileKind {
    fn describe(&self) -> String {
        match self {
            Self::OverlayPng => format!("a PNG {WRITTEN_BY} wrote (with its Software text chunk)"),
            Self::RawFrame { bytes } => format!("a raw frame of this size ({bytes} bytes)"),
            Self::Text { what, .. } | Self::Beside { what, .. } => (*what).to_owned(),
        }
    }

    fn matches(&self, path: &Path, size: u64) -> bool {
        match self {
            Self::OverlayPng => {
                let head = head(path, 4096);
                let text = format!("tEXtSoftware\0{WRITTEN_BY}");
                head.starts_with(b"\x89PNG\r\n\x1a\n")
                    && head.windows(text.len()).any(|w| w == text.as_bytes())
            }
            Self::RawFrame { bytes } => size == *bytes,
            Self::Text { prefix, .. } => head(path, prefix.len()).starts_with(prefix.as_bytes()),
            Self::Beside { beside, prefix, .. } => {
                head(beside, prefix.len()).starts_with(prefix.as_bytes())
            }
        }
    }
}

/// Up to `n` bytes from the start of `path` (none when unreadable).
fn head(path: &Path, n: usize) -> Vec<u8> {
    let mut bytes = Vec::new();
    if let Ok(file) = std::fs::File::open(path) {
        let _ = file.take(n as u64).read_to_end(&mut bytes);
    }
    bytes
}

/// Whether `target` may receive a file output of `kind` through `flag`:
/// absent, empty, a device or FIFO (written in place), or a file of `kind`
/// that we wrote.
pub fn check_file(flag: &str, target: &Path, kind: &FileKind) -> Result<(), OutputError> {
    let Ok(metadata) = std::fs::metadata(target) else {
        return Ok(());
    };
    if metadata.is_dir() {
        return Err(refused(
            target,
            format!("is a folder: give {flag} a file path"),
        ));
    }
    if !metadata.is_file() || metadata.len() == 0 || kind.matches(target, metadata.len()) {
        return Ok(());
    }
    Err(refused(
        target,
        format!(
            "exists and is not {}: choose another {flag} or remove it",
            kind.describe()
        ),
    ))
}

/// The same file (device and inode), both existing.
pub fn same_file(a: &Path, b: &Path) -> bool {
    match (std::fs::metadata(a), std::fs::metadata(b)) {
        (Ok(x), Ok(y)) => x.dev() == y.dev() && x.ino() == y.ino(),
        _ => false,
    }
}

/// Whether the existing `path` lies inside (or is) the existing folder
/// `folder`, links resolved.
pub fn inside(folder: &Path, path: &Path) -> bool {
    match (std::fs::canonicalize(folder), std::fs::canonicalize(path)) {
        (Ok(f), Ok(p)) => p.starts_with(f),
        _ => false,
    }
}

/// One input of a command, named for messages: `("the configuration",
/// path)`.
pub type Input = (&'static str, PathBuf);

/// Refuses an output that is, or (for a folder) holds, one of `inputs`.
pub fn refuse_inputs(
    flag: &str,
    out: &Path,
    folder: bool,
    inputs: &[Input],
) -> Result<(), OutputError> {
    for (what, input) in inputs {
        if same_file(out, input) {
            return Err(refused(
                out,
                format!(
                    "is {what} given as input ({}): choose another {flag}",
                    input.display()
                ),
            ));
        }
        if folder && inside(out, input) {
            return Err(refused(
                out,
                format!(
                    "holds {what} {}, an input: choose an {flag} outside it",
                    input.display()
                ),
            ));
        }
    }
    Ok(())
}

/// Refuses two output flags naming the same file: `[("--out", a), ("--raw",
/// b)]`.
pub fn refuse_same_outputs(outputs: &[(&str, &Path)]) -> Result<(), OutputError> {
    for (i, (flag_a, a)) in outputs.iter().enumerate() {
        for (flag_b, b) in &outputs[i + 1..] {
            let same = a == b || same_file(a, b) || absolute(a) == absolute(b);
            if same {
                return Err(refused(
                    a,
                    format!("given to both {flag_a} and {flag_b}: give each its own file"),
                ));
            }
        }
    }
    Ok(())
}

fn absolute(path: &Path) -> Option<PathBuf> {
    let parent = path.parent().filter(|p| !p.as_os_str().is_empty());
    let parent = std::fs::canonicalize(parent.unwrap_or(Path::new("."))).ok()?;
    Some(parent.join(path.file_name()?))
}

/// `target` relative to the folder `base` (both resolved), or `target`
/// made absolute where no relative path leads there.
pub fn relative_to(target: &Path, base: &Path) -> PathBuf {
    let (Ok(target), Ok(base)) = (std::fs::canonicalize(target), std::fs::canonicalize(base))
    else {
        return std::path::absolute(target).unwrap_or_else(|_| target.to_owned());
    };
    let t: Vec<_> = target.components().collect();
    let b: Vec<_> = base.components().collect();
    let common = t.iter().zip(&b).take_while(|(x, y)| x == y).count();
    if common <= 1 {
        // Only the root in common: the absolute path says more.
        return target;
    }
    let mut relative = PathBuf::new();
    for _ in common..b.len() {
        relative.push("..");
    }
    for c in &t[common..] {
        relative.push(c);
    }
    relative
}

/// The subfolder of each log when several are replayed together: its file
/// stem, made unique with `-2`, `-3`... A log whose stem names nothing
/// (`..log`, `...log`: `.`, `..`; `X.toml` beside it would be the folder
/// itself) is refused, naming the log, however many there are; among
/// several, so is a stem that is the manifest's name.
pub fn review_names(logs: &[PathBuf]) -> Result<Vec<String>, OutputError> {
    let mut seen = std::collections::BTreeSet::new();
    logs.iter()
        .map(|log| {
            let stem = log
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            if stem.is_empty() || stem == "." || stem == ".." {
                return Err(refused(
                    log,
                    format!(
                        "the log's name has no stem ({stem:?}) to name its review folder, \
                         scenario (X.toml) and ground truth (X.truth.csv) after: rename it"
                    ),
                ));
            }
            if logs.len() > 1 && stem == MANIFEST {
                return Err(refused(
                    log,
                    format!("its review folder would be named {MANIFEST}: rename the log"),
                ));
            }
            let mut name = stem.clone();
            let mut n = 1;
            while !seen.insert(name.clone()) {
                n += 1;
                name = format!("{stem}-{n}");
            }
            Ok(name)
        })
        .collect()
}

/// Prepares `out` for one review per log: refuses a folder that is not new,
/// empty or a folder of reviews, writes its manifest (the subfolders of
/// earlier runs still there, and these) and returns each log's subfolder.
pub fn prepare_reviews(out: &Path, names: &[String]) -> Result<Vec<PathBuf>, OutputError> {
    let old = check_folder(out, FolderKind::Reviews)?;
    create_folders(out).map_err(io_error(out))?;
    let mut files: Vec<String> = old
        .map(|m| m.files)
        .unwrap_or_default()
        .into_iter()
        .filter(|f| out.join(f).exists())
        .collect();
    files.extend(names.iter().map(|n| format!("{n}/")));
    Manifest::new(FolderKind::Reviews, files).write(out)?;
    Ok(names.iter().map(|n| out.join(n)).collect())
}

/// After the reviews of [`prepare_reviews`]: the manifest lists only the
/// subfolders (and older files) that are there, so one whose log failed is
/// not claimed; a folder `created` by this run in which no review was
/// written is removed again, so a run that wrote nothing leaves nothing.
pub fn settle_reviews(out: &Path, created: bool) -> Result<(), OutputError> {
    let files: Vec<String> = check_folder(out, FolderKind::Reviews)?
        .map(|m| m.files)
        .unwrap_or_default()
        .into_iter()
        .filter(|f| out.join(f).exists())
        .collect();
    if files.is_empty() && created {
        let manifest = out.join(MANIFEST);
        std::fs::remove_file(&manifest).map_err(io_error(&manifest))?;
        // Only if empty: anything else there is not ours to remove.
        let _ = std::fs::remove_dir(out);
        return Ok(());
    }
    Manifest::new(FolderKind::Reviews, files).write(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_paths_climb_to_the_common_folder() {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let a = dir.path().join("a/b");
        let c = dir.path().join("c");
        std::fs::create_dir_all(&a).unwrap_or_else(|e| panic!("{e}"));
        std::fs::create_dir_all(&c).unwrap_or_else(|e| panic!("{e}"));
        std::fs::write(c.join("x.toml"), "").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(
            relative_to(&c.join("x.toml"), &a),
            Path::new("../../c/x.toml")
        );
    }
}
