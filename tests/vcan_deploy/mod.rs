//! The unit installs and starts in the QEMU harness:
//! `deploy/vm-start-check` installs the release binary with `deploy/install`
//! into the guest's root, starts the unit's ExecStart the way systemd would
//! (User/Group, SupplementaryGroups only, NoNewPrivileges, no capabilities,
//! MemoryMax/TasksMax as a cgroup, NOTIFY_SOCKET and WATCHDOG_USEC), checks
//! the running process, its notifications and its advisories on the unit's
//! interface, reloads it (SIGHUP), stops it (SIGTERM) and uninstalls it.
//! The guest has no systemd, so the sandboxing options (ProtectSystem=,
//! seccomp, ...) are only checked to be in the unit, by deploy/check-unit
//! (tests/deploy.rs).
//!
//! Self-contained (no use of the vcan harness), so that tests/vcan.rs only
//! needs `#[path = "vcan_deploy/mod.rs"] mod vcan_deploy;` and a wrapper.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// What deploy/vm-start-check must report, each on an "ok" line.
const EXPECTED: [&str; 12] = [
    "ok   READY=1 after ",
    "ok   ids: uid ",
    "ok   capabilities: CapInh=0000000000000000 CapPrm=0000000000000000 CapEff=0000000000000000 CapBnd=0000000000000000 CapAmb=0000000000000000",
    "ok   NoNewPrivs: 1 ",
    "ok   exe: /usr/local/bin/trailer-advisor",
    "ok   cgroup: 0::/trailer-advisor.service (memory.max 67108864, pids.max 16)",
    "ok   display: /dev/fb0 open",
    "ok   watchdog: ",
    "ok   advisories: ",
    "ok   SIGHUP ",
    "ok   SIGTERM: ",
    "ok   uninstall: ",
];

/// Runs deploy/vm-start-check on the release binary (`TA_BIN`, as
/// scripts/vcan-test sets it) and checks its report. Outside the VM
/// (`VCAN_VM` not 1) it only says it was skipped: the script installs into
/// `/` and creates a system user.
pub fn unit_installs_and_starts() {
    if std::env::var("VCAN_VM").as_deref() != Ok("1") {
        println!(
            "SKIPPED: deploy/vm-start-check installs into / and creates a user; \
             it runs only inside scripts/vcan-vm's QEMU guest (VCAN_VM=1)"
        );
        return;
    }
    let project = Path::new(env!("CARGO_MANIFEST_DIR"));
    let bin = std::env::var_os("TA_BIN")
        .map(PathBuf::from)
        .unwrap_or_else(|| project.join("target/release/trailer-advisor"));
    assert!(
        bin.is_file(),
        "no release binary at {} (cargo build --release)",
        bin.display()
    );
    // The check makes the unit's interface (can0) as a vcan link if absent,
    // and deletes it again.
    let can0_before = Path::new("/sys/class/net/can0").exists();
    let out = Command::new(project.join("deploy/vm-start-check"))
        .arg("--binary")
        .arg(&bin)
        .stdin(Stdio::null())
        .output()
        .unwrap_or_else(|e| panic!("cannot run deploy/vm-start-check: {e}"));
    let report = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    println!("{report}");
    assert!(
        out.status.success(),
        "deploy/vm-start-check failed ({}):\n{report}",
        out.status
    );
    for line in EXPECTED {
        assert!(
            report.lines().any(|l| l.starts_with(line)),
            "deploy/vm-start-check did not report {line:?}:\n{report}"
        );
    }
    let fails: Vec<&str> = report.lines().filter(|l| l.starts_with("FAIL ")).collect();
    assert!(fails.is_empty(), "failed checks: {fails:?}");
    assert!(
        report
            .lines()
            .last()
            .is_some_and(|l| l.starts_with("vm-start-check: PASS (")),
        "no PASS line at the end:\n{report}"
    );

    // What it left: nothing of the service, and not the link it made.
    for path in [
        "/usr/local/bin/trailer-advisor",
        "/etc/systemd/system/trailer-advisor.service",
        "/etc/trailer-advisor",
        "/var/lib/trailer-advisor",
    ] {
        assert!(!Path::new(path).exists(), "{path} is left after the check");
    }
    let passwd = std::fs::read_to_string("/etc/passwd").unwrap_or_default();
    assert!(
        !passwd.lines().any(|l| l.starts_with("trailer-advisor:")),
        "the user trailer-advisor is left after the check"
    );
    assert_eq!(
        Path::new("/sys/class/net/can0").exists(),
        can0_before,
        "can0 is not as it was before the check"
    );
}
