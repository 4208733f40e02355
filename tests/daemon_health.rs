//! The daemon's schedule and health figures without a bus: the sync-message
//! cycle (`daemon.sync_message`) on a bundled drive, the latency histogram,
//! the /proc readings and the health CAN message's layout against the DBC.
#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use trailer_advisor::can::TimedFrame;
use trailer_advisor::config::Config;
use trailer_advisor::daemon::{LATENCY_EDGES_US, LatencyStats, ProcessUsage, cpu_ns_from_stat};

fn manifest(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// The default config with `[daemon]` lines added, written next to the
/// reference DBC's relative path.
fn config_with(daemon: &str) -> Config {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(manifest("firmware-config/default.toml")).unwrap();
    let text = text.replace(
        "../dbc/reference.dbc",
        manifest("dbc/reference.dbc").to_str().unwrap(),
    );
    let path = dir.path().join("c.toml");
    std::fs::write(&path, format!("{text}\n[daemon]\n{daemon}\n")).unwrap();
    Config::load(&path).unwrap()
}

fn drive_frames() -> Vec<TimedFrame> {
    let log = std::fs::read(manifest("drives/park-fig11.log")).unwrap();
    trailer_advisor::logs::candump::records(&log)
        .map(|r| r.unwrap().timed())
        .collect()
}

const HITCH_KEY: u32 = 0x18FF_2A42 | 0x8000_0000;

#[test]
fn sync_message_cycles_on_every_other_hitch_frame_then_falls_back_to_the_timer() {
    let config = config_with("sync_message = \"HITCH_ANGLE\"");
    let mut pipeline = config.pipeline(None).unwrap();
    assert!(pipeline.synced());
    let frames = drive_frames();
    let hitch_times: Vec<i64> = frames
        .iter()
        .filter(|f| f.frame.key() == HITCH_KEY)
        .map(|f| f.timestamp_ns)
        .collect();
    // The hitch sensor stops at 10 s into the drive: the last 2 s run on the
    // fallback timer.
    let t0 = frames[0].timestamp_ns;
    let cut = t0 + 10_000_000_000;
    let end = t0 + 12_000_000_000;
    let mut cycles = Vec::new();
    for f in frames.iter().filter(|f| f.timestamp_ns < end) {
        if f.frame.key() == HITCH_KEY && f.timestamp_ns >= cut {
            continue;
        }
        pipeline.feed(f, &mut |out| cycles.push(out.advisory.time_ns));
    }
    pipeline.finish(end, &mut |out| cycles.push(out.advisory.time_ns));

    // Before the cut every cycle is at a hitch frame's time, 20 ms apart
    // (the sensor sends every 10 ms).
    let before: Vec<i64> = cycles.iter().copied().filter(|&t| t < cut).collect();
    let first_hitch = hitch_times[0];
    let synced: Vec<i64> = before
        .iter()
        .copied()
        .filter(|&t| t >= first_hitch)
        .collect();
    assert!(synced.len() > 400, "{} synced cycles", synced.len());
    for t in &synced {
        assert!(
            hitch_times.binary_search(t).is_ok(),
            "cycle at {t} is not at a hitch frame"
        );
    }
    for pair in synced.windows(2) {
        let gap = pair[1] - pair[0];
        assert!((15_000_000..=25_000_000).contains(&gap), "gap {gap} ns");
    }
    // After the cut: the first fallback cycle 30 ms after the last synced
    // one, then every 20 ms up to the end.
    let last_synced = *synced.last().unwrap();
    let after: Vec<i64> = cycles
        .iter()
        .copied()
        .filter(|&t| t > last_synced)
        .collect();
    assert_eq!(after[0], last_synced + 30_000_000);
    for pair in after.windows(2) {
        assert_eq!(pair[1] - pair[0], 20_000_000);
    }
    let expected = (end - after[0]) / 20_000_000 + 1;
    assert_eq!(after.len() as i64, expected);
}

#[test]
fn sync_message_must_be_a_mapped_message() {
    let config = config_with("sync_message = \"ENGINE_DATA\"");
    let err = config.pipeline(None).unwrap_err().to_string();
    assert!(
        err.contains("daemon.sync_message = \"ENGINE_DATA\""),
        "{err}"
    );
    assert!(err.contains("HITCH_ANGLE"), "{err}");
}

#[test]
fn the_timer_schedule_is_a_fixed_grid_that_skips_missed_cycles() {
    let config = config_with("");
    let mut pipeline = config.pipeline(None).unwrap();
    assert!(!pipeline.synced());
    assert_eq!(pipeline.next_timer_ns(1_000), 1_000);
    pipeline.cycle_on_timer(1_000);
    assert_eq!(pipeline.next_timer_ns(0), 20_001_000);
    // Late by 2.5 cycles: the grid skips to the next point after now.
    pipeline.cycle_on_timer(70_000_000);
    assert_eq!(pipeline.next_timer_ns(0), 80_001_000);
}

#[test]
fn latency_bins_split_at_their_edges() {
    let mut stats = LatencyStats::default();
    for ns in [0, 24_999, 25_000, 999_999, 1_000_000, 25_000_000] {
        stats.record(ns);
    }
    assert_eq!(stats.count(), 6);
    let hist = stats.histogram();
    assert!(hist.starts_with("<25us:2,<50us:1,"), "{hist}");
    assert!(hist.contains(",<1000us:1,<2000us:1,"), "{hist}");
    assert!(hist.ends_with(",>=20000us:1"), "{hist}");
    assert_eq!(hist.split(',').count(), LATENCY_EDGES_US.len() + 1);
    let (p50, p99, max) = stats.percentiles();
    // Sorted: 0, 24999, 25000, 999999, 1000000, 25000000; p50 index 2.5 → 3.
    assert_eq!((p50, p99, max), (999_999, 25_000_000, 25_000_000));
}

#[test]
fn cpu_time_comes_from_the_fields_after_the_command_name() {
    // A command name with spaces and parentheses; utime 150, stime 50 ticks.
    let line = "4242 (we) ird (name) S 1 4242 4242 0 -1 4194560 100 0 0 0 150 50 0 0 20 0 1 0";
    assert_eq!(cpu_ns_from_stat(line), Some(2_000_000_000));
    assert_eq!(cpu_ns_from_stat("4242 (short) S 1"), None);
    assert_eq!(cpu_ns_from_stat("no parenthesis"), None);
}

#[test]
fn process_usage_sees_cpu_spent_and_memory_held() {
    // This thread spins until its own clock (CLOCK_THREAD_CPUTIME_ID, not
    // the process clock read by the code under test) has run 300 ms: a
    // count of CPU given, however busy the machine (other tests run beside).
    let thread_ns = || {
        let t = nix::time::clock_gettime(nix::time::ClockId::CLOCK_THREAD_CPUTIME_ID)
            .expect("thread CPU clock");
        t.tv_sec() as u64 * 1_000_000_000 + t.tv_nsec() as u64
    };
    let stat_ns = || {
        std::fs::read_to_string("/proc/self/stat")
            .ok()
            .and_then(|s| cpu_ns_from_stat(&s))
            .expect("/proc/self/stat")
    };
    let before = ProcessUsage::now();
    let (thread_before, stat_before) = (thread_ns(), stat_ns());
    let began = std::time::Instant::now();
    let mut x = 0u64;
    while thread_ns() - thread_before < 300_000_000 {
        assert!(
            began.elapsed() < std::time::Duration::from_secs(60),
            "300 ms of CPU not given in 60 s"
        );
        for _ in 0..10_000 {
            x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
        }
    }
    let thread_spent = thread_ns() - thread_before;
    let block = vec![1u8; 32 << 20];
    let after = ProcessUsage::now();
    let stat_spent = stat_ns() - stat_before;
    std::hint::black_box(&block);
    let spent = after.cpu_ns.unwrap() - before.cpu_ns.unwrap();
    // The process ran at least what this thread did, exactly.
    assert!(spent >= thread_spent, "{spent} ns < {thread_spent} ns");
    // The kernel's tick-sampled count of the same (10 ms ticks, a few
    // either way) agrees: the fallback reads the same CPU.
    assert!(stat_spent >= 250_000_000, "stat {stat_spent} ns");
    assert!(after.rss_kib.unwrap() >= 32 * 1024, "{after:?}");
    assert!(
        after.peak_rss_kib.unwrap() >= after.rss_kib.unwrap(),
        "{after:?}"
    );
}
