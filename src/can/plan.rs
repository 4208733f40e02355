//! The decoding plan: flat tables the decoder walks per frame, for each
//! message its id, length, frame format, cycle time and E2E checks, for
//! each input role its signal's bit layout, scaling, SNA values and limits.
//! [`crate::config::plan`] compiles it from a configuration's `[can]`
//! section and its DBC files.

use super::e2e::E2eKind;
use super::signal::{ByteOrder, SignalLayout};
use std::fmt::Write as _;
use std::path::PathBuf;

/// An input the advisor reads. The discriminant is the role's bit in
/// `TRAILER_ADVISORY.InputsValid`, set while the role reads valid
/// ([`super::decoder::InputSnapshot::valid_mask`]).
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
    /// Which trailer is hitched (`can.trailer_select`): a value the
    /// trailer profiles are chosen by, not an input of the advisory, so it
    /// has no `InputsValid` bit and no status text ([`Role::INPUTS`]).
    TrailerSelect = 10,
}

impl Role {
    pub const COUNT: usize = 11;
    /// The advisory's inputs: every role but [`Role::TrailerSelect`].
    pub const INPUTS: [Role; 10] = [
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
        Role::TrailerSelect,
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
            Role::TrailerSelect => "can.trailer_select",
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
            Role::Direction | Role::HitchStatus | Role::TrailerSelect => "",
        }
    }

    /// Default accepted range after the transform.
    pub(crate) fn default_range(self) -> (f64, f64) {
        match self {
            Role::SteeringWheelAngle => (-1500.0, 1500.0),
            Role::SteeringWheelRate => (-5000.0, 5000.0),
            Role::HitchAngle => (-180.0, 180.0),
            Role::WheelSpeedFrontLeft
            | Role::WheelSpeedFrontRight
            | Role::WheelSpeedRearLeft
            | Role::WheelSpeedRearRight
            | Role::VehicleSpeed => (-100.0, 100.0),
            Role::Direction | Role::HitchStatus | Role::TrailerSelect => {
                (f64::NEG_INFINITY, f64::INFINITY)
            }
        }
    }

    /// Default plausible rate of change (unit/s): a hand at the wheel
    /// reaches ~1000 deg/s; a locking wheel sheds speed at ~100 m/s^2 at
    /// most; a trailer does not swing faster than 200 deg/s at parking and
    /// road speeds. `None`: unchecked.
    pub(crate) fn default_max_rate(self) -> Option<f64> {
        match self {
            Role::SteeringWheelAngle => Some(2000.0),
            Role::HitchAngle => Some(200.0),
            Role::WheelSpeedFrontLeft
            | Role::WheelSpeedFrontRight
            | Role::WheelSpeedRearLeft
            | Role::WheelSpeedRearRight
            | Role::VehicleSpeed => Some(150.0),
            Role::SteeringWheelRate | Role::Direction | Role::HitchStatus | Role::TrailerSelect => {
                None
            }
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
    pub fn one(
        kind: PlanErrorKind,
        location: impl Into<String>,
        reason: impl Into<String>,
    ) -> Self {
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

impl DecodePlan {
    pub fn role(&self, role: Role) -> Option<&RolePlan> {
        self.roles.iter().find(|r| r.role == role)
    }

    pub fn message_by_key(&self, key: u32) -> Option<usize> {
        self.messages.binary_search_by_key(&key, |m| m.key).ok()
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
            "  {:<22} {:>21} {:>4} {:>5} {:>8} {:>10}  e2e",
            "message", "id", "len", "fd", "cycle", "timeout"
        );
        for m in &self.messages {
            let id = if m.extended {
                format!("0x{:08X} (extended)", m.id)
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
                "  {:<22} {:>21} {:>4} {:>5} {:>6}ms {:>8}ms  {e2e}",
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
