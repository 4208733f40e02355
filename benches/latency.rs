//! Input-to-advisory latency inside the daemon (target: p99 <= 1 ms): with
//! `daemon.sync_message = "HITCH_ANGLE"`, the time from a hitch frame in
//! hand to the `TRAILER_ADVISORY` frame ready for the socket: the daemon's
//! state taking the frame (ingest, the cycle with its prediction and paths,
//! the encoding, the status texts for the display) and the SocketCAN frame
//! made of the frame it says to send, on the bundled drive's bus. Criterion
//! gives the median; a second pass times 20 000 cycles one by one and
//! prints the histogram and percentiles the daemon's summary line uses. The
//! kernel's part (a vcan or CAN socket's send and receive) is not in it:
//! this host has no CAN; the vcan harness reports the whole path under QEMU.

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use std::path::Path;
use std::time::{Duration, Instant};
use trailer_advisor::can::TimedFrame;
use trailer_advisor::config::Config;
use trailer_advisor::daemon::{Action, DaemonState, Event, LatencyStats, Outgoing, Setup};

struct Bus {
    daemon: DaemonState,
    frames: Vec<TimedFrame>,
    next: usize,
    offset_ns: i64,
    span_ns: i64,
}

impl Bus {
    fn new() -> Option<Self> {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let text = std::fs::read_to_string(root.join("firmware-config/default.toml")).ok()?;
        let dbc = root.join("dbc/reference.dbc");
        let text = text.replace("../dbc/reference.dbc", dbc.to_str()?);
        let dir = std::env::temp_dir().join(format!("ta-latency-{}", std::process::id()));
        std::fs::create_dir_all(&dir).ok()?;
        let path = dir.join("sync.toml");
        std::fs::write(
            &path,
            format!("{text}\n[daemon]\nsync_message = \"HITCH_ANGLE\"\n"),
        )
        .ok()?;
        let config = Config::load(&path).ok()?;
        let _ = std::fs::remove_dir_all(&dir);
        let setup = Setup {
            config_path: path,
            dbc_override: None,
            bus_name: "latency".into(),
            display_fps: Some(30.0),
            watchdog: None,
        };
        let mut daemon = DaemonState::new(config, setup).ok()?;
        daemon.handle(
            0,
            Event::Started {
                usage: Default::default(),
            },
        );
        daemon.handle(0, Event::BusOpened);
        let log = std::fs::read(root.join("drives/park-fig11.log")).ok()?;
        let frames: Vec<TimedFrame> = trailer_advisor::logs::candump::records(&log)
            .filter_map(Result::ok)
            .map(|r| r.timed())
            .collect();
        let span_ns = frames.last()?.timestamp_ns - frames.first()?.timestamp_ns + 10_000_000;
        Some(Self {
            daemon,
            frames,
            next: 0,
            offset_ns: 0,
            span_ns,
        })
    }

    /// Hands frames to the daemon's state up to the next one that triggers
    /// a cycle, and times that one: ingest, cycle, SocketCAN frame.
    fn next_cycle(&mut self) -> Duration {
        loop {
            if self.next == self.frames.len() {
                self.next = 0;
                self.offset_ns += self.span_ns;
            }
            let mut f = self.frames[self.next];
            self.next += 1;
            f.timestamp_ns += self.offset_ns;
            let began = Instant::now();
            let actions = self.daemon.handle(f.timestamp_ns, Event::Frame(f));
            let advisory = actions.iter().find_map(|a| match a {
                Action::Send {
                    frame,
                    what: Outgoing::Advisory,
                } => Some(frame),
                _ => None,
            });
            if let Some(frame) = advisory {
                let any = socketcan::CanAnyFrame::try_from(frame);
                black_box(&any);
                return began.elapsed();
            }
        }
    }
}

fn latency(c: &mut Criterion) {
    let Some(mut bus) = Bus::new() else {
        eprintln!("latency bench: cannot load the default config or the bundled drive");
        return;
    };
    c.bench_function("hitch frame to TRAILER_ADVISORY (sync cycle)", |b| {
        b.iter_custom(|iters| (0..iters).map(|_| bus.next_cycle()).sum())
    });
    let mut stats = LatencyStats::default();
    for _ in 0..20_000 {
        stats.record(bus.next_cycle().as_nanos() as u64);
    }
    let (p50, p99, max) = stats.percentiles();
    println!(
        "latency over {} cycles: p50 {:.1} us, p99 {:.1} us, max {:.1} us\nhistogram {}",
        stats.count(),
        p50 as f64 / 1e3,
        p99 as f64 / 1e3,
        max as f64 / 1e3,
        stats.histogram()
    );
}

criterion_group!(benches, latency);
criterion_main!(benches);
