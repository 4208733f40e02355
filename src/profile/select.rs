//! Which trailer's profile a run uses.

use super::TrailerName;

/// Where the chosen trailer's name came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrailerSource {
    /// `--trailer NAME` on the command line.
    Cli,
    /// The mapped CAN signal's value, through the config's table.
    CanSignal,
    /// The config's trailer name.
    Config,
    /// The state directory's `active` file: the trailer used last.
    LastActive,
}

impl TrailerSource {
    /// As a log line gives it: `trailer boat (from the CAN signal)`.
    pub fn describe(self) -> &'static str {
        match self {
            Self::Cli => "--trailer",
            Self::CanSignal => "the CAN signal",
            Self::Config => "the config",
            Self::LastActive => "the last active trailer",
        }
    }
}

/// What [`select_trailer`] chooses from. Every name is already a valid
/// [`TrailerName`]: the CLI, the config and the store check theirs when
/// they read them.
#[derive(Debug, Clone, Copy, Default)]
pub struct SelectionInputs<'a> {
    /// `--trailer NAME`.
    pub cli: Option<&'a TrailerName>,
    /// The mapped CAN signal's current value (its physical value, as the
    /// decoder gives it); `None` when no signal is mapped or its reading
    /// is not valid.
    pub can_signal: Option<f64>,
    /// The config's table of signal value to trailer.
    pub can_table: &'a [(i64, TrailerName)],
    /// The config's trailer name.
    pub config: Option<&'a TrailerName>,
    /// The store's last active trailer.
    pub last_active: Option<&'a TrailerName>,
}

/// The trailer chosen and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TrailerSelection {
    pub name: TrailerName,
    pub source: TrailerSource,
}

/// The trailer of a signal value in `table`: the value must be a whole
/// number (within 1e-6, the decoder's scaling of an integer raw value)
/// that the table lists. A value the table does not list (lights off, a
/// code for "no trailer") gives none.
pub fn trailer_for_signal(value: f64, table: &[(i64, TrailerName)]) -> Option<&TrailerName> {
    if !value.is_finite() {
        return None;
    }
    let whole = value.round();
    if (value - whole).abs() > 1e-6 || whole.abs() > 9.0e15 {
        return None;
    }
    // In range just above, and whole: the cast is exact.
    let key = whole as i64;
    table.iter().find(|(k, _)| *k == key).map(|(_, name)| name)
}

/// The trailer a run uses, first of:
///
/// 1. `--trailer NAME`: the user's explicit choice for this run (a bench
///    test, a trailer the vehicle cannot tell apart) overrides everything;
/// 2. the CAN signal, if mapped, valid, and its value in the table: what
///    the rig says is hitched now, which beats a name fixed in a file;
/// 3. the config's trailer name: the trailer the vehicle is set up for;
/// 4. the last active trailer: nothing names one, so the one used last.
///
/// `None` when none of them names a trailer: no profile, the config's
/// geometry as it is. A trailer chosen need not have a profile yet (the
/// store's `load` says `None`): it starts from the config and gets one
/// when learned. Pure: called again whenever an input changes (the CAN
/// signal in the middle of a drive: a trailer swap).
pub fn select_trailer(inputs: &SelectionInputs<'_>) -> Option<TrailerSelection> {
    let chosen = |name: &TrailerName, source| TrailerSelection {
        name: name.clone(),
        source,
    };
    if let Some(name) = inputs.cli {
        return Some(chosen(name, TrailerSource::Cli));
    }
    if let Some(name) = inputs
        .can_signal
        .and_then(|value| trailer_for_signal(value, inputs.can_table))
    {
        return Some(chosen(name, TrailerSource::CanSignal));
    }
    if let Some(name) = inputs.config {
        return Some(chosen(name, TrailerSource::Config));
    }
    inputs
        .last_active
        .map(|name| chosen(name, TrailerSource::LastActive))
}
