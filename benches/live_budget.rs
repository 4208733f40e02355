//! The live resource budget (targets: <= 2 % of one core, peak RSS <= 20 MB):
//! the daemon's work at its real pace for `TA_BUDGET_SECONDS` (default 20)
//! of wall time, on one tokio current-thread runtime as `run` uses: four
//! input messages at 100 Hz (the reference car's steering, wheel speeds and
//! hitch angle from the bundled drive, plus BRAKE_DATA, which the decoder
//! ignores), read at each cycle as `run` reads its socket queue on the
//! timer, the 50 Hz advisory cycle with its TRAILER_ADVISORY frame, and
//! 30 fps rendering at 800x480 RGB565 through the live display (scene,
//! camera, full frame) into memory. CPU time and memory from /proc, as the
//! daemon's summary line reads them. Not in it: the socket system calls and
//! the copy to /dev/fb0 (this host has neither CAN nor a framebuffer; the
//! vcan harness reports the daemon's own CPU and RSS under QEMU).

use std::path::Path;
use std::time::{Duration, Instant};
use trailer_advisor::can::{CanFrame, FrameKind, TimedFrame};
use trailer_advisor::config::Config;
use trailer_advisor::daemon::{Display, ProcessUsage, cpu_percent, status_messages};
use trailer_advisor::overlay::live::LiveDisplay;
use trailer_advisor::pipeline::Pipeline;

fn main() {
    let seconds: u64 = std::env::var("TA_BUDGET_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let Ok(config) = Config::load(&root.join("firmware-config/default.toml")) else {
        eprintln!("live budget: cannot load firmware-config/default.toml");
        std::process::exit(1);
    };
    let (Ok(mut pipeline), Ok(mut display), Ok(log)) = (
        Pipeline::new(&config, None),
        LiveDisplay::offscreen(&config),
        std::fs::read(root.join("drives/park-fig11.log")),
    ) else {
        eprintln!("live budget: cannot build the pipeline, the display or read the drive");
        std::process::exit(1);
    };
    pipeline.place_upright();
    // The drive's frames in 10 ms groups, each with a BRAKE_DATA frame.
    let frames: Vec<TimedFrame> = trailer_advisor::candump::records(&log)
        .filter_map(Result::ok)
        .map(|r| r.timed())
        .collect();
    let Some(t0) = frames.first().map(|f| f.timestamp_ns) else {
        eprintln!("live budget: the drive is empty");
        std::process::exit(1);
    };
    let mut groups: Vec<Vec<CanFrame>> = Vec::new();
    for f in &frames {
        let slot = ((f.timestamp_ns - t0) / 10_000_000) as usize;
        if groups.len() <= slot {
            groups.resize_with(slot + 1, Vec::new);
        }
        groups[slot].push(f.frame);
    }
    let brake = CanFrame {
        id: 0xD0,
        extended: false,
        kind: FrameKind::Classical,
        len: 8,
        data: [0; 64],
    };
    for g in &mut groups {
        g.push(brake);
    }

    let Ok(rt) = tokio::runtime::Builder::new_current_thread()
        .enable_time()
        .build()
    else {
        eprintln!("live budget: cannot start tokio");
        std::process::exit(1);
    };
    let (frames_in, cycles, rendered, usage_before, usage_after, wall) = rt.block_on(async {
        let start = Instant::now();
        let now_ns = || start.elapsed().as_nanos() as i64;
        let mut cycle = tokio::time::interval(Duration::from_millis(20));
        let mut render = tokio::time::interval(Duration::from_secs_f64(1.0 / 30.0));
        // A second to settle (first frame, camera, allocations), then measure.
        let warm = Duration::from_secs(1);
        let end = warm + Duration::from_secs(seconds);
        let (mut n_frames, mut n_cycles, mut n_rendered) = (0u64, 0u64, 0u64);
        let mut group = 0usize;
        let mut latest = None;
        let mut before: Option<(ProcessUsage, Instant)> = None;
        let (mut t_in, mut t_cycle, mut t_render) = (Duration::ZERO, Duration::ZERO, Duration::ZERO);
        loop {
            if before.is_none() && start.elapsed() >= warm {
                before = Some((ProcessUsage::now(), Instant::now()));
                (n_frames, n_cycles, n_rendered) = (0, 0, 0);
                (t_in, t_cycle, t_render) = (Duration::ZERO, Duration::ZERO, Duration::ZERO);
            }
            if start.elapsed() >= end {
                break;
            }
            tokio::select! {
                _ = cycle.tick() => {
                    // The frames the socket queued since the last cycle, with
                    // their arrival times (one 10 ms group each), read first,
                    // as `run` does on its timer.
                    let began = Instant::now();
                    let now = now_ns();
                    while (group as i64) * 10_000_000 <= now {
                        for frame in &groups[group % groups.len()] {
                            let timed = TimedFrame {
                                timestamp_ns: group as i64 * 10_000_000,
                                frame: *frame,
                            };
                            pipeline.ingest(&timed);
                            n_frames += 1;
                        }
                        group += 1;
                    }
                    t_in += began.elapsed();
                    let began = Instant::now();
                    let out = pipeline.cycle_on_timer(now_ns());
                    let any = out.frame.as_ref().map(socketcan::CanAnyFrame::try_from);
                    std::hint::black_box(&any);
                    let status = status_messages(&out);
                    latest = Some((out.advisory, status));
                    n_cycles += 1;
                    t_cycle += began.elapsed();
                }
                _ = render.tick() => {
                    if let Some((advisory, status)) = &latest {
                        let began = Instant::now();
                        display.render(advisory, status);
                        n_rendered += 1;
                        t_render += began.elapsed();
                    }
                }
            }
        }
        let (usage_before, began) = before.unwrap_or((ProcessUsage::now(), Instant::now()));
        let wall = began.elapsed().as_secs_f64();
        println!(
            "in the loop, per second of wall time: ingest {:.2} ms, cycles {:.2} ms, rendering {:.2} ms \
             (per frame {:.0} us)",
            t_in.as_secs_f64() * 1e3 / wall,
            t_cycle.as_secs_f64() * 1e3 / wall,
            t_render.as_secs_f64() * 1e3 / wall,
            t_render.as_secs_f64() * 1e6 / n_rendered.max(1) as f64
        );
        (
            n_frames,
            n_cycles,
            n_rendered,
            usage_before,
            ProcessUsage::now(),
            began.elapsed(),
        )
    });
    let cpu = cpu_percent(&usage_before, &usage_after, wall);
    let secs = wall.as_secs_f64();
    println!(
        "live budget over {secs:.1} s: {:.0} input frames/s, {:.1} cycles/s, {:.1} frames/s rendered 800x480; \
         CPU {} of one core; peak RSS {} KiB",
        frames_in as f64 / secs,
        cycles as f64 / secs,
        rendered as f64 / secs,
        cpu.map_or_else(|| "unknown".to_owned(), |c| format!("{c:.2} %")),
        usage_after.peak_rss_kib.unwrap_or(0)
    );
}
