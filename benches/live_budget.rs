//! The live resource budget (targets: <= 2 % of one core, peak RSS <= 20 MB):
//! the daemon's work at its real pace for `TA_BUDGET_SECONDS` (default 20)
//! of wall time, on one tokio current-thread runtime as `run` uses: four
//! input messages at 100 Hz (the reference car's steering, wheel speeds and
//! hitch angle from the bundled drive, plus BRAKE_DATA, which the decoder
//! ignores), the 50 Hz advisory cycle with its TRAILER_ADVISORY frame, and
//! 30 fps rendering at 800x480 RGB565 as `run` draws (after a cycle, tiles
//! that changed). This host has neither CAN nor a framebuffer, so the I/O
//! is the nearest the kernel offers: a child process (its CPU not counted)
//! sends the frames as datagrams on a Unix socket at their real pace, read
//! at each cycle as `run` reads its CAN socket queue, TRAILER_ADVISORY goes
//! back the same way, and each frame's changed rows are written with
//! `pwrite` to a file as `run` writes them to /dev/fb0. CPU time and memory
//! from /proc, as the daemon's summary line reads them. Before it, the same
//! 50 Hz timer loop doing nothing gives the floor: what a timer wake-up
//! costs on this machine.

use std::os::unix::fs::FileExt;
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use trailer_advisor::can::{CanFrame, FrameKind, TimedFrame};
use trailer_advisor::config::Config;
use trailer_advisor::core::pipeline::Pipeline;
use trailer_advisor::daemon::{FramePacer, ProcessUsage, cpu_percent};
use trailer_advisor::overlay::scene_builder::SceneBuilder;
use trailer_advisor::overlay::status::status_messages;
use trailer_advisor::sink::renderer::Renderer;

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
    let (Ok(mut pipeline), Ok(mut builder), Ok(mut renderer), Ok(log)) = (
        Pipeline::new(&config, None),
        SceneBuilder::new(&config),
        Renderer::offscreen(&config.display),
        std::fs::read(root.join("drives/park-fig11.log")),
    ) else {
        eprintln!("live budget: cannot build the pipeline, the display or read the drive");
        std::process::exit(1);
    };
    pipeline.place_upright();
    // The drive's frames in 10 ms groups, each with a BRAKE_DATA frame.
    let frames: Vec<TimedFrame> = trailer_advisor::logs::candump::records(&log)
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

    if let Some(dir) = std::env::var_os(BUS_ENV) {
        let epoch_ns = std::env::var(EPOCH_ENV)
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or_else(unix_ns);
        bus_child(&PathBuf::from(dir), &groups, seconds, epoch_ns);
        return;
    }
    let dir = std::env::temp_dir().join(format!("ta-live-budget-{}", std::process::id()));
    let (Ok(()), Ok(exe)) = (std::fs::create_dir_all(&dir), std::env::current_exe()) else {
        eprintln!("live budget: cannot make {}", dir.display());
        std::process::exit(1);
    };
    let (Ok(rx), Ok(device)) = (
        UnixDatagram::bind(dir.join("daemon.sock")),
        std::fs::File::create(dir.join("fb0")),
    ) else {
        eprintln!(
            "live budget: cannot bind {}/daemon.sock or make fb0",
            dir.display()
        );
        std::process::exit(1);
    };
    if rx.set_nonblocking(true).is_err() {
        std::process::exit(1);
    }
    let bus_addr = dir.join("bus.sock");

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
    // The bus starts after the floor, so no backlog waits for the loop.
    // Both sides share one clock, the daemon's: it starts here, and the bus
    // stamps each frame with the time since then when it sends it, as the
    // kernel stamps a frame when it arrives (the wall clock carries the
    // origin across the processes; over a minute it does not drift).
    let start = Instant::now();
    let epoch_ns = unix_ns();
    let Ok(mut child) = std::process::Command::new(exe)
        .env(BUS_ENV, &dir)
        .env(EPOCH_ENV, epoch_ns.to_string())
        .env("TA_BUDGET_SECONDS", seconds.to_string())
        .spawn()
    else {
        eprintln!("live budget: cannot start the bus process");
        std::process::exit(1);
    };
    let run = rt.block_on(async {
        let now_ns = || start.elapsed().as_nanos() as i64;
        let mut cycle = tokio::time::interval(Duration::from_millis(20));
        let mut pacer = FramePacer::new(30.0);
        // A second to settle (first frame, camera, allocations), then measure.
        let warm = Duration::from_secs(1);
        let end = warm + Duration::from_secs(seconds);
        let mut run = Run::default();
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
            // The frames the socket queued since the last cycle, read
            // first, as `run` does on its timer.
            let began = Instant::now();
            let mut record = [0u8; RECORD_BYTES];
            while let Ok(n) = rx.recv(&mut record) {
                if let Some(timed) = decode_record(&record[..n]) {
                    pipeline.ingest(&timed);
                    run.frames += 1;
                }
            }
            run.t_in += began.elapsed();
            let began = Instant::now();
            let out = pipeline.cycle_on_timer(now_ns());
            if let Some(frame) = &out.frame {
                let timed = TimedFrame {
                    timestamp_ns: 0,
                    frame: *frame,
                };
                let _ = rx.send_to(&encode_record(&timed), &bus_addr);
            }
            let status = status_messages(&out);
            run.cycles += 1;
            if out.inputs.invalid_roles().is_empty() {
                run.valid_cycles += 1;
            }
            run.t_cycle += began.elapsed();
            // As `run` draws: right after the cycle, when a frame is due,
            // and the rows that changed written to the device.
            if pacer.due(now_ns()) {
                let began = Instant::now();
                builder.observe(&out.advisory);
                let scene = builder.scene(&out.advisory, &status);
                if renderer.render(&scene).is_ok() {
                    let frame = renderer.frame();
                    let stride = frame.stride();
                    for rows in renderer.presented_rows() {
                        run.rows_presented += u64::from(rows.end - rows.start);
                        let (a, b) = (rows.start as usize * stride, rows.end as usize * stride);
                        let _ = device.write_all_at(&frame.bytes()[a..b], a as u64);
                    }
                }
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
    let _ = child.kill();
    let _ = child.wait();
    let _ = std::fs::remove_dir_all(&dir);
    let secs = run.wall.as_secs_f64().max(1e-9);
    let per_s = |d: Duration| d.as_secs_f64() * 1e3 / secs;
    println!(
        "in the loop, per second of wall time: reading frames {:.2} ms, cycles {:.2} ms, rendering \
         and presenting {:.2} ms (per frame {:.0} us, {:.0} of {} rows presented)",
        per_s(run.t_in),
        per_s(run.t_cycle),
        per_s(run.t_render),
        run.t_render.as_secs_f64() * 1e6 / run.rendered.max(1) as f64,
        run.rows_presented as f64 / run.rendered.max(1) as f64,
        config.display.height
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
    // A bus that fell behind (or a clock off) would leave the inputs timed
    // out and the loop on its cheap path: then the figure is not the budget.
    let valid_share = run.valid_cycles as f64 / run.cycles.max(1) as f64;
    println!(
        "cycles with every input valid: {} of {} ({:.1} %)",
        run.valid_cycles,
        run.cycles,
        valid_share * 100.0
    );
    if valid_share < 0.95 {
        eprintln!(
            "live budget: only {:.1} % of the cycles had every input valid (expected >= 95 %): \
             the bus did not keep pace, so the figure above is not the live budget",
            valid_share * 100.0
        );
        std::process::exit(1);
    }
}

/// What one run measured.
#[derive(Debug, Default)]
struct Run {
    frames: u64,
    cycles: u64,
    /// Cycles with every mapped input valid: the bus kept pace.
    valid_cycles: u64,
    rendered: u64,
    rows_presented: u64,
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

/// Names the folder of the sockets, for the bus process.
const BUS_ENV: &str = "TA_BUDGET_BUS";
/// The daemon's start, nanoseconds since the Unix epoch, for the bus process.
const EPOCH_ENV: &str = "TA_BUDGET_EPOCH_NS";

fn unix_ns() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as i64)
}

/// One frame on the socket: timestamp, id, extended, FD,
/// length, 64 data bytes.
const RECORD_BYTES: usize = 8 + 4 + 3 + 64;

fn encode_record(timed: &TimedFrame) -> [u8; RECORD_BYTES] {
    let f = &timed.frame;
    let mut r = [0u8; RECORD_BYTES];
    r[..8].copy_from_slice(&timed.timestamp_ns.to_le_bytes());
    r[8..12].copy_from_slice(&f.id.to_le_bytes());
    r[12] = u8::from(f.extended);
    r[13] = u8::from(matches!(f.kind, FrameKind::Fd { .. }));
    r[14] = f.len;
    r[15..].copy_from_slice(&f.data);
    r
}

fn decode_record(r: &[u8]) -> Option<TimedFrame> {
    let r: &[u8; RECORD_BYTES] = r.try_into().ok()?;
    let mut data = [0u8; 64];
    data.copy_from_slice(&r[15..]);
    Some(TimedFrame {
        timestamp_ns: i64::from_le_bytes(r[..8].try_into().ok()?),
        frame: CanFrame {
            id: u32::from_le_bytes(r[8..12].try_into().ok()?),
            extended: r[12] != 0,
            kind: if r[13] != 0 {
                FrameKind::Fd {
                    brs: false,
                    esi: false,
                }
            } else {
                FrameKind::Classical
            },
            len: r[14],
            data,
        },
    })
}

/// The bus: sends each 10 ms group of frames at its time, each stamped as
/// the kernel would, on the daemon's clock (nanoseconds since `epoch_ns`,
/// the daemon's start on the wall clock) when it is sent, and reads what
/// the daemon sends back, until the daemon is gone.
fn bus_child(dir: &Path, groups: &[Vec<CanFrame>], seconds: u64, epoch_ns: i64) {
    let (Ok(socket), daemon) = (
        UnixDatagram::bind(dir.join("bus.sock")),
        dir.join("daemon.sock"),
    ) else {
        return;
    };
    if socket.set_nonblocking(true).is_err() {
        return;
    }
    let start = Instant::now();
    let mut sink = [0u8; RECORD_BYTES];
    for group in 0usize.. {
        let due = start + Duration::from_millis(10 * group as u64);
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        let timestamp_ns = unix_ns() - epoch_ns;
        for frame in &groups[group % groups.len()] {
            let timed = TimedFrame {
                timestamp_ns,
                frame: *frame,
            };
            // A full queue drops the frame, as a CAN socket's does; the
            // daemon gone ends the bus.
            if let Err(e) = socket.send_to(&encode_record(&timed), &daemon)
                && e.kind() != std::io::ErrorKind::WouldBlock
            {
                return;
            }
        }
        while socket.recv(&mut sink).is_ok() {}
        if start.elapsed() > Duration::from_secs(2 * seconds + 30) {
            return;
        }
    }
}
