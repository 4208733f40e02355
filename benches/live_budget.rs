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
use trailer_advisor::daemon::{Display, FramePacer, ProcessUsage, cpu_percent, status_messages};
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
    // The floor: the same 50 Hz timer loop doing nothing, in this process,
    // just before. Each wake-up of a timer costs the machine what it costs
    // (in a nested VM, exits for the timer and the halt); what the daemon
    // adds is the difference.
    let floor = rt.block_on(async {
        let mut cycle = tokio::time::interval(Duration::from_millis(20));
        let mut windows = Vec::new();
        let begin = Instant::now();
        let mut window = (ProcessUsage::now(), Instant::now());
        while begin.elapsed() < Duration::from_secs(seconds.div_ceil(2)) {
            cycle.tick().await;
            if window.1.elapsed() >= Duration::from_secs(1) {
                let now = (ProcessUsage::now(), Instant::now());
                if let Some(c) = cpu_percent(&window.0, &now.0, window.1.elapsed()) {
                    windows.push(c);
                }
                window = now;
            }
        }
        windows
    });
    let run = rt.block_on(async {
        let start = Instant::now();
        let now_ns = || start.elapsed().as_nanos() as i64;
        let mut cycle = tokio::time::interval(Duration::from_millis(20));
        let mut pacer = FramePacer::new(30.0);
        // A second to settle (first frame, camera, allocations), then measure.
        let warm = Duration::from_secs(1);
        let end = warm + Duration::from_secs(seconds);
        let mut run = Run::default();
        let mut group = 0usize;
        let mut window: Option<(ProcessUsage, Instant)> = None;
        let mut first: Option<(ProcessUsage, Instant, u64)> = None;
        loop {
            cycle.tick().await;
            let elapsed = start.elapsed();
            // /proc is read once a second, not every cycle: reading it
            // costs about what a cycle does.
            if elapsed >= warm {
                match &window {
                    None => {
                        let now = (ProcessUsage::now(), Instant::now());
                        first = Some((now.0, now.1, machine_steal_ticks()));
                        run = Run::default();
                        window = Some(now);
                    }
                    Some((usage, at)) if at.elapsed() >= Duration::from_secs(1) => {
                        let now = (ProcessUsage::now(), Instant::now());
                        if let Some(c) = cpu_percent(usage, &now.0, now.1 - *at) {
                            run.windows.push(c);
                        }
                        window = Some(now);
                    }
                    _ => {}
                }
            }
            if elapsed >= end {
                break;
            }
            // The frames the socket queued since the last cycle, with their
            // arrival times (one 10 ms group each), read first, as `run`
            // does on its timer.
            let began = Instant::now();
            let now = now_ns();
            while (group as i64) * 10_000_000 <= now {
                for frame in &groups[group % groups.len()] {
                    let timed = TimedFrame {
                        timestamp_ns: group as i64 * 10_000_000,
                        frame: *frame,
                    };
                    pipeline.ingest(&timed);
                    run.frames += 1;
                }
                group += 1;
            }
            run.t_in += began.elapsed();
            let began = Instant::now();
            let out = pipeline.cycle_on_timer(now_ns());
            let any = out.frame.as_ref().map(socketcan::CanAnyFrame::try_from);
            std::hint::black_box(&any);
            let status = status_messages(&out);
            run.cycles += 1;
            run.t_cycle += began.elapsed();
            // As `run` draws: right after the cycle, when a frame is due.
            if pacer.due(now_ns()) {
                let began = Instant::now();
                display.render(&out.advisory, &status);
                run.rendered += 1;
                run.t_render += began.elapsed();
            }
        }
        if let Some((usage, at, steal)) = first {
            run.wall = at.elapsed();
            run.cpu = cpu_percent(&usage, &ProcessUsage::now(), run.wall);
            run.steal_ticks = machine_steal_ticks().saturating_sub(steal);
        }
        run
    });
    let secs = run.wall.as_secs_f64().max(1e-9);
    let per_s = |d: Duration| d.as_secs_f64() * 1e3 / secs;
    println!(
        "in the loop, per second of wall time: ingest {:.2} ms, cycles {:.2} ms, rendering {:.2} ms \
         (per frame {:.0} us)",
        per_s(run.t_in),
        per_s(run.t_cycle),
        per_s(run.t_render),
        run.t_render.as_secs_f64() * 1e6 / run.rendered.max(1) as f64
    );
    let quantile = |windows: &[f64], q: f64| {
        let mut sorted = windows.to_vec();
        sorted.sort_by(f64::total_cmp);
        sorted
            .get(((sorted.len() as f64 - 1.0) * q).round() as usize)
            .copied()
    };
    let windows = &run.windows;
    let show = |c: Option<f64>| c.map_or_else(|| "unknown".to_owned(), |c| format!("{c:.2} %"));
    // Time the hypervisor gave to others while this machine wanted to run
    // (all its CPUs, USER_HZ ticks): when it is high, CPU time counted here
    // includes waiting for the host.
    let ticks_per_s = 100.0;
    println!(
        "per-second windows ({}): median {}, min {}, max {}; machine steal {:.1} % of a core",
        windows.len(),
        show(quantile(windows, 0.5)),
        show(quantile(windows, 0.0)),
        show(quantile(windows, 1.0)),
        run.steal_ticks as f64 / ticks_per_s / secs * 100.0
    );
    println!(
        "live budget over {secs:.1} s: {:.0} input frames/s, {:.1} cycles/s, {:.1} frames/s rendered 800x480; \
         CPU {} of one core (median of 1 s windows {}); peak RSS {} KiB",
        run.frames as f64 / secs,
        run.cycles as f64 / secs,
        run.rendered as f64 / secs,
        show(run.cpu),
        show(quantile(windows, 0.5)),
        ProcessUsage::now().peak_rss_kib.unwrap_or(0)
    );
    println!(
        "floor: the same 50 Hz loop doing nothing, {} windows: median {}, min {}, max {}",
        floor.len(),
        show(quantile(&floor, 0.5)),
        show(quantile(&floor, 0.0)),
        show(quantile(&floor, 1.0)),
    );
}

/// What one run measured.
#[derive(Debug, Default)]
struct Run {
    frames: u64,
    cycles: u64,
    rendered: u64,
    t_in: Duration,
    t_cycle: Duration,
    t_render: Duration,
    /// CPU per one-second window, percent of one core.
    windows: Vec<f64>,
    wall: Duration,
    cpu: Option<f64>,
    steal_ticks: u64,
}

/// The machine's steal time so far (`/proc/stat`, all CPUs, USER_HZ ticks).
fn machine_steal_ticks() -> u64 {
    std::fs::read_to_string("/proc/stat")
        .ok()
        .and_then(|s| {
            s.lines()
                .next()
                .and_then(|l| l.split_whitespace().nth(8))
                .and_then(|v| v.parse().ok())
        })
        .unwrap_or(0)
}
