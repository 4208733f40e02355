//! Trailer profiles: the file format, every corrupt file refused with its
//! name and reason, the store's folder handling, the prior handed to the
//! estimator, which trailer is chosen, and the save surviving SIGKILL at
//! any moment.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod profile_support;

use nalgebra::Matrix3;
use std::path::Path;
use trailer_advisor::core::learn::{LearnParams, LearnState, TrailerEstimate, TrailerEstimator};
use trailer_advisor::profile::{
    Profile, ProfileError, ProfileStore, SelectionInputs, TrailerName, TrailerSource,
    select_trailer, trailer_for_signal,
};

fn name(s: &str) -> TrailerName {
    TrailerName::new(s).unwrap()
}

/// Value A of the kill test as its file must read, written out by hand.
const A_TEXT: &str = "\
# trailer-advisor trailer profile: written by the daemon or a replay, read back as the prior.
format_version = 1
name = \"kill-test\"
trailer_length_m = 4.25
trailer_length_sigma_m = 0.0625
hitch_offset_m = 1.05
hitch_offset_sigma_m = 0.03
sensor_offset_deg = 0.8
sensor_offset_sigma_deg = 0.05
state = \"learned\"
distance_m = 52.5
rows = 105
updated_unix_s = 1797500000
";

/// A valid profile of trailer `boat`, one key per line.
const BOAT: &str = "\
format_version = 1
name = \"boat\"
trailer_length_m = 5.5
trailer_length_sigma_m = 0.08
hitch_offset_m = 0.95
hitch_offset_sigma_m = 0.04
sensor_offset_deg = -0.6
sensor_offset_sigma_deg = 0.07
state = \"differs_from_profile\"
distance_m = 75.25
rows = 150
updated_unix_s = 1797400000
";

/// `BOAT` with the line of `key` replaced by `line`.
fn boat_with(key: &str, line: &str) -> String {
    let mut found = false;
    let text: String = BOAT
        .lines()
        .map(|l| {
            if l.starts_with(&format!("{key} = ")) {
                found = true;
                format!("{line}\n")
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    assert!(found, "{key} is not a key of BOAT");
    text
}

#[test]
fn a_profile_round_trips_and_reads_as_the_format_says() {
    let dir = tempfile::tempdir().unwrap();
    let mut store = ProfileStore::open(dir.path()).unwrap();
    let a = profile_support::value_a();
    let path = store.save(&a).unwrap();
    assert_eq!(path, dir.path().join("trailers/kill-test.toml"));
    assert_eq!(std::fs::read_to_string(&path).unwrap(), A_TEXT);
    assert_eq!(store.load(&a.name).unwrap(), Some(a));
    // B over A: the other value, exactly, and nothing else in the folder.
    let b = profile_support::value_b();
    store.save(&b).unwrap();
    assert_eq!(store.load(&b.name).unwrap(), Some(b));
    let entries: Vec<_> = std::fs::read_dir(dir.path().join("trailers"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    assert_eq!(entries, ["kill-test.toml"]);
}

#[test]
fn awkward_floats_round_trip_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let mut store = ProfileStore::open(dir.path()).unwrap();
    let values = [
        (0.1 + 0.2, 5e-324, -0.0, 1e-300),
        (
            29.999_999_999_999_996,
            1e-9,
            9.999_999_999_999_998,
            123_456.789,
        ),
        (0.3, 0.0, -10.0, 0.0),
        (30.0, 1e300, 1.0 / 3.0, 2.0f64.powi(-40)),
    ];
    for (length, sigma, hitch, distance) in values {
        let profile = Profile {
            trailer_length_m: length,
            trailer_length_sigma_m: sigma,
            hitch_offset_m: hitch,
            distance_m: distance,
            sensor_offset_deg: -20.0,
            rows: u64::from(u32::MAX) * 4,
            ..profile_support::value_b()
        };
        store.save(&profile).unwrap();
        let back = store.load(&profile.name).unwrap().unwrap();
        for (x, y) in [
            (back.trailer_length_m, length),
            (back.trailer_length_sigma_m, sigma),
            (back.hitch_offset_m, hitch),
            (back.distance_m, distance),
        ] {
            assert_eq!(x.to_bits(), y.to_bits(), "{x} read back as {y}");
        }
        assert_eq!(back, profile);
    }
}

#[test]
fn a_hand_written_file_loads_with_its_values() {
    let dir = tempfile::tempdir().unwrap();
    let store = ProfileStore::open(dir.path()).unwrap();
    std::fs::write(dir.path().join("trailers/boat.toml"), BOAT).unwrap();
    let boat = store.load(&name("boat")).unwrap().unwrap();
    assert_eq!(boat.name.as_str(), "boat");
    assert_eq!(boat.trailer_length_m, 5.5);
    assert_eq!(boat.trailer_length_sigma_m, 0.08);
    assert_eq!(boat.hitch_offset_m, 0.95);
    assert_eq!(boat.hitch_offset_sigma_m, 0.04);
    assert_eq!(boat.sensor_offset_deg, -0.6);
    assert_eq!(boat.sensor_offset_sigma_deg, 0.07);
    assert_eq!(boat.state, LearnState::DiffersFromProfile);
    assert_eq!(boat.distance_m, 75.25);
    assert_eq!(boat.rows, 150);
    assert_eq!(boat.updated_unix_s, 1_797_400_000);
    // Keys in another order, comments and blank lines: the same profile.
    let mut lines: Vec<&str> = BOAT.lines().collect();
    lines.reverse();
    let shuffled = format!("# by hand\n\n{}\n", lines.join("\n# -\n"));
    std::fs::write(dir.path().join("trailers/boat.toml"), shuffled).unwrap();
    assert_eq!(store.load(&name("boat")).unwrap(), Some(boat));
}

/// Writes `bytes` as `trailers/boat.toml`, loads it, and returns the
/// refusal's message, which must start with the file's path.
fn refusal(bytes: &[u8]) -> String {
    let dir = tempfile::tempdir().unwrap();
    let store = ProfileStore::open(dir.path()).unwrap();
    let path = dir.path().join("trailers/boat.toml");
    std::fs::write(&path, bytes).unwrap();
    let error = store
        .load(&name("boat"))
        .expect_err("a corrupt profile must be refused");
    let message = error.to_string();
    assert!(
        message.starts_with(&format!("{}: ", path.display())),
        "not named by its path: {message}"
    );
    // The file is left for the user to look at.
    assert_eq!(std::fs::read(&path).unwrap(), bytes);
    message.replacen(&format!("{}: ", path.display()), "", 1)
}

#[test]
fn every_corrupt_file_is_refused_naming_the_file_and_the_fault() {
    let cut_mid_line = &BOAT[..BOAT.find("0.95").unwrap() + 2];
    let cut_after_line = &BOAT[..BOAT.find("hitch_offset_m").unwrap()];
    let mut too_large = BOAT.to_owned();
    too_large.push_str(&format!("# {}\n", "x".repeat(70 << 10)));
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        (
            "empty",
            vec![],
            "format_version missing: not a trailer profile",
        ),
        (
            "cut after a line",
            cut_after_line.into(),
            "missing field `hitch_offset_m`",
        ),
        (
            "cut mid-value",
            cut_mid_line.into(),
            "line 5: invalid fraction",
        ),
        (
            "cut in the version line",
            b"format_vers".to_vec(),
            "line 1: ",
        ),
        (
            "garbage bytes",
            vec![0xff, 0xfe, 0x00, 0x9c, 0x13, 0x37, 0x80],
            "not UTF-8 text: not a trailer profile",
        ),
        (
            "garbage text",
            b"\x01\x02 {{ nonsense ]]".to_vec(),
            "line 1: ",
        ),
        (
            "NaN length",
            boat_with("trailer_length_m", "trailer_length_m = nan").into(),
            "trailer_length_m = NaN: expected a finite number",
        ),
        (
            "infinite sigma",
            boat_with("hitch_offset_sigma_m", "hitch_offset_sigma_m = inf").into(),
            "hitch_offset_sigma_m = inf: expected a finite number",
        ),
        (
            "negative length",
            boat_with("trailer_length_m", "trailer_length_m = -3.0").into(),
            "trailer_length_m = -3: expected 0.3..=30 m",
        ),
        (
            "length too long",
            boat_with("trailer_length_m", "trailer_length_m = 31.0").into(),
            "trailer_length_m = 31: expected 0.3..=30 m",
        ),
        (
            "length too short",
            boat_with("trailer_length_m", "trailer_length_m = 0.29").into(),
            "trailer_length_m = 0.29: expected 0.3..=30 m",
        ),
        (
            "hitch offset out of range",
            boat_with("hitch_offset_m", "hitch_offset_m = -10.5").into(),
            "hitch_offset_m = -10.5: expected -10..=10 m",
        ),
        (
            "sensor offset out of range",
            boat_with("sensor_offset_deg", "sensor_offset_deg = 25.0").into(),
            "sensor_offset_deg = 25: expected -20..=20 deg",
        ),
        (
            "negative sigma",
            boat_with("sensor_offset_sigma_deg", "sensor_offset_sigma_deg = -0.1").into(),
            "sensor_offset_sigma_deg = -0.1: expected at least 0",
        ),
        (
            "negative distance",
            boat_with("distance_m", "distance_m = -1.0").into(),
            "distance_m = -1: expected at least 0",
        ),
        (
            "negative rows",
            boat_with("rows", "rows = -1").into(),
            "line 11: ",
        ),
        (
            "negative time",
            boat_with("updated_unix_s", "updated_unix_s = -5").into(),
            "updated_unix_s = -5: expected seconds since 1970",
        ),
        (
            "a newer version",
            boat_with("format_version", "format_version = 2").into(),
            "format_version = 2: expected 1",
        ),
        (
            "the version as a string",
            boat_with("format_version", "format_version = \"1\"").into(),
            "format_version = \"1\": expected 1",
        ),
        (
            "no version",
            BOAT.replace("format_version = 1\n", "").into(),
            "format_version missing",
        ),
        (
            "another trailer's name",
            boat_with("name", "name = \"canoe\"").into(),
            "name = \"canoe\": the file is boat.toml, expected name = \"boat\"",
        ),
        (
            "an unknown state",
            boat_with("state", "state = \"guessing\"").into(),
            "state = \"guessing\": expected one of prior, learning, learned, differs_from_profile",
        ),
        (
            "a misspelt key",
            boat_with("distance_m", "distanse_m = 75.25").into(),
            "unknown field `distanse_m`",
        ),
        (
            "a length as text",
            boat_with("trailer_length_m", "trailer_length_m = \"5.5\"").into(),
            "line 3: ",
        ),
        (
            "a key twice",
            format!("{BOAT}rows = 150\n").into(),
            "line 13: ",
        ),
        (
            "larger than 64 KiB",
            too_large.into(),
            "expected at most 65536 bytes (64 KiB) for a trailer profile",
        ),
    ];
    for (what, bytes, expected) in &cases {
        let message = refusal(bytes);
        println!("{what}: {message}");
        assert!(
            message.contains(expected),
            "{what}: expected {expected:?} in {message:?}"
        );
        assert!(!message.contains('\n'), "{what}: not one line: {message:?}");
    }
    println!("{} corrupt files refused", cases.len());
}

#[test]
fn a_directory_in_place_of_the_file_is_a_read_error_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let store = ProfileStore::open(dir.path()).unwrap();
    let path = dir.path().join("trailers/boat.toml");
    std::fs::create_dir(&path).unwrap();
    let error = store.load(&name("boat")).unwrap_err();
    assert!(matches!(error, ProfileError::Read(_)), "{error:?}");
    assert!(
        error
            .to_string()
            .starts_with(&format!("{}: cannot read", path.display())),
        "{error}"
    );
}

#[test]
fn open_creates_the_folders_and_refuses_a_file_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let state = dir.path().join("new/state");
    let store = ProfileStore::open(&state).unwrap();
    assert!(state.join("trailers").is_dir());
    assert_eq!(store.dir(), state);
    assert_eq!(store.list().unwrap(), Vec::<TrailerName>::new());

    let file = dir.path().join("a-file");
    std::fs::write(&file, "x").unwrap();
    let message = ProfileStore::open(&file).unwrap_err().to_string();
    assert!(
        message.starts_with(&format!("{}: not a directory", file.display())),
        "{message}"
    );
    let under_file = file.join("state");
    let message = ProfileStore::open(&under_file).unwrap_err().to_string();
    assert!(
        message.starts_with(&format!("{}: not a directory", under_file.display())),
        "{message}"
    );
    let with_file = dir.path().join("odd");
    std::fs::create_dir(&with_file).unwrap();
    std::fs::write(with_file.join("trailers"), "x").unwrap();
    let message = ProfileStore::open(&with_file).unwrap_err().to_string();
    let trailers = with_file.join("trailers");
    assert!(
        message.starts_with(&format!("{}: not a directory", trailers.display())),
        "{message}"
    );
}

#[test]
fn list_names_only_profile_files_and_a_missing_one_loads_as_none() {
    let dir = tempfile::tempdir().unwrap();
    let mut store = ProfileStore::open(dir.path()).unwrap();
    let trailers = dir.path().join("trailers");
    store
        .save(&Profile {
            name: name("caravan"),
            ..profile_support::value_a()
        })
        .unwrap();
    std::fs::write(trailers.join("boat.toml"), BOAT).unwrap();
    std::fs::write(trailers.join("broken.toml"), "junk").unwrap();
    for other in [
        ".boat.toml.tmp-99999999",
        ".hidden.toml",
        "bad name.toml",
        "notes.txt",
        "boat.toml~",
    ] {
        std::fs::write(trailers.join(other), BOAT).unwrap();
    }
    std::fs::create_dir(trailers.join("sub")).unwrap();
    let listed = store.list().unwrap();
    assert_eq!(listed, [name("boat"), name("broken"), name("caravan")]);
    assert_eq!(store.load(&name("trailer-9")).unwrap(), None);
    // The temporary file is never read in place of a missing profile.
    std::fs::write(trailers.join(".ghost.toml.tmp-99999999"), BOAT).unwrap();
    assert_eq!(store.load(&name("ghost")).unwrap(), None);
}

#[test]
fn a_save_removes_what_killed_writers_left_and_spares_a_live_one() {
    let dir = tempfile::tempdir().unwrap();
    let mut store = ProfileStore::open(dir.path()).unwrap();
    let trailers = dir.path().join("trailers");
    // A process that has exited (and been reaped): its PID is free.
    let mut gone = std::process::Command::new("true").spawn().unwrap();
    let gone_pid = gone.id();
    gone.wait().unwrap();
    // One that is alive while the save runs.
    let mut live = std::process::Command::new("sleep")
        .arg("30")
        .spawn()
        .unwrap();
    let dead_temp = trailers.join(format!(".boat.toml.tmp-{gone_pid}"));
    let other_dead = trailers.join(format!(".caravan.toml.tmp-{gone_pid}"));
    let live_temp = trailers.join(format!(".boat.toml.tmp-{}", live.id()));
    for path in [&dead_temp, &other_dead, &live_temp] {
        std::fs::write(path, &BOAT[..40]).unwrap();
    }
    store
        .save(&Profile {
            name: name("boat"),
            ..profile_support::value_b()
        })
        .unwrap();
    let left = (dead_temp.exists(), other_dead.exists(), live_temp.exists());
    live.kill().unwrap();
    live.wait().unwrap();
    assert_eq!(left, (false, false, true), "dead, other dead, live");
}

#[test]
fn a_profile_that_would_not_read_back_is_not_saved() {
    let dir = tempfile::tempdir().unwrap();
    let mut store = ProfileStore::open(dir.path()).unwrap();
    let a = profile_support::value_a();
    store.save(&a).unwrap();
    for (bad, expected) in [
        (
            Profile {
                trailer_length_m: f64::NAN,
                ..a.clone()
            },
            "not saved: trailer_length_m = NaN: expected a finite number",
        ),
        (
            Profile {
                hitch_offset_sigma_m: -1e-9,
                ..a.clone()
            },
            "not saved: hitch_offset_sigma_m = -0.000000001: expected at least 0",
        ),
    ] {
        let message = store.save(&bad).unwrap_err().to_string();
        assert!(message.ends_with(expected), "{message}");
        assert_eq!(
            store.load(&a.name).unwrap().as_ref(),
            Some(&a),
            "the old file stays"
        );
    }
}

#[test]
fn the_active_trailer_is_kept_and_a_bad_active_file_refused() {
    let dir = tempfile::tempdir().unwrap();
    let mut store = ProfileStore::open(dir.path()).unwrap();
    assert_eq!(store.active().unwrap(), None);
    store.set_active(&name("boat")).unwrap();
    assert_eq!(
        std::fs::read_to_string(dir.path().join("active")).unwrap(),
        "boat\n"
    );
    assert_eq!(store.active().unwrap(), Some(name("boat")));
    store.set_active(&name("horse-box_2")).unwrap();
    assert_eq!(
        ProfileStore::open(dir.path()).unwrap().active().unwrap(),
        Some(name("horse-box_2"))
    );
    let active = dir.path().join("active");
    for (bytes, expected) in [
        (&b"../etc/passwd\n"[..], "expected only A-Z a-z 0-9 _ -"),
        (b"\n", "empty"),
        (b"\xff\xfe", "not UTF-8 text"),
        (b"boat\nboat\n", "expected only A-Z a-z 0-9 _ -"),
    ] {
        std::fs::write(&active, bytes).unwrap();
        let message = store.active().unwrap_err().to_string();
        assert!(
            message.starts_with(&format!("{}: ", active.display())) && message.contains(expected),
            "{message}"
        );
    }
}

#[test]
fn trailer_names_are_file_names_never_paths() {
    let long = "x".repeat(64);
    for good in ["boat", "A", "horse-box_2", "0", long.as_str()] {
        assert_eq!(TrailerName::new(good).unwrap().as_str(), good);
    }
    let too_long = "x".repeat(65);
    for bad in [
        "",
        too_long.as_str(),
        "..",
        "a/b",
        ".boat",
        "boat.toml",
        "bo at",
        "böat",
        "boat\n",
    ] {
        assert!(TrailerName::new(bad).is_err(), "{bad:?} accepted");
    }
    assert_eq!(
        TrailerName::new("a/b").unwrap_err().to_string(),
        "trailer name \"a/b\": expected only A-Z a-z 0-9 _ -"
    );
}

#[test]
fn an_estimate_becomes_a_profile_and_the_profile_a_floored_prior() {
    // σ(L_T) = 0.2 m, σ(L_H) = 0.03 m, σ(c) = 0.05° = 0.000872664626 rad.
    let sigma_c_rad = 0.05 * std::f64::consts::PI / 180.0;
    let estimate = TrailerEstimate {
        trailer_length_m: 5.0,
        hitch_offset_m: 0.9,
        sensor_offset_rad: 1.5 * std::f64::consts::PI / 180.0,
        covariance: Matrix3::new(
            0.04,
            0.001,
            0.0,
            0.001,
            0.0009,
            0.0,
            0.0,
            0.0,
            sigma_c_rad * sigma_c_rad,
        ),
        state: LearnState::Learned,
        rows: 96,
        distance_m: 48.0,
    };
    let profile = Profile::from_estimate(name("boat"), &estimate, 1_797_000_000);
    assert_eq!(profile.name.as_str(), "boat");
    assert_eq!(profile.trailer_length_m, 5.0);
    assert!((profile.trailer_length_sigma_m - 0.2).abs() < 1e-15);
    assert_eq!(profile.hitch_offset_m, 0.9);
    assert!((profile.hitch_offset_sigma_m - 0.03).abs() < 1e-15);
    assert!((profile.sensor_offset_deg - 1.5).abs() < 1e-12);
    assert!((profile.sensor_offset_sigma_deg - 0.05).abs() < 1e-12);
    assert_eq!(profile.state, LearnState::Learned);
    assert_eq!((profile.rows, profile.distance_m), (96, 48.0));
    assert_eq!(profile.updated_unix_s, 1_797_000_000);

    // Above the floors the stored σ goes through: 0.2 m of 5 m is 4 %,
    // 0.03 m is under the 0.05 m floor, 0.05° under the 0.2° floor.
    let mut params = LearnParams::for_rig(3.0, 1.2, 6.0);
    profile.apply_to(&mut params);
    assert_eq!(params.trailer_length_m, 5.0);
    assert_eq!(params.hitch_offset_m, 0.9);
    assert!((params.sensor_offset_rad - 1.5f64.to_radians()).abs() < 1e-15);
    assert!((params.length_sigma_share - 0.04).abs() < 1e-15);
    assert_eq!(params.hitch_offset_sigma_m, 0.05);
    assert!((params.sensor_offset_sigma_rad - 0.2 * std::f64::consts::PI / 180.0).abs() < 1e-15);
    // The rest stays the config's.
    let config = LearnParams::for_rig(3.0, 1.2, 6.0);
    assert_eq!(params.wheelbase_m, 3.0);
    assert_eq!(params.segment_m, config.segment_m);
    assert_eq!(params.sensor_noise_rad, config.sensor_noise_rad);
    assert_eq!(params.forgetting_per_m, config.forgetting_per_m);

    // A stored σ of zero: every σ at its floor (2 % of the length,
    // 0.05 m, 0.2°), so the estimator can still move.
    let frozen = Profile {
        trailer_length_sigma_m: 0.0,
        hitch_offset_sigma_m: 0.0,
        sensor_offset_sigma_deg: 0.0,
        ..profile
    };
    let prior = frozen.prior();
    assert!((prior.length_sigma_m - 0.1).abs() < 1e-15);
    assert_eq!(prior.hitch_offset_sigma_m, 0.05);
    assert!((prior.sensor_offset_sigma_rad - 0.2 * std::f64::consts::PI / 180.0).abs() < 1e-15);
    frozen.apply_to(&mut params);
    assert!((params.length_sigma_share - 0.02).abs() < 1e-15);
    // The estimator started from it stands at the profile with that σ.
    let start = TrailerEstimator::new(params).estimate();
    assert_eq!(start.state, LearnState::Prior);
    assert!((start.trailer_length_m - 5.0).abs() < 1e-12);
    assert!((start.length_sigma_m() - 0.1).abs() < 1e-9, "{start:?}");
    assert!((start.hitch_offset_m - 0.9).abs() < 1e-12);
    assert!((start.sensor_offset_rad - 1.5f64.to_radians()).abs() < 1e-12);
}

#[test]
fn the_trailer_is_chosen_by_cli_then_can_then_config_then_last_active() {
    let (cli, boat, canoe, config, last) = (
        name("cli"),
        name("boat"),
        name("canoe"),
        name("config"),
        name("last"),
    );
    let table = [(1, boat.clone()), (2, canoe.clone())];
    let all = SelectionInputs {
        cli: Some(&cli),
        can_signal: Some(2.0),
        can_table: &table,
        config: Some(&config),
        last_active: Some(&last),
    };
    let pick = |inputs: SelectionInputs| {
        select_trailer(&inputs).map(|s| (s.name.as_str().to_owned(), s.source))
    };
    let chosen = |n: &str, source| Some((n.to_owned(), source));
    assert_eq!(pick(all), chosen("cli", TrailerSource::Cli));
    let no_cli = SelectionInputs { cli: None, ..all };
    assert_eq!(pick(no_cli), chosen("canoe", TrailerSource::CanSignal));
    assert_eq!(
        pick(SelectionInputs {
            can_signal: Some(1.0),
            ..no_cli
        }),
        chosen("boat", TrailerSource::CanSignal)
    );
    // The signal not mapped, not valid, or a value the table does not
    // list (0: lights off; 1.5, NaN): the config's name.
    for signal in [
        None,
        Some(0.0),
        Some(1.5),
        Some(f64::NAN),
        Some(f64::INFINITY),
        Some(3.0),
    ] {
        assert_eq!(
            pick(SelectionInputs {
                can_signal: signal,
                ..no_cli
            }),
            chosen("config", TrailerSource::Config),
            "{signal:?}"
        );
    }
    // A signal with no table: the config's name.
    assert_eq!(
        pick(SelectionInputs {
            can_table: &[],
            ..no_cli
        }),
        chosen("config", TrailerSource::Config)
    );
    let only_last = SelectionInputs {
        can_signal: None,
        config: None,
        ..no_cli
    };
    assert_eq!(pick(only_last), chosen("last", TrailerSource::LastActive));
    assert_eq!(
        pick(SelectionInputs {
            last_active: None,
            ..only_last
        }),
        None
    );
    // The CLI wins even with nothing else; the CAN signal over the last.
    assert_eq!(
        pick(SelectionInputs {
            cli: Some(&cli),
            ..SelectionInputs::default()
        }),
        chosen("cli", TrailerSource::Cli)
    );
    assert_eq!(
        pick(SelectionInputs {
            can_signal: Some(1.0),
            config: None,
            ..no_cli
        }),
        chosen("boat", TrailerSource::CanSignal)
    );
    // A decoded value a hair off the integer (scaling) still matches.
    assert_eq!(trailer_for_signal(2.000_000_000_1, &table), Some(&canoe));
    assert_eq!(trailer_for_signal(-1.0, &table), None);
}

/// Not a test of its own: the child process of
/// [`a_save_survives_sigkill_at_any_moment`]. Returns at once (passes)
/// unless the kill test started it.
#[test]
fn profile_kill_writer() {
    profile_support::writer_if_asked();
}

#[test]
fn a_save_survives_sigkill_at_any_moment() {
    let dir = tempfile::tempdir().unwrap();
    let report = profile_support::kill_loop(
        dir.path(),
        || profile_support::writer_command("profile_kill_writer"),
        &profile_support::KillOptions::default(),
    );
    report.assert_meaningful();
    assert!(report.elapsed.as_secs_f64() < 20.0, "{report:?}");
    assert_load_is_a(dir.path());
}

fn assert_load_is_a(dir: &Path) {
    let store = ProfileStore::open(dir).unwrap();
    assert_eq!(
        store.load(&name(profile_support::TRAILER)).unwrap(),
        Some(profile_support::value_a())
    );
}
