//! `trailer-advisor check`: loads a configuration and its DBC and prints the
//! resolved decoding plan (a table, or one JSON object with `--json`), or
//! every problem found, each naming the file, the line and the reason (exit
//! status 2). With `--log FILE` it also reads a candump log through the plan
//! and says which mapped messages appear in it and which roles never arrive.

use super::print_stdout;
use anyhow::{Context, Result, anyhow, bail};
use serde_json::{Value, json};
use std::fmt::Write as _;
use std::io::{BufReader, Read as _};
use std::path::{Path, PathBuf};

use trailer_advisor::can::decoder::IngestOutcome;
use trailer_advisor::can::plan::{MessagePlan, RoleKind, RolePlan};
use trailer_advisor::can::signal::SignalLayout;
use trailer_advisor::can::{DecodePlan, Decoder, MessageEncoder, Role};
use trailer_advisor::config::Config;
use trailer_advisor::files::MAX_LOG_BYTES;
use trailer_advisor::logs::candump::{ReadError, Reader};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Vehicle configuration (TOML) with a [can] section.
    #[arg(long)]
    config: PathBuf,
    /// Use this DBC instead of the config's `can.dbc`.
    #[arg(long)]
    dbc: Option<PathBuf>,
    /// Print one JSON object (the plan: DBC files, messages, roles, output
    /// frame; with --log, what the log holds) instead of tables.
    #[arg(long)]
    json: bool,
    /// A candump -L log to read through the plan: frames per mapped
    /// message (accepted, rejected), per role (valid values), the roles
    /// that never arrive.
    #[arg(long, value_name = "FILE")]
    log: Option<PathBuf>,
}

pub fn run(args: &Args) -> Result<()> {
    let config = Config::load(&args.config)?;
    // What `replay` and `run` build: whatever they refuse, so does `check`.
    config
        .pipeline_params(args.dbc.as_deref())
        .map_err(|e| anyhow!("{e}"))?;
    let plan = config
        .decode_plan(args.dbc.as_deref())
        .map_err(|e| anyhow!("{e}"))?;
    let encoder = config
        .output_encoder(args.dbc.as_deref())
        .map_err(|e| anyhow!("{e}"))?;
    let log = args
        .log
        .as_deref()
        .map(|path| LogReport::read(path, &plan))
        .transpose()?;
    if args.json {
        let mut object = plan_json(&plan, encoder.as_ref());
        if let (Some(log), Some(map)) = (&log, object.as_object_mut()) {
            map.insert("log".into(), log.json(&plan));
        }
        return print_stdout(&format!("{}\n", serde_json::to_string_pretty(&object)?));
    }
    let mut out = plan.describe();
    if let Some(encoder) = &encoder {
        out.push_str(&output_text(encoder));
    }
    if let Some(log) = &log {
        out.push_str(&log.text(&plan));
    }
    print_stdout(&out)
}

fn output_text(encoder: &MessageEncoder) -> String {
    let e2e = encoder.e2e();
    let mut out = format!(
        "\noutput: {} id 0x{:X}{} len {} {} cycle {} e2e {} (data id 0x{:04X})\n",
        encoder.name,
        encoder.id,
        if encoder.extended { " (extended)" } else { "" },
        encoder.len,
        if encoder.fd { "CAN FD" } else { "classical" },
        encoder
            .cycle_ms
            .map_or("unset".to_owned(), |ms| format!("{ms} ms")),
        e2e.kind.name(),
        e2e.data_id,
    );
    for s in &encoder.signals {
        let l = &s.layout;
        let _ = writeln!(
            out,
            "  {:<26} {:>4}|{:<2} {:<8} {:<8} x{} +{}{}",
            s.name,
            l.start_bit,
            l.length,
            l.byte_order,
            if l.signed { "signed" } else { "unsigned" },
            l.factor,
            l.offset,
            s.sna.map_or(String::new(), |v| format!(" sna={v}")),
        );
    }
    out
}

fn id_hex(id: u32, extended: bool) -> String {
    if extended {
        format!("0x{id:08X}")
    } else {
        format!("0x{id:03X}")
    }
}

fn layout_json(l: &SignalLayout) -> Value {
    json!({
        "start_bit": l.start_bit,
        "length": l.length,
        "byte_order": l.byte_order.to_string(),
        "signed": l.signed,
        "factor": l.factor,
        "offset": l.offset,
    })
}

fn message_json(m: &MessagePlan) -> Value {
    json!({
        "name": m.name,
        "id": m.id,
        "id_hex": id_hex(m.id, m.extended),
        "extended": m.extended,
        "len": m.len,
        "fd": m.fd,
        "cycle_ms": m.cycle_ms,
        "timeout_ms": m.timeout_ns as f64 / 1e6,
        "e2e": m.e2e.name(),
        "counter": m.counter.as_ref().map(|c| json!({"signal": c.signal, "modulus": c.modulus})),
        "crc": m.crc.as_ref().map(|c| json!({"signal": c.signal, "byte": c.byte, "data_id": c.data_id})),
        "roles": m.roles.iter().map(|r| r.name()).collect::<Vec<_>>(),
    })
}

fn role_json(plan: &DecodePlan, r: &RolePlan) -> Value {
    let meaning = match &r.kind {
        RoleKind::Value => json!({"kind": "value"}),
        RoleKind::Direction(g) => json!({
            "kind": "direction",
            "reverse": g.reverse,
            "forward": g.forward,
            "neutral": g.neutral,
            "park": g.park,
        }),
        RoleKind::Status { ok } => json!({"kind": "status", "ok": ok}),
    };
    json!({
        "role": r.role.name(),
        "key": r.role.key(),
        "message": plan.messages[r.message].name,
        "signal": r.signal,
        "layout": layout_json(&r.layout),
        "dbc_unit": r.unit,
        "dbc_range": r.dbc_range.map(|(lo, hi)| [lo, hi]),
        "sna": r.sna,
        "invert": r.invert,
        "scale": r.scale,
        "offset": r.offset,
        "unit": r.role.unit(),
        // Non-finite ends (no limit) are JSON null.
        "range": [r.range.0, r.range.1],
        "max_rate_per_s": r.max_rate_per_s,
        "meaning": meaning,
    })
}

fn plan_json(plan: &DecodePlan, encoder: Option<&MessageEncoder>) -> Value {
    let output = encoder.map(|e| {
        let fill = e.e2e();
        json!({
            "name": e.name,
            "id": e.id,
            "id_hex": id_hex(e.id, e.extended),
            "extended": e.extended,
            "len": e.len,
            "fd": e.fd,
            "cycle_ms": e.cycle_ms,
            "e2e": fill.kind.name(),
            "data_id": fill.data_id,
            "signals": e.signals.iter().map(|s| json!({
                "name": s.name,
                "layout": layout_json(&s.layout),
                "sna": s.sna,
            })).collect::<Vec<_>>(),
        })
    });
    json!({
        "config": plan.config_path,
        "dbc": plan.dbc_paths,
        "max_bad_counters": plan.max_bad_counters,
        "messages": plan.messages.iter().map(message_json).collect::<Vec<_>>(),
        "roles": plan.roles.iter().map(|r| role_json(plan, r)).collect::<Vec<_>>(),
        "output": output,
    })
}

/// What a candump log holds for the plan.
struct LogReport {
    path: PathBuf,
    lines: usize,
    bad_lines: usize,
    first_bad: Option<String>,
    frames: u64,
    error_frames: u64,
    /// Frames of ids the plan does not map, and how many distinct ids.
    unmapped_frames: u64,
    unmapped_ids: usize,
    /// Per message of the plan: frames, accepted, rejected by reason.
    messages: Vec<MessageSeen>,
    /// Per role (as in `plan.roles`): frames carrying it, valid values.
    roles: Vec<(u64, u64)>,
}

#[derive(Default)]
struct MessageSeen {
    frames: u64,
    accepted: u64,
    rejected: std::collections::BTreeMap<&'static str, u64>,
}

impl LogReport {
    /// Reads the log line by line through a decoder of `plan`.
    fn read(path: &Path, plan: &DecodePlan) -> Result<Self> {
        let file = std::fs::File::open(path)
            .with_context(|| format!("{}: cannot read", path.display()))?;
        // The same limit as `replay`'s: a larger file is refused from its
        // size, before anything is read, and a stream that goes on past it
        // is cut there and refused below.
        let too_large = |size| trailer_advisor::files::ReadError::TooLarge {
            path: path.to_owned(),
            size,
            max: MAX_LOG_BYTES,
            what: "a candump log (split it)",
        };
        let metadata = file
            .metadata()
            .with_context(|| format!("{}: cannot read", path.display()))?;
        if metadata.is_file() && metadata.len() > MAX_LOG_BYTES {
            return Err(too_large(Some(metadata.len())).into());
        }
        let mut reader = Reader::new(BufReader::new(file.take(MAX_LOG_BYTES + 1)));
        let mut decoder = Decoder::new(plan.clone());
        let mut report = LogReport {
            path: path.to_owned(),
            lines: 0,
            bad_lines: 0,
            first_bad: None,
            frames: 0,
            error_frames: 0,
            unmapped_frames: 0,
            unmapped_ids: 0,
            messages: plan
                .messages
                .iter()
                .map(|_| MessageSeen::default())
                .collect(),
            roles: vec![(0, 0); plan.roles.len()],
        };
        let mut unmapped = std::collections::BTreeSet::new();
        loop {
            match reader.next_record() {
                Ok(Some(record)) => {
                    report.frames += 1;
                    let frame = record.frame;
                    match decoder.ingest(&record.timed()) {
                        IngestOutcome::Decoded {
                            message,
                            invalid_roles,
                        } => report.decoded(plan, message, invalid_roles),
                        IngestOutcome::Rejected { message, reason } => {
                            report.rejected(plan, message, reason.name())
                        }
                        IngestOutcome::ErrorFrame { .. } => report.error_frames += 1,
                        IngestOutcome::Ignored(_) => {
                            report.unmapped_frames += 1;
                            unmapped.insert((frame.id, frame.extended));
                        }
                    }
                }
                Ok(None) => break,
                Err(ReadError::Line(e)) => {
                    report.bad_lines += 1;
                    report.first_bad.get_or_insert_with(|| e.to_string());
                }
                Err(ReadError::Io(e)) => bail!("{}: cannot read: {e}", path.display()),
            }
        }
        if reader.bytes_read() > MAX_LOG_BYTES {
            return Err(too_large(None).into());
        }
        report.lines = reader.line();
        report.unmapped_ids = unmapped.len();
        if report.frames == 0 && report.bad_lines > 0 {
            bail!(
                "{}: 0 of {} lines are candump -L frames ({})",
                path.display(),
                report.lines,
                report.first_bad.unwrap_or_default()
            );
        }
        if report.frames == 0 {
            // Empty, or blank lines only: nothing to check the plan against.
            bail!(
                "{}: no CAN frame to check: 0 of {} lines are candump -L frames `(seconds) iface id#data`",
                path.display(),
                report.lines
            );
        }
        Ok(report)
    }

    fn decoded(&mut self, plan: &DecodePlan, message: usize, invalid_roles: u16) {
        let seen = &mut self.messages[message];
        seen.frames += 1;
        seen.accepted += 1;
        for (i, r) in plan.roles.iter().enumerate() {
            if r.message == message {
                self.roles[i].0 += 1;
                if invalid_roles & (1 << r.role.index()) == 0 {
                    self.roles[i].1 += 1;
                }
            }
        }
    }

    fn rejected(&mut self, plan: &DecodePlan, message: usize, reason: &'static str) {
        let seen = &mut self.messages[message];
        seen.frames += 1;
        *seen.rejected.entry(reason).or_default() += 1;
        for (i, r) in plan.roles.iter().enumerate() {
            if r.message == message {
                self.roles[i].0 += 1;
            }
        }
    }

    /// Roles no frame of the log carries.
    fn never_arrived(&self, plan: &DecodePlan) -> Vec<Role> {
        plan.roles
            .iter()
            .zip(&self.roles)
            .filter(|(_, (frames, _))| *frames == 0)
            .map(|(r, _)| r.role)
            .collect()
    }

    fn text(&self, plan: &DecodePlan) -> String {
        let seen = self.messages.iter().filter(|m| m.frames > 0).count();
        let mut out = format!(
            "\nlog: {}: {} frames, {} bad lines, {} error frames; {} of {} mapped messages seen; {} frames of {} unmapped ids\n",
            self.path.display(),
            self.frames,
            self.bad_lines,
            self.error_frames,
            seen,
            plan.messages.len(),
            self.unmapped_frames,
            self.unmapped_ids,
        );
        if let Some(first) = &self.first_bad {
            let _ = writeln!(out, "  first bad line: {first}");
        }
        let _ = writeln!(
            out,
            "  {:<22} {:>21} {:>9} {:>9}  rejected",
            "message", "id", "frames", "accepted"
        );
        for (m, s) in plan.messages.iter().zip(&self.messages) {
            let rejected: Vec<String> =
                s.rejected.iter().map(|(k, n)| format!("{k} {n}")).collect();
            let _ = writeln!(
                out,
                "  {:<22} {:>21} {:>9} {:>9}  {}",
                m.name,
                id_hex(m.id, m.extended) + if m.extended { " (extended)" } else { "" },
                s.frames,
                s.accepted,
                if rejected.is_empty() {
                    "-".to_owned()
                } else {
                    rejected.join(", ")
                }
            );
        }
        let _ = writeln!(out, "  {:<26} {:>9} {:>9}", "role", "frames", "valid");
        for (r, (frames, valid)) in plan.roles.iter().zip(&self.roles) {
            let _ = writeln!(out, "  {:<26} {frames:>9} {valid:>9}", r.role.name());
        }
        let never: Vec<&str> = self.never_arrived(plan).iter().map(|r| r.name()).collect();
        let _ = writeln!(
            out,
            "roles never received: {}",
            if never.is_empty() {
                "none".to_owned()
            } else {
                never.join(", ")
            }
        );
        out
    }

    fn json(&self, plan: &DecodePlan) -> Value {
        json!({
            "path": self.path,
            "lines": self.lines,
            "frames": self.frames,
            "bad_lines": self.bad_lines,
            "error_frames": self.error_frames,
            "first_bad_line": self.first_bad,
            "unmapped_frames": self.unmapped_frames,
            "unmapped_ids": self.unmapped_ids,
            "messages": plan.messages.iter().zip(&self.messages).map(|(m, s)| json!({
                "name": m.name,
                "frames": s.frames,
                "accepted": s.accepted,
                "rejected": s.rejected,
            })).collect::<Vec<_>>(),
            "roles": plan.roles.iter().zip(&self.roles).map(|(r, (frames, valid))| json!({
                "role": r.role.name(),
                "frames": frames,
                "valid": valid,
            })).collect::<Vec<_>>(),
            "never_received": self.never_arrived(plan).iter().map(|r| r.name()).collect::<Vec<_>>(),
        })
    }
}
