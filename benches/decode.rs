//! Decode plus signal health per frame (target: <= 0.5 us), and candump
//! parse + decode per line (replay target: >= 3 M lines/s), on the
//! reference vehicle's bus: valid frames of its three input messages with
//! counters and CRCs, as the simulator would send them.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use std::path::Path;
use trailer_advisor::can::{
    CanFrame, DbcFile, Decoder, E2eKind, IngestOutcome, MessageEncoder, TimedFrame,
};
use trailer_advisor::config::Config;
use trailer_advisor::logs::candump;

/// 150 cycles (a multiple of the counters' 15) of the three input messages.
fn frames() -> Option<(Decoder, Vec<CanFrame>)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = Config::load(&root.join("firmware-config/default.toml")).ok()?;
    let plan = config.decode_plan(None).ok()?;
    let dbc = DbcFile::load(&root.join("dbc/reference.dbc")).ok()?;
    let mut encoders = Vec::new();
    for m in &plan.messages {
        let mut enc = MessageEncoder::new(
            &dbc,
            &m.name,
            m.e2e,
            m.counter.as_ref().map(|c| c.signal.as_str()),
            m.crc.as_ref().map(|c| c.signal.as_str()),
            m.crc.as_ref().map_or(0, |c| c.data_id),
        )
        .ok()?;
        if m.e2e == E2eKind::None {
            return None;
        }
        for s in ["HitchAngleStatus", "GearPosition"] {
            if let Some(id) = enc.signal(s) {
                enc.set_raw(id, if s == "GearPosition" { 1 } else { 0 });
            }
        }
        encoders.push(enc);
    }
    let mut out = Vec::new();
    for cycle in 0..150 {
        let t = f64::from(cycle) * 0.01;
        for enc in &mut encoders {
            for (name, value) in [
                ("SteeringWheelAngle", 300.0 * (t * 0.5).sin()),
                ("SteeringWheelRate", 150.0 * (t * 0.5).cos()),
                ("WheelSpeedFL", 1.0 + 0.1 * t),
                ("WheelSpeedFR", 1.0 + 0.1 * t),
                ("WheelSpeedRL", 1.0 + 0.1 * t),
                ("WheelSpeedRR", 1.0 + 0.1 * t),
                ("HitchAngle", 20.0 * (t * 0.3).sin()),
            ] {
                if let Some(id) = enc.signal(name) {
                    enc.set(id, value).ok()?;
                }
            }
            out.push(enc.finish());
        }
    }
    Some((Decoder::new(plan), out))
}

fn bench(c: &mut Criterion) {
    let Some((mut decoder, frames)) = frames() else {
        eprintln!("cannot build the reference frames");
        return;
    };
    let period_ns = 10_000_000 / 3;
    let mut group = c.benchmark_group("decode");
    group.throughput(Throughput::Elements(frames.len() as u64));
    let mut now = 0i64;
    group.bench_function("ingest_per_frame", |b| {
        b.iter(|| {
            let mut accepted = 0u32;
            for frame in &frames {
                now += period_ns;
                let outcome = decoder.ingest(black_box(&TimedFrame {
                    timestamp_ns: now,
                    frame: *frame,
                }));
                accepted += u32::from(matches!(
                    outcome,
                    IngestOutcome::Decoded {
                        invalid_roles: 0,
                        ..
                    }
                ));
            }
            accepted
        })
    });
    // Every frame must have been accepted, or the bench measured rejections.
    let counters: Vec<_> = decoder.all_message_counters().map(|(_, c)| c).collect();
    for c in &counters {
        assert_eq!(c.accepted, c.frames, "{c:?}");
    }

    let mut log = Vec::new();
    for (i, frame) in frames.iter().enumerate() {
        let _ = candump::write_line(
            &mut log,
            1_700_000_000_000_000_000 + i as i64 * period_ns,
            "can0",
            frame,
        );
    }
    group.bench_function("candump_parse_and_ingest_per_line", |b| {
        b.iter(|| {
            let mut accepted = 0u32;
            for record in candump::records(black_box(&log)).flatten() {
                now += period_ns;
                let mut timed = record.timed();
                timed.timestamp_ns = now;
                accepted += u32::from(matches!(
                    decoder.ingest(&timed),
                    IngestOutcome::Decoded { .. }
                ));
            }
            accepted
        })
    });
    group.bench_function("candump_parse_per_line", |b| {
        b.iter(|| {
            candump::records(black_box(&log))
                .filter(Result::is_ok)
                .count()
        })
    });
    group.finish();
    c.bench_function("decode/snapshot_all_roles", |b| {
        b.iter(|| decoder.snapshot(black_box(now)).valid_mask())
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
