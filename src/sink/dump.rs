//! PNG dumps of overlay frames, off the render path.
//!
//! The renderer calls [`Dumper::offer`] once per frame. The [`DumpSchedule`]
//! decides whether this frame is wanted (on request, e.g. SIGUSR1 through a
//! [`DumpTrigger`]; every N frames; on a change of warning level); only then
//! is the frame copied and handed to the dumper thread over a bounded
//! channel. If the thread is still busy the dump is dropped and counted,
//! never waited for. The thread encodes the PNG, writes it atomically into
//! the dump directory, and removes the oldest dumps beyond the configured
//! count and size.
//!
//! A dump that cannot be written (the directory read-only or missing, the
//! disk full) is counted in [`DumpStats::failed`] and logged with the file
//! and the OS reason — the first failure and then every 2^n-th, so a full
//! disk at 30 fps does not flood the journal — and nothing else changes:
//! no temporary file stays behind, the renderer goes on, and dumps resume
//! once there is room again. An unusable directory at start is logged, not
//! fatal: the overlay matters more than its dumps.

use super::png;
use crate::config::display::DisplayConfig;
use crate::core::warning::WarningLevel;
use crate::overlay::framebuffer::Framebuffer;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;

/// Why a frame was dumped; part of the file name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DumpReason {
    Requested,
    Periodic,
    WarningChange,
}

impl DumpReason {
    pub fn name(self) -> &'static str {
        match self {
            Self::Requested => "requested",
            Self::Periodic => "periodic",
            Self::WarningChange => "warning",
        }
    }
}

/// A handle that asks for the next frame to be dumped; cheap to clone and
/// safe to call from a signal-handling task.
#[derive(Debug, Clone, Default)]
pub struct DumpTrigger(Arc<AtomicBool>);

impl DumpTrigger {
    pub fn request(&self) {
        self.0.store(true, Ordering::Release);
    }

    fn take(&self) -> bool {
        self.0.swap(false, Ordering::AcqRel)
    }
}

/// Which frames are dumped. Pure: the tests drive it frame by frame.
#[derive(Debug, Clone)]
pub struct DumpSchedule {
    pub every_n_frames: u32,
    pub on_warning_change: bool,
    trigger: DumpTrigger,
    last_warning: Option<WarningLevel>,
}

impl DumpSchedule {
    pub fn new(every_n_frames: u32, on_warning_change: bool) -> Self {
        Self {
            every_n_frames,
            on_warning_change,
            trigger: DumpTrigger::default(),
            last_warning: None,
        }
    }

    pub fn trigger(&self) -> DumpTrigger {
        self.trigger.clone()
    }

    /// Whether frame `frame_index` (counting from 0) with this warning is to
    /// be dumped, and why. The first frame sets the warning level without
    /// counting as a change.
    pub fn due(&mut self, frame_index: u64, warning: WarningLevel) -> Option<DumpReason> {
        let changed = self.last_warning.is_some_and(|w| w != warning);
        self.last_warning = Some(warning);
        if self.trigger.take() {
            Some(DumpReason::Requested)
        } else if changed && self.on_warning_change {
            Some(DumpReason::WarningChange)
        } else if self.every_n_frames > 0
            && frame_index.is_multiple_of(u64::from(self.every_n_frames))
        {
            Some(DumpReason::Periodic)
        } else {
            None
        }
    }
}

/// Counters of the dumper, readable while it runs.
#[derive(Debug, Default)]
pub struct DumpStats {
    pub written: AtomicU64,
    /// Dumps dropped because the thread was still busy with earlier ones.
    pub dropped_busy: AtomicU64,
    pub failed: AtomicU64,
    /// Old dumps removed to stay within the limits.
    pub removed: AtomicU64,
}

#[derive(Debug, thiserror::Error)]
pub enum DumpError {
    #[error("cannot start the dumper thread: {0}")]
    Spawn(std::io::Error),
}

/// Where dumps go and how many are kept.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DumpStore {
    pub dir: PathBuf,
    pub max_count: u32,
    pub max_bytes: u64,
}

const PREFIX: &str = "overlay-";

impl DumpStore {
    /// Dump files in the directory, oldest first (the sequence number in
    /// the name orders them), with their sizes.
    pub fn existing(&self) -> Vec<(PathBuf, u64)> {
        let Ok(entries) = std::fs::read_dir(&self.dir) else {
            return Vec::new();
        };
        let mut files: Vec<(PathBuf, u64)> = entries
            .filter_map(Result::ok)
            .filter(|e| {
                let name = e.file_name();
                let name = name.to_string_lossy();
                name.starts_with(PREFIX) && name.ends_with(".png")
            })
            .filter_map(|e| Some((e.path(), e.metadata().ok()?.len())))
            .collect();
        files.sort();
        files
    }

    /// The next sequence number: one past the newest file, so a restart
    /// continues rather than overwrites.
    fn next_sequence(&self) -> u64 {
        self.existing()
            .last()
            .and_then(|(p, _)| {
                let name = p.file_name()?.to_string_lossy().into_owned();
                name.strip_prefix(PREFIX)?.get(..8)?.parse::<u64>().ok()
            })
            .map_or(0, |n| n + 1)
    }

    fn path_for(&self, sequence: u64, frame_index: u64, reason: DumpReason) -> PathBuf {
        self.dir.join(format!(
            "{PREFIX}{sequence:08}-frame{frame_index:08}-{}.png",
            reason.name()
        ))
    }

    /// Writes one PNG and trims the directory, creating the directory
    /// first if it is missing. A PNG larger than the whole byte budget is
    /// refused rather than written. The error names the file and gives the
    /// OS reason.
    pub fn store(&self, path: &Path, bytes: &[u8]) -> Result<u64, String> {
        if bytes.len() as u64 > self.max_bytes {
            return Err(format!(
                "{}: {} bytes exceed display.dump_max_bytes = {}",
                path.display(),
                bytes.len(),
                self.max_bytes
            ));
        }
        std::fs::create_dir_all(&self.dir).map_err(|e| {
            format!(
                "{}: cannot create the dump directory: {e}",
                self.dir.display()
            )
        })?;
        png::write_atomically(path, bytes).map_err(|e| crate::files::error_chain(&e))?;
        Ok(self.trim(path))
    }

    /// Removes the oldest dumps until the count and byte limits hold,
    /// keeping `newest`. Returns how many were removed.
    fn trim(&self, newest: &Path) -> u64 {
        let mut files = self.existing();
        let mut total: u64 = files.iter().map(|(_, n)| n).sum();
        let mut removed = 0;
        while files.len() > self.max_count as usize || total > self.max_bytes {
            let Some((oldest, size)) = files.first().cloned() else {
                break;
            };
            if oldest == newest {
                break;
            }
            if std::fs::remove_file(&oldest).is_ok() {
                removed += 1;
            }
            total = total.saturating_sub(size);
            files.remove(0);
        }
        removed
    }
}

struct Job {
    frame: Framebuffer,
    frame_index: u64,
    reason: DumpReason,
}

/// The dumper: schedule on the render side, PNG writing on its own thread.
#[derive(Debug)]
pub struct Dumper {
    schedule: DumpSchedule,
    sender: Option<SyncSender<Job>>,
    thread: Option<JoinHandle<()>>,
    stats: Arc<DumpStats>,
}

/// Frames waiting for the thread at most; each is a full frame copy.
const QUEUE_FRAMES: usize = 2;

impl Dumper {
    /// Starts the dumper for `[display]`; `None` when no `dump_dir` is set.
    pub fn spawn(config: &DisplayConfig) -> Result<Option<Self>, DumpError> {
        let Some(dir) = &config.dump_dir else {
            return Ok(None);
        };
        let store = DumpStore {
            dir: dir.clone(),
            max_count: config.dump_max_count,
            max_bytes: config.dump_max_bytes,
        };
        let schedule = DumpSchedule::new(config.dump_every_n_frames, config.dump_on_warning_change);
        Self::start(store, schedule).map(Some)
    }

    /// Starts the thread. A directory that cannot be created is logged and
    /// tried again at every dump.
    pub fn start(store: DumpStore, schedule: DumpSchedule) -> Result<Self, DumpError> {
        if let Err(error) = std::fs::create_dir_all(&store.dir) {
            tracing::warn!(
                dir = %store.dir.display(),
                %error,
                "display.dump_dir cannot be created; dumps fail until it can"
            );
        }
        let (sender, receiver) = sync_channel(QUEUE_FRAMES);
        let stats = Arc::new(DumpStats::default());
        let thread_stats = Arc::clone(&stats);
        let thread = std::thread::Builder::new()
            .name("overlay-dumper".into())
            .spawn(move || write_dumps(&store, &receiver, &thread_stats))
            .map_err(DumpError::Spawn)?;
        Ok(Self {
            schedule,
            sender: Some(sender),
            thread: Some(thread),
            stats,
        })
    }

    /// The handle SIGUSR1 handling calls.
    pub fn trigger(&self) -> DumpTrigger {
        self.schedule.trigger()
    }

    pub fn stats(&self) -> &DumpStats {
        &self.stats
    }

    /// Called once per rendered frame: copies and queues the frame if the
    /// schedule wants it. Never blocks.
    pub fn offer(
        &mut self,
        frame_index: u64,
        warning: WarningLevel,
        frame: &Framebuffer,
    ) -> Option<DumpReason> {
        let reason = self.schedule.due(frame_index, warning)?;
        let sender = self.sender.as_ref()?;
        let job = Job {
            frame: frame.clone(),
            frame_index,
            reason,
        };
        match sender.try_send(job) {
            Ok(()) => Some(reason),
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {
                self.stats.dropped_busy.fetch_add(1, Ordering::Relaxed);
                None
            }
        }
    }

    /// Writes what is queued and stops the thread.
    pub fn finish(mut self) -> Arc<DumpStats> {
        self.shutdown();
        Arc::clone(&self.stats)
    }

    fn shutdown(&mut self) {
        self.sender.take();
        if let Some(thread) = self.thread.take()
            && thread.join().is_err()
        {
            tracing::warn!("overlay dumper thread panicked");
        }
    }
}

impl Drop for Dumper {
    fn drop(&mut self) {
        self.shutdown();
    }
}

fn write_dumps(store: &DumpStore, receiver: &Receiver<Job>, stats: &DumpStats) {
    for (sequence, job) in (store.next_sequence()..).zip(receiver.iter()) {
        let path = store.path_for(sequence, job.frame_index, job.reason);
        let result = png::encode(&job.frame)
            .map_err(|e| crate::files::error_chain(&e))
            .and_then(|bytes| store.store(&path, &bytes));
        match result {
            Ok(removed) => {
                stats.written.fetch_add(1, Ordering::Relaxed);
                stats.removed.fetch_add(removed, Ordering::Relaxed);
                tracing::debug!(path = %path.display(), reason = job.reason.name(), "overlay dump");
            }
            Err(error) => {
                let failed = stats.failed.fetch_add(1, Ordering::Relaxed) + 1;
                if failed.is_power_of_two() {
                    tracing::warn!(failed, "overlay dump failed: {error}");
                }
            }
        }
    }
}
