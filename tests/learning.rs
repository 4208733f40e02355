//! Learning the trailer and checking the hitch sensor, through the binary:
//! each plant drive in `drives/` (a true trailer or a sensor that is not
//! the config's, `[plant]` in its scenario) replayed into a review whose
//! `summary.json` and `advisory.csv` are judged against the scenario's own
//! numbers and the simulator's ground truth (`X.truth.csv`), not against
//! the estimator.
#![allow(clippy::expect_used, clippy::unwrap_used)]

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn manifest(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// Replays `drives/NAME.log` (its scenario's config) into `tmp/NAME`.
fn replay(name: &str, tmp: &Path, extra: &[&str]) -> PathBuf {
    let out = tmp.join(name);
    let output = Command::new(env!("CARGO_BIN_EXE_trailer-advisor"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .arg("replay")
        .arg(manifest(&format!("drives/{name}.log")))
        .arg("--out")
        .arg(&out)
        .arg("--no-render")
        .args(extra)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{name}: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    out
}

fn summary(out: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

/// A CSV as rows of column name → text.
fn csv(path: &Path) -> Vec<std::collections::HashMap<String, String>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_owned)
        .collect();
    lines
        .map(|l| {
            header
                .iter()
                .cloned()
                .zip(l.split(',').map(str::to_owned))
                .collect()
        })
        .collect()
}

fn num(row: &std::collections::HashMap<String, String>, key: &str) -> Option<f64> {
    row.get(key).and_then(|v| v.parse().ok())
}

/// The scenario's `[plant]` value (the truth the drive was made with).
fn plant(name: &str, key: &str) -> Option<f64> {
    let text = std::fs::read_to_string(manifest(&format!("drives/{name}.toml"))).unwrap();
    let scenario: toml::Value = toml::from_str(&text).unwrap();
    scenario.get("plant")?.get(key)?.as_float()
}

/// Ground truth: time, |distance| travelled so far, signed speed, trailer
/// yaw (deg).
struct Truth {
    time_s: Vec<f64>,
    travel_m: Vec<f64>,
    speed_mps: Vec<f64>,
    trailer_yaw_deg: Vec<f64>,
}

fn truth(name: &str) -> Truth {
    let rows = csv(&manifest(&format!("drives/{name}.truth.csv")));
    let mut t = Truth {
        time_s: Vec::new(),
        travel_m: Vec::new(),
        speed_mps: Vec::new(),
        trailer_yaw_deg: Vec::new(),
    };
    let mut travel = 0.0;
    for r in &rows {
        let time = num(r, "time_s").unwrap();
        let v = num(r, "speed_mps").unwrap();
        if let Some(&t0) = t.time_s.last() {
            travel += v.abs() * (time - t0);
        }
        t.time_s.push(time);
        t.travel_m.push(travel);
        t.speed_mps.push(v);
        t.trailer_yaw_deg.push(num(r, "trailer_yaw_deg").unwrap());
    }
    t
}

impl Truth {
    fn at(&self, time_s: f64) -> usize {
        self.time_s
            .partition_point(|&t| t < time_s - 1e-6)
            .min(self.time_s.len() - 1)
    }
}

fn percentile(values: &mut [f64], q: f64) -> f64 {
    values.sort_by(f64::total_cmp);
    values[((values.len() - 1) as f64 * q).round() as usize]
}

#[test]
fn a_drive_learns_the_true_trailer_and_sensor_offset_and_predicts_better() {
    let tmp = tempfile::tempdir().unwrap();
    let name = "learn-from-scratch";
    let out = replay(name, tmp.path(), &[]);
    let true_length = plant(name, "trailer_length_m").unwrap();
    let true_offset = plant(name, "hitch_offset_deg").unwrap();
    let truth = truth(name);
    let rows = csv(&out.join("advisory.csv"));

    // After 50 m of driving with steering (the drive's first 56 m weave),
    // the length is within 3 % and the 2σ band holds the truth.
    let at_50 = truth.time_s[truth.travel_m.partition_point(|&d| d < 50.0)];
    let row = rows
        .iter()
        .find(|r| num(r, "time_s").unwrap() >= at_50 - 1e-6)
        .unwrap();
    let length = num(row, "learned_length_m").unwrap();
    let sigma = num(row, "learned_length_sigma_m").unwrap();
    eprintln!(
        "at 50 m (t = {at_50:.2} s): L_T {length:.4} ± {sigma:.4} m (truth {true_length}, config 2.5)"
    );
    assert!(
        (length - true_length).abs() <= 0.03 * true_length,
        "{length}"
    );
    assert!(
        (length - true_length).abs() <= 2.0 * sigma,
        "{length} ± {sigma}"
    );

    // After the 100 m straight: the offset within 0.2°, and in use.
    let s = summary(&out);
    let t = &s["trailer"];
    let offset = t["learned"]["sensor_offset_deg"].as_f64().unwrap();
    eprintln!("end: {t}");
    assert!((offset - true_offset).abs() <= 0.2, "{offset}");
    assert_eq!(t["state"], "differs_from_profile");
    assert_eq!(t["in_use"]["learned"], true);
    assert!(t["sensor_faults"].as_array().unwrap().is_empty());

    // The 1 s heading prediction against the plant: the trailer's true
    // yaw change over the next second, where the speed and the steering
    // the prediction assumed held (as the truth says), before and after
    // the learned trailer is in use.
    let horizon = 1.0;
    let mut before = Vec::new();
    let mut after = Vec::new();
    for r in &rows {
        let (Some(time), Some(predicted)) = (num(r, "time_s"), num(r, "pred_heading_change_deg"))
        else {
            continue;
        };
        let i = truth.at(time);
        let j = truth.at(time + horizon);
        if (truth.time_s[j] - time - horizon).abs() > 0.006 || truth.speed_mps[i].abs() < 0.2 {
            continue;
        }
        let held = (i..=j).all(|k| (truth.speed_mps[k] - truth.speed_mps[i]).abs() < 0.05);
        let steer = |k: usize| truth_road_wheel(name, k);
        if !held || (i..=j).any(|k| (steer(k) - steer(i)).abs() > 0.5) {
            continue;
        }
        let realised = truth.trailer_yaw_deg[j] - truth.trailer_yaw_deg[i];
        let error = (predicted - realised).abs();
        let learned = num(r, "in_use_length_m").unwrap() != 2.5;
        if learned { &mut after } else { &mut before }.push(error);
    }
    let (nb, na) = (before.len(), after.len());
    let p90_before = percentile(&mut before, 0.9);
    let p90_after = percentile(&mut after, 0.9);
    eprintln!(
        "1 s heading error against the plant: p90 {p90_before:.3}° before learning ({nb}), {p90_after:.3}° after ({na})"
    );
    assert!(na > 500 && nb > 50, "{nb} {na}");
    assert!(p90_after <= 0.25, "{p90_after}");
    assert!(p90_before > 2.0 * p90_after, "{p90_before} {p90_after}");
}

/// The truth's road-wheel angle at row `k` (read once per drive).
fn truth_road_wheel(name: &str, k: usize) -> f64 {
    use std::sync::OnceLock;
    static CACHE: OnceLock<std::sync::Mutex<std::collections::HashMap<String, Vec<f64>>>> =
        OnceLock::new();
    let cache = CACHE.get_or_init(Default::default);
    let mut cache = cache.lock().unwrap();
    let column = cache.entry(name.to_owned()).or_insert_with(|| {
        csv(&manifest(&format!("drives/{name}.truth.csv")))
            .iter()
            .map(|r| num(r, "road_wheel_deg").unwrap())
            .collect()
    });
    column[k]
}

/// Travel between `from_s` and `to_s` (|distance|, or only reversing).
fn travel(truth: &Truth, from_s: f64, to_s: f64, reversing_only: bool) -> f64 {
    let (i, j) = (truth.at(from_s), truth.at(to_s));
    (i..j)
        .filter(|&k| !reversing_only || truth.speed_mps[k] < 0.0)
        .map(|k| truth.speed_mps[k].abs() * (truth.time_s[k + 1] - truth.time_s[k]))
        .sum()
}

fn first_fault(out: &Path) -> (String, f64) {
    let s = summary(out);
    let faults = s["trailer"]["sensor_faults"].as_array().unwrap().clone();
    assert!(!faults.is_empty(), "no fault found: {}", s["trailer"]);
    (
        faults[0]["fault"].as_str().unwrap().to_owned(),
        faults[0]["time_s"].as_f64().unwrap(),
    )
}

#[test]
fn each_sensor_fault_is_found_within_its_travel_and_withdraws_the_advice() {
    let tmp = tempfile::tempdir().unwrap();
    let length: f64 = 2.5; // the default config's trailer, the plant's too
    for (name, fault, onset_key, limit_m, reversing_only) in [
        (
            "hitch-stuck",
            "stuck",
            "hitch_stuck_at_s",
            2.0 * length,
            false,
        ),
        (
            "hitch-bias-step",
            "bias_step",
            "hitch_bias_step_at_s",
            3.0 * length,
            false,
        ),
        ("hitch-wrong-sign", "wrong_sign", "", 1.0, true),
        ("hitch-wrong-scale", "wrong_scale", "", 30.0, false),
    ] {
        let out = replay(name, tmp.path(), &[]);
        let (found, at_s) = first_fault(&out);
        let onset = if onset_key.is_empty() {
            0.0
        } else {
            plant(name, onset_key).unwrap()
        };
        let truth = truth(name);
        let travelled = travel(&truth, onset, at_s, reversing_only);
        eprintln!(
            "{name}: {found} at {at_s:.2} s, {travelled:.2} m {}after the onset at {onset} s (limit {limit_m} m)",
            if reversing_only { "of reversing " } else { "" }
        );
        assert_eq!(found, fault, "{name}");
        assert!(at_s >= onset, "{name}: found before the fault began");
        assert!(travelled <= limit_m, "{name}: {travelled} m");
        // From then on the advice is withdrawn, saying why.
        for r in csv(&out.join("advisory.csv")) {
            if num(&r, "time_s").unwrap() >= at_s + 0.02 {
                assert_eq!(r["sensor_fault"], fault, "{name}");
                assert_eq!(r["advice"], "", "{name}");
                assert_eq!(r["warning_level"], "3", "{name}");
                assert!(r["invalid"].contains("hitch_angle: implausible"), "{name}");
            }
        }
    }
}

#[test]
fn no_clean_drive_raises_a_sensor_fault() {
    let tmp = tempfile::tempdir().unwrap();
    for name in [
        "faults",
        "jackknife",
        "park-fig11",
        "park-fig12",
        "semi-reverse",
        "learn-from-scratch",
        "trailer-swap",
    ] {
        let out = replay(name, tmp.path(), &[]);
        let s = summary(&out);
        assert_eq!(
            s["trailer"]["sensor_faults"],
            serde_json::json!([]),
            "{name}: {}",
            s["trailer"]
        );
    }
}

#[test]
fn a_new_trailer_hitched_mid_drive_is_learned_afresh() {
    let tmp = tempfile::tempdir().unwrap();
    let out = replay("trailer-swap", tmp.path(), &[]);
    let text = std::fs::read_to_string(manifest("drives/trailer-swap.toml")).unwrap();
    let scenario: toml::Value = toml::from_str(&text).unwrap();
    let swap = &scenario["trailer_swap"][0];
    let new_length = swap["trailer_length_m"].as_float().unwrap();
    let at_s = swap["at_s"].as_float().unwrap();
    let t = summary(&out)["trailer"].clone();
    eprintln!("{t}");
    assert_eq!(t["reconnections"], 1);
    let length = t["learned"]["length_m"].as_f64().unwrap();
    assert!((length - new_length).abs() <= 0.03 * new_length, "{length}");
    assert_eq!(t["in_use"]["learned"], true);
    // Nothing learned of the first trailer carries over: right after the
    // new connection the estimate is the prior again.
    let rows = csv(&out.join("advisory.csv"));
    let after = rows
        .iter()
        .find(|r| num(r, "time_s").unwrap() > at_s + 3.1 && !r["hitch_deg"].is_empty())
        .unwrap();
    assert_eq!(after["learn_state"], "prior", "{after:?}");
    assert_eq!(num(after, "in_use_length_m"), Some(2.5));
}

#[test]
fn learning_off_keeps_the_config_as_given() {
    let tmp = tempfile::tempdir().unwrap();
    let config = tmp.path().join("no-learning.toml");
    let text = std::fs::read_to_string(manifest("firmware-config/default.toml")).unwrap();
    let dbc = manifest("dbc/reference.dbc");
    let text = text.replace(
        "\"../dbc/reference.dbc\"",
        &format!("{:?}", dbc.display().to_string()),
    );
    std::fs::write(&config, format!("{text}\n[learning]\nenabled = false\n")).unwrap();
    let out = replay(
        "learn-from-scratch",
        tmp.path(),
        &["--config", config.to_str().unwrap()],
    );
    let rows = csv(&out.join("advisory.csv"));
    assert!(rows.iter().all(|r| r["in_use_length_m"] == "2.5000"));
    assert!(
        rows.iter()
            .all(|r| r["in_use_sensor_offset_deg"] == "0.000")
    );
    let t = summary(&out)["trailer"].clone();
    // Still estimated and reported, but not used.
    assert_eq!(t["learning"], false);
    assert_eq!(t["in_use"]["learned"], false);
    assert_eq!(t["state"], "differs_from_profile");
}
