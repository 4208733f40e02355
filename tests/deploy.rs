//! deploy/: `check-unit` on the shipped unit and on copies that lose or
//! weaken one hardening option each (with `systemd-analyze security
//! --offline` where systemd is installed), and `install` into a staging root
//! (files, the account, idempotence, the DBC rewrite, refusals, uninstall).
//!
//! The install tests need root (useradd --prefix, chown); without it they
//! print that they were skipped. What the service does once started is
//! checked inside the QEMU harness (`tests/vcan_deploy`, `deploy/vm-start-check`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::fs;
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

/// The hardening options check-unit must insist on.
const REQUIRED: [&str; 10] = [
    "NoNewPrivileges",
    "ProtectSystem",
    "PrivateTmp",
    "RestrictAddressFamilies",
    "CapabilityBoundingSet",
    "MemoryMax",
    "WatchdogSec",
    "Restart",
    "User",
    "SupplementaryGroups",
];

fn manifest(relative: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(relative)
}

fn shipped_unit() -> String {
    fs::read_to_string(manifest("deploy/trailer-advisor.service")).unwrap()
}

fn run(command: &mut Command) -> Output {
    command
        .stdin(Stdio::null())
        .output()
        .unwrap_or_else(|e| panic!("cannot run {command:?}: {e}"))
}

fn text(out: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

fn has_systemd_analyze() -> bool {
    Command::new("systemd-analyze")
        .arg("--version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

fn is_root() -> bool {
    // /proc/self belongs to the process's effective uid.
    fs::metadata("/proc/self").is_ok_and(|m| m.uid() == 0)
}

/// Runs check-unit on `unit` (written as trailer-advisor.service in a
/// scratch folder, since systemd-analyze wants a unit name).
fn check_unit(unit: &str, args: &[&str]) -> (Output, String) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("trailer-advisor.service");
    fs::write(&path, unit).unwrap();
    let out = run(Command::new(manifest("deploy/check-unit"))
        .args(args)
        .arg(&path));
    let t = text(&out);
    (out, t)
}

/// The unit without its `KEY=` lines (asserting there were some).
fn without(unit: &str, key: &str) -> String {
    let prefix = format!("{key}=");
    let kept: Vec<&str> = unit.lines().filter(|l| !l.starts_with(&prefix)).collect();
    assert!(
        kept.len() < unit.lines().count(),
        "the shipped unit has no {key}= line"
    );
    kept.join("\n") + "\n"
}

/// The unit with every `KEY=` line replaced by `line`.
fn with(unit: &str, key: &str, line: &str) -> String {
    let prefix = format!("{key}=");
    let mut done = false;
    let mut out = String::new();
    for l in unit.lines() {
        if l.starts_with(&prefix) {
            if !done {
                out.push_str(line);
                out.push('\n');
                done = true;
            }
        } else {
            out.push_str(l);
            out.push('\n');
        }
    }
    assert!(done, "the shipped unit has no {key}= line");
    out
}

/// `line` added at the end of [Service] (just before [Install]).
fn adding(unit: &str, line: &str) -> String {
    unit.replacen("\n[Install]", &format!("\n{line}\n\n[Install]"), 1)
}

#[test]
fn check_unit_passes_on_the_shipped_unit() {
    let out = run(&mut Command::new(manifest("deploy/check-unit")));
    let t = text(&out);
    println!("{t}");
    assert!(
        out.status.success(),
        "check-unit failed on the shipped unit:\n{t}"
    );
    for key in REQUIRED {
        assert!(
            t.lines().any(|l| l.starts_with(&format!("ok   {key}="))),
            "no ok line for {key}:\n{t}"
        );
    }
    if has_systemd_analyze() {
        let line = t
            .lines()
            .find(|l| l.starts_with("ok   systemd-analyze security: exposure "))
            .unwrap_or_else(|| panic!("no exposure figure although systemd-analyze exists:\n{t}"));
        let figure: f64 = line["ok   systemd-analyze security: exposure ".len()..]
            .split_whitespace()
            .next()
            .and_then(|f| f.parse().ok())
            .unwrap_or_else(|| panic!("cannot read the figure in {line:?}"));
        assert!(
            (0.0..=2.0).contains(&figure),
            "exposure {figure} is over check-unit's default bound 2.0"
        );
        println!("systemd-analyze security --offline: exposure {figure}");
    } else {
        assert!(
            t.contains("systemd-analyze not found: exposure not measured"),
            "check-unit did not say that it skipped systemd-analyze:\n{t}"
        );
        println!(
            "SKIPPED the systemd-analyze part: systemd-analyze is not installed (Debian package systemd)"
        );
    }
}

#[test]
fn check_unit_fails_naming_each_removed_option() {
    let unit = shipped_unit();
    for key in REQUIRED {
        let (out, t) = check_unit(&without(&unit, key), &[]);
        assert_eq!(out.status.code(), Some(1), "without {key}:\n{t}");
        assert!(
            t.lines()
                .any(|l| l.starts_with(&format!("FAIL {key}: missing"))),
            "without {key}, no 'FAIL {key}: missing' line:\n{t}"
        );
        assert!(
            t.lines()
                .last()
                .is_some_and(|l| l.contains("checks failed") && l.contains(key)),
            "the summary does not name {key}:\n{t}"
        );
    }
}

#[test]
fn check_unit_fails_naming_each_weakened_option() {
    let unit = shipped_unit();
    let weakened = [
        (
            "NoNewPrivileges",
            with(&unit, "NoNewPrivileges", "NoNewPrivileges=no"),
        ),
        (
            "ProtectSystem",
            with(&unit, "ProtectSystem", "ProtectSystem=full"),
        ),
        ("PrivateTmp", with(&unit, "PrivateTmp", "PrivateTmp=false")),
        (
            "RestrictAddressFamilies",
            with(
                &unit,
                "RestrictAddressFamilies",
                "RestrictAddressFamilies=AF_CAN AF_NETLINK AF_UNIX AF_INET",
            ),
        ),
        // A later assignment adds to the list.
        (
            "RestrictAddressFamilies",
            adding(&unit, "RestrictAddressFamilies=AF_PACKET"),
        ),
        (
            "RestrictAddressFamilies",
            with(
                &unit,
                "RestrictAddressFamilies",
                "RestrictAddressFamilies=~AF_INET AF_INET6",
            ),
        ),
        (
            "CapabilityBoundingSet",
            adding(&unit, "CapabilityBoundingSet=CAP_NET_RAW"),
        ),
        ("MemoryMax", with(&unit, "MemoryMax", "MemoryMax=infinity")),
        // An empty assignment resets to the default: no watchdog.
        ("WatchdogSec", adding(&unit, "WatchdogSec=")),
        ("WatchdogSec", with(&unit, "WatchdogSec", "WatchdogSec=0")),
        ("Restart", with(&unit, "Restart", "Restart=no")),
        ("User", with(&unit, "User", "User=root")),
        (
            "SupplementaryGroups",
            with(
                &unit,
                "SupplementaryGroups",
                "SupplementaryGroups=video audio",
            ),
        ),
    ];
    for (key, variant) in &weakened {
        let (out, t) = check_unit(variant, &[]);
        assert_eq!(out.status.code(), Some(1), "weakened {key}:\n{t}");
        assert!(
            t.lines().any(|l| l.starts_with(&format!("FAIL {key}: "))),
            "weakened {key}, no 'FAIL {key}:' line:\n{t}"
        );
    }
    // Spelled differently, still what is required: passes.
    let same = with(&unit, "NoNewPrivileges", "NoNewPrivileges=true");
    let same = with(
        &same,
        "RestrictAddressFamilies",
        "RestrictAddressFamilies=AF_INET\nRestrictAddressFamilies=\nRestrictAddressFamilies=AF_UNIX \\\n  AF_CAN\nRestrictAddressFamilies=AF_NETLINK",
    );
    let (out, t) = check_unit(&same, &["--no-analyze"]);
    assert!(out.status.success(), "equivalent spelling refused:\n{t}");
    assert!(
        t.contains("ok   RestrictAddressFamilies=AF_CAN AF_NETLINK AF_UNIX"),
        "{t}"
    );

    let out = run(Command::new(manifest("deploy/check-unit")).arg("/nonexistent/x.service"));
    assert_eq!(out.status.code(), Some(2), "{}", text(&out));
}

#[test]
fn check_unit_fails_on_what_systemd_analyze_finds() {
    if !has_systemd_analyze() {
        println!("SKIPPED: systemd-analyze is not installed (Debian package systemd)");
        return;
    }
    let unit = shipped_unit();
    // A key systemd does not know (a typo, or one in the wrong section).
    let (out, t) = check_unit(&adding(&unit, "NoNewPrivilege=yes"), &[]);
    assert_eq!(out.status.code(), Some(1), "{t}");
    assert!(
        t.lines()
            .any(|l| l.starts_with("FAIL systemd-analyze: ") && l.contains("NoNewPrivilege")),
        "no systemd-analyze failure naming the unknown key:\n{t}"
    );
    // An exposure over the bound.
    let (out, t) = check_unit(&unit, &["--max-exposure", "0.5"]);
    assert_eq!(out.status.code(), Some(1), "{t}");
    assert!(
        t.lines()
            .any(|l| l.starts_with("FAIL systemd-analyze: exposure ") && l.contains("at most 0.5")),
        "{t}"
    );
}

// --- install ------------------------------------------------------------------

const PASSWD: &str =
    "root:x:0:0:root:/root:/bin/sh\nnobody:x:65534:65534:nobody:/nonexistent:/usr/sbin/nologin\n";
const GROUP: &str = "root:x:0:\naudio:x:29:\nvideo:x:44:\nnogroup:x:65534:\n";

/// A staging root with the target's account files.
fn staging_root() -> tempfile::TempDir {
    let root = tempfile::tempdir().unwrap();
    fs::create_dir(root.path().join("etc")).unwrap();
    fs::write(root.path().join("etc/passwd"), PASSWD).unwrap();
    fs::write(root.path().join("etc/group"), GROUP).unwrap();
    root
}

fn install(root: &Path, args: &[&str]) -> Command {
    let mut c = Command::new(manifest("deploy/install"));
    c.arg("--prefix-root")
        .arg(root)
        .arg("--binary")
        .arg(env!("CARGO_BIN_EXE_trailer-advisor"))
        .args(args);
    c
}

/// The passwd line of `name` in the staging root, split at ':'.
fn passwd_entry(root: &Path, name: &str) -> Option<Vec<String>> {
    fs::read_to_string(root.join("etc/passwd"))
        .unwrap()
        .lines()
        .map(|l| l.split(':').map(str::to_owned).collect::<Vec<_>>())
        .find(|f| f[0] == name)
}

/// (gid, members) of group `name`.
fn group_entry(root: &Path, name: &str) -> Option<(u32, Vec<String>)> {
    fs::read_to_string(root.join("etc/group"))
        .unwrap()
        .lines()
        .map(|l| l.split(':').collect::<Vec<_>>())
        .find(|f| f[0] == name)
        .map(|f| {
            (
                f[2].parse().unwrap(),
                f[3].split(',')
                    .filter(|m| !m.is_empty())
                    .map(str::to_owned)
                    .collect(),
            )
        })
}

/// Every file and folder under `root` (but the account files' backups):
/// path, mode, owner, and content for files.
fn snapshot(root: &Path) -> Vec<String> {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<String>) {
        let mut entries: Vec<_> = fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        entries.sort();
        for p in entries {
            let rel = p.strip_prefix(root).unwrap().display().to_string();
            if rel.ends_with('-') || rel.ends_with(".lock") {
                continue;
            }
            let m = fs::symlink_metadata(&p).unwrap();
            let content = if m.is_file() {
                format!("{:x}", fnv1a(&fs::read(&p).unwrap()))
            } else {
                String::new()
            };
            out.push(format!(
                "{rel} {:o} {}:{} {content}",
                m.mode(),
                m.uid(),
                m.gid()
            ));
            if m.is_dir() {
                walk(root, &p, out);
            }
        }
    }
    let mut out = Vec::new();
    walk(root, root, &mut out);
    out
}

/// A cheap content fingerprint (FNV-1a, 64 bit) for the snapshots.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(*b)).wrapping_mul(0x0100_0000_01b3)
    })
}

fn mode(path: &Path) -> u32 {
    fs::metadata(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .permissions()
        .mode()
        & 0o7777
}

#[test]
fn install_into_a_staging_root_is_idempotent_and_uninstalls() {
    if !is_root() {
        println!("SKIPPED: deploy/install needs root (useradd --prefix, chown)");
        return;
    }
    let stage = staging_root();
    let r = stage.path();
    let out = run(&mut install(r, &[]));
    let t = text(&out);
    println!("{t}");
    assert!(out.status.success(), "install failed:\n{t}");

    // Files, where the unit says, root-owned.
    let bin = r.join("usr/local/bin/trailer-advisor");
    assert_eq!(
        fs::read(&bin).unwrap(),
        fs::read(env!("CARGO_BIN_EXE_trailer-advisor")).unwrap()
    );
    assert_eq!(mode(&bin), 0o755);
    let unit = r.join("etc/systemd/system/trailer-advisor.service");
    assert_eq!(fs::read_to_string(&unit).unwrap(), shipped_unit());
    assert_eq!(mode(&unit), 0o644);
    let config = r.join("etc/trailer-advisor/config.toml");
    let config_text = fs::read_to_string(&config).unwrap();
    assert_eq!(mode(&config), 0o644);
    assert!(
        config_text
            .lines()
            .any(|l| l.starts_with("dbc = \"dbc/reference.dbc\"")),
        "the installed config's dbc is not pointed at the copy:\n{config_text}"
    );
    assert_eq!(
        fs::read(r.join("etc/trailer-advisor/dbc/reference.dbc")).unwrap(),
        fs::read(manifest("dbc/reference.dbc")).unwrap()
    );
    assert!(
        r.join("usr/local/share/doc/trailer-advisor/README.md")
            .is_file()
    );
    for p in [&bin, &unit, &config] {
        let m = fs::metadata(p).unwrap();
        assert_eq!((m.uid(), m.gid()), (0, 0), "{} not root-owned", p.display());
    }
    // The installed config loads, with its DBC, from where it was put.
    let check = run(Command::new(&bin).arg("check").arg("--config").arg(&config));
    assert!(check.status.success(), "{}", text(&check));

    // The account: system user, own group, only video besides, no home, no shell.
    let user = passwd_entry(r, "trailer-advisor").expect("no user trailer-advisor");
    let (gid, _) = group_entry(r, "trailer-advisor").expect("no group trailer-advisor");
    let uid: u32 = user[2].parse().unwrap();
    assert!(uid > 0 && uid < 1000, "uid {uid} is not a system uid");
    assert_eq!(user[3], gid.to_string(), "primary group");
    assert_eq!(user[5], "/nonexistent", "home");
    assert!(
        user[6].ends_with("nologin") || user[6].ends_with("false"),
        "shell {}",
        user[6]
    );
    assert!(!r.join("nonexistent").exists());
    assert_eq!(group_entry(r, "video").unwrap().1, ["trailer-advisor"]);
    assert!(group_entry(r, "audio").unwrap().1.is_empty());
    let state = fs::metadata(r.join("var/lib/trailer-advisor")).unwrap();
    assert!(state.is_dir());
    assert_eq!(
        (state.uid(), state.gid()),
        (uid, gid),
        "state directory owner"
    );

    // Again (DESTDIR this time): nothing changes.
    let before = snapshot(r);
    let out = run(Command::new(manifest("deploy/install"))
        .env("DESTDIR", r)
        .arg("--binary")
        .arg(env!("CARGO_BIN_EXE_trailer-advisor")));
    let t = text(&out);
    assert!(out.status.success(), "second install failed:\n{t}");
    for word in [
        "install: installed ",
        "install: created ",
        "install: updated ",
        "install: made ",
    ] {
        assert!(
            !t.contains(word),
            "the second run changed something ({word}):\n{t}"
        );
    }
    assert!(
        t.contains("install: unchanged /usr/local/bin/trailer-advisor"),
        "{t}"
    );
    assert_eq!(
        snapshot(r),
        before,
        "the second run changed the staging root"
    );

    // An extra supplementary group is taken away again.
    let group = fs::read_to_string(r.join("etc/group"))
        .unwrap()
        .replace("audio:x:29:", "audio:x:29:trailer-advisor");
    fs::write(r.join("etc/group"), group).unwrap();
    let out = run(&mut install(r, &[]));
    let t = text(&out);
    assert!(out.status.success(), "{t}");
    assert!(
        t.contains("install: updated user trailer-advisor: groups video (were audio,video)"),
        "{t}"
    );
    assert!(group_entry(r, "audio").unwrap().1.is_empty());
    assert_eq!(group_entry(r, "video").unwrap().1, ["trailer-advisor"]);

    // Uninstall: all gone, the account files as they were.
    let out = run(Command::new(manifest("deploy/install"))
        .arg("--uninstall")
        .arg("--prefix-root")
        .arg(r));
    let t = text(&out);
    println!("{t}");
    assert!(out.status.success(), "uninstall failed:\n{t}");
    for p in [
        "usr/local/bin/trailer-advisor",
        "etc/systemd/system/trailer-advisor.service",
        "etc/trailer-advisor",
        "usr/local/share/doc/trailer-advisor",
        "var/lib/trailer-advisor",
    ] {
        assert!(!r.join(p).exists(), "{p} is left after --uninstall");
    }
    assert_eq!(fs::read_to_string(r.join("etc/passwd")).unwrap(), PASSWD);
    assert_eq!(fs::read_to_string(r.join("etc/group")).unwrap(), GROUP);
    let out = run(Command::new(manifest("deploy/install"))
        .arg("--uninstall")
        .arg("--prefix-root")
        .arg(r));
    assert!(
        out.status.success(),
        "a second --uninstall failed:\n{}",
        text(&out)
    );
    assert!(text(&out).contains("install: absent user trailer-advisor"));
}

#[test]
fn install_copies_every_dbc_the_config_names() {
    if !is_root() {
        println!("SKIPPED: deploy/install needs root (useradd --prefix, chown)");
        return;
    }
    let src = tempfile::tempdir().unwrap();
    fs::create_dir(src.path().join("extra")).unwrap();
    fs::write(
        src.path().join("extra/aux.dbc"),
        "VERSION \"\"\n\nNS_ :\n\nBS_:\n\nBU_: AUX\n\nBO_ 1792 AUX_STATUS: 8 AUX\n SG_ AuxCounter : 0|8@1+ (1,0) [0|255] \"\" Vector__XXX\n",
    )
    .unwrap();
    let default = fs::read_to_string(manifest("firmware-config/default.toml")).unwrap();
    let dbc_line = default
        .lines()
        .find(|l| l.starts_with("dbc = "))
        .expect("default.toml has no dbc line");
    let config = default.replace(
        dbc_line,
        "dbc = \"${TA_TEST_DBC_DIR}/reference.dbc\"\nextra_dbc = [\"extra/aux.dbc\", \"${TA_TEST_DBC_DIR}/reference.dbc\"]",
    );
    let config_path = src.path().join("car.toml");
    fs::write(&config_path, config).unwrap();

    // The variable unset: refused before anything is installed.
    let stage = staging_root();
    let r = stage.path();
    let out =
        run(install(r, &["--config", config_path.to_str().unwrap()]).env_remove("TA_TEST_DBC_DIR"));
    let t = text(&out);
    assert_eq!(out.status.code(), Some(1), "{t}");
    assert!(t.contains("needs $TA_TEST_DBC_DIR set"), "{t}");
    assert!(
        !r.join("usr").exists(),
        "files were installed before the config was refused"
    );
    assert!(
        passwd_entry(r, "trailer-advisor").is_none(),
        "the user was made before the config was refused"
    );

    let out = run(install(r, &["--config", config_path.to_str().unwrap()])
        .env("TA_TEST_DBC_DIR", manifest("dbc")));
    let t = text(&out);
    println!("{t}");
    assert!(out.status.success(), "{t}");
    let installed = fs::read_to_string(r.join("etc/trailer-advisor/config.toml")).unwrap();
    assert!(
        installed.contains("dbc = \"dbc/reference.dbc\"\n"),
        "{installed}"
    );
    assert!(
        installed.contains("extra_dbc = [\"dbc/aux.dbc\", \"dbc/reference.dbc\"]\n"),
        "{installed}"
    );
    let mut names: Vec<_> = fs::read_dir(r.join("etc/trailer-advisor/dbc"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    names.sort();
    assert_eq!(names, ["aux.dbc", "reference.dbc"]);
}

#[test]
fn install_refuses_without_the_binary() {
    let stage = tempfile::tempdir().unwrap();
    let out = run(Command::new(manifest("deploy/install"))
        .arg("--prefix-root")
        .arg(stage.path())
        .arg("--binary")
        .arg("/nonexistent/trailer-advisor"));
    let t = text(&out);
    assert_eq!(out.status.code(), Some(1), "{t}");
    assert!(
        t.contains("install: error: no binary at /nonexistent/trailer-advisor"),
        "{t}"
    );
    assert_eq!(
        fs::read_dir(stage.path()).unwrap().count(),
        0,
        "something was installed"
    );
}

#[test]
fn install_refuses_when_not_root() {
    let stage = staging_root();
    let mut command = if is_root() {
        // As nobody (setpriv, util-linux).
        let mut c = Command::new("setpriv");
        c.args(["--reuid=65534", "--regid=65534", "--clear-groups", "--"]);
        c.arg(manifest("deploy/install"));
        c
    } else {
        Command::new(manifest("deploy/install"))
    };
    let out = run(command
        .arg("--prefix-root")
        .arg(stage.path())
        .arg("--binary")
        .arg(env!("CARGO_BIN_EXE_trailer-advisor")));
    let t = text(&out);
    assert_eq!(out.status.code(), Some(1), "{t}");
    assert!(t.contains("install: error: must be run as root"), "{t}");
    assert_eq!(
        fs::read_to_string(stage.path().join("etc/passwd")).unwrap(),
        PASSWD
    );
    assert!(!stage.path().join("usr").exists());
}
