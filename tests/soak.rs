//! The soak test end to end: `trailer-advisor sim soak` for an
//! hour of simulated driving at full bus load with random faults, judged
//! from its JSON report; and the same command with a deliberately wrong
//! truth, which must fail.
#![allow(clippy::expect_used, clippy::unwrap_used)]

use serde_json::Value;
use std::path::Path;
use std::process::{Command, Output};
use std::time::Instant;

fn soak(args: &[&str], json: &Path) -> (Output, Value) {
    let output = Command::new(env!("CARGO_BIN_EXE_trailer-advisor"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["sim", "soak", "--json"])
        .arg(json)
        .args(args)
        .output()
        .unwrap();
    let report = serde_json::from_slice(&std::fs::read(json).unwrap()).unwrap();
    (output, report)
}

fn u(v: &Value) -> u64 {
    v.as_u64().unwrap_or_else(|| panic!("not a count: {v}"))
}

/// Every fault the issue names, by the report's names.
const KINDS: [&str; 9] = [
    "hitch_dropout",
    "hitch_fault_status",
    "steering_crc_error",
    "wheel_speed_crc_error",
    "steering_counter_jump",
    "wheel_speed_loss",
    "garbage_payload",
    "short_frames",
    "error_frames",
];

#[test]
fn an_hour_at_full_bus_load_with_random_faults_stays_consistent() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("soak.json");
    let began = Instant::now();
    let (output, r) = soak(&["--hours", "1", "--seed", "7"], &json);
    let wall = began.elapsed().as_secs_f64();
    let stdout = String::from_utf8_lossy(&output.stdout);
    eprintln!("{stdout}(test wall time {wall:.1} s)");
    assert!(
        output.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert_eq!(r["ok"], true);

    assert_eq!(u(&r["panics"]), 0);
    // 50 Hz for 3600 s.
    assert_eq!(u(&r["cycles"]), 180_000);
    assert_eq!(u(&r["compared"]["cycles"]), 180_000);
    assert_eq!(u(&r["compared"]["frames"]), 180_000);

    // Every kind injected, and (but for error frames, which invalidate
    // nothing) long enough to be seen.
    for kind in KINDS {
        let c = r["faults"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["kind"] == kind)
            .unwrap_or_else(|| panic!("{kind} missing from the report"));
        assert!(u(&c["injected"]) >= 20, "{kind}: {c}");
        if kind != "error_frames" {
            assert!(u(&c["observable"]) >= 10, "{kind}: {c}");
        }
    }
    assert!(u(&r["frames"]["error_frames"]) > 0);
    assert!(u(&r["frames"]["garbage"]) > 0);
    assert!(u(&r["frames"]["short"]) > 0);

    // Zero mismatches, of checks that ran: most cycles compared the hitch
    // angle, many had inputs that had to be invalid, every warning level
    // was reached.
    assert_eq!(u(&r["mismatch_total"]), 0, "{}", r["mismatch_examples"]);
    for (check, count) in r["mismatches"].as_object().unwrap() {
        assert_eq!(u(count), 0, "{check}");
    }
    let compared = &r["compared"];
    for what in ["hitch_angle", "steering_wheel_angle", "speed", "direction"] {
        assert!(u(&compared[what]) > 120_000, "{what}: {compared}");
    }
    assert!(u(&compared["must_invalid_cycles"]) > 10_000, "{compared}");
    for (level, n) in compared["warning_cycles"]
        .as_array()
        .unwrap()
        .iter()
        .enumerate()
    {
        assert!(u(n) > 0, "warning level {level} never reached");
    }

    // Full load of a 500 kbit/s bus: 5000 bit times per 10 ms, 8-byte
    // frames of 135 to 160 bit times at worst-case stuffing.
    assert_eq!(u(&r["bus"]["bitrate_bps"]), 500_000);
    let load = r["bus"]["load"].as_f64().unwrap();
    assert!(load > 0.98 && load <= 1.0, "load {load}");
    let per_s = r["bus"]["frames_per_s"].as_f64().unwrap();
    assert!(
        per_s > 500_000.0 / 160.0 && per_s < 500_000.0 / 135.0 + 100.0,
        "{per_s} frames/s"
    );

    // The overlay drawn once per simulated second by the daemon's frame
    // pacer, which takes a frame a quarter period early: at t = 0, then at
    // the first 50 Hz cycle at or after k - 0.25 s (k - 0.24 s) for
    // k = 1..=3600, all before the hour's last cycle at 3599.98 s.
    assert_eq!(u(&r["renders"]), 3601);
    assert_eq!(u(&r["render_errors"]), 0);

    // Memory: a sample per simulated minute, flat after the warm-up.
    let rss = &r["rss"];
    assert_eq!(rss["samples_kib"].as_array().unwrap().len(), 61);
    let growth = rss["growth_kib"].as_i64().unwrap();
    assert!(growth < 1024, "RSS grew {growth} KiB: {rss}");
    assert!(u(&rss["max_kib"]) < 64 * 1024, "{rss}");
}

#[test]
fn the_soak_fails_when_the_truth_it_checks_against_is_off() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("soak.json");
    // Two hundredths of a degree: four times what the bus rounding allows.
    let (output, r) = soak(
        &[
            "--hours",
            "0.01",
            "--render-fps",
            "0",
            "--check-offset-deg",
            "0.02",
        ],
        &json,
    );
    assert_eq!(output.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&output.stderr).contains("soak failed"));
    assert_eq!(r["ok"], false);
    // 36 s at 50 Hz; every hitch comparison fails, nothing else does.
    assert_eq!(u(&r["cycles"]), 1800);
    let compared = u(&r["compared"]["hitch_angle"]);
    assert!(compared > 1000, "{compared}");
    assert_eq!(u(&r["mismatches"]["hitch_angle"]), compared);
    assert_eq!(u(&r["mismatch_total"]), compared);
}

/// The opendbc DBCs the Hyundai and Ford configs name (`OPENDBC_DIR`, else
/// where `scripts/fetch-test-deps` unpacks them).
fn opendbc_dir() -> std::path::PathBuf {
    let dir = std::env::var_os("OPENDBC_DIR")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("target/test-deps/opendbc"));
    for f in ["hyundai_kia_generic.dbc", "ford_lincoln_base_pt.dbc"] {
        assert!(
            dir.join(f).is_file(),
            "{} is missing: run scripts/fetch-test-deps or set OPENDBC_DIR",
            dir.join(f).display()
        );
    }
    dir
}

#[test]
fn every_shipped_config_soaks_clean_within_the_bus_it_has() {
    let dir = tempfile::tempdir().unwrap();
    let mut configs: Vec<_> =
        std::fs::read_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("firmware-config"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "toml"))
            .collect();
    configs.sort();
    assert!(configs.len() >= 5, "{configs:?}");
    let began = Instant::now();
    for config in &configs {
        let json = dir.path().join("soak.json");
        // Three simulated minutes each: faults start 2..10 s in and recur
        // every 1..20 s per lane, so every lane shows several.
        let output = Command::new(env!("CARGO_BIN_EXE_trailer-advisor"))
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .env("OPENDBC_DIR", opendbc_dir())
            .args([
                "sim",
                "soak",
                "--hours",
                "0.05",
                "--seed",
                "5",
                "--render-fps",
                "1",
                "--json",
            ])
            .arg(&json)
            .arg("--config")
            .arg(config)
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&output.stdout);
        let name = config.display();
        assert!(
            output.status.success(),
            "{name}:\n{stdout}{}",
            String::from_utf8_lossy(&output.stderr)
        );
        let r: Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
        assert_eq!(r["ok"], true, "{name}: {stdout}");
        assert_eq!(
            u(&r["mismatch_total"]),
            0,
            "{name}: {}",
            r["mismatch_examples"]
        );
        assert_eq!(u(&r["panics"]), 0, "{name}");
        // 180 s at 50 Hz, every cycle checked.
        assert_eq!(u(&r["cycles"]), 9_000, "{name}");
        assert_eq!(u(&r["compared"]["cycles"]), 9_000, "{name}");
        for what in ["hitch_angle", "steering_wheel_angle", "speed", "direction"] {
            assert!(
                u(&r["compared"][what]) > 5_000,
                "{name}: {what}: {}",
                r["compared"]
            );
        }
        assert!(
            u(&r["compared"]["must_invalid_cycles"]) > 100,
            "{name}: {}",
            r["compared"]
        );
        let observable: u64 = r["faults"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| u(&c["observable"]))
            .sum();
        assert!(observable >= 10, "{name}: {}", r["faults"]);
        // Never more than the bus carries (the Hyundai and Ford DBCs
        // describe more than one 500 kbit/s bus: 128.6 % and 134.2 % before).
        let load = r["bus"]["load"].as_f64().unwrap();
        assert!(load > 0.98 && load <= 1.0, "{name}: load {load}");
        let layout = &r["bus"]["layout"];
        assert!(
            u(&layout["mapped_peak_bits"]) <= u(&layout["budget_bits"]),
            "{name}: {layout}"
        );
    }
    let wall = began.elapsed().as_secs_f64();
    eprintln!("{} configs in {wall:.1} s", configs.len());
}

/// Worst-case stuffed bit times of a classical frame (Davis et al. 2007),
/// interframe space included.
fn classical_bits(n: u32, extended: bool) -> u32 {
    let g = if extended { 54 } else { 34 };
    8 * n + g + 13 + (g + 8 * n - 1) / 4
}

#[test]
fn a_bus_the_mapped_messages_overfill_is_refused_with_the_load() {
    let dir = tempfile::tempdir().unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    std::fs::copy(
        root.join("dbc/reference.dbc"),
        dir.path().join("reference.dbc"),
    )
    .unwrap();
    let default = std::fs::read_to_string(root.join("firmware-config/default.toml"))
        .unwrap()
        .replace("\"../dbc/reference.dbc\"", "\"reference.dbc\"");
    let with_cycle = |ms: &str| {
        default.replace(
            "[can.messages.SAS_STEERING]\n",
            &format!("[can.messages.SAS_STEERING]\ncycle_ms = {ms}\n"),
        )
    };
    let run = |name: &str, text: String| {
        let config = dir.path().join(name);
        std::fs::write(&config, text).unwrap();
        let json = dir.path().join("soak.json");
        let output = Command::new(env!("CARGO_BIN_EXE_trailer-advisor"))
            .current_dir(root)
            .args(["sim", "soak", "--hours", "0.01", "--json"])
            .arg(&json)
            .arg("--config")
            .arg(&config)
            .output()
            .unwrap();
        assert!(!json.exists(), "{name}: a report was written");
        let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
        assert_eq!(output.status.code(), Some(2), "{name}: {stderr}");
        assert_eq!(stderr.lines().count(), 1, "{stderr}");
        assert!(
            stderr.starts_with("error: ") && stderr.contains(name),
            "{stderr}"
        );
        stderr
    };
    // Steering every 1 ms makes the interval 1 ms (500 bit times); at t = 0
    // it holds SAS_STEERING and WHEEL_SPEEDS (11-bit, 8 bytes), HITCH_ANGLE
    // (29-bit, 8 bytes) and TRAILER_ADVISORY (CAN FD, 16 bytes, 4x data
    // phase: 21 arbitration + ceil(193 / 4) data + 13 tail bit times).
    let advisory = 17 + 16 / 4 + (5 + 128 + 4 + 17 + 6 + (5 + 128 - 1) / 4_u32).div_ceil(4) + 13;
    let need = 2 * classical_bits(8, false) + classical_bits(8, true) + advisory;
    assert_eq!(need, 513);
    let stderr = run("fast.toml", with_cycle("1.0"));
    assert!(
        stderr.contains("cannot simulate its bus")
            && stderr.contains(&format!("need {need} bit times in the busiest 1 ms"))
            && stderr.contains(&format!("{:.1} % of the 500", f64::from(need) / 5.0)),
        "{stderr}"
    );
    // A period off the grid the others are sent on.
    let stderr = run("odd.toml", with_cycle("15.0"));
    assert!(
        stderr.contains("message SAS_STEERING every 15 ms is not a multiple of the shortest mapped period, 10 ms"),
        "{stderr}"
    );
}
