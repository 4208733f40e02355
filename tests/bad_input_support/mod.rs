//! Helpers of the command-line and file rows of the bad-input table: running
//! the real binary, a read-only directory and a full disk that work as root
//! (root ignores file modes), and the log lines of the library.
//!
//! How each is made, in order of preference:
//! - read-only directory: a tmpfs mounted `ro` (EROFS, "Read-only file
//!   system"); without the right to mount, `chattr +i` (EPERM, "Operation not
//!   permitted"); without that, mode 0555, which holds for a non-root user
//!   (EACCES, "Permission denied"). Each is probed before use: creating a
//!   file in it must fail.
//! - full disk: a 64 KiB tmpfs (ENOSPC, "No space left on device"). Without
//!   the right to mount (a container without CAP_SYS_ADMIN), the command runs
//!   under `ulimit -f 16` with SIGXFSZ ignored, so every write past 8 KiB
//!   (16 KiB where sh is bash) fails with EFBIG ("File too large"); in-process
//!   tests then rerun themselves in a child under that limit.
//!   `BAD_INPUT_NO_MOUNT=1` forces the fallback, to test it where mounting
//!   works.
#![allow(clippy::expect_used, clippy::unwrap_used)]
#![allow(dead_code)]

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

pub const BIN: &str = env!("CARGO_BIN_EXE_trailer-advisor");

pub fn manifest(relative: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(relative)
}

/// `firmware-config/default.toml` with its DBC path made absolute and
/// `extra` appended (sections it lacks, such as `[learning]`), written to
/// `dir/name`.
pub fn default_config_with(dir: &Path, name: &str, extra: &str) -> PathBuf {
    let text = std::fs::read_to_string(manifest("firmware-config/default.toml")).unwrap();
    let dbc = manifest("dbc/reference.dbc");
    let text = text.replace(
        "dbc = \"../dbc/reference.dbc\"",
        &format!("dbc = {:?}", dbc.display().to_string()),
    );
    let path = dir.join(name);
    std::fs::write(&path, format!("{text}\n{extra}")).unwrap();
    path
}

/// What a command did.
#[derive(Debug)]
pub struct Run {
    pub code: Option<i32>,
    pub stdout: String,
    pub stderr: String,
}

impl Run {
    /// The first line of stderr (clap adds usage lines after it).
    pub fn first_line(&self) -> &str {
        self.stderr.lines().next().unwrap_or("")
    }
}

fn finish(out: Output) -> Run {
    Run {
        code: out.status.code(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

/// Runs `command` in the manifest directory (where the default config and
/// the bundled drives are), killing it after `limit`: a command that reads
/// `/dev/zero` to its end would otherwise hang the test instead of failing
/// it.
pub fn run_for(mut command: Command, limit: Duration) -> Run {
    command
        .current_dir(manifest(""))
        .env("RUST_LOG", "warn")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let mut child = command.spawn().unwrap();
    let start = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            return finish(child.wait_with_output().unwrap());
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let out = child.wait_with_output().unwrap();
            panic!(
                "{command:?} still running after {limit:?}; stderr: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// The binary with `args`, at most 60 s.
pub fn bin(args: &[&str]) -> Run {
    let mut c = Command::new(BIN);
    c.args(args);
    run_for(c, Duration::from_secs(60))
}

pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Every regular file under `dir`, relative, sorted (what a failed command
/// left behind).
pub fn files_under(dir: &Path) -> Vec<String> {
    fn walk(dir: &Path, base: &Path, out: &mut Vec<String>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for e in entries {
            let path = e.unwrap().path();
            if path.is_dir() {
                walk(&path, base, out);
            } else {
                out.push(path.strip_prefix(base).unwrap().display().to_string());
            }
        }
    }
    let mut out = Vec::new();
    walk(dir, dir, &mut out);
    out.sort();
    out
}

/// Every entry (files and folders) directly in `dir`, sorted.
pub fn entries(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

fn mount_tmpfs(dir: &Path, options: &str) -> bool {
    if std::env::var_os("BAD_INPUT_NO_MOUNT").is_some() {
        return false;
    }
    Command::new("mount")
        .args(["-t", "tmpfs", "-o", options, "bad-input", s(dir)])
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

fn umount(dir: &Path) {
    let ok = Command::new("umount")
        .arg(dir)
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        // Busy (a file still open): detach it; it goes with the last user.
        let _ = Command::new("umount").arg("-l").arg(dir).status();
    }
}

fn can_create_in(dir: &Path) -> bool {
    let probe = dir.join(".probe");
    let created = std::fs::File::create(&probe).is_ok();
    let _ = std::fs::remove_file(&probe);
    created
}

/// How a [`ReadOnlyDir`] is read-only.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReadOnly {
    Mount,
    Immutable,
    Mode,
}

/// A directory nobody, root included, can create files in.
#[derive(Debug)]
pub struct ReadOnlyDir {
    pub path: PathBuf,
    pub how: ReadOnly,
    _tmp: tempfile::TempDir,
}

impl ReadOnlyDir {
    pub fn new() -> Self {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("ro");
        std::fs::create_dir(&path).unwrap();
        let how = if mount_tmpfs(&path, "ro,size=4k") && !can_create_in(&path) {
            ReadOnly::Mount
        } else if Command::new("chattr")
            .args(["+i", s(&path)])
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
            && !can_create_in(&path)
        {
            ReadOnly::Immutable
        } else {
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o555)).unwrap();
            assert!(
                !can_create_in(&path),
                "no way to make a read-only directory here: mounting, chattr +i and \
                 mode 0555 all leave {} writable",
                path.display()
            );
            ReadOnly::Mode
        };
        println!("read-only directory: {how:?}");
        Self {
            path,
            how,
            _tmp: tmp,
        }
    }

    /// The OS reason a write in it fails with.
    pub fn reason(&self) -> &'static str {
        match self.how {
            ReadOnly::Mount => "Read-only file system (os error 30)",
            ReadOnly::Immutable => "Operation not permitted (os error 1)",
            ReadOnly::Mode => "Permission denied (os error 13)",
        }
    }
}

impl Drop for ReadOnlyDir {
    fn drop(&mut self) {
        match self.how {
            ReadOnly::Mount => umount(&self.path),
            ReadOnly::Immutable => {
                let _ = Command::new("chattr").args(["-i", s(&self.path)]).status();
            }
            ReadOnly::Mode => {
                use std::os::unix::fs::PermissionsExt;
                let _ =
                    std::fs::set_permissions(&self.path, std::fs::Permissions::from_mode(0o755));
            }
        }
    }
}

/// Set in the child an in-process test reruns itself in under the file-size
/// limit.
const CHILD: &str = "BAD_INPUT_FSIZE_CHILD";

/// How a [`FullDisk`] is full.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Full {
    /// A 64 KiB tmpfs.
    Tmpfs,
    /// `ulimit -f 16` on the commands run (or on this process, in the child).
    FileSizeLimit,
}

/// A directory on a (nearly) full disk.
#[derive(Debug)]
pub struct FullDisk {
    pub path: PathBuf,
    pub how: Full,
    _tmp: tempfile::TempDir,
}

impl FullDisk {
    pub const TMPFS_BYTES: u64 = 64 << 10;

    pub fn new() -> Self {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("full");
        std::fs::create_dir(&path).unwrap();
        let how = if std::env::var_os(CHILD).is_none()
            && mount_tmpfs(&path, &format!("size={}", Self::TMPFS_BYTES))
        {
            Full::Tmpfs
        } else {
            Full::FileSizeLimit
        };
        println!("full disk: {how:?}");
        Self {
            path,
            how,
            _tmp: tmp,
        }
    }

    /// The OS reason a write on it fails with.
    pub fn reason(&self) -> &'static str {
        match self.how {
            Full::Tmpfs => "No space left on device (os error 28)",
            Full::FileSizeLimit => "File too large (os error 27)",
        }
    }

    /// Fills the tmpfs until at most `free` bytes are left (nothing to do
    /// under the file-size limit: every file stops at 8 KiB anyway). The
    /// filler is `path/filler`.
    pub fn fill_leaving(&self, free: u64) {
        if self.how != Full::Tmpfs {
            return;
        }
        let mut file = std::fs::File::create(self.path.join("filler")).unwrap();
        let want = Self::TMPFS_BYTES.saturating_sub(free) as usize;
        let chunk = vec![0x55u8; 4096];
        let mut written = 0;
        while written < want {
            let n = chunk.len().min(want - written);
            if file.write_all(&chunk[..n]).is_err() {
                break;
            }
            written += n;
        }
        file.sync_all().unwrap();
    }

    /// The binary with `args`, under the file-size limit if that is how
    /// this disk is full.
    pub fn bin(&self, args: &[&str]) -> Run {
        let command = match self.how {
            Full::Tmpfs => {
                let mut c = Command::new(BIN);
                c.args(args);
                c
            }
            Full::FileSizeLimit => {
                let mut c = Command::new("sh");
                c.args(["-c", "trap '' XFSZ; ulimit -f 16; exec \"$0\" \"$@\"", BIN])
                    .args(args);
                c
            }
        };
        run_for(command, Duration::from_secs(120))
    }

    /// For in-process tests: under the file-size limit and not yet in the
    /// child, reruns the test `name` of this binary in a child under the
    /// limit, asserts it passed, and returns `true` (the caller returns).
    pub fn rerun_in_child(&self, name: &str) -> bool {
        if self.how != Full::FileSizeLimit || std::env::var_os(CHILD).is_some() {
            return false;
        }
        let exe = std::env::current_exe().unwrap();
        let mut c = Command::new("sh");
        c.args(["-c", "trap '' XFSZ; ulimit -f 16; exec \"$0\" \"$@\""])
            .arg(exe)
            .args(["--exact", name, "--nocapture", "--test-threads=1"])
            .env(CHILD, "1");
        let run = run_for(c, Duration::from_secs(120));
        println!("child under ulimit -f 16:\n{}{}", run.stdout, run.stderr);
        assert_eq!(run.code, Some(0), "the child failed");
        assert!(run.stdout.contains("1 passed"), "the child ran no test");
        true
    }
}

impl Drop for FullDisk {
    fn drop(&mut self) {
        if self.how == Full::Tmpfs {
            umount(&self.path);
        }
    }
}

/// The library's log lines (`tracing`) from every thread of this process.
static LOG: Mutex<Vec<u8>> = Mutex::new(Vec::new());

struct LogSink;

impl std::io::Write for LogSink {
    fn write(&mut self, bytes: &[u8]) -> std::io::Result<usize> {
        LOG.lock().unwrap().extend_from_slice(bytes);
        Ok(bytes.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// Starts capturing log lines (idempotent).
pub fn capture_log() {
    static INSTALLED: OnceLock<()> = OnceLock::new();
    INSTALLED.get_or_init(|| {
        let subscriber = tracing_subscriber::fmt()
            .with_max_level(tracing::Level::INFO)
            .with_ansi(false)
            .with_writer(|| LogSink)
            .finish();
        tracing::subscriber::set_global_default(subscriber).unwrap();
    });
}

/// The log lines captured so far that contain `needle`.
pub fn log_lines_with(needle: &str) -> Vec<String> {
    let text = String::from_utf8_lossy(&LOG.lock().unwrap()).into_owned();
    text.lines()
        .filter(|l| l.contains(needle))
        .map(str::to_owned)
        .collect()
}

/// Waits until `done` (at most 20 s).
pub fn wait_for(what: &str, done: impl Fn() -> bool) {
    let start = Instant::now();
    while !done() {
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "timed out waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// The `Axes` iTXt chunk of a review plot: every panel's title, ranges
/// and the tick labels drawn, as JSON.
pub fn plot_axes(path: &Path) -> Vec<serde_json::Value> {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .unwrap();
    let chunk = reader
        .info()
        .utf8_text
        .iter()
        .find(|t| t.keyword == "Axes")
        .unwrap_or_else(|| panic!("{}: no Axes chunk", path.display()));
    serde_json::from_str::<serde_json::Value>(&chunk.get_text().unwrap())
        .unwrap()
        .as_array()
        .unwrap()
        .clone()
}

/// The `Software` tEXt chunk of a PNG, if any.
pub fn software_chunk(path: &Path) -> Option<String> {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .unwrap();
    reader
        .info()
        .uncompressed_latin1_text
        .iter()
        .find(|t| t.keyword == "Software")
        .map(|t| t.text.clone())
}
