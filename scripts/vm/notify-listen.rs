// notify-listen SOCKET: the receiving end of sd_notify(3) for the vcan-vm
// guest, which has no systemd (used by deploy/vm-start-check).  Binds a unix
// datagram socket at SOCKET (mode 0666, like /run/systemd/notify), then
// prints every message it receives, one line per assignment, each prefixed
// with the wall-clock time in seconds, as bash's $EPOCHREALTIME gives it
// ("1700000000.123456 READY=1"), until killed.
// Std only; scripts/vm/lib.sh builds it into the initramfs:
//   rustc --edition 2021 -O -o notify-listen scripts/vm/notify-listen.rs
use std::io::Write;
use std::os::unix::fs::PermissionsExt;
use std::os::unix::net::UnixDatagram;
use std::time::{SystemTime, UNIX_EPOCH};

/// The same clock as bash's `$EPOCHREALTIME`, so that the checking script
/// can compare its own times with these (the guest has no NTP to step it).
fn now_s() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

fn main() {
    let Some(path) = std::env::args_os().nth(1) else {
        eprintln!("usage: notify-listen SOCKET");
        std::process::exit(2);
    };
    let _ = std::fs::remove_file(&path);
    let socket = UnixDatagram::bind(&path).unwrap_or_else(|e| {
        eprintln!("notify-listen: bind {}: {e}", path.to_string_lossy());
        std::process::exit(1)
    });
    if let Err(e) = std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o666)) {
        eprintln!("notify-listen: chmod {}: {e}", path.to_string_lossy());
        std::process::exit(1);
    }
    let mut buf = vec![0u8; 4096];
    let stdout = std::io::stdout();
    loop {
        let n = match socket.recv(&mut buf) {
            Ok(n) => n,
            Err(e) => {
                eprintln!("notify-listen: recv: {e}");
                std::process::exit(1)
            }
        };
        let t = now_s();
        let text = String::from_utf8_lossy(&buf[..n]);
        let mut out = stdout.lock();
        for line in text.lines().filter(|l| !l.is_empty()) {
            let _ = writeln!(out, "{t:.6} {line}");
        }
        let _ = out.flush();
    }
}
