//! One full prediction: heading horizon, paths and advice together, for the
//! shipped configurations.

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use std::path::Path;
use trailer_advisor::config::Config;
use trailer_advisor::core::predict::PredictionInput;

fn bench(c: &mut Criterion) {
    for name in ["default", "semi-tractor"] {
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("firmware-config/{name}.toml"));
        let Ok(config) = Config::load(&path) else {
            eprintln!("cannot load {}", path.display());
            return;
        };
        let predictor = config.predictor();
        let input = PredictionInput {
            hitch_angle_rad: 10f64.to_radians(),
            road_wheel_angle_rad: 5f64.to_radians(),
            speed_mps: -1.0,
            requested_virtual_steer_rad: Some(2f64.to_radians()),
        };
        c.bench_function(&format!("predict/{name}"), |b| {
            b.iter(|| predictor.predict(black_box(&input)))
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
