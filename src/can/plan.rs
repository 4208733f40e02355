//! The decoding plan: the `[can]` section resolved against its DBC, once at
//! start, into flat tables the decoder walks per frame: for each message
//! its id, length, frame format, cycle time and E2E checks; for each input
//! role its signal's bit layout, scaling, SNA values and limits.
//!
//! Compiling reports every problem it finds, each naming the file and line
//! (the config's for names, the DBC's for layouts): unknown message or
//! signal, overlapping bits, a signal too wide for its message, a role left
//! unmapped, multiplexed or float signals, unusable counter/CRC signals.

use super::dbc::{DbcFile, dbc_range, is_sna_description, key_of, layout_of};
use super::e2e::E2eKind;
use super::signal::{ByteOrder, SignalLayout};
use crate::config::Config;
use crate::config::can::{
    CanConfig, ConfigLocator, DirectionSignal, MessageConfig, RoleSignal, StatusSignal,
};
use can_dbc::{Message, MultiplexIndicator};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use toml::Spanned;

/// An input the advisor reads. The discriminant is the role's bit in
/// `TRAILER_ADVISORY.InputsValid`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// deg, left positive.
    SteeringWheelAngle = 0,
    /// deg/s.
    SteeringWheelRate = 1,
    /// m/s.
    WheelSpeedFrontLeft = 2,
    WheelSpeedFrontRight = 3,
    WheelSpeedRearLeft = 4,
    WheelSpeedRearRight = 5,
    /// m/s.
    VehicleSpeed = 6,
    /// Gear / driving direction (see [`Gear`]).
    Direction = 7,
    /// deg, `phi = vehicle yaw - trailer yaw`.
    HitchAngle = 8,
    /// Hitch sensor status (OK or not).
    HitchStatus = 9,
}

impl Role {
    pub const COUNT: usize = 10;
    pub const ALL: [Role; Role::COUNT] = [
        Role::SteeringWheelAngle,
        Role::SteeringWheelRate,
        Role::WheelSpeedFrontLeft,
        Role::WheelSpeedFrontRight,
        Role::WheelSpeedRearLeft,
        Role::WheelSpeedRearRight,
        Role::VehicleSpeed,
        Role::Direction,
        Role::HitchAngle,
        Role::HitchStatus,
    ];

    pub fn index(self) -> usize {
        self as usize
    }

    /// The config key that maps it.
    pub fn key(self) -> &'static str {
        match self {
            Role::SteeringWheelAngle => "can.steering_wheel_angle",
            Role::SteeringWheelRate => "can.steering_wheel_rate",
            Role::WheelSpeedFrontLeft => "can.wheel_speeds.front_left",
            Role::WheelSpeedFrontRight => "can.wheel_speeds.front_right",
            Role::WheelSpeedRearLeft => "can.wheel_speeds.rear_left",
            Role::WheelSpeedRearRight => "can.wheel_speeds.rear_right",
            Role::VehicleSpeed => "can.vehicle_speed",
            Role::Direction => "can.direction",
            Role::HitchAngle => "can.hitch_angle",
            Role::HitchStatus => "can.hitch_status",
        }
    }

    pub fn name(self) -> &'static str {
        self.key().trim_start_matches("can.")
    }

    pub fn unit(self) -> &'static str {
        match self {
            Role::SteeringWheelAngle | Role::HitchAngle => "deg",
            Role::SteeringWheelRate => "deg/s",
            Role::WheelSpeedFrontLeft
            | Role::WheelSpeedFrontRight
            | Role::WheelSpeedRearLeft
            | Role::WheelSpeedRearRight
            | Role::VehicleSpeed => "m/s",
            Role::Direction | Role::HitchStatus => "",
        }
    }

    /// Default accepted range after the transform.
    fn default_range(self) -> (f64, f64) {
        match self {
            Role::SteeringWheelAngle => (-1500.0, 1500.0),
            Role::SteeringWheelRate => (-5000.0, 5000.0),
            Role::HitchAngle => (-180.0, 180.0),
            Role::WheelSpeedFrontLeft
            | Role::WheelSpeedFrontRight
            | Role::WheelSpeedRearLeft
            | Role::WheelSpeedRearRight
            | Role::VehicleSpeed => (-100.0, 100.0),
            Role::Direction | Role::HitchStatus => (f64::NEG_INFINITY, f64::INFINITY),
        }
    }

    /// Default plausible rate of change (unit/s): a hand at the wheel
    /// reaches ~1000 deg/s; a locking wheel sheds speed at ~100 m/s^2 at
    /// most; a trailer does not swing faster than 200 deg/s at parking and
    /// road speeds. `None`: unchecked.
    fn default_max_rate(self) -> Option<f64> {
        match self {
            Role::SteeringWheelAngle => Some(2000.0),
            Role::HitchAngle => Some(200.0),
            Role::WheelSpeedFrontLeft
            | Role::WheelSpeedFrontRight
            | Role::WheelSpeedRearLeft
            | Role::WheelSpeedRearRight
            | Role::VehicleSpeed => Some(150.0),
            Role::SteeringWheelRate | Role::Direction | Role::HitchStatus => None,
        }
    }
}

impl std::fmt::Display for Role {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What the direction signal says.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Gear {
    Forward,
    Reverse,
    Neutral,
    Park,
}

/// Raw values to gears.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GearMap {
    pub reverse: Vec<i64>,
    /// Empty: anything else is forward.
    pub forward: Vec<i64>,
    pub neutral: Vec<i64>,
    pub park: Vec<i64>,
}

impl GearMap {
    pub fn gear(&self, raw: i64) -> Option<Gear> {
        if self.reverse.contains(&raw) {
            Some(Gear::Reverse)
        } else if self.neutral.contains(&raw) {
            Some(Gear::Neutral)
        } else if self.park.contains(&raw) {
            Some(Gear::Park)
        } else if self.forward.is_empty() || self.forward.contains(&raw) {
            Some(Gear::Forward)
        } else {
            None
        }
    }
}

/// How a role's raw value is judged beyond SNA and range.
#[derive(Debug, Clone, PartialEq)]
pub enum RoleKind {
    /// A number in the role's unit.
    Value,
    /// Gear: valid when the raw value maps to a gear.
    Direction(GearMap),
    /// Sensor status: valid when the raw value is one of these.
    Status { ok: Vec<i64> },
}

/// One mapped role, compiled.
#[derive(Debug, Clone, PartialEq)]
pub struct RolePlan {
    pub role: Role,
    /// Index into [`DecodePlan::messages`].
    pub message: usize,
    pub signal: String,
    pub layout: SignalLayout,
    pub unit: String,
    /// Raw integer values that mean "not available".
    pub sna: Vec<i64>,
    /// DBC `[min|max]` in DBC units, when the DBC sets one.
    pub dbc_range: Option<(f64, f64)>,
    pub invert: bool,
    pub scale: f64,
    pub offset: f64,
    /// Accepted range after the transform.
    pub range: (f64, f64),
    pub max_rate_per_s: Option<f64>,
    pub kind: RoleKind,
}

impl RolePlan {
    /// DBC physical value to the role's value.
    #[inline]
    pub fn transform(&self, dbc_value: f64) -> f64 {
        let v = if self.invert { -dbc_value } else { dbc_value };
        v * self.scale + self.offset
    }
}

/// The alive counter of a message.
#[derive(Debug, Clone, PartialEq)]
pub struct CounterPlan {
    pub signal: String,
    pub layout: SignalLayout,
    /// Counter values run `0..modulus` (DBC max + 1, e.g. 15 for E2E
    /// profile 1's 0..14, or 2^bits).
    pub modulus: u16,
}

/// The CRC of a message.
#[derive(Debug, Clone, PartialEq)]
pub struct CrcPlan {
    pub signal: String,
    pub layout: SignalLayout,
    /// Payload byte that holds the CRC (left out of the computation).
    pub byte: usize,
    pub data_id: u16,
}

/// One message the decoder reads.
#[derive(Debug, Clone, PartialEq)]
pub struct MessagePlan {
    pub name: String,
    pub id: u32,
    pub extended: bool,
    /// `id`, bit 31 set when extended (the lookup key).
    pub key: u32,
    /// DBC length in bytes; shorter frames are rejected.
    pub len: u8,
    /// The DBC declares CAN FD (else FD frames are rejected).
    pub fd: bool,
    pub cycle_ms: f64,
    pub timeout_ns: i64,
    pub e2e: E2eKind,
    pub counter: Option<CounterPlan>,
    pub crc: Option<CrcPlan>,
    /// Roles decoded from this message.
    pub roles: Vec<Role>,
}

/// A compiled plan: messages sorted by key, roles by [`Role`].
#[derive(Debug, Clone, PartialEq)]
pub struct DecodePlan {
    pub config_path: PathBuf,
    /// `can.dbc` first, then `can.extra_dbc`.
    pub dbc_paths: Vec<PathBuf>,
    pub messages: Vec<MessagePlan>,
    pub roles: Vec<RolePlan>,
    pub max_bad_counters: u8,
}

/// What kind of problem a [`PlanError`] is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PlanErrorKind {
    NoCanSection,
    Config,
    Dbc,
    UnknownMessage,
    UnknownSignal,
    OverlappingBits,
    TooWide,
    UnmappedRole,
    Unsupported,
    E2e,
    MissingCycleTime,
}

/// One problem, with where it is (`file:line`) and why.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{}{reason}", if location.is_empty() { String::new() } else { format!("{location}: ") })]
pub struct PlanError {
    pub kind: PlanErrorKind,
    pub location: String,
    pub reason: String,
}

/// Every problem found while compiling.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub struct PlanErrors(pub Vec<PlanError>);

impl std::fmt::Display for PlanErrors {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        for (i, e) in self.0.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(f, "{e}")?;
        }
        Ok(())
    }
}

impl PlanErrors {
    fn one(kind: PlanErrorKind, location: impl Into<String>, reason: impl Into<String>) -> Self {
        Self(vec![PlanError {
            kind,
            location: location.into(),
            reason: reason.into(),
        }])
    }

    pub fn kinds(&self) -> Vec<PlanErrorKind> {
        self.0.iter().map(|e| e.kind).collect()
    }
}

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

impl DecodePlan {
    /// Loads the config's DBC (or `dbc_override`) and compiles the plan.
    /// `${VAR}` in DBC paths comes from the process environment.
    pub fn load(config: &Config, dbc_override: Option<&Path>) -> Result<Self, PlanErrors> {
        Self::load_with_env(config, dbc_override, &|var| std::env::var(var).ok())
    }

    /// As [`Self::load`], with `${VAR}` looked up by `env`.
    pub fn load_with_env(
        config: &Config,
        dbc_override: Option<&Path>,
        env: &dyn Fn(&str) -> Option<String>,
    ) -> Result<Self, PlanErrors> {
        let Some(can) = &config.can else {
            return Err(PlanErrors::one(
                PlanErrorKind::NoCanSection,
                config.source.display().to_string(),
                "no [can] section: add one naming the DBC and the signal of each input role",
            ));
        };
        let config_error = |e: crate::config::ConfigError| {
            PlanErrors::one(PlanErrorKind::Config, "", e.to_string())
        };
        let mut paths = vec![match dbc_override {
            Some(p) => p.to_owned(),
            None => can
                .dbc_path_with(&config.source, env)
                .map_err(config_error)?,
        }];
        for extra in &can.extra_dbc {
            paths.push(
                crate::config::can::resolve_path(
                    extra.get_ref(),
                    "can.extra_dbc",
                    &config.source,
                    env,
                )
                .map_err(config_error)?,
            );
        }
        let dbcs = paths
            .iter()
            .map(|p| DbcFile::load(p))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| PlanErrors::one(PlanErrorKind::Dbc, "", e.to_string()))?;
        let locator = ConfigLocator::new(&config.source);
        Self::compile(can, &dbcs, &locator)
    }

    /// Compiles against already loaded DBCs (`can.dbc`, then the extra ones).
    pub fn compile(
        can: &CanConfig,
        dbcs: &[DbcFile],
        toml: &ConfigLocator,
    ) -> Result<Self, PlanErrors> {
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
        // Messages listed under [can.messages] but carrying no role are
        // still checked (their names must exist).
        for name in can.messages.keys() {
            if !c.messages.iter().any(|m| &m.name == name.get_ref())
                && c.find(name.get_ref()).is_none()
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
        Ok(Self {
            config_path: toml.path.clone(),
            dbc_paths: dbcs.iter().map(|d| d.path.clone()).collect(),
            messages,
            roles,
            max_bad_counters: can.max_bad_counters,
        })
    }

    pub fn role(&self, role: Role) -> Option<&RolePlan> {
        self.roles.iter().find(|r| r.role == role)
    }

    pub fn message_by_key(&self, key: u32) -> Option<usize> {
        self.messages.binary_search_by_key(&key, |m| m.key).ok()
    }
}

/// A role's config entry, whichever shape it has.
enum Mapping<'a> {
    Value(&'a RoleSignal),
    Direction(&'a DirectionSignal),
    Status(&'a StatusSignal),
}

impl Mapping<'_> {
    fn names(&self) -> (&Spanned<String>, &Spanned<String>) {
        match self {
            Mapping::Value(r) => (&r.message, &r.signal),
            Mapping::Direction(d) => (&d.message, &d.signal),
            Mapping::Status(s) => (&s.message, &s.signal),
        }
    }

    fn extra_sna(&self) -> &[i64] {
        match self {
            Mapping::Value(r) => &r.sna,
            Mapping::Direction(d) => &d.sna,
            Mapping::Status(s) => &s.sna,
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

impl DecodePlan {
    /// The plan as a table, for `trailer-advisor check`.
    pub fn describe(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(out, "config: {}", self.config_path.display());
        for path in &self.dbc_paths {
            let _ = writeln!(out, "dbc:    {}", path.display());
        }
        let _ = writeln!(out, "\nmessages:");
        let _ = writeln!(
            out,
            "  {:<22} {:>12} {:>4} {:>5} {:>8} {:>10}  e2e",
            "message", "id", "len", "fd", "cycle", "timeout"
        );
        for m in &self.messages {
            let id = if m.extended {
                format!("0x{:08X}x", m.id)
            } else {
                format!("0x{:03X}", m.id)
            };
            let mut e2e = m.e2e.name().to_owned();
            if let Some(c) = &m.counter {
                let _ = write!(e2e, " counter={} (mod {})", c.signal, c.modulus);
            }
            if let Some(c) = &m.crc {
                let _ = write!(
                    e2e,
                    " crc={} (byte {}, data id 0x{:04X})",
                    c.signal, c.byte, c.data_id
                );
            }
            let _ = writeln!(
                out,
                "  {:<22} {:>12} {:>4} {:>5} {:>6}ms {:>8}ms  {e2e}",
                m.name,
                id,
                m.len,
                if m.fd { "yes" } else { "no" },
                m.cycle_ms,
                m.timeout_ns as f64 / 1e6,
            );
        }
        let _ = writeln!(out, "\nroles:");
        let _ = writeln!(
            out,
            "  {:<26} {:<44} {:>5} {:>3} {:<8} {:<6} {:>10} {:>10}  {:<22} {:<18} transform / rate / meaning",
            "role",
            "message.signal",
            "start",
            "len",
            "order",
            "sign",
            "factor",
            "offset",
            "dbc range",
            "sna (raw)"
        );
        for r in &self.roles {
            let m = &self.messages[r.message];
            let l = &r.layout;
            let dbc_range = r
                .dbc_range
                .map_or("-".to_owned(), |(lo, hi)| format!("[{lo}|{hi}] {}", r.unit));
            let sna = if r.sna.is_empty() {
                "-".to_owned()
            } else {
                r.sna
                    .iter()
                    .map(i64::to_string)
                    .collect::<Vec<_>>()
                    .join(",")
            };
            let meaning = match &r.kind {
                RoleKind::Value => {
                    let mut t = String::new();
                    if r.invert {
                        t.push_str("-x");
                    } else {
                        t.push('x');
                    }
                    if r.scale != 1.0 {
                        let _ = write!(t, " * {}", r.scale);
                    }
                    if r.offset != 0.0 {
                        let _ = write!(t, " + {}", r.offset);
                    }
                    let _ = write!(t, " in [{}, {}] {}", r.range.0, r.range.1, r.role.unit());
                    match r.max_rate_per_s {
                        Some(rate) => {
                            let _ = write!(t, ", rate <= {rate} {}/s", r.role.unit());
                        }
                        None => t.push_str(", rate unchecked"),
                    }
                    t
                }
                RoleKind::Direction(g) => format!(
                    "reverse={:?} forward={} neutral={:?} park={:?}",
                    g.reverse,
                    if g.forward.is_empty() {
                        "any other".to_owned()
                    } else {
                        format!("{:?}", g.forward)
                    },
                    g.neutral,
                    g.park
                ),
                RoleKind::Status { ok } => format!("ok={ok:?}"),
            };
            let _ = writeln!(
                out,
                "  {:<26} {:<44} {:>5} {:>3} {:<8} {:<6} {:>10} {:>10}  {:<22} {:<18} {meaning}",
                r.role.name(),
                format!("{}.{}", m.name, r.signal),
                l.start_bit,
                l.length,
                match l.byte_order {
                    ByteOrder::Intel => "intel",
                    ByteOrder::Motorola => "motorola",
                },
                if l.signed { "signed" } else { "unsigned" },
                l.factor,
                l.offset,
                dbc_range,
                sna,
            );
        }
        out
    }
}
