//! The trailer estimator's cost per cycle (target: <= 2 us): one sample of
//! a 50 Hz weave at 1.5 m/s, with a row every half metre and a stretch
//! closed every 20 m, as on the road; and the estimate (the 3x3 solve and
//! its covariance), which the advisor reads once per cycle. Then the whole
//! tracker (`core::trailer`: the estimator and the hitch-sensor monitor
//! take the reading as its frame arrives, the scorer and the estimate run
//! each cycle) on the default config's parameters, a new hitch reading
//! every cycle.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use std::path::Path;
use trailer_advisor::config::Config;
use trailer_advisor::core::learn::{LearnParams, LearnSample, TrailerEstimator};
use trailer_advisor::core::model::{Controls, Geometry, RigState};
use trailer_advisor::core::trailer::{HitchReading, TrailerTracker};

fn samples(n: usize) -> Vec<LearnSample> {
    (0..n)
        .map(|k| {
            let t = k as f64 * 0.02;
            LearnSample {
                time_ns: k as i64 * 20_000_000,
                speed_mps: 1.5,
                road_wheel_angle_rad: 0.17 * (t * 0.6).sin(),
                hitch_measured_rad: 0.2 * (t * 0.6 - 0.5).sin(),
            }
        })
        .collect()
}

/// The same weave driven by the model itself (RK4 at 2 ms), so that the
/// monitor finds nothing and the tracker stays on its learning path.
fn driven(geometry: &Geometry, n: usize) -> Vec<LearnSample> {
    let steer = |t: f64| 0.17 * (t * 0.6).sin();
    let mut state = RigState::at_origin(0.0);
    let mut out = Vec::with_capacity(n);
    for k in 0..n {
        let t = k as f64 * 0.02;
        out.push(LearnSample {
            time_ns: k as i64 * 20_000_000,
            speed_mps: 1.5,
            road_wheel_angle_rad: steer(t),
            hitch_measured_rad: state.hitch_angle_rad(),
        });
        for j in 0..10 {
            let controls = Controls {
                speed_mps: 1.5,
                road_wheel_angle_rad: steer(t + (j as f64 + 0.5) * 0.002),
            };
            state = geometry.rk4_step(&state, controls, 0.002);
        }
    }
    out
}

fn bench(c: &mut Criterion) {
    let inputs = samples(3000);
    let mut group = c.benchmark_group("learn");
    group.throughput(Throughput::Elements(inputs.len() as u64));
    group.bench_function("observe_per_cycle", |b| {
        b.iter(|| {
            let mut estimator = TrailerEstimator::new(LearnParams::for_rig(3.0, 1.0, 4.0));
            for s in &inputs {
                estimator.observe(black_box(*s));
            }
            estimator
        })
    });
    group.bench_function("observe_and_estimate_per_cycle", |b| {
        b.iter(|| {
            let mut estimator = TrailerEstimator::new(LearnParams::for_rig(3.0, 1.0, 4.0));
            let mut length = 0.0;
            for s in &inputs {
                estimator.observe(black_box(*s));
                length += estimator.estimate().trailer_length_m;
            }
            length
        })
    });
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("firmware-config/default.toml");
    match Config::load(&path) {
        Ok(config) => {
            let params = config.trailer_params();
            let inputs = driven(&config.geometry(), inputs.len());
            let run = |tracker: &mut TrailerTracker| {
                let mut length = 0.0;
                let mut faults = 0;
                for s in &inputs {
                    // The reading as its frame arrives, then the cycle.
                    tracker.take_reading(
                        Some(s.road_wheel_angle_rad),
                        Some(s.speed_mps),
                        HitchReading {
                            measured_rad: s.hitch_measured_rad,
                            received_ns: s.time_ns,
                        },
                    );
                    let status = tracker.observe(
                        s.time_ns,
                        Some(s.road_wheel_angle_rad),
                        Some(s.speed_mps),
                        Some(s.hitch_measured_rad),
                        Some(black_box(0.01)),
                    );
                    length += status.in_use.trailer_length_m;
                    faults += u32::from(status.fault.is_some());
                }
                (length, faults)
            };
            let (_, faults) = run(&mut TrailerTracker::new(params.clone()));
            if faults > 0 {
                eprintln!(
                    "learn bench: the tracker found a fault in {faults} cycles of a clean drive"
                );
            }
            group.bench_function("tracker_per_cycle", |b| {
                b.iter(|| run(&mut TrailerTracker::new(params.clone())))
            });
        }
        Err(e) => eprintln!("learn bench: {}: {e}", path.display()),
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
