//! The trailer profiles in the daemon: which trailer the run uses, its
//! profile as the tracker's prior, and when the learned profile is
//! written back. Part of the [`super::DaemonState`]: no I/O, the store is
//! the loop's, reached through [`Action`]s ([`Action::ReadActive`],
//! [`Action::LoadProfile`], [`Action::SaveProfile`],
//! [`Action::SetActive`]) answered by [`super::Event`]s.
//!
//! The order of a start: the state directory's `active` file is read,
//! the trailer chosen ([`TrailerSelector`]: `--trailer`, the config's
//! `trailer.profile`, the last active, else `default`; a mapped CAN signal
//! once it reads valid), `active` written if it changed, and the
//! trailer's profile read: a profile that is refused (corrupt, implausible
//! or of another vehicle) is logged with its path and reason on one line
//! and the config's geometry is used. While running, each cycle's learned
//! estimate goes through the write policy ([`Writes`]); a clean shutdown
//! and a change of trailer write what is left.

use super::state::Action;
use crate::can::Role;
use crate::config::Config;
use crate::core::pipeline::{CycleOutput, Pipeline};
use crate::core::trailer::TrailerParams;
use crate::profile::{
    Profile, TrailerName, TrailerSelection, TrailerSelector, WritePolicy, WriteReason, Writes,
};
use std::path::PathBuf;
use tracing::{info, warn};

/// What `run` adds for the profiles: where they are kept and `--trailer`.
#[derive(Debug, Clone, Default)]
pub struct ProfileOptions {
    /// `--state-dir`, else `$STATE_DIRECTORY`; `None`: nothing is kept.
    pub state_dir: Option<PathBuf>,
    /// `--trailer NAME`.
    pub trailer: Option<TrailerName>,
}

/// The state directory as the loop found it.
#[derive(Debug, Clone)]
pub enum StateDir {
    /// None given: nothing is kept.
    None,
    /// Open (created if missing).
    Open(PathBuf),
    /// Given but not usable (not a folder, not writable): nothing is kept.
    Failed { error: String },
}

/// The profiles' log lines.
#[derive(Debug, Clone, PartialEq)]
pub enum ProfileReport {
    NoStateDir,
    StateDirFailed {
        error: String,
    },
    StateDir {
        dir: PathBuf,
    },
    LearningOff,
    ActiveRefused {
        error: String,
    },
    Selected {
        name: String,
        source: &'static str,
    },
    Loaded {
        path: PathBuf,
        profile: Box<Profile>,
    },
    NoProfile {
        path: PathBuf,
        name: String,
    },
    Refused {
        error: String,
    },
    Written {
        path: PathBuf,
        reason: &'static str,
        profile: Box<Profile>,
    },
    WriteFailed {
        error: String,
    },
}

impl ProfileReport {
    pub fn log(&self) {
        match self {
            Self::NoStateDir => warn!(
                "no state directory (--state-dir, or $STATE_DIRECTORY under systemd): learned trailer profiles are not kept"
            ),
            Self::StateDirFailed { error } => {
                warn!(error = %error, "state directory unusable: learned trailer profiles are not kept");
            }
            Self::StateDir { dir } => {
                info!(dir = %dir.display(), "trailer profiles kept in the state directory")
            }
            Self::LearningOff => {
                info!("learning.enabled = false: trailer profiles are neither read nor written")
            }
            Self::ActiveRefused { error } => {
                warn!(error = %error, "last active trailer refused; ignored");
            }
            Self::Selected { name, source } => {
                info!(trailer = %name, from = source, "trailer chosen")
            }
            Self::Loaded { path, profile } => info!(
                path = %path.display(),
                state = profile.state.name(),
                trailer_length_m = profile.trailer_length_m,
                hitch_offset_m = profile.hitch_offset_m,
                sensor_offset_deg = profile.sensor_offset_deg,
                "trailer profile loaded as the prior"
            ),
            Self::NoProfile { path, name } => info!(
                trailer = %name,
                path = %path.display(),
                "no trailer profile yet: starting from the config"
            ),
            Self::Refused { error } => {
                warn!(error = %error, "trailer profile refused; starting from the config");
            }
            Self::Written {
                path,
                reason,
                profile,
            } => info!(
                path = %path.display(),
                reason = *reason,
                state = profile.state.name(),
                trailer_length_m = profile.trailer_length_m,
                hitch_offset_m = profile.hitch_offset_m,
                sensor_offset_deg = profile.sensor_offset_deg,
                distance_m = profile.distance_m,
                "trailer profile written"
            ),
            Self::WriteFailed { error } => {
                warn!(error = %error, "cannot write the trailer profile")
            }
        }
    }
}

fn log(report: ProfileReport) -> Action {
    Action::Log(super::report::Report::Profile(report))
}

/// The daemon's part of the profiles.
#[derive(Debug)]
pub struct Trailers {
    options: ProfileOptions,
    dir: StateDir,
    /// `learning.enabled`: without it no profile is used.
    learning: bool,
    selector: TrailerSelector,
    /// The current trailer's profile in use as the prior.
    prior: Option<Profile>,
    writes: Writes,
    /// What `active` holds (as read, then as written).
    active: Option<TrailerName>,
}

impl Trailers {
    pub fn new(config: &Config, options: ProfileOptions, dir: StateDir) -> Self {
        let learning = config.learning.enabled;
        let selector = TrailerSelector::new(
            options.trailer.clone(),
            select_table(config),
            config.trailer.profile.clone(),
            None,
        );
        Self {
            options,
            dir,
            learning,
            selector,
            prior: None,
            writes: Writes::new(WritePolicy::default()),
            active: None,
        }
    }

    /// Profiles are read and written: the store is open and learning on.
    fn persist(&self) -> bool {
        self.learning && matches!(self.dir, StateDir::Open(_))
    }

    /// The trailer in use.
    pub fn current(&self) -> &TrailerSelection {
        self.selector.current()
    }

    /// The current trailer's profile, applied to `config`'s tracker
    /// parameters (a reload builds new ones): the prior in use.
    pub fn trailer_params(&self, config: &Config) -> TrailerParams {
        let mut params = config.trailer_params();
        if let Some(profile) = &self.prior
            && config.learning.enabled
            && profile.check_for(&params).is_ok()
        {
            profile.apply_to_trailer(&mut params);
        }
        params
    }

    /// The start: what to log, then the reading of `active` (answered by
    /// [`super::Event::ActiveRead`]) or, without a store, the choice at once.
    pub fn start(&mut self) -> Vec<Action> {
        let mut actions = vec![match &self.dir {
            StateDir::None => log(ProfileReport::NoStateDir),
            StateDir::Failed { error } => log(ProfileReport::StateDirFailed {
                error: error.clone(),
            }),
            StateDir::Open(dir) => log(ProfileReport::StateDir { dir: dir.clone() }),
        }];
        if !self.learning {
            actions.push(log(ProfileReport::LearningOff));
            return actions;
        }
        if self.persist() {
            actions.push(Action::ReadActive);
        } else {
            actions.push(self.selected_log());
        }
        actions
    }

    fn selected_log(&self) -> Action {
        let c = self.selector.current();
        log(ProfileReport::Selected {
            name: c.name.to_string(),
            source: c.source.describe(),
        })
    }

    /// `active` read: the choice, `active` written if it changed, and the
    /// profile read.
    pub fn active_read(
        &mut self,
        config: &Config,
        result: Result<Option<TrailerName>, String>,
    ) -> Vec<Action> {
        let mut actions = Vec::new();
        let last = match result {
            Ok(last) => last,
            Err(error) => {
                actions.push(log(ProfileReport::ActiveRefused { error }));
                None
            }
        };
        self.active = last.clone();
        self.selector = TrailerSelector::new(
            self.options.trailer.clone(),
            select_table(config),
            config.trailer.profile.clone(),
            last,
        );
        actions.push(self.selected_log());
        actions.extend(self.enter_current());
        actions
    }

    /// The current trailer's `active` and profile read.
    fn enter_current(&mut self) -> Vec<Action> {
        if !self.persist() {
            return Vec::new();
        }
        let name = self.selector.current().name.clone();
        let mut actions = Vec::new();
        if self.active.as_ref() != Some(&name) {
            self.active = Some(name.clone());
            actions.push(Action::SetActive(name.clone()));
        }
        actions.push(Action::LoadProfile(name));
        actions
    }

    /// The current trailer's profile read: the prior of a new tracker.
    pub fn profile_loaded(
        &mut self,
        config: &Config,
        pipeline: &mut Pipeline,
        name: &TrailerName,
        path: PathBuf,
        result: Result<Option<Profile>, String>,
    ) -> Vec<Action> {
        if *name != self.selector.current().name {
            // Another trailer has been chosen since: its own load follows.
            return Vec::new();
        }
        let params = config.trailer_params();
        let report = match result {
            Ok(Some(profile)) => match profile.check_for(&params) {
                Ok(()) => {
                    let report = ProfileReport::Loaded {
                        path,
                        profile: Box::new(profile.clone()),
                    };
                    self.prior = Some(profile);
                    report
                }
                Err(reason) => {
                    self.prior = None;
                    ProfileReport::Refused {
                        error: format!("{}: {reason}", path.display()),
                    }
                }
            },
            Ok(None) => {
                self.prior = None;
                ProfileReport::NoProfile {
                    path,
                    name: name.to_string(),
                }
            }
            Err(error) => {
                self.prior = None;
                ProfileReport::Refused { error }
            }
        };
        pipeline.set_trailer(self.trailer_params(config));
        vec![log(report)]
    }

    /// After each cycle: the CAN signal's choice (a change of trailer
    /// writes the old one's profile and reads the new one's), and the
    /// write policy on the tracker's learned estimate.
    pub fn cycle(
        &mut self,
        now_ns: i64,
        config: &Config,
        pipeline: &mut Pipeline,
        out: &CycleOutput,
    ) -> Vec<Action> {
        if !self.learning {
            return Vec::new();
        }
        let reading = out.inputs.valid(Role::TrailerSelect);
        if let Some(selection) = self.selector.observe(now_ns, reading) {
            return self.change_to(now_ns, config, pipeline, &selection);
        }
        if !self.persist() {
            return Vec::new();
        }
        let Some(tracker) = pipeline.trailer.as_ref() else {
            return Vec::new();
        };
        let name = &self.selector.current().name;
        // Only what would be read back: a hitch offset the tracker has not
        // yet found to be a scale error (its σ still wide) is not kept.
        let candidate = Profile::learned_by(tracker, name)
            .filter(|p| p.check_for(&config.trailer_params()).is_ok());
        let distance_m = tracker.estimate().distance_m;
        let fault = tracker.fault().is_some();
        match self.writes.observe(now_ns, candidate, distance_m, fault) {
            Some((profile, reason)) => vec![self.save(now_ns, profile, reason)],
            None => Vec::new(),
        }
    }

    fn save(&mut self, now_ns: i64, profile: Profile, reason: WriteReason) -> Action {
        // Counted as written when asked for: a write that fails is logged
        // and waits for the next change, rather than being retried at
        // every cycle.
        self.writes.written(now_ns, profile.clone());
        Action::SaveProfile {
            profile: Box::new(profile),
            reason,
        }
    }

    /// What is left to write at a clean shutdown.
    pub fn finish(&mut self, now_ns: i64) -> Vec<Action> {
        if !self.persist() {
            return Vec::new();
        }
        match self.writes.finish() {
            Some((profile, reason)) => vec![self.save(now_ns, profile, reason)],
            None => Vec::new(),
        }
    }

    fn change_to(
        &mut self,
        now_ns: i64,
        config: &Config,
        pipeline: &mut Pipeline,
        selection: &TrailerSelection,
    ) -> Vec<Action> {
        let mut actions = Vec::new();
        if self.persist()
            && let Some((profile, reason)) = self.writes.finish()
        {
            actions.push(self.save(now_ns, profile, reason));
        }
        self.writes = Writes::new(WritePolicy::default());
        self.prior = None;
        actions.push(log(ProfileReport::Selected {
            name: selection.name.to_string(),
            source: selection.source.describe(),
        }));
        if self.persist() {
            actions.extend(self.enter_current());
        } else {
            // Nothing to read: the new trailer starts from the config.
            pipeline.set_trailer(self.trailer_params(config));
        }
        actions
    }

    /// A configuration reloaded: the table and the config's name may have
    /// changed, and with them the trailer.
    pub fn reconfigure(
        &mut self,
        now_ns: i64,
        config: &Config,
        pipeline: &mut Pipeline,
    ) -> Vec<Action> {
        let was_learning = self.learning;
        self.learning = config.learning.enabled;
        if !self.learning {
            return if was_learning {
                vec![log(ProfileReport::LearningOff)]
            } else {
                Vec::new()
            };
        }
        let changed = self
            .selector
            .reconfigure(select_table(config), config.trailer.profile.clone());
        match changed {
            Some(selection) => self.change_to(now_ns, config, pipeline, &selection),
            // Learning turned on: the trailer's profile from now on.
            None if !was_learning => {
                let mut actions = vec![self.selected_log()];
                actions.extend(self.enter_current());
                actions
            }
            None => Vec::new(),
        }
    }

    /// A write's outcome, for the log.
    pub fn written(&mut self, event: WriteOutcome) -> Vec<Action> {
        let report = match event.result {
            Ok(path) => match event.profile {
                Some(profile) => ProfileReport::Written {
                    path,
                    reason: event.reason.map_or("", WriteReason::name),
                    profile,
                },
                None => return Vec::new(),
            },
            Err(error) => ProfileReport::WriteFailed { error },
        };
        vec![log(report)]
    }
}

/// What became of an [`Action::SaveProfile`] or [`Action::SetActive`].
#[derive(Debug)]
pub struct WriteOutcome {
    /// The profile written (`None`: the `active` file).
    pub profile: Option<Box<Profile>>,
    pub reason: Option<WriteReason>,
    /// The file written, or the error naming it.
    pub result: Result<PathBuf, String>,
}

/// The config's `can.trailer_select` table (validated when loaded).
fn select_table(config: &Config) -> Vec<(i64, TrailerName)> {
    config
        .can
        .as_ref()
        .and_then(|c| c.trailer_select.as_ref())
        .and_then(|s| s.table(&config.source).ok())
        .unwrap_or_default()
}
