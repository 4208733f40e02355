//! The trailer estimator's cost per cycle (target: <= 2 us): one sample of
//! a 50 Hz weave at 1.5 m/s, with a row every half metre and a stretch
//! closed every 20 m, as on the road; and the estimate (the 3x3 solve and
//! its covariance), which the advisor reads once per cycle.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use trailer_advisor::core::learn::{LearnParams, LearnSample, TrailerEstimator};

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
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
