//! Compiling the decoding plan: the `[can]` section resolved against its
//! DBC files, once at start, into the [`DecodePlan`] the decoder walks per
//! frame.
//!
//! Compiling reports every problem it finds, each naming the file and line
//! (the config's for names, the DBC's for layouts): unknown message or
//! signal, overlapping bits, a signal too wide for its message, a role left
//! unmapped, multiplexed or float signals, unusable counter/CRC signals.

use super::Config;
use super::can::{
    CanConfig, ConfigLocator, DirectionSignal, MessageConfig, RoleSignal, StatusSignal,
    TrailerSelectSignal,
};
use crate::can::dbc::{DbcFile, dbc_min_max, dbc_range, is_sna_description, key_of, layout_of};
use crate::can::e2e::E2eKind;
use crate::can::plan::*;
use crate::can::signal::SignalLayout;
use can_dbc::{Message, MultiplexIndicator};
use std::path::Path;
use toml::Spanned;

/// Collects errors while compiling.
struct Compiler<'a> {
    can: &'a CanConfig,
    dbcs: &'a [DbcFile],
    toml: &'a ConfigLocator,
    errors: Vec<PlanError>,
    messages: Vec<MessagePlan>,
    /// Messages already reported as unusable (reported once).
    failed: Vec<String>,
}

/// Loads the config's DBC (or `dbc_override`) and compiles the plan.
/// `${VAR}` in DBC paths comes from the process environment.
pub fn load(config: &Config, dbc_override: Option<&Path>) -> Result<DecodePlan, PlanErrors> {
    load_with_env(config, dbc_override, &|var| std::env::var(var).ok())
}

/// As [`load`], with `${VAR}` looked up by `env`.
pub fn load_with_env(
    config: &Config,
    dbc_override: Option<&Path>,
    env: &dyn Fn(&str) -> Option<String>,
) -> Result<DecodePlan, PlanErrors> {
    let Some(can) = &config.can else {
        return Err(PlanErrors::one(
            PlanErrorKind::NoCanSection,
            config.source.display().to_string(),
            "no [can] section: add one naming the DBC and the signal of each input role",
        ));
    };
    let config_error =
        |e: crate::config::ConfigError| PlanErrors::one(PlanErrorKind::Config, "", e.to_string());
    let mut paths = vec![match dbc_override {
        Some(p) => p.to_owned(),
        None => can
            .dbc_path_with(&config.source, env)
            .map_err(config_error)?,
    }];
    for extra in &can.extra_dbc {
        paths.push(
            crate::config::can::resolve_path(extra.get_ref(), "can.extra_dbc", &config.source, env)
                .map_err(config_error)?,
        );
    }
    let dbcs = paths
        .iter()
        .map(|p| DbcFile::load(p))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| PlanErrors::one(PlanErrorKind::Dbc, "", e.to_string()))?;
    let locator = ConfigLocator::new(&config.source);
    compile(can, &dbcs, &locator)
}

/// Compiles against already loaded DBCs (`can.dbc`, then the extra ones).
pub fn compile(
    can: &CanConfig,
    dbcs: &[DbcFile],
    toml: &ConfigLocator,
) -> Result<DecodePlan, PlanErrors> {
    let mut c = Compiler {
        can,
        dbcs,
        toml,
        errors: Vec::new(),
        messages: Vec::new(),
        failed: Vec::new(),
    };
    let mut roles = Vec::new();
    let mapped: Vec<(Role, Mapping<'_>)> = role_mappings(can);
    for (role, mapping) in &mapped {
        if let Some(plan) = c.role(*role, mapping) {
            roles.push(plan);
        }
    }
    c.require_roles(&mapped);
    c.check_shared_signals(&mapped, &roles);
    // Messages listed under [can.messages] but carrying no role are
    // still checked (their names must exist).
    for name in can.messages.keys() {
        if !c.messages.iter().any(|m| &m.name == name.get_ref()) && c.find(name.get_ref()).is_none()
        {
            c.unknown_message(name, "can.messages");
        }
    }
    if !c.errors.is_empty() {
        return Err(PlanErrors(c.errors));
    }
    // Sort messages by key and renumber the roles' message indices.
    let mut order: Vec<usize> = (0..c.messages.len()).collect();
    order.sort_by_key(|&i| c.messages[i].key);
    let mut new_index = vec![0; order.len()];
    for (new, &old) in order.iter().enumerate() {
        new_index[old] = new;
    }
    let mut messages: Vec<Option<MessagePlan>> = c.messages.into_iter().map(Some).collect();
    let messages: Vec<MessagePlan> = order.iter().filter_map(|&i| messages[i].take()).collect();
    for r in &mut roles {
        r.message = new_index[r.message];
    }
    roles.sort_by_key(|r: &RolePlan| r.role);
    Ok(DecodePlan {
        config_path: toml.path.clone(),
        dbc_paths: dbcs.iter().map(|d| d.path.clone()).collect(),
        messages,
        roles,
        max_bad_counters: can.max_bad_counters,
    })
}

/// A role's config entry, whichever shape it has.
enum Mapping<'a> {
    Value(&'a RoleSignal),
    Direction(&'a DirectionSignal),
    Status(&'a StatusSignal),
    Select(&'a TrailerSelectSignal),
}

impl Mapping<'_> {
    fn names(&self) -> (&Spanned<String>, &Spanned<String>) {
        match self {
            Mapping::Value(r) => (&r.message, &r.signal),
            Mapping::Direction(d) => (&d.message, &d.signal),
            Mapping::Status(s) => (&s.message, &s.signal),
            Mapping::Select(s) => (&s.message, &s.signal),
        }
    }

    fn extra_sna(&self) -> &[i64] {
        match self {
            Mapping::Value(r) => &r.sna,
            Mapping::Direction(d) => &d.sna,
            Mapping::Status(s) => &s.sna,
            Mapping::Select(s) => &s.sna,
        }
    }
}

fn role_mappings(can: &CanConfig) -> Vec<(Role, Mapping<'_>)> {
    let mut out = Vec::new();
    fn value<'c>(out: &mut Vec<(Role, Mapping<'c>)>, role: Role, r: &'c Option<RoleSignal>) {
        if let Some(r) = r {
            out.push((role, Mapping::Value(r)));
        }
    }
    value(
        &mut out,
        Role::SteeringWheelAngle,
        &can.steering_wheel_angle,
    );
    value(&mut out, Role::SteeringWheelRate, &can.steering_wheel_rate);
    if let Some(w) = &can.wheel_speeds {
        out.push((Role::WheelSpeedFrontLeft, Mapping::Value(&w.front_left)));
        out.push((Role::WheelSpeedFrontRight, Mapping::Value(&w.front_right)));
        out.push((Role::WheelSpeedRearLeft, Mapping::Value(&w.rear_left)));
        out.push((Role::WheelSpeedRearRight, Mapping::Value(&w.rear_right)));
    }
    value(&mut out, Role::VehicleSpeed, &can.vehicle_speed);
    if let Some(d) = &can.direction {
        out.push((Role::Direction, Mapping::Direction(d)));
    }
    value(&mut out, Role::HitchAngle, &can.hitch_angle);
    if let Some(s) = &can.hitch_status {
        out.push((Role::HitchStatus, Mapping::Status(s)));
    }
    if let Some(s) = &can.trailer_select {
        out.push((Role::TrailerSelect, Mapping::Select(s)));
    }
    out
}

impl<'a> Compiler<'a> {
    fn err(&mut self, kind: PlanErrorKind, location: String, reason: String) {
        self.errors.push(PlanError {
            kind,
            location,
            reason,
        });
    }

    /// The DBC and message with this name (first DBC that has it).
    fn find(&self, name: &str) -> Option<(&'a DbcFile, &'a Message)> {
        let dbcs: &'a [DbcFile] = self.dbcs;
        dbcs.iter().find_map(|d| d.message(name).map(|m| (d, m)))
    }

    fn unknown_message(&mut self, name: &Spanned<String>, key: &str) {
        let suggestion = self.similar_message(name.get_ref());
        let files: Vec<String> = self
            .dbcs
            .iter()
            .map(|d| d.path.display().to_string())
            .collect();
        self.err(
            PlanErrorKind::UnknownMessage,
            self.toml.at(name),
            format!(
                "{key}: message `{}` is not in {}{suggestion}",
                name.get_ref(),
                files.join(" or ")
            ),
        );
    }

    fn similar_message(&self, name: &str) -> String {
        let lower = name.to_ascii_lowercase();
        self.dbcs
            .iter()
            .flat_map(|d| d.dbc.messages.iter())
            .find(|m| m.name.to_ascii_lowercase() == lower)
            .map(|m| format!(" (did you mean `{}`?)", m.name))
            .unwrap_or_default()
    }

    fn require_roles(&mut self, mapped: &[(Role, Mapping<'_>)]) {
        let has = |role| mapped.iter().any(|(r, _)| *r == role);
        let at = self.toml.header("[can");
        let mut missing = Vec::new();
        if !has(Role::SteeringWheelAngle) {
            missing
                .push("steering_wheel_angle ([can.steering_wheel_angle] with message and signal)");
        }
        if !has(Role::WheelSpeedFrontLeft) && !has(Role::VehicleSpeed) {
            missing.push("speed ([can.wheel_speeds] with front_left/front_right/rear_left/rear_right, or [can.vehicle_speed])");
        }
        if !has(Role::Direction) {
            missing.push("direction ([can.direction] with message, signal and the reverse values)");
        }
        if !has(Role::HitchAngle) {
            missing.push("hitch_angle ([can.hitch_angle] with message and signal)");
        }
        for m in missing {
            self.err(
                PlanErrorKind::UnmappedRole,
                at.clone(),
                format!("role {m} is not mapped"),
            );
        }
    }

    /// Finds or adds the message plan; `None` after reporting a problem.
    fn message(&mut self, name: &Spanned<String>, key: &str) -> Option<usize> {
        if let Some(i) = self.messages.iter().position(|m| &m.name == name.get_ref()) {
            return Some(i);
        }
        if self.failed.contains(name.get_ref()) {
            return None;
        }
        self.failed.push(name.get_ref().clone());
        let Some((dbc, message)) = self.find(name.get_ref()) else {
            self.unknown_message(name, key);
            return None;
        };
        let key_taken = self.messages.iter().find(|m| m.key == key_of(message.id));
        if let Some(other) = key_taken {
            let reason = format!(
                "{key}: message {} ({}) has the same id as {}, from another DBC",
                message.name,
                dbc.at(dbc.message_line(message)),
                other.name
            );
            self.err(PlanErrorKind::Dbc, self.toml.at(name), reason);
            return None;
        }
        let config = self
            .can
            .messages
            .iter()
            .find(|(k, _)| k.get_ref() == name.get_ref())
            .map(|(_, v)| v);
        let plan = self.message_plan(dbc, message, config)?;
        self.failed.pop();
        self.messages.push(plan);
        Some(self.messages.len() - 1)
    }

    fn message_plan(
        &mut self,
        dbc: &DbcFile,
        message: &Message,
        config: Option<&MessageConfig>,
    ) -> Option<MessagePlan> {
        let errors_before = self.errors.len();
        let dbc_at = dbc.at(dbc.message_line(message));
        if message.size > 64 {
            self.err(
                PlanErrorKind::TooWide,
                dbc_at.clone(),
                format!(
                    "message {} has {} bytes: at most 64",
                    message.name, message.size
                ),
            );
            return None;
        }
        let len = message.size as usize;
        self.check_layouts(dbc, message);
        let cycle_ms = config
            .and_then(|c| c.cycle_ms)
            .or_else(|| dbc.cycle_time_ms(message));
        let cycle_ms = match cycle_ms {
            Some(ms) => ms,
            None => {
                self.err(
                    PlanErrorKind::MissingCycleTime,
                    dbc_at.clone(),
                    format!(
                        "message {} has no GenMsgCycleTime: set can.messages.{}.cycle_ms",
                        message.name, message.name
                    ),
                );
                0.0
            }
        };
        let timeout_cycles = config
            .and_then(|c| c.timeout_cycles)
            .unwrap_or(self.can.timeout_cycles);
        let e2e = config.map_or(E2eKind::None, |c| c.e2e);
        let counter = match config.and_then(|c| c.counter.as_ref()) {
            Some(name) if e2e.has_counter() => self.counter(dbc, message, name),
            _ => None,
        };
        let crc = match (
            config.and_then(|c| c.crc.as_ref()),
            config.and_then(|c| c.data_id),
        ) {
            (Some(name), Some(data_id)) if e2e.has_crc() => self.crc(dbc, message, name, data_id),
            _ => None,
        };
        if self.errors.len() > errors_before {
            return None;
        }
        let key = key_of(message.id);
        Some(MessagePlan {
            name: message.name.clone(),
            id: key & 0x1FFF_FFFF,
            extended: key & 0x8000_0000 != 0,
            key,
            len: len as u8,
            fd: dbc.is_fd(message),
            cycle_ms,
            timeout_ns: (cycle_ms * timeout_cycles * 1e6).round() as i64,
            e2e,
            counter,
            crc,
            roles: Vec::new(),
        })
    }

    /// Every plain signal of the message must fit and not overlap another.
    fn check_layouts(&mut self, dbc: &DbcFile, message: &Message) {
        let len = message.size as usize;
        let mut owner: Vec<Option<usize>> = vec![None; len * 8];
        for (i, signal) in message.signals.iter().enumerate() {
            let at = dbc.at(dbc.signal_line(message, &signal.name));
            let layout = match layout_of(signal, len) {
                Ok(l) => l,
                Err(e) => {
                    self.err(
                        PlanErrorKind::TooWide,
                        at,
                        format!(
                            "signal {}.{} ({}|{}@{}) is too wide for its {}-byte message: {e}",
                            message.name,
                            signal.name,
                            signal.start_bit,
                            signal.size,
                            if signal.byte_order == can_dbc::ByteOrder::LittleEndian {
                                1
                            } else {
                                0
                            },
                            message.size
                        ),
                    );
                    continue;
                }
            };
            if matches!(
                signal.multiplexer_indicator,
                MultiplexIndicator::MultiplexedSignal(_)
                    | MultiplexIndicator::MultiplexorAndMultiplexedSignal(_)
            ) {
                continue;
            }
            for bit in layout.occupied_bits() {
                let slot = &mut owner[usize::from(bit)];
                match slot {
                    Some(other) => {
                        let other_name = &message.signals[*other].name;
                        let other_at = dbc.signal_line(message, other_name);
                        self.err(
                            PlanErrorKind::OverlappingBits,
                            at.clone(),
                            format!(
                                "signal {}.{} overlaps {} (line {}) at bit {bit}",
                                message.name,
                                signal.name,
                                other_name,
                                other_at.map_or("?".to_owned(), |l| l.to_string())
                            ),
                        );
                        break;
                    }
                    None => *slot = Some(i),
                }
            }
        }
    }

    fn signal<'m>(
        &mut self,
        dbc: &DbcFile,
        message: &'m Message,
        name: &Spanned<String>,
        key: &str,
    ) -> Option<(&'m can_dbc::Signal, SignalLayout)> {
        let Some(signal) = message.signals.iter().find(|s| &s.name == name.get_ref()) else {
            let known: Vec<&str> = message.signals.iter().map(|s| s.name.as_str()).collect();
            self.err(
                PlanErrorKind::UnknownSignal,
                self.toml.at(name),
                format!(
                    "{key}: signal `{}` is not in message {} ({}); it has: {}",
                    name.get_ref(),
                    message.name,
                    dbc.at(dbc.message_line(message)),
                    known.join(", ")
                ),
            );
            return None;
        };
        let at = dbc.at(dbc.signal_line(message, &signal.name));
        if signal.multiplexer_indicator != MultiplexIndicator::Plain {
            self.err(
                PlanErrorKind::Unsupported,
                at,
                format!(
                    "{key}: signal {}.{} is multiplexed; multiplexed signals are not supported",
                    message.name, signal.name
                ),
            );
            return None;
        }
        if dbc.is_float(message, &signal.name) {
            self.err(
                PlanErrorKind::Unsupported,
                at,
                format!(
                    "{key}: signal {}.{} is an IEEE float (SIG_VALTYPE_); not supported",
                    message.name, signal.name
                ),
            );
            return None;
        }
        if !signal.factor.is_finite() || signal.factor == 0.0 {
            self.err(
                PlanErrorKind::Unsupported,
                at,
                format!(
                    "{key}: signal {}.{} has factor {}; expected a finite, non-zero factor (every raw value would decode alike)",
                    message.name, signal.name, signal.factor
                ),
            );
            return None;
        }
        let (min, max) = dbc_min_max(signal);
        if max < min {
            self.err(
                PlanErrorKind::Unsupported,
                at,
                format!(
                    "{key}: signal {}.{} has range [{min}|{max}], max below min; expected [min|max] with min <= max, or [0|0] for none",
                    message.name, signal.name
                ),
            );
            return None;
        }
        // Too wide was reported by check_layouts.
        let layout = layout_of(signal, message.size as usize).ok()?;
        Some((signal, layout))
    }

    fn counter(
        &mut self,
        dbc: &DbcFile,
        message: &Message,
        name: &Spanned<String>,
    ) -> Option<CounterPlan> {
        let key = format!("can.messages.{}.counter", message.name);
        let (signal, layout) = self.signal(dbc, message, name, &key)?;
        if layout.length > 8 || layout.signed {
            self.err(
                PlanErrorKind::E2e,
                self.toml.at(name),
                format!(
                    "{key}: {} must be an unsigned counter of at most 8 bits",
                    signal.name
                ),
            );
            return None;
        }
        let full = 1u16 << layout.length;
        let modulus = dbc_range(signal)
            .map(|(_, hi)| hi)
            .filter(|hi| hi.fract() == 0.0 && *hi >= 1.0 && *hi < f64::from(full))
            .map_or(full, |hi| hi as u16 + 1);
        Some(CounterPlan {
            signal: signal.name.clone(),
            layout,
            modulus,
        })
    }

    fn crc(
        &mut self,
        dbc: &DbcFile,
        message: &Message,
        name: &Spanned<String>,
        data_id: u16,
    ) -> Option<CrcPlan> {
        let key = format!("can.messages.{}.crc", message.name);
        let (signal, layout) = self.signal(dbc, message, name, &key)?;
        let (first, last) = layout.byte_span();
        if layout.length != 8 || first != last {
            self.err(
                PlanErrorKind::E2e,
                self.toml.at(name),
                format!(
                    "{key}: {} must be one whole byte (8 bits, byte aligned) to hold a CRC-8",
                    signal.name
                ),
            );
            return None;
        }
        Some(CrcPlan {
            signal: signal.name.clone(),
            layout,
            byte: first,
            data_id,
        })
    }

    /// A signal carries one thing: two roles on one signal, or a role on
    /// its message's counter or CRC, would show a counter or a checksum
    /// as a valid angle.
    fn check_shared_signals(&mut self, mapped: &[(Role, Mapping<'_>)], roles: &[RolePlan]) {
        for (i, plan) in roles.iter().enumerate() {
            let location = mapped
                .iter()
                .find(|(r, _)| *r == plan.role)
                .map(|(_, m)| self.toml.at(m.names().1))
                .unwrap_or_default();
            let message = &self.messages[plan.message];
            let reason = if let Some(other) = roles[..i]
                .iter()
                .find(|o| o.message == plan.message && o.signal == plan.signal)
            {
                Some((
                    PlanErrorKind::Config,
                    format!(
                        "{}: signal {}.{} is already {}'s; expected a signal of its own",
                        plan.role.key(),
                        message.name,
                        plan.signal,
                        other.role.key()
                    ),
                ))
            } else {
                [
                    message.counter.as_ref().map(|c| (&c.signal, "counter")),
                    message.crc.as_ref().map(|c| (&c.signal, "CRC")),
                ]
                .into_iter()
                .flatten()
                .find(|(s, _)| **s == plan.signal)
                .map(|(_, what)| {
                    (
                        PlanErrorKind::E2e,
                        format!(
                            "{}: signal {}.{} is the message's {what}; expected a signal carrying the value",
                            plan.role.key(),
                            message.name,
                            plan.signal,
                        ),
                    )
                })
            };
            if let Some((kind, reason)) = reason {
                self.err(kind, location, reason);
            }
        }
    }

    fn role(&mut self, role: Role, mapping: &Mapping<'_>) -> Option<RolePlan> {
        let (message_name, signal_name) = mapping.names();
        let index = self.message(message_name, role.key());
        // The signal name is checked even when its message has problems.
        let (dbc, dbc_message) = self.find(message_name.get_ref())?;
        let (signal, layout) = self.signal(dbc, dbc_message, signal_name, role.key())?;
        let index = index?;
        // A status signal's fault values are what `ok` judges, reported as
        // StatusNotOk with the raw value: only configured SNA values there.
        let mut sna: Vec<i64> = if matches!(mapping, Mapping::Status(_)) {
            Vec::new()
        } else {
            dbc.value_descriptions(dbc_message, &signal.name)
                .iter()
                .filter(|d| is_sna_description(&d.description))
                .map(|d| d.id)
                .collect()
        };
        // VAL_ lines may write negative values as their unsigned bits
        // (or the reverse); compare as this signal's raw integer.
        for v in &mut sna {
            *v = layout.raw_value(layout.bits_of(*v));
        }
        sna.extend(
            mapping
                .extra_sna()
                .iter()
                .map(|v| layout.raw_value(layout.bits_of(*v))),
        );
        sna.sort_unstable();
        sna.dedup();
        let (kind, invert, scale, offset, range, max_rate) = match mapping {
            Mapping::Value(r) => {
                let (lo, hi) = role.default_range();
                (
                    RoleKind::Value,
                    r.invert,
                    r.scale,
                    r.offset,
                    (r.min.unwrap_or(lo), r.max.unwrap_or(hi)),
                    match r.max_rate_per_s.or(role.default_max_rate()) {
                        Some(rate) if rate > 0.0 => Some(rate),
                        _ => None,
                    },
                )
            }
            Mapping::Direction(d) => (
                RoleKind::Direction(GearMap {
                    reverse: d.reverse.clone(),
                    forward: d.forward.clone(),
                    neutral: d.neutral.clone(),
                    park: d.park.clone(),
                }),
                false,
                1.0,
                0.0,
                role.default_range(),
                None,
            ),
            Mapping::Status(s) => (
                RoleKind::Status { ok: s.ok.clone() },
                false,
                1.0,
                0.0,
                role.default_range(),
                None,
            ),
            // The DBC's value as it is: the table's keys are in its units.
            Mapping::Select(_) => (RoleKind::Value, false, 1.0, 0.0, role.default_range(), None),
        };
        self.messages[index].roles.push(role);
        Some(RolePlan {
            role,
            message: index,
            signal: signal.name.clone(),
            layout,
            unit: signal.unit.clone(),
            sna,
            dbc_range: dbc_range(signal),
            invert,
            scale,
            offset,
            range,
            max_rate_per_s: max_rate,
            kind,
        })
    }
}
