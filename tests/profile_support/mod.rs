//! The kill test of the profile store, shared by `tests/profile.rs` (on
//! the host) and the vcan suite (in the QEMU guest): a child process saves
//! a profile in a tight loop, alternating two values, and is SIGKILLed at
//! random moments; after every kill the file must load and be one of the
//! two values exactly.
//!
//! The child is the test binary itself, re-run on one test: a test binary
//! that includes this module has a test that calls [`writer_if_asked`]
//! (it returns at once unless [`WRITER_DIR_ENV`] is set, so as a test it
//! passes trivially), and passes that test's name to [`writer_command`]:
//!
//! ```ignore
//! #[test]
//! fn profile_kill_writer() {
//!     profile_support::writer_if_asked();
//! }
//!
//! #[test]
//! fn profile_survives_kill() {
//!     let dir = tempfile::tempdir().unwrap();
//!     let report = profile_support::kill_loop(
//!         dir.path(),
//!         || profile_support::writer_command("profile_kill_writer"),
//!         &profile_support::KillOptions::default(),
//!     );
//!     report.assert_meaningful();
//! }
//! ```
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use std::io::{BufRead, BufReader, Read};
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};
use trailer_advisor::core::learn::LearnState;
use trailer_advisor::profile::{Profile, ProfileStore, TrailerName};

/// Set in the child only: the state directory it writes to.
pub const WRITER_DIR_ENV: &str = "TA_PROFILE_KILL_WRITER_DIR";
/// The line the child prints once it is about to save in its loop.
const READY: &str = "profile-writer: saving";
/// The trailer the kill test writes.
pub const TRAILER: &str = "kill-test";

/// The two values the writer alternates, different in every field. Plain
/// literals: the test compares what it loads with these, not with
/// anything the code under test computed.
pub fn value_a() -> Profile {
    Profile {
        name: TrailerName::new(TRAILER).unwrap(),
        trailer_length_m: 4.25,
        trailer_length_sigma_m: 0.0625,
        hitch_offset_m: 1.05,
        hitch_offset_sigma_m: 0.03,
        sensor_offset_deg: 0.8,
        sensor_offset_sigma_deg: 0.05,
        state: LearnState::Learned,
        distance_m: 52.5,
        rows: 105,
        updated_unix_s: 1_797_500_000,
    }
}

pub fn value_b() -> Profile {
    Profile {
        name: TrailerName::new(TRAILER).unwrap(),
        trailer_length_m: 7.123_456_789_012_345,
        trailer_length_sigma_m: 0.1,
        hitch_offset_m: -0.3,
        hitch_offset_sigma_m: 0.017,
        sensor_offset_deg: -1.25,
        sensor_offset_sigma_deg: 0.2,
        state: LearnState::Learning,
        distance_m: 12.0,
        rows: 24,
        updated_unix_s: 1_797_500_100,
    }
}

/// In the child (with [`WRITER_DIR_ENV`] set): saves B, A, B, ... in the
/// state directory it names until killed; never returns. Without it,
/// returns at once.
pub fn writer_if_asked() {
    let Some(dir) = std::env::var_os(WRITER_DIR_ENV) else {
        return;
    };
    let mut store = ProfileStore::open(Path::new(&dir)).unwrap();
    let values = [value_b(), value_a()];
    println!("{READY}");
    use std::io::Write as _;
    std::io::stdout().flush().unwrap();
    for i in 0usize.. {
        if let Err(e) = store.save(&values[i % 2]) {
            eprintln!("profile-writer: {e}");
            std::process::exit(3);
        }
    }
}

/// The test binary itself, to run only `test_name` (the test that calls
/// [`writer_if_asked`]).
pub fn writer_command(test_name: &str) -> Command {
    let mut command = Command::new(std::env::current_exe().unwrap());
    command.args([test_name, "--exact", "--nocapture", "--test-threads=1"]);
    command
}

#[derive(Debug, Clone)]
pub struct KillOptions {
    /// Kills wanted.
    pub kills: usize,
    /// Each kill comes a random 0..=`max_delay` after the child says it
    /// is saving.
    pub max_delay: Duration,
    /// The loop stops after this even if fewer kills are done.
    pub time_budget: Duration,
    /// The delays' random seed (printed: a failure can be rerun).
    pub seed: u64,
    /// How long a child may take to say it is saving.
    pub start_timeout: Duration,
}

impl Default for KillOptions {
    fn default() -> Self {
        Self {
            kills: 200,
            max_delay: Duration::from_millis(40),
            time_budget: Duration::from_secs(15),
            seed: 0x5eed_0013,
            start_timeout: Duration::from_secs(10),
        }
    }
}

/// What the kills found (every load was one of the two values, or the
/// loop panicked).
#[derive(Debug, Clone, Default)]
pub struct KillReport {
    pub kills: usize,
    /// Loads that gave value A (the seed and every second save) or B.
    pub held_a: usize,
    pub held_b: usize,
    /// Kills that left the writer's temporary file: the kill came between
    /// creating it and renaming it over the profile, mid-write.
    pub mid_write: usize,
    /// Temporary files left after the loop and one more save (must be 0:
    /// the next save removes a killed writer's).
    pub temps_after_save: usize,
    pub elapsed: Duration,
}

impl KillReport {
    /// The loop proved something: enough kills, the writer got saves in
    /// (B was seen), some kills landed mid-write, and the leftovers were
    /// cleaned.
    pub fn assert_meaningful(&self) {
        assert!(
            self.kills >= 50,
            "only {} kills in the time budget",
            self.kills
        );
        assert!(
            self.held_b > 0,
            "the writer never completed a save: {self:?}"
        );
        assert!(
            self.held_a > 0,
            "the writer never completed a second save: {self:?}"
        );
        assert!(self.mid_write > 0, "no kill landed mid-write: {self:?}");
        assert_eq!(self.temps_after_save, 0, "{self:?}");
    }
}

fn temp_files(trailers: &Path) -> Vec<String> {
    std::fs::read_dir(trailers)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".tmp-"))
        .collect()
}

/// xorshift64*: reproducible delays without a dependency.
fn next_random(state: &mut u64) -> u64 {
    *state ^= *state >> 12;
    *state ^= *state << 25;
    *state ^= *state >> 27;
    state.wrapping_mul(0x2545_f491_4f6c_dd1d)
}

/// Seeds `dir` with value A, then kills writers (from `writer`, which
/// [`kill_loop`] gives the env var) at random moments; after each kill,
/// loads the profile and panics unless it is exactly A or B, and checks
/// that the listing ignores a temporary file left behind.
pub fn kill_loop(dir: &Path, writer: impl Fn() -> Command, options: &KillOptions) -> KillReport {
    let start = Instant::now();
    let name = TrailerName::new(TRAILER).unwrap();
    let mut store = ProfileStore::open(dir).unwrap();
    store.save(&value_a()).unwrap();
    let trailers = dir.join("trailers");
    let (a, b) = (value_a(), value_b());
    let mut report = KillReport::default();
    let mut seed = options.seed.max(1);
    while report.kills < options.kills && start.elapsed() < options.time_budget {
        let mut child = writer()
            .env(WRITER_DIR_ENV, dir)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let stdout = child.stdout.take().unwrap();
        let (ready_tx, ready_rx) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                // libtest may put it after its own `test NAME ... `.
                if line.ends_with(READY) {
                    let _ = ready_tx.send(());
                }
            }
        });
        if ready_rx.recv_timeout(options.start_timeout).is_err() {
            let _ = child.kill();
            let _ = child.wait();
            let mut stderr = String::new();
            let _ = child.stderr.take().unwrap().read_to_string(&mut stderr);
            panic!("the writer child did not start saving: {stderr}");
        }
        let delay_ns = next_random(&mut seed) % (options.max_delay.as_nanos() as u64 + 1);
        std::thread::sleep(Duration::from_nanos(delay_ns));
        // std's kill is SIGKILL on Unix: no handler, no cleanup, as a
        // power loss would leave the file system (without the page cache).
        if let Ok(Some(status)) = child.try_wait() {
            let mut stderr = String::new();
            let _ = child.stderr.take().unwrap().read_to_string(&mut stderr);
            panic!("the writer child exited by itself ({status}): {stderr}");
        }
        let pid = child.id();
        child.kill().unwrap();
        child.wait().unwrap();
        report.kills += 1;
        let temps = temp_files(&trailers);
        if temps.contains(&format!(".{TRAILER}.toml.tmp-{pid}")) {
            report.mid_write += 1;
        }
        if !temps.is_empty() {
            assert_eq!(store.list().unwrap(), vec![name.clone()], "{temps:?}");
        }
        let loaded = ProfileStore::open(dir)
            .unwrap()
            .load(&name)
            .unwrap_or_else(|e| panic!("kill {}: {e}", report.kills))
            .unwrap_or_else(|| panic!("kill {}: the profile is gone", report.kills));
        if loaded == a {
            report.held_a += 1;
        } else if loaded == b {
            report.held_b += 1;
        } else {
            panic!("kill {}: neither value: {loaded:?}", report.kills);
        }
    }
    store.save(&value_a()).unwrap();
    report.temps_after_save = temp_files(&trailers).len();
    report.elapsed = start.elapsed();
    println!(
        "profile kill test: {} kills in {:.1} s (delays 0..={} ms, seed {:#x}): \
         {} held A, {} held B, {} mid-write (temporary file left), \
         {} temporary files after the next save",
        report.kills,
        report.elapsed.as_secs_f64(),
        options.max_delay.as_millis(),
        options.seed,
        report.held_a,
        report.held_b,
        report.mid_write,
        report.temps_after_save
    );
    report
}
