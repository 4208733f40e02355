//! What the plant effects the advisor's model leaves out do to learning,
//! to the 1 s heading prediction and to the hitch-sensor monitor, through
//! the binary: steering lag (`plant.steering_lag_ms`), hitch-sensor
//! latency (`hitch_latency_ms`), a tyre radius error (`wheel_speed_scale`)
//! and low-speed tyre side-slip (`side_slip_deg_per_mps2`). Each case is a
//! scenario written here (a shipped drive with `[plant]` keys added, or a
//! steering weave), run through `sim`, then `replay`, and judged against
//! closed forms derived below from eq. 5 and against the simulator's
//! ground truth, not against the estimator.
#![allow(clippy::expect_used, clippy::unwrap_used)]

#[path = "bad_input_support/mod.rs"]
mod bad_input_support;
mod common;

use bad_input_support as bi;
use common::drive_files::{HeadingErrors, Truth, csv, num, percentile, summary, windows};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// The default config's rig (`firmware-config/default.toml`).
const HITCH_OFFSET_M: f64 = 1.05;
const CONFIG_LENGTH_M: f64 = 2.5;

/// `[plant]` keys and values.
type PlantKeys<'a> = &'a [(&'a str, f64)];

/// A simulated drive replayed: its review folder and its truth.
struct Replayed {
    review: PathBuf,
    truth: Truth,
}

impl Replayed {
    fn trailer(&self) -> Value {
        summary(&self.review)["trailer"].clone()
    }

    fn learned(&self, key: &str) -> f64 {
        self.trailer()["learned"][key].as_f64().unwrap()
    }

    fn faults(&self) -> Vec<String> {
        self.trailer()["sensor_faults"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| f["fault"].as_str().unwrap().to_owned())
            .collect()
    }

    /// The learned length and its σ once `distance_m` has been travelled.
    fn length_at(&self, distance_m: f64) -> (f64, f64) {
        let at = self.truth.time_at_travel(distance_m);
        let rows = csv(&self.review.join("advisory.csv"));
        let row = rows
            .iter()
            .find(|r| num(r, "time_s").unwrap() >= at - 1e-6)
            .unwrap();
        (
            num(row, "learned_length_m").unwrap(),
            num(row, "learned_length_sigma_m").unwrap(),
        )
    }

    /// p90 of the 1 s heading error against the plant, before and after
    /// the learned trailer is in use (deg), with the counts.
    fn heading_p90(&self) -> ((f64, usize), (f64, usize)) {
        let rows = csv(&self.review.join("advisory.csv"));
        let HeadingErrors {
            mut before,
            mut after,
        } = HeadingErrors::of(&rows, &self.truth, 1.0, CONFIG_LENGTH_M);
        let p90 = |v: &mut Vec<f64>| {
            if v.is_empty() {
                f64::NAN
            } else {
                percentile(v, 0.9)
            }
        };
        (
            (p90(&mut before), before.len()),
            (p90(&mut after), after.len()),
        )
    }
}

/// `sim` on `scenario` (TOML text) into `dir/TAG.log`, then `replay` of
/// that log (with the scenario's config) into `dir/TAG`.
fn sim_and_replay(dir: &Path, tag: &str, scenario: &str) -> Replayed {
    let path = dir.join(format!("{tag}-scenario.toml"));
    std::fs::write(&path, scenario).unwrap();
    let log = dir.join(format!("{tag}.log"));
    let run = bi::bin(&["sim", bi::s(&path), "--out", bi::s(&log)]);
    assert_eq!(run.code, Some(0), "{tag}: sim: {}", run.stderr);
    let review = dir.join(tag);
    let run = bi::bin(&[
        "replay",
        bi::s(&log),
        "--out",
        bi::s(&review),
        "--no-render",
    ]);
    assert_eq!(run.code, Some(0), "{tag}: replay: {}", run.stderr);
    Replayed {
        review,
        truth: Truth::read(&log.with_extension("truth.csv")),
    }
}

/// The shipped `drives/NAME.toml` with `plant` added to its `[plant]`
/// (its config named by absolute path, since it is written elsewhere).
fn shipped_with(name: &str, plant: PlantKeys) -> String {
    let text = std::fs::read_to_string(bi::manifest(&format!("drives/{name}.toml"))).unwrap();
    let mut scenario: toml::Table = toml::from_str(&text).unwrap();
    let config = scenario["config"].as_str().unwrap().to_owned();
    let config = bi::manifest("drives").join(config);
    scenario.insert(
        "config".into(),
        toml::Value::String(config.display().to_string()),
    );
    // `noise.KEY` goes to `[noise]`, every other key to `[plant]`.
    for (key, value) in plant {
        let (section, key) = key.split_once('.').unwrap_or(("plant", key));
        scenario
            .entry(section)
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            .as_table_mut()
            .unwrap()
            .insert(key.into(), toml::Value::Float(*value));
    }
    toml::to_string(&scenario).unwrap()
}

/// The true trailer of the weaves: 3.5 m where the config says 2.5 m, a
/// sensor 1.5° high in 0.1° steps (as `drives/learn-from-scratch`).
const WEAVE_TRUE_LENGTH_M: f64 = 3.5;

/// A forward sine weave of the road wheels, `±amplitude_deg` with a period
/// of `period_s`, at `speed_mps` for `duration_s` (as 0.1 s steps, well
/// within the 40 °/s steering rate), after a second standing.
fn weave(
    speed_mps: f64,
    period_s: f64,
    amplitude_deg: f64,
    duration_s: f64,
    plant: PlantKeys,
) -> String {
    let config = bi::manifest("firmware-config/default.toml");
    let mut t = format!(
        "config = {:?}\ndescription = \"sine weave\"\n[start]\nhitch_deg = 0.0\n\
         [noise]\nsteering_wheel_deg = 0.3\nhitch_deg = 0.15\nwheel_speed_mps = 0.01\nseed = 13\n\
         [plant]\ntrailer_length_m = {WEAVE_TRUE_LENGTH_M:?}\nhitch_offset_deg = 1.5\n\
         hitch_quantization_deg = 0.1\n",
        bi::s(&config)
    );
    for (key, value) in plant {
        t.push_str(&format!("{key} = {value:?}\n"));
    }
    t.push_str("[[segment]]\nduration_s = 1.0\nspeed_mps = 0.0\nsteer_deg = 0.0\n");
    let step_s = 0.1;
    for i in 0..(duration_s / step_s).round() as usize {
        let steer =
            amplitude_deg * (std::f64::consts::TAU * (i as f64 + 0.5) * step_s / period_s).sin();
        t.push_str(&format!(
            "[[segment]]\nduration_s = {step_s:?}\nspeed_mps = {speed_mps:?}\nsteer_deg = {steer:.3}\n"
        ));
    }
    t.push_str("[[segment]]\nduration_s = 1.0\nspeed_mps = 0.0\nsteer_deg = 0.0\n");
    t
}

/// The length and hitch offset a first-order fit of eq. 5 learns from a
/// sine weave of angular frequency `omega` (rad per metre) when the road
/// wheels (or the sensor's reading) are behind what the estimator sees by
/// a transfer function whose inverse at `jω` is `inverse_delay`.
///
/// For small angles eq. 5 in the distance domain is
/// `dφ/ds = −a·φ + (1 + b)·κ` (`a = 1/L_T`, `b = L_H/L_T`): the hitch
/// angle follows the curvature through `(1 + b) / (jω + a)`. A delay of
/// the curvature behind the steering sensor, `D(jω)`, or of the reading
/// behind the angle (the same factor on the output of a linear system),
/// makes the response `(1 + b)·D / (jω + a)`, and at one frequency a model
/// of the form `(1 + b') / (jω + a')` fits it exactly: `(jω + a')/(1 + b')
/// = (jω + a)/((1 + b)·D)` gives `b'` from the imaginary part and `a'` from
/// the real one. Least squares on readings of that sine find that exact
/// fit.
fn fitted_under_delay(omega: f64, inverse_delay: (f64, f64)) -> (f64, f64) {
    let a = 1.0 / WEAVE_TRUE_LENGTH_M;
    let b = HITCH_OFFSET_M / WEAVE_TRUE_LENGTH_M;
    let (dr, di) = inverse_delay;
    // (a + jω)(dr + j di) / (1 + b)
    let re = (a * dr - omega * di) / (1.0 + b);
    let im = (a * di + omega * dr) / (1.0 + b);
    let one_plus_b = omega / im;
    let a_fit = re * one_plus_b;
    (1.0 / a_fit, (one_plus_b - 1.0) / a_fit)
}

#[test]
fn a_steering_lag_or_a_late_hitch_reading_lengthens_the_learned_trailer_as_eq_5_says() {
    let tmp = tempfile::tempdir().unwrap();
    let (speed, period_s) = (2.5, 6.0);
    // 60 s of weave: 150 m, ten periods of 15 m.
    let drive = |tag: &str, plant: PlantKeys| {
        sim_and_replay(tmp.path(), tag, &weave(speed, period_s, 8.0, 60.0, plant))
    };
    let omega = std::f64::consts::TAU / (speed * period_s);
    let base = drive("none", &[]);
    let (base_length, base_hitch) = (base.learned("length_m"), base.learned("hitch_offset_m"));
    let base_offset = base.learned("sensor_offset_deg");
    eprintln!(
        "no delay: L_T {base_length:.3} m, L_H {base_hitch:.3} m, offset {base_offset:.3}° (truth 3.5, 1.05, 1.5)"
    );
    assert!((base_length - WEAVE_TRUE_LENGTH_M).abs() < 0.03 * WEAVE_TRUE_LENGTH_M);
    for (key, ms) in [
        ("steering_lag_ms", 100.0),
        ("steering_lag_ms", 200.0),
        ("hitch_latency_ms", 50.0),
        ("hitch_latency_ms", 100.0),
    ] {
        // The lag is first order in time, so in distance at a steady
        // speed `1 / (1 + jω·vτ)`; the latency a pure delay `e^(−jω·vτ)`.
        let d = speed * ms * 1e-3;
        let inverse = if key == "steering_lag_ms" {
            (1.0, omega * d)
        } else {
            ((omega * d).cos(), (omega * d).sin())
        };
        let (length, hitch) = fitted_under_delay(omega, inverse);
        let run = drive(&format!("{key}-{ms}"), &[(key, ms)]);
        let (got_length, got_hitch) = (run.learned("length_m"), run.learned("hitch_offset_m"));
        let offset = run.learned("sensor_offset_deg");
        let length_share = (got_length - base_length) / (length - WEAVE_TRUE_LENGTH_M);
        let hitch_share = (got_hitch - base_hitch) / (hitch - HITCH_OFFSET_M);
        eprintln!(
            "MEASURED {key} = {ms}: L_T {got_length:.3} m (expected {length:.3}: {:.0} % of the shift), L_H {got_hitch:.3} m (expected {hitch:.3}: {:.0} %), offset {offset:.3}°, faults {:?}",
            100.0 * length_share,
            100.0 * hitch_share,
            run.faults()
        );
        // Longer, by 80-105 % of what the closed form says (measured
        // 91-93 %: the fit is at first order in the angles).
        assert!(
            (0.80..=1.05).contains(&length_share),
            "{key} {ms}: {length_share}"
        );
        assert!(
            (0.80..=1.40).contains(&hitch_share),
            "{key} {ms}: {hitch_share}"
        );
        assert!((offset - base_offset).abs() < 0.15, "{key} {ms}: {offset}");
        assert!(run.faults().is_empty(), "{key} {ms}: {:?}", run.faults());
    }
}

#[test]
fn side_slip_shortens_the_trailer_learned_forward_by_k_v_squared() {
    // Each axle moving k·(lateral acceleration) off its wheels' direction,
    // outward, is to first order a rig without slip whose trailer is
    // shorter and whose hitch is further back: the trailer axle's slip
    // velocity `−k·u·|u|·ψ2'` turns `ψ2'·L_T = w` into `ψ2'·(L_T − k·u|u|)
    // = w`, and the rear axle's, `−k·v|v|·ψ1'`, adds to the hitch's
    // `−L_H·ψ1'`. Forward at a steady `v ≈ u` the fit learns
    // `L_T − k·v²` and `L_H + k·v²` (the front axle's slip changes the
    // yaw rate at second order only).
    let tmp = tempfile::tempdir().unwrap();
    for speed in [2.0, 4.0] {
        // The same 15 m period and 150 m of travel at either speed.
        let drive = |tag: &str, plant: PlantKeys| {
            let scenario = weave(speed, 15.0 / speed, 8.0, 150.0 / speed, plant);
            sim_and_replay(tmp.path(), &format!("{tag}-{speed}"), &scenario)
        };
        let base = drive("none", &[]);
        let (base_length, base_hitch) = (base.learned("length_m"), base.learned("hitch_offset_m"));
        for k_deg in [0.3, 1.0] {
            let run = drive(
                &format!("slip-{k_deg}"),
                &[("side_slip_deg_per_mps2", k_deg)],
            );
            let shift = k_deg.to_radians() * speed * speed;
            let (length, hitch) = (run.learned("length_m"), run.learned("hitch_offset_m"));
            let length_share = (base_length - length) / shift;
            let hitch_share = (hitch - base_hitch) / shift;
            eprintln!(
                "MEASURED slip {k_deg}°/(m/s²) at {speed} m/s: L_T {length:.4} m ({:+.4} against no slip; k·v² = {shift:.4}: {:.0} %), L_H {hitch:.4} m ({:+.4}: {:.0} %), faults {:?}",
                length - base_length,
                100.0 * length_share,
                hitch - base_hitch,
                100.0 * hitch_share,
                run.faults()
            );
            // Measured 93-104 %.
            assert!(
                (0.85..=1.15).contains(&length_share),
                "{speed} {k_deg}: {length_share}"
            );
            assert!(
                (0.8..=1.2).contains(&hitch_share),
                "{speed} {k_deg}: {hitch_share}"
            );
            assert!(
                run.faults().is_empty(),
                "{speed} {k_deg}: {:?}",
                run.faults()
            );
        }
    }
}

/// `drives/learn-from-scratch` with `plant` added: what was learned after
/// 50 m and at the end, the 1 s heading error against the plant, faults.
struct LearnFigures {
    run: Replayed,
    at_50: (f64, f64),
    length: f64,
    hitch_offset: f64,
    sensor_offset_deg: f64,
    p90_before: f64,
    p90_after: f64,
    scored_after: usize,
    faults: Vec<String>,
}

fn learn_from_scratch_with(dir: &Path, tag: &str, plant: PlantKeys) -> LearnFigures {
    learn_from_scratch_scenario(dir, tag, shipped_with("learn-from-scratch", plant))
}

/// [`learn_from_scratch_with`], replayed with `learning.hitch_lag_ms =
/// lag_ms` in a copy of the drive's config.
fn learn_from_scratch_lagged(dir: &Path, tag: &str, plant: PlantKeys, lag_ms: f64) -> LearnFigures {
    let config = bi::default_config_with(
        dir,
        &format!("{tag}-config.toml"),
        &format!("[learning]\nhitch_lag_ms = {lag_ms}\n"),
    );
    let mut scenario: toml::Table =
        toml::from_str(&shipped_with("learn-from-scratch", plant)).unwrap();
    scenario.insert(
        "config".into(),
        toml::Value::String(config.display().to_string()),
    );
    learn_from_scratch_scenario(dir, tag, toml::to_string(&scenario).unwrap())
}

fn learn_from_scratch_scenario(dir: &Path, tag: &str, scenario: String) -> LearnFigures {
    let run = sim_and_replay(dir, tag, &scenario);
    let ((p90_before, _), (p90_after, scored_after)) = run.heading_p90();
    let figures = LearnFigures {
        at_50: run.length_at(50.0),
        length: run.learned("length_m"),
        hitch_offset: run.learned("hitch_offset_m"),
        sensor_offset_deg: run.learned("sensor_offset_deg"),
        p90_before,
        p90_after,
        scored_after,
        faults: run.faults(),
        run,
    };
    eprintln!(
        "MEASURED learn-from-scratch {tag}: L_T at 50 m {:.4} ± {:.4} m, at the end {:.4} m, L_H {:.3} m, offset {:.3}°; 1 s heading p90 {:.3}° before, {:.3}° after learning ({} scored); faults {:?}",
        figures.at_50.0,
        figures.at_50.1,
        figures.length,
        figures.hitch_offset,
        figures.sensor_offset_deg,
        figures.p90_before,
        figures.p90_after,
        figures.scored_after,
        figures.faults
    );
    figures
}

/// The scenario's truth for `drives/learn-from-scratch`.
const LEARN_TRUE_LENGTH_M: f64 = 3.5;
const LEARN_TRUE_OFFSET_DEG: f64 = 1.5;

#[test]
fn side_slip_at_a_realistic_size_keeps_the_learning_targets() {
    // 0.3°/(m/s²) per axle: a car tyre's cornering stiffness against its
    // load gives about that.
    let tmp = tempfile::tempdir().unwrap();
    let f = learn_from_scratch_with(tmp.path(), "slip", &[("side_slip_deg_per_mps2", 0.3)]);
    assert!((f.at_50.0 - LEARN_TRUE_LENGTH_M).abs() <= 0.03 * LEARN_TRUE_LENGTH_M);
    assert!((f.sensor_offset_deg - LEARN_TRUE_OFFSET_DEG).abs() <= 0.2);
    assert!(f.p90_after <= 0.25, "{}", f.p90_after);
    assert!(f.faults.is_empty(), "{:?}", f.faults);
}

#[test]
fn a_tyre_radius_error_scales_the_learned_length_by_it() {
    // The wheel speeds read k·v, so every distance the estimator
    // integrates is k times the true one: eq. 5 per reported metre is
    // `dφ/ds_r = (κ(1 + b·cos φ) − a·sin φ)/k` (κ per true metre), which
    // the model `κ(1 + b'·cos φ) − a'·sin φ` matches for cos φ ≈ 1 with
    // `a' = a/k` and `1 + b' = (1 + b)/k`: `L_T' = k·L_T` and
    // `L_H' = L_T + L_H − k·L_T`; the sensor offset is untouched. The
    // hitch angle is then predicted right per reported metre, the
    // vehicle's yaw `k` times too large: the heading prediction moves by
    // `(k − 1)` times the vehicle's true yaw change over the horizon.
    //
    // Without the sensors' noise: rows fall every half reported metre, so
    // k moves them to other readings, and with the drive's noise the
    // lengths at 50 m would differ by about √2·σ(L_T) (0.9 %) whatever k
    // does, more than the 0.5 % this checks.
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let quiet: &[(&str, f64)] = &[
        ("noise.hitch_deg", 0.0),
        ("noise.steering_wheel_deg", 0.0),
        ("noise.wheel_speed_mps", 0.0),
    ];
    let base = learn_from_scratch_with(dir, "none", quiet);
    let base_windows = base_windows(&base);
    for k in [0.97, 1.03] {
        let keys = [quiet, &[("wheel_speed_scale", k)]].concat();
        let f = learn_from_scratch_with(dir, &format!("scale-{k}"), &keys);
        let expected_length = k * LEARN_TRUE_LENGTH_M;
        assert!(
            (f.at_50.0 - expected_length).abs() <= 0.005 * LEARN_TRUE_LENGTH_M,
            "{k}: {}",
            f.at_50.0
        );
        assert!(
            (f.length / base.length - k).abs() <= 0.005,
            "{k}: {} against {}",
            f.length,
            base.length
        );
        let hitch_shift = (1.0 - k) * LEARN_TRUE_LENGTH_M;
        assert!(
            (f.hitch_offset - base.hitch_offset - hitch_shift).abs() <= 0.03,
            "{k}: {}",
            f.hitch_offset
        );
        assert!((f.sensor_offset_deg - LEARN_TRUE_OFFSET_DEG).abs() <= 0.2);
        // The prediction against the one without the error, cycle by
        // cycle (the plant moves alike: only the sensors differ).
        let rows = csv(&f.run.review.join("advisory.csv"));
        let truth = &f.run.truth;
        let mut moved = Vec::new();
        let mut expected = Vec::new();
        for w in windows(&rows, truth, 1.0) {
            let Some(&base_prediction) = base_windows.get(&rows[w.row]["time_s"]) else {
                continue;
            };
            if num(&rows[w.row], "in_use_length_m") == Some(CONFIG_LENGTH_M) {
                continue;
            }
            let yaw = truth.vehicle_yaw_deg[w.to] - truth.vehicle_yaw_deg[w.from];
            moved.push(w.predicted_deg - base_prediction);
            expected.push((k - 1.0) * yaw);
        }
        let mut off: Vec<f64> = moved
            .iter()
            .zip(&expected)
            .map(|(m, e)| (m - e).abs())
            .collect();
        let mut size: Vec<f64> = expected.iter().map(|e| e.abs()).collect();
        let (p90_off, p90_size) = (percentile(&mut off, 0.9), percentile(&mut size, 0.9));
        eprintln!(
            "MEASURED wheel_speed_scale {k}: the prediction moved by (k − 1)·Δψ1 within {p90_off:.3}° (p90; p90 of |(k − 1)·Δψ1| {p90_size:.3}°, {} cycles)",
            off.len()
        );
        assert!(off.len() > 500, "{}", off.len());
        // Measured within 6-7 % of its size.
        assert!(p90_off <= 0.2 * p90_size, "{p90_off} {p90_size}");
        assert!(
            f.p90_after <= base.p90_after + 1.5 * p90_size,
            "{}",
            f.p90_after
        );
        assert!(f.faults.is_empty(), "{k}: {:?}", f.faults);
    }
}

/// The heading predictions of a run after learning, by cycle time.
fn base_windows(f: &LearnFigures) -> std::collections::HashMap<String, f64> {
    let rows = csv(&f.run.review.join("advisory.csv"));
    windows(&rows, &f.run.truth, 1.0)
        .into_iter()
        .filter(|w| num(&rows[w.row], "in_use_length_m") != Some(CONFIG_LENGTH_M))
        .map(|w| (rows[w.row]["time_s"].clone(), w.predicted_deg))
        .collect()
}

#[test]
fn a_steering_lag_or_a_late_hitch_reading_misses_the_length_target_on_learn_from_scratch() {
    // The drive weaves ±10° in 3 s halves at 2.5 m/s: a square wave of
    // 15 m period. Against the closed form at its fundamental
    // ([`fitted_under_delay`]) the measured shift is smaller (its harmonics
    // and the reversing pull less), but in the same direction and of that
    // size.
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let base = learn_from_scratch_with(dir, "none", &[]);
    let (speed, omega) = (2.5, std::f64::consts::TAU / 15.0);
    for (key, ms) in [
        ("steering_lag_ms", 100.0),
        ("hitch_latency_ms", 50.0),
        ("hitch_latency_ms", 100.0),
    ] {
        let f = learn_from_scratch_with(dir, &format!("{key}-{ms}"), &[(key, ms)]);
        let d = speed * ms * 1e-3;
        let inverse = if key == "steering_lag_ms" {
            (1.0, omega * d)
        } else {
            ((omega * d).cos(), (omega * d).sin())
        };
        let (expected, _) = fitted_under_delay(omega, inverse);
        let share = (f.at_50.0 - LEARN_TRUE_LENGTH_M) / (expected - LEARN_TRUE_LENGTH_M);
        eprintln!(
            "MEASURED {key} = {ms}: L_T at 50 m {:+.1} % ({:.0} % of the closed form's {:+.1} %)",
            100.0 * (f.at_50.0 / LEARN_TRUE_LENGTH_M - 1.0),
            100.0 * share,
            100.0 * (expected / LEARN_TRUE_LENGTH_M - 1.0)
        );
        // Longer, past the 3 % target (measured 73-75 % of the closed form).
        assert!(
            f.at_50.0 > 1.05 * LEARN_TRUE_LENGTH_M,
            "{key} {ms}: {}",
            f.at_50.0
        );
        assert!((0.55..=1.0).contains(&share), "{key} {ms}: {share}");
        // The offset target still holds, and learning still helps the
        // prediction, if less than without the delay.
        assert!((f.sensor_offset_deg - LEARN_TRUE_OFFSET_DEG).abs() <= 0.2);
        assert!(f.p90_after > base.p90_after, "{key} {ms}: {}", f.p90_after);
        assert!(
            f.p90_after < f.p90_before / 4.0,
            "{key} {ms}: {}",
            f.p90_after
        );
        assert!(f.faults.is_empty(), "{key} {ms}: {:?}", f.faults);
    }
    // Where the 3 % target ends: about 15 ms at this speed.
    for (key, ms, holds) in [
        ("steering_lag_ms", 10.0, true),
        ("hitch_latency_ms", 10.0, true),
        ("steering_lag_ms", 20.0, false),
        ("hitch_latency_ms", 20.0, false),
    ] {
        let f = learn_from_scratch_with(dir, &format!("{key}-{ms}"), &[(key, ms)]);
        let error = f.at_50.0 / LEARN_TRUE_LENGTH_M - 1.0;
        eprintln!("MEASURED {key} = {ms}: L_T at 50 m {:+.1} %", 100.0 * error);
        assert!(f.at_50.0 > base.at_50.0, "{key} {ms}");
        if holds {
            assert!(error.abs() <= 0.03, "{key} {ms}: {error}");
        }
    }
    // From 200 ms of steering lag on, the fit moves the hitch offset more
    // than the scale check's 0.5 m (a sensor scale error looks the same to
    // the estimator), and the tracker withdraws the advice as `wrong_scale`
    // and keeps the config: a limit, in the README.
    for ms in [200.0, 300.0] {
        let f = learn_from_scratch_with(dir, &format!("lag-{ms}"), &[("steering_lag_ms", ms)]);
        assert_eq!(f.faults, ["wrong_scale"], "{ms}");
        assert_eq!(f.run.trailer()["in_use"]["learned"], false);
    }
}

/// A known delay taken out: the same drives with `learning.hitch_lag_ms`
/// set to the plant's hitch latency (a pure delay) or steering lag (first
/// order, so the pairing is exact only at low frequency) learn the length
/// within the 3 % target again, where without the key they were 9-19 %
/// long (above); the 200 ms lag's false `wrong_scale` is gone.
#[test]
fn a_known_lag_in_the_config_is_taken_out() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    for (key, ms) in [
        ("hitch_latency_ms", 50.0),
        ("hitch_latency_ms", 100.0),
        ("steering_lag_ms", 100.0),
        ("steering_lag_ms", 200.0),
    ] {
        let f = learn_from_scratch_lagged(dir, &format!("known-{key}-{ms}"), &[(key, ms)], ms);
        let error = f.at_50.0 / LEARN_TRUE_LENGTH_M - 1.0;
        eprintln!(
            "MEASURED {key} = {ms} with learning.hitch_lag_ms = {ms}: L_T at 50 m {:+.2} %, offset {:.3}°, heading p90 after learning {:.3}°, faults {:?}",
            100.0 * error,
            f.sensor_offset_deg,
            f.p90_after,
            f.faults
        );
        assert!(error.abs() <= 0.03, "{key} {ms}: {error}");
        assert!((f.sensor_offset_deg - LEARN_TRUE_OFFSET_DEG).abs() <= 0.2);
        assert!(f.faults.is_empty(), "{key} {ms}: {:?}", f.faults);
    }
}

/// Every shipped drive with no sensor fault in it.
const CLEAN_DRIVES: [&str; 7] = [
    "faults",
    "jackknife",
    "park-fig11",
    "park-fig12",
    "semi-reverse",
    "learn-from-scratch",
    "trailer-swap",
];

#[test]
fn no_clean_drive_raises_a_sensor_fault_with_realistic_plant_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let variants: [(&str, PlantKeys); 9] = [
        ("lag-100", &[("steering_lag_ms", 100.0)]),
        ("lag-200", &[("steering_lag_ms", 200.0)]),
        ("lag-300", &[("steering_lag_ms", 300.0)]),
        ("latency-50", &[("hitch_latency_ms", 50.0)]),
        ("latency-100", &[("hitch_latency_ms", 100.0)]),
        ("radius-0.97", &[("wheel_speed_scale", 0.97)]),
        ("radius-1.03", &[("wheel_speed_scale", 1.03)]),
        ("slip-0.3", &[("side_slip_deg_per_mps2", 0.3)]),
        (
            "all",
            &[
                ("steering_lag_ms", 100.0),
                ("hitch_latency_ms", 50.0),
                ("wheel_speed_scale", 1.02),
                ("side_slip_deg_per_mps2", 0.3),
            ],
        ),
    ];
    let mut runs = 0;
    for name in CLEAN_DRIVES {
        for (tag, plant) in variants {
            let run = sim_and_replay(
                tmp.path(),
                &format!("{name}-{tag}"),
                &shipped_with(name, plant),
            );
            let faults = run.faults();
            runs += 1;
            // The limit the length test shows: the lag's fit taken for a
            // scale error (and nothing else).
            if name == "learn-from-scratch" && matches!(tag, "lag-200" | "lag-300") {
                assert_eq!(faults, ["wrong_scale"], "{name} {tag}");
                continue;
            }
            assert!(faults.is_empty(), "{name} {tag}: {:?}", run.trailer());
        }
    }
    eprintln!("MEASURED {runs} clean drives with plant errors: no fault but the 2 lag cases");
}

#[test]
fn driving_off_from_a_large_hitch_angle_is_no_equilibrium_fault() {
    // After a parking manoeuvre: straight ahead from 40° with a trailer
    // 40 % longer than the config's (not learned yet: the monitor allows
    // its length ±2σ). Eq. 5 with the wheels straight decays tan(φ/2) by
    // e over each L_T, so after 3·L_T of the config's (7.5 m) the true
    // 3.5 m trailer is still at 2·atan(tan 20°·e^(−7.5/3.5)) = 4.9°, past
    // the check's 2.5° tolerance; it settles by about 12 m.
    let tmp = tempfile::tempdir().unwrap();
    let config = bi::manifest("firmware-config/default.toml");
    for (length, hitch_deg) in [(3.5_f64, 40.0_f64), (3.5, 60.0), (2.5, 60.0)] {
        let scenario = format!(
            "config = {:?}\ndescription = \"drive off\"\n[start]\nhitch_deg = {hitch_deg:?}\n\
             [noise]\nhitch_deg = 0.15\nseed = 3\n[plant]\ntrailer_length_m = {length:?}\n\
             [[segment]]\nduration_s = 1.0\nspeed_mps = 0.0\nsteer_deg = 0.0\n\
             [[segment]]\nduration_s = 12.0\nspeed_mps = 2.0\nsteer_deg = 0.0\n",
            bi::s(&config)
        );
        let run = sim_and_replay(tmp.path(), &format!("off-{length}-{hitch_deg}"), &scenario);
        let left = 2.0 * ((hitch_deg / 2.0_f64).to_radians().tan() * (-7.5 / length).exp()).atan();
        eprintln!(
            "MEASURED driving off from {hitch_deg}° with a {length} m trailer: {:.1}° left after 7.5 m; faults {:?}",
            left.to_degrees(),
            run.faults()
        );
        assert!(
            run.faults().is_empty(),
            "{length} {hitch_deg}: {:?}",
            run.trailer()
        );
    }
}
