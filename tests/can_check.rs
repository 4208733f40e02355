//! `trailer-advisor check` end to end: the shipped configs print their plan;
//! broken ones exit non-zero naming the file, the line and the reason.

// Helpers outside #[test] functions unwrap too: a failure is a test failure.
#![allow(clippy::unwrap_used)]

mod can_support;

use can_support::*;
use std::path::Path;
use std::process::Command;

fn check(args: &[&str], opendbc: bool) -> (i32, String, String) {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_trailer-advisor"));
    cmd.arg("check")
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"));
    if opendbc {
        cmd.env("OPENDBC_DIR", opendbc_dir());
    } else {
        cmd.env_remove("OPENDBC_DIR");
    }
    let out = cmd.output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// 1-based line of the first line containing `needle`.
fn line_of(text: &str, needle: &str) -> usize {
    text.lines()
        .position(|l| l.contains(needle))
        .unwrap_or_else(|| panic!("{needle:?} not in text"))
        + 1
}

struct Broken {
    dir: tempfile::TempDir,
    config: String,
    dbc: String,
}

impl Broken {
    /// default.toml and reference.dbc copied side by side, then edited.
    fn new(edit_config: impl Fn(String) -> String, edit_dbc: impl Fn(String) -> String) -> Self {
        let dir = tempfile::tempdir().unwrap();
        let config = edit_config(
            std::fs::read_to_string(manifest("firmware-config/default.toml"))
                .unwrap()
                .replace("dbc = \"../dbc/reference.dbc\"", "dbc = \"broken.dbc\""),
        );
        let dbc = edit_dbc(std::fs::read_to_string(manifest("dbc/reference.dbc")).unwrap());
        std::fs::write(dir.path().join("broken.toml"), &config).unwrap();
        std::fs::write(dir.path().join("broken.dbc"), &dbc).unwrap();
        Self { dir, config, dbc }
    }

    fn path(&self, name: &str) -> String {
        self.dir.path().join(name).display().to_string()
    }

    fn run(&self) -> String {
        let (code, stdout, stderr) = check(&["--config", &self.path("broken.toml")], false);
        assert_ne!(code, 0, "accepted:\n{stdout}");
        assert!(stdout.is_empty(), "printed a plan despite errors: {stdout}");
        stderr
    }
}

#[test]
fn shipped_configs_print_their_plan() {
    for (name, opendbc) in [
        ("default.toml", false),
        ("car-short-trailer.toml", false),
        ("semi-tractor.toml", false),
        ("hyundai-genesis.toml", true),
        ("ford-trailer-aid.toml", true),
    ] {
        let path = format!("firmware-config/{name}");
        let (code, stdout, stderr) = check(&["--config", &path], opendbc);
        assert_eq!(code, 0, "{name}: {stderr}");
        for role in ["steering_wheel_angle ", "direction ", "hitch_angle "] {
            assert!(stdout.contains(role), "{name}: no {role} in\n{stdout}");
        }
        assert!(
            stdout.contains("output: TRAILER_ADVISORY id 0x3C0"),
            "{stdout}"
        );
    }
    let (_, stdout, _) = check(&["--config", "firmware-config/default.toml"], false);
    let hitch = stdout
        .lines()
        .find(|l| l.contains("HITCH_ANGLE.HitchAngle "))
        .unwrap();
    for field in [
        "23",
        "16",
        "motorola",
        "signed",
        "0.01",
        "[-90|90] deg",
        "-32768",
        "rate <= 200",
    ] {
        assert!(hitch.contains(field), "{field} missing: {hitch}");
    }
    let msg = stdout
        .lines()
        .find(|l| l.trim_start().starts_with("HITCH_ANGLE"))
        .unwrap();
    assert!(
        msg.contains("0x18FF2A42 (extended)")
            && msg.contains("crc8h2f")
            && msg.contains("data id 0x0103"),
        "{msg}"
    );
    let (_, stdout, _) = check(&["--config", "firmware-config/ford-trailer-aid.toml"], true);
    let ford = stdout
        .lines()
        .find(|l| l.contains("TrlrHitchYaw_An_Actl"))
        .unwrap();
    for field in [
        "motorola",
        "unsigned",
        "0.1",
        "-90",
        "4094,4095",
        "in [-90, 90] deg",
    ] {
        assert!(ford.contains(field), "{field} missing: {ford}");
    }
}

#[test]
fn opendbc_dir_unset_is_named() {
    let (code, _, stderr) = check(&["--config", "firmware-config/hyundai-genesis.toml"], false);
    assert_ne!(code, 0);
    assert!(
        stderr.contains("hyundai-genesis.toml")
            && stderr.contains("can.dbc")
            && stderr.contains("OPENDBC_DIR"),
        "{stderr}"
    );
    // --dbc overrides the config's path.
    let dbc = opendbc_dir().join("hyundai_kia_generic.dbc");
    let (code, stdout, stderr) = check(
        &[
            "--config",
            "firmware-config/hyundai-genesis.toml",
            "--dbc",
            &dbc.display().to_string(),
        ],
        false,
    );
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("SAS11.SAS_Angle"), "{stdout}");
}

#[test]
fn unknown_signal_and_message() {
    let b = Broken::new(
        |c| {
            c.replace(
                "signal = \"SteeringWheelAngle\"",
                "signal = \"SteeringWheelAngel\"",
            )
        },
        |d| d,
    );
    let e = b.run();
    let at = format!(
        "{}:{}",
        b.path("broken.toml"),
        line_of(&b.config, "SteeringWheelAngel")
    );
    assert!(e.contains(&at), "{e}");
    assert!(
        e.contains("signal `SteeringWheelAngel` is not in message SAS_STEERING"),
        "{e}"
    );
    assert!(
        e.contains(&format!(
            "broken.dbc:{}",
            line_of(&b.dbc, "BO_ 272 SAS_STEERING")
        )),
        "{e}"
    );

    let b = Broken::new(
        |c| {
            c.replace(
                "message = \"HITCH_ANGLE\"\nsignal = \"HitchAngle\"",
                "message = \"hitch_angle\"\nsignal = \"HitchAngle\"",
            )
        },
        |d| d,
    );
    let e = b.run();
    let at = format!(
        "{}:{}",
        b.path("broken.toml"),
        line_of(&b.config, "\"hitch_angle\"")
    );
    assert!(e.contains(&at), "{e}");
    assert!(
        e.contains("message `hitch_angle` is not in") && e.contains("did you mean `HITCH_ANGLE`?"),
        "{e}"
    );
}

#[test]
fn overlapping_bits_and_too_wide() {
    let b = Broken::new(
        |c| c,
        |d| {
            d.replace(
                "SteeringWheelRate : 32|12@1-",
                "SteeringWheelRate : 28|12@1-",
            )
        },
    );
    let e = b.run();
    let at = format!(
        "{}:{}",
        b.path("broken.dbc"),
        line_of(&b.dbc, "SG_ SteeringWheelRate")
    );
    assert!(e.contains(&at), "{e}");
    let angle_line = line_of(&b.dbc, "SG_ SteeringWheelAngle");
    assert!(
        e.contains(&format!("signal SAS_STEERING.SteeringWheelRate overlaps SteeringWheelAngle (line {angle_line}) at bit 28")),
        "{e}"
    );

    let b = Broken::new(
        |c| c,
        |d| d.replace("WheelSpeedRR : 52|12@1+", "WheelSpeedRR : 56|12@1+"),
    );
    let e = b.run();
    let at = format!(
        "{}:{}",
        b.path("broken.dbc"),
        line_of(&b.dbc, "SG_ WheelSpeedRR")
    );
    assert!(e.contains(&at), "{e}");
    assert!(
        e.contains("too wide for its 8-byte message") && e.contains("bits 56..=67"),
        "{e}"
    );

    // Motorola: MSB at bit 35 with 40 bits runs past byte 7.
    let b = Broken::new(
        |c| c,
        |d| d.replace("HitchAngleStatus : 35|4@0+", "HitchAngleStatus : 35|40@0+"),
    );
    let e = b.run();
    assert!(
        e.contains(&format!(
            "broken.dbc:{}",
            line_of(&b.dbc, "SG_ HitchAngleStatus")
        )),
        "{e}"
    );
    assert!(e.contains("too wide"), "{e}");
}

#[test]
fn unmapped_roles_are_named() {
    let b = Broken::new(
        |c| {
            let start = c.find("[can.hitch_angle]").unwrap();
            let end = c.find("[can.hitch_status]").unwrap();
            let c = format!("{}{}", &c[..start], &c[end..]);
            let start = c.find("[can.wheel_speeds]").unwrap();
            let end = c.find("[can.direction]").unwrap();
            format!("{}{}", &c[..start], &c[end..])
        },
        |d| d,
    );
    let e = b.run();
    let at = format!("{}:{}", b.path("broken.toml"), line_of(&b.config, "[can]"));
    assert!(e.contains(&format!("{at}: role hitch_angle")), "{e}");
    assert!(e.contains(&format!("{at}: role speed")), "{e}");
    assert_eq!(e.matches("is not mapped").count(), 2, "{e}");
}

#[test]
fn bad_values_syntax_and_missing_files() {
    let b = Broken::new(
        |c| c.replace("timeout_cycles = 10 ", "timeout_cycles = 0 "),
        |d| d,
    );
    let e = b.run();
    let at = format!(
        "{}:{}",
        b.path("broken.toml"),
        line_of(&b.config, "timeout_cycles = 0")
    );
    assert!(
        e.contains(&format!(
            "{at}: can.timeout_cycles = 0: expected a number in 1..=1000 cycles"
        )),
        "{e}"
    );

    let b = Broken::new(|c| c.replace("data_id = 0x0103\n", ""), |d| d);
    let e = b.run();
    assert!(
        e.contains("can.messages.HITCH_ANGLE.data_id") && e.contains("crc8h2f"),
        "{e}"
    );

    let b = Broken::new(
        |c| c.replace("max_bad_counters = 5", "max_bad_counter = 5"),
        |d| d,
    );
    let e = b.run();
    assert!(
        e.contains("broken.toml")
            && e.contains("unknown field `max_bad_counter`")
            && e.contains("line"),
        "{e}"
    );

    let b = Broken::new(
        |c| c,
        |d| d.replace("BO_ 416 WHEEL_SPEEDS: 8 ESC", "BO_ 416 WHEEL_SPEEDS 8 ESC"),
    );
    let e = b.run();
    assert!(
        e.contains(&format!(
            "broken.dbc:{}: cannot parse DBC",
            line_of(&b.dbc, "BO_ 416 WHEEL_SPEEDS")
        )),
        "{e}"
    );

    let b = Broken::new(
        |c| c.replace("dbc = \"broken.dbc\"", "dbc = \"missing.dbc\""),
        |d| d,
    );
    let e = b.run();
    assert!(e.contains("missing.dbc: cannot read"), "{e}");

    let b = Broken::new(
        |c| {
            c.replace(
                "counter = \"SteeringCounter\"",
                "counter = \"SteeringWheelAngle\"",
            )
        },
        |d| d,
    );
    let e = b.run();
    assert!(
        e.contains(&format!(
            "broken.toml:{}",
            line_of(&b.config, "counter = \"SteeringWheelAngle\"")
        )),
        "{e}"
    );
    assert!(e.contains("unsigned counter of at most 8 bits"), "{e}");
}

#[test]
fn multiplexed_signals_are_refused() {
    let b = Broken::new(
        |c| c,
        |d| {
            d.replace(
                " SG_ SteeringWheelRate : 32|12@1-",
                " SG_ Mux M : 48|4@1+ (1,0) [0|15] \"\" TAD\n SG_ SteeringWheelRate m1 : 32|12@1-",
            )
        },
    );
    let e = b.run();
    assert!(e.contains("SteeringWheelRate is multiplexed"), "{e}");
    assert!(
        e.contains(&format!(
            "broken.dbc:{}",
            line_of(&b.dbc, "SG_ SteeringWheelRate m1")
        )),
        "{e}"
    );
    assert!(Path::new(&b.path("broken.dbc")).exists());
}
