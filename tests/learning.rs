//! Learning the trailer and checking the hitch sensor, through the binary:
//! each plant drive in `drives/` (a true trailer or a sensor that is not
//! the config's, `[plant]` in its scenario) replayed into a review whose
//! `summary.json` and `advisory.csv` are judged against the scenario's own
//! numbers and the simulator's ground truth (`X.truth.csv`), not against
//! the estimator.
#![allow(clippy::expect_used, clippy::unwrap_used)]

#[path = "bad_input_support/mod.rs"]
mod bad_input_support;
mod common;

use bad_input_support as bi;
use common::drive_files::{HeadingErrors, Truth, csv, num, percentile, summary};
use std::path::{Path, PathBuf};

/// The default config's trailer length (`firmware-config/default.toml`),
/// which every drive here starts from.
const CONFIG_LENGTH_M: f64 = 2.5;

/// Replays `drives/NAME.log` (its scenario's config) into `tmp/NAME`.
fn replay(name: &str, tmp: &Path, extra: &[&str]) -> PathBuf {
    let out = tmp.join(name);
    let log = bi::manifest(&format!("drives/{name}.log"));
    let mut args = vec!["replay", bi::s(&log), "--out", bi::s(&out), "--no-render"];
    args.extend_from_slice(extra);
    let run = bi::bin(&args);
    assert_eq!(run.code, Some(0), "{name}: {}", run.stderr);
    out
}

/// The scenario's `[plant]` value (the truth the drive was made with).
fn plant(name: &str, key: &str) -> Option<f64> {
    let text = std::fs::read_to_string(bi::manifest(&format!("drives/{name}.toml"))).unwrap();
    let scenario: toml::Value = toml::from_str(&text).unwrap();
    scenario.get("plant")?.get(key)?.as_float()
}

/// The drive's ground truth.
fn truth(name: &str) -> Truth {
    Truth::read(&bi::manifest(&format!("drives/{name}.truth.csv")))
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
    let at_50 = truth.time_at_travel(50.0);
    let row = rows
        .iter()
        .find(|r| num(r, "time_s").unwrap() >= at_50 - 1e-6)
        .unwrap();
    let length = num(row, "learned_length_m").unwrap();
    let sigma = num(row, "learned_length_sigma_m").unwrap();
    eprintln!(
        "at 50 m (t = {at_50:.2} s): L_T {length:.4} ± {sigma:.4} m (truth {true_length}, config {CONFIG_LENGTH_M})"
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
    let HeadingErrors {
        mut before,
        mut after,
    } = HeadingErrors::of(&rows, &truth, 1.0, CONFIG_LENGTH_M);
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
    // The config's trailer is the plant's too.
    let length = CONFIG_LENGTH_M;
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
        let travelled = truth.travel(onset, at_s, reversing_only);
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
    let text = std::fs::read_to_string(bi::manifest("drives/trailer-swap.toml")).unwrap();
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
    assert_eq!(num(after, "in_use_length_m"), Some(CONFIG_LENGTH_M));
}

#[test]
fn learning_off_keeps_the_config_as_given() {
    let tmp = tempfile::tempdir().unwrap();
    let config = bi::default_config_with(
        tmp.path(),
        "no-learning.toml",
        "[learning]\nenabled = false\n",
    );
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

/// `learning.monitor = false`: on a drive whose sensor sticks (and one
/// with a 3° bias step) no fault is reported, the advice stays, and
/// learning goes on: the state never falls back to `prior` once the drive
/// has begun teaching it (it used to, silently, at the fault's onset).
#[test]
fn monitoring_off_reports_nothing_and_keeps_learning() {
    let tmp = tempfile::tempdir().unwrap();
    let config = bi::default_config_with(
        tmp.path(),
        "no-monitor.toml",
        "[learning]\nmonitor = false\n",
    );
    for drive in ["hitch-stuck", "hitch-bias-step"] {
        let out = replay(drive, tmp.path(), &["--config", config.to_str().unwrap()]);
        let rows = csv(&out.join("advisory.csv"));
        assert!(rows.iter().all(|r| r["sensor_fault"].is_empty()), "{drive}");
        let first_learning = rows
            .iter()
            .position(|r| r["learn_state"] != "prior")
            .unwrap_or_else(|| panic!("{drive}: never learning"));
        let back = rows[first_learning..]
            .iter()
            .find(|r| r["learn_state"] == "prior");
        assert!(
            back.is_none(),
            "{drive}: back to prior at {:?}",
            back.map(|r| &r["time_s"])
        );
        let t = summary(&out)["trailer"].clone();
        assert_eq!(
            t["sensor_faults"].as_array().map(Vec::len),
            Some(0),
            "{drive}"
        );
        assert_ne!(t["state"], "prior", "{drive}");
    }
}
