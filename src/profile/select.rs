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
    /// Nothing named one: [`DEFAULT_TRAILER`].
    Default,
}

impl TrailerSource {
    /// As a log line gives it: `trailer boat (from the CAN signal)`.
    pub fn describe(self) -> &'static str {
        match self {
            Self::Cli => "--trailer",
            Self::CanSignal => "the CAN signal",
            Self::Config => "the config",
            Self::LastActive => "the last active trailer",
            Self::Default => "nothing names one: the default",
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

/// The trailer a run uses when nothing names one: its profile is still
/// kept (`trailers/default.toml`), so a vehicle that only ever tows one
/// trailer needs no name anywhere.
pub const DEFAULT_TRAILER: &str = "default";

/// How long the mapped CAN signal must keep selecting another trailer,
/// reading valid all along, before the run changes to it: a connector
/// plugged in chatters, and every change restarts the learning.
pub const SELECT_SETTLE_NS: i64 = 1_000_000_000;

/// [`select_trailer`] through a run: the choice at the start (without the
/// CAN signal, not yet read), then again at each valid reading of the
/// mapped signal. A reading that is not valid (timed out, never
/// received, SNA) keeps the trailer in use: a lost frame is not an
/// unhitched trailer. Another trailer is taken only once the readings
/// have selected it for [`SELECT_SETTLE_NS`] without a break. When
/// nothing names a trailer, [`DEFAULT_TRAILER`] ([`TrailerSource::Default`]).
#[derive(Debug, Clone)]
pub struct TrailerSelector {
    cli: Option<TrailerName>,
    table: Vec<(i64, TrailerName)>,
    config: Option<TrailerName>,
    last_active: Option<TrailerName>,
    current: TrailerSelection,
    /// Another trailer the readings select, since when.
    pending: Option<(TrailerSelection, i64)>,
}

impl TrailerSelector {
    /// The choice without the CAN signal: `--trailer`, the config's name,
    /// the last active, else the default.
    pub fn new(
        cli: Option<TrailerName>,
        table: Vec<(i64, TrailerName)>,
        config: Option<TrailerName>,
        last_active: Option<TrailerName>,
    ) -> Self {
        let mut selector = Self {
            cli,
            table,
            config,
            last_active,
            current: TrailerSelection {
                name: default_name(),
                source: TrailerSource::Default,
            },
            pending: None,
        };
        selector.current = selector.choose(None);
        selector
    }

    fn choose(&self, can_signal: Option<f64>) -> TrailerSelection {
        select_trailer(&SelectionInputs {
            cli: self.cli.as_ref(),
            can_signal,
            can_table: &self.table,
            config: self.config.as_ref(),
            last_active: self.last_active.as_ref(),
        })
        .unwrap_or_else(|| TrailerSelection {
            name: default_name(),
            source: TrailerSource::Default,
        })
    }

    /// The trailer in use.
    pub fn current(&self) -> &TrailerSelection {
        &self.current
    }

    /// Whether a mapped CAN signal can change the choice (one is mapped
    /// and `--trailer` does not override it).
    pub fn follows_signal(&self) -> bool {
        self.cli.is_none() && !self.table.is_empty()
    }

    /// One reading of the mapped signal at `now_ns` (`None`: not valid).
    /// The new selection when the run changes trailer now.
    pub fn observe(&mut self, now_ns: i64, can_signal: Option<f64>) -> Option<TrailerSelection> {
        if !self.follows_signal() {
            return None;
        }
        let Some(value) = can_signal else {
            self.pending = None;
            return None;
        };
        let chosen = self.choose(Some(value));
        if chosen.name == self.current.name {
            // The same trailer, perhaps for another reason now.
            self.current.source = chosen.source;
            self.pending = None;
            return None;
        }
        match &self.pending {
            Some((pending, since))
                if pending.name == chosen.name
                    && now_ns.saturating_sub(*since) >= SELECT_SETTLE_NS =>
            {
                self.pending = None;
                self.current = chosen;
                Some(self.current.clone())
            }
            Some((pending, _)) if pending.name == chosen.name => None,
            _ => {
                self.pending = Some((chosen, now_ns));
                None
            }
        }
    }

    /// New inputs (a configuration reloaded): the choice they give without
    /// the CAN signal, kept when the signal chose the trailer in use and
    /// still may. The new selection when it changes.
    pub fn reconfigure(
        &mut self,
        table: Vec<(i64, TrailerName)>,
        config: Option<TrailerName>,
    ) -> Option<TrailerSelection> {
        self.table = table;
        self.config = config;
        self.pending = None;
        if self.current.source == TrailerSource::CanSignal && self.follows_signal() {
            return None;
        }
        let chosen = self.choose(None);
        if chosen.name == self.current.name {
            self.current.source = chosen.source;
            return None;
        }
        self.current = chosen;
        Some(self.current.clone())
    }
}

fn default_name() -> TrailerName {
    // A literal of valid characters: never refused.
    TrailerName::new(DEFAULT_TRAILER)
        .unwrap_or_else(|_| unreachable!("{DEFAULT_TRAILER:?} is a trailer name"))
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: i64 = 1_000_000;

    fn name(s: &str) -> TrailerName {
        TrailerName::new(s).unwrap_or_else(|e| panic!("{e}"))
    }

    fn lights() -> TrailerSelector {
        TrailerSelector::new(None, vec![(1, name("boat"))], Some(name("box")), None)
    }

    /// The signal must select boat for 1 s of valid readings (every 100
    /// ms here) before the change, and the change comes then, not later.
    #[test]
    fn a_change_needs_a_second_of_readings() {
        let mut s = lights();
        assert_eq!(s.current().name, name("box"));
        assert_eq!(s.current().source, TrailerSource::Config);
        for k in 0..10 {
            assert_eq!(s.observe(k * 100 * MS, Some(1.0)), None, "at {k}");
        }
        let changed = s.observe(1_000 * MS, Some(1.0));
        assert_eq!(
            changed,
            Some(TrailerSelection {
                name: name("boat"),
                source: TrailerSource::CanSignal
            })
        );
        assert_eq!(s.observe(1_100 * MS, Some(1.0)), None, "once");
    }

    /// A reading that is not valid breaks the second (it keeps the
    /// trailer in use, and the count starts again).
    #[test]
    fn an_invalid_reading_keeps_the_trailer_and_restarts_the_count() {
        let mut s = lights();
        s.observe(0, Some(1.0));
        s.observe(500 * MS, None);
        assert_eq!(s.observe(1_000 * MS, Some(1.0)), None);
        assert_eq!(s.observe(1_900 * MS, Some(1.0)), None);
        assert!(s.observe(2_000 * MS, Some(1.0)).is_some());
        // Lost for a long time: still boat.
        for k in 0..100 {
            assert_eq!(s.observe(3_000 * MS + k * 100 * MS, None), None);
        }
        assert_eq!(s.current().name, name("boat"));
    }

    /// A value the table does not list (lights off) names none: back to
    /// the config's trailer, after the same second.
    #[test]
    fn an_unlisted_value_falls_back_to_the_config() {
        let mut s = lights();
        s.observe(0, Some(1.0));
        s.observe(1_000 * MS, Some(1.0));
        assert_eq!(s.current().name, name("boat"));
        assert_eq!(s.observe(2_000 * MS, Some(0.0)), None);
        let back = s.observe(3_000 * MS, Some(0.0));
        assert_eq!(
            back.map(|b| (b.name, b.source)),
            Some((name("box"), TrailerSource::Config))
        );
        // A value between two whole numbers is no value.
        assert_eq!(s.observe(4_000 * MS, Some(0.5)), None);
        assert_eq!(s.observe(5_500 * MS, Some(0.5)), None);
        assert_eq!(s.current().name, name("box"));
    }

    /// `--trailer` overrides the signal for the whole run; nothing at all
    /// gives the default.
    #[test]
    fn the_cli_wins_and_nothing_gives_the_default() {
        let mut s = TrailerSelector::new(
            Some(name("van")),
            vec![(1, name("boat"))],
            Some(name("box")),
            None,
        );
        assert!(!s.follows_signal());
        for k in 0..30 {
            assert_eq!(s.observe(k * 100 * MS, Some(1.0)), None);
        }
        assert_eq!(s.current().name, name("van"));
        let s = TrailerSelector::new(None, Vec::new(), None, None);
        assert_eq!(s.current().name.as_str(), DEFAULT_TRAILER);
        assert_eq!(s.current().source, TrailerSource::Default);
        let s = TrailerSelector::new(None, Vec::new(), None, Some(name("old")));
        assert_eq!(
            (s.current().name.as_str(), s.current().source),
            ("old", TrailerSource::LastActive)
        );
    }

    /// A reload that changes the config's trailer changes the run's,
    /// unless the signal chose it and still may.
    #[test]
    fn a_reload_follows_the_configs_name() {
        let mut s = lights();
        assert_eq!(
            s.reconfigure(vec![(1, name("boat"))], Some(name("crate"))),
            Some(TrailerSelection {
                name: name("crate"),
                source: TrailerSource::Config
            })
        );
        s.observe(0, Some(1.0));
        s.observe(1_000 * MS, Some(1.0));
        assert_eq!(s.current().name, name("boat"));
        assert_eq!(
            s.reconfigure(vec![(1, name("boat"))], Some(name("box"))),
            None
        );
        assert_eq!(s.current().name, name("boat"));
        // The table no longer maps anything: the config's again.
        assert_eq!(
            s.reconfigure(Vec::new(), Some(name("box"))).map(|c| c.name),
            Some(name("box"))
        );
    }
}
