//! The parameter structs of the core, built from a validated configuration:
//! the advisor's, the pipeline's (decoding plan, `TRAILER_ADVISORY`
//! encoder, cycle schedule) and the encoder of any message the config
//! describes ([`Config::message_encoder`]).
//! The core never sees a [`Config`].

use super::can::{ConfigLocator, resolve_path};
use super::{Config, ConfigError};
use crate::can::{DbcFile, E2eKind, MessageEncoder, PlanError, PlanErrorKind, PlanErrors};
use crate::core::advisor::{Advisor, AdvisorParams};
use crate::core::learn::LearnParams;
use crate::core::monitor::MonitorParams;
use crate::core::pipeline::{AdvisoryEncoder, Pipeline, PipelineParams};
use crate::core::score::ScoreParams;
use crate::core::trailer::TrailerParams;
use crate::core::warning::WarningThresholds;
use crate::overlay::scene::{JackknifeZones, RigOutline, Scene};
use crate::overlay::scene_builder::{SceneBuilder, SceneParams, StillState};
use std::path::{Path, PathBuf};

/// Why a pipeline could not be built.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    // Transparent: `{0}` with `#[from]` printed the problems twice through
    // `{:#}` (once as the message, once as its source).
    #[error(transparent)]
    Plan(#[from] PlanErrors),
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("{path}: [can.output] message lacks signal {signal}")]
    OutputSignal { path: String, signal: &'static str },
    #[error("{}{line}: daemon.sync_message = {name:?}: expected one of the mapped messages ({mapped})", config.display())]
    SyncMessage {
        config: PathBuf,
        /// `:N`, the key's line in the file, or empty.
        line: String,
        name: String,
        mapped: String,
    },
    /// `daemon.health_message` or `daemon.trailer_message` (`key`), from
    /// [`OwnMessage::error`], which the daemon's encoders use too: a refusal
    /// by `check`, at start and at a reload reads the same.
    #[error("{}{line}: {key}: {reason}", config.display())]
    OwnMessage {
        config: PathBuf,
        /// `:N`, the key's line in the file, or empty.
        line: String,
        key: &'static str,
        reason: String,
    },
}

/// One of the daemon's own messages: the `[daemon]` key naming it, the
/// signals it must have (besides its counter and CRC) and its fixed
/// end-to-end protection.
#[derive(Debug, Clone, Copy)]
pub struct OwnMessage {
    pub key: &'static str,
    pub signals: &'static [&'static str],
    /// It is sent every `GenMsgCycleTime` of its DBC, which it must have
    /// (else at every summary).
    pub cyclic: bool,
    protection: Protection<'static>,
    /// The key's value.
    named: fn(&super::DaemonConfig) -> Option<&str>,
}

/// `daemon.health_message`, sent at every summary.
pub const HEALTH_MESSAGE: OwnMessage = OwnMessage {
    key: "daemon.health_message",
    signals: &[
        "CpuLoad",
        "PeakRss",
        "LatencyP99",
        "InputFrameRate",
        "BusOnline",
    ],
    cyclic: false,
    named: |d| d.health_message.as_deref(),
    protection: Protection {
        e2e: E2eKind::Crc8SaeJ1850,
        counter: Some("HealthCounter"),
        crc: Some("HealthCrc"),
        data_id: 0x0202,
    },
};

/// `daemon.trailer_message`, sent every `GenMsgCycleTime`.
pub const TRAILER_MESSAGE: OwnMessage = OwnMessage {
    key: "daemon.trailer_message",
    signals: &[
        "LearnState",
        "LearnedInUse",
        "LearningEnabled",
        "SensorFault",
        "MonitorEnabled",
        "TrailerLength",
        "HitchOffset",
        "SensorOffset",
        "TrailerLengthSigma",
        "PredErrorP50",
        "PredErrorP95",
    ],
    cyclic: true,
    named: |d| d.trailer_message.as_deref(),
    protection: Protection {
        e2e: E2eKind::Crc8SaeJ1850,
        counter: Some("TrailerCounter"),
        crc: Some("TrailerCrc"),
        data_id: 0x0203,
    },
};

impl OwnMessage {
    /// The message the config names for it, if any.
    pub fn name_in<'c>(&self, config: &'c Config) -> Option<&'c str> {
        (self.named)(&config.daemon)
    }

    /// The refusal naming the key (at its line in `config`'s file).
    pub fn error(&self, config: &Config, reason: String) -> PipelineError {
        PipelineError::OwnMessage {
            config: config.source.clone(),
            line: config.key_line_suffix(self.key),
            key: self.key,
            reason,
        }
    }

    /// Its encoder from the output DBC, checked: the signals there, its
    /// cycle time when it is cyclic, and not a message the daemon already
    /// sends for something else. `None` when the config names none.
    pub fn encoder(
        &self,
        config: &Config,
        dbc_override: Option<&Path>,
    ) -> Result<Option<MessageEncoder>, PipelineError> {
        let Some(name) = self.name_in(config) else {
            return Ok(None);
        };
        let fail = |reason: String| self.error(config, reason);
        let output = config
            .can
            .as_ref()
            .and_then(|c| c.output.as_ref())
            .map(|o| o.message.get_ref().as_str());
        if output == Some(name) {
            return Err(fail(format!(
                "{name} is the [can.output] message: name a message of its own"
            )));
        }
        // One frame cannot carry both (the later key is the one refused).
        if self.key == TRAILER_MESSAGE.key && HEALTH_MESSAGE.name_in(config) == Some(name) {
            return Err(fail(format!(
                "{name} is {} too: name a message of its own",
                HEALTH_MESSAGE.key
            )));
        }
        let encoder = config
            .message_encoder(name, dbc_override)
            .map_err(|e| fail(e.to_string()))?;
        if let Some(signal) = self.signals.iter().find(|s| encoder.signal(s).is_none()) {
            return Err(fail(format!(
                "{name} lacks signal {signal} (expected {})",
                self.signals.join(", ")
            )));
        }
        if self.cyclic && encoder.cycle_ms.is_none() {
            return Err(fail(format!(
                "{name} has no GenMsgCycleTime in its DBC: the daemon sends it at that period"
            )));
        }
        Ok(Some(encoder))
    }
}

impl Config {
    /// `:N` when the file sets `key` at line N (read again: a refusal is
    /// rare and the loaded config keeps no text), else empty.
    fn key_line_suffix(&self, key: &str) -> String {
        crate::files::read_capped_to_string(
            &self.source,
            crate::files::MAX_CONFIG_BYTES,
            "a configuration",
        )
        .ok()
        .and_then(|text| super::key_line(&text, key))
        .map_or_else(String::new, |n| format!(":{n}"))
    }

    /// The warning thresholds of `[warning]`.
    pub fn warning_thresholds(&self) -> WarningThresholds {
        let w = &self.warning;
        WarningThresholds {
            caution_margin_deg: w.caution_margin_deg,
            imminent_margin_deg: w.imminent_margin_deg,
            imminent_distance_m: w.imminent_distance_m,
        }
    }

    /// What the advisor is built from.
    pub fn advisor_params(&self) -> Result<AdvisorParams, ConfigError> {
        Ok(AdvisorParams {
            predictor: self.predictor(),
            steering: self.steering_table()?,
            warning: self.warning_thresholds(),
            max_speed_mps: self.prediction.max_speed_mps,
        })
    }

    /// Loads the DBC (`dbc_override` instead of `can.dbc`) and compiles the
    /// decoding plan; `${VAR}` in DBC paths comes from the environment.
    pub fn decode_plan(
        &self,
        dbc_override: Option<&Path>,
    ) -> Result<crate::can::DecodePlan, PlanErrors> {
        super::plan::load(self, dbc_override)
    }

    /// As [`Self::decode_plan`], with `${VAR}` looked up by `env`.
    pub fn decode_plan_with_env(
        &self,
        dbc_override: Option<&Path>,
        env: &dyn Fn(&str) -> Option<String>,
    ) -> Result<crate::can::DecodePlan, PlanErrors> {
        super::plan::load_with_env(self, dbc_override, env)
    }

    /// The advisor for this configuration.
    pub fn advisor(&self) -> Result<Advisor, ConfigError> {
        Ok(Advisor::new(self.advisor_params()?))
    }

    /// What the pipeline is built from: the decoding plan, the advisor, the
    /// `TRAILER_ADVISORY` encoder and the cycle schedule. The daemon's
    /// messages (`daemon.sync_message`, `daemon.health_message`,
    /// `daemon.trailer_message`) are checked here too, so `check`, `replay`
    /// and `run` refuse the same configs.
    pub fn pipeline_params(
        &self,
        dbc_override: Option<&Path>,
    ) -> Result<PipelineParams, PipelineError> {
        let plan = self.decode_plan(dbc_override)?;
        let output = self
            .output_encoder(dbc_override)?
            .map(|e| {
                AdvisoryEncoder::new(e).map_err(|missing| PipelineError::OutputSignal {
                    path: self.source.display().to_string(),
                    signal: missing.0,
                })
            })
            .transpose()?;
        let sync_key = match &self.daemon.sync_message {
            None => None,
            Some(name) => Some(
                plan.messages
                    .iter()
                    .find(|m| &m.name == name)
                    .map(|m| m.key)
                    .ok_or_else(|| PipelineError::SyncMessage {
                        config: self.source.clone(),
                        line: self.key_line_suffix("daemon.sync_message"),
                        name: name.clone(),
                        mapped: plan
                            .messages
                            .iter()
                            .map(|m| m.name.as_str())
                            .collect::<Vec<_>>()
                            .join(", "),
                    })?,
            ),
        };
        HEALTH_MESSAGE.encoder(self, dbc_override)?;
        TRAILER_MESSAGE.encoder(self, dbc_override)?;
        Ok(PipelineParams {
            plan,
            advisor: self.advisor_params()?,
            output,
            cycle_ns: (1e9 / self.daemon.cycle_hz).round() as i64,
            sync_key,
            standstill_speed_mps: self.prediction.standstill_speed_mps,
            trailer: Some(self.trailer_params()),
        })
    }

    /// The tracker's parameters: the configured trailer as the prior, with
    /// `[learning]`'s uncertainties.
    pub fn trailer_params(&self) -> TrailerParams {
        let g = self.geometry();
        let l = &self.learning;
        let offset = l.sensor_offset_deg.to_radians();
        let mut learn = LearnParams::for_rig(g.wheelbase_m, g.hitch_offset_m, g.trailer_length_m);
        learn.sensor_offset_rad = offset;
        learn.length_sigma_share = l.length_sigma_percent / 100.0;
        learn.hitch_offset_sigma_m = l.hitch_offset_sigma_m;
        learn.sensor_offset_sigma_rad = l.sensor_offset_sigma_deg.to_radians();
        learn.sensor_noise_rad = l.sensor_noise_deg.to_radians();
        let mut monitor = MonitorParams::new(g, offset);
        monitor.trailer_length_sigma_m = learn.length_sigma_share * g.trailer_length_m;
        monitor.sensor_noise_rad = learn.sensor_noise_rad;
        TrailerParams {
            learn,
            monitor,
            score: ScoreParams::new(g.wheelbase_m, self.prediction.horizon_s),
            learning: l.enabled,
            monitoring: l.monitor,
            reconnect_ns: (l.reconnect_s * 1e9).round() as i64,
            hitch_lag_ns: (l.hitch_lag_ms * 1e6).round() as i64,
        }
    }

    /// The pipeline for this configuration (and an optional DBC path
    /// overriding `can.dbc`).
    pub fn pipeline(&self, dbc_override: Option<&Path>) -> Result<Pipeline, PipelineError> {
        Ok(Pipeline::new(self.pipeline_params(dbc_override)?))
    }

    /// The DBC the daemon's own messages come from: `can.output.dbc`, else
    /// `dbc_override`, else `can.dbc`. `None` without a `[can]` section.
    pub fn output_dbc_path(
        &self,
        dbc_override: Option<&Path>,
    ) -> Result<Option<PathBuf>, ConfigError> {
        let Some(can) = &self.can else {
            return Ok(None);
        };
        let output_dbc = can.output.as_ref().and_then(|o| o.dbc.as_ref());
        match (output_dbc, dbc_override) {
            (Some(dbc), _) => resolve_path(dbc.get_ref(), "can.output.dbc", &self.source, |v| {
                std::env::var(v).ok()
            }),
            (None, Some(p)) => Ok(p.to_owned()),
            (None, None) => can.dbc_path(&self.source),
        }
        .map(Some)
    }

    /// The encoder for the `[can.output]` message (`None` without one), from
    /// [`Self::output_dbc_path`]'s DBC.
    pub fn output_encoder(
        &self,
        dbc_override: Option<&Path>,
    ) -> Result<Option<MessageEncoder>, PlanErrors> {
        match self.can.as_ref().and_then(|c| c.output.as_ref()) {
            None => Ok(None),
            Some(output) => self
                .message_encoder(output.message.get_ref(), dbc_override)
                .map(Some),
        }
    }

    /// The encoder of message `name`, from the DBC and with the end-to-end
    /// protection the configuration gives it:
    /// - the `[can.output]` message, `daemon.health_message` and
    ///   `daemon.trailer_message` (the daemon's own) come from
    ///   [`Self::output_dbc_path`]'s DBC, with `[can.output]`'s protection
    ///   and the fixed ones of [`HEALTH_MESSAGE`] and [`TRAILER_MESSAGE`];
    /// - any other (an input message, as the simulator sends it) from the
    ///   decoding plan's DBCs (`dbc_override` or `can.dbc`, then
    ///   `can.extra_dbc`), the first that has it, with its
    ///   `[can.messages.NAME]` protection, none without one.
    pub fn message_encoder(
        &self,
        name: &str,
        dbc_override: Option<&Path>,
    ) -> Result<MessageEncoder, PlanErrors> {
        let Some(can) = &self.can else {
            return Err(PlanErrors::one(
                PlanErrorKind::NoCanSection,
                self.source.display().to_string(),
                format!("no [can] section: message {name} needs the DBC it names"),
            ));
        };
        let locator = ConfigLocator::new(&self.source);
        let output = can.output.as_ref().filter(|o| o.message.get_ref() == name);
        let own = [HEALTH_MESSAGE, TRAILER_MESSAGE]
            .into_iter()
            .find(|m| m.name_in(self) == Some(name));
        // The protection, where the config sets it (for errors), and the
        // DBCs to look in.
        let (protection, setting, dbc_paths) = if let Some(o) = output {
            let protection = Protection {
                e2e: o.e2e,
                counter: o.counter.as_ref().map(|s| s.get_ref().as_str()),
                crc: o.crc.as_ref().map(|s| s.get_ref().as_str()),
                data_id: o.data_id.unwrap_or(0),
            };
            let at = Some((locator.at(&o.message), "can.output"));
            (protection, at, self.own_dbc_paths(dbc_override)?)
        } else if let Some(own) = own {
            // No setting: whoever reports the error names the key
            // ([`OwnMessage::error`]), the DBC's path stays on the reason.
            (own.protection, None, self.own_dbc_paths(dbc_override)?)
        } else {
            let settings = can.messages.iter().find(|(k, _)| k.get_ref() == name);
            let protection = settings.map_or(Protection::NONE, |(_, m)| Protection {
                e2e: m.e2e,
                counter: m.counter.as_ref().map(|s| s.get_ref().as_str()),
                crc: m.crc.as_ref().map(|s| s.get_ref().as_str()),
                data_id: m.data_id.unwrap_or(0),
            });
            let at = settings.map(|(k, _)| (locator.at(k), "can.messages"));
            (protection, at, self.decode_plan(dbc_override)?.dbc_paths)
        };
        let mut dbcs = Vec::with_capacity(dbc_paths.len());
        for path in &dbc_paths {
            let file = DbcFile::load(path)
                .map_err(|e| PlanErrors::one(PlanErrorKind::Dbc, "", e.to_string()))?;
            let found = file.message(name).is_some();
            dbcs.push(file);
            if found {
                break;
            }
        }
        // Not found in one DBC: the encoder says so, naming it.
        let dbc = match dbcs.pop() {
            Some(dbc) if dbcs.is_empty() || dbc.message(name).is_some() => dbc,
            _ => {
                let paths: Vec<String> =
                    dbc_paths.iter().map(|p| p.display().to_string()).collect();
                return Err(PlanErrors::one(
                    PlanErrorKind::UnknownMessage,
                    setting.map_or_else(|| self.source.display().to_string(), |(at, _)| at),
                    format!(
                        "message {name} is in none of the DBCs ({})",
                        paths.join(", ")
                    ),
                ));
            }
        };
        MessageEncoder::new(
            &dbc,
            name,
            protection.e2e,
            protection.counter,
            protection.crc,
            protection.data_id,
        )
        .map_err(|mut e: PlanError| {
            if let Some((at, key)) = setting {
                e.location = at;
                e.reason = format!("{key}: {}", e.reason);
            }
            PlanErrors(vec![e])
        })
    }

    /// [`Self::output_dbc_path`] as the list [`Self::message_encoder`]
    /// searches.
    fn own_dbc_paths(&self, dbc_override: Option<&Path>) -> Result<Vec<PathBuf>, PlanErrors> {
        self.output_dbc_path(dbc_override)
            .map(|p| p.into_iter().collect())
            .map_err(|e| PlanErrors::one(PlanErrorKind::Config, "", e.to_string()))
    }
}

/// What [`MessageEncoder::new`] needs besides the DBC: the end-to-end
/// protection of one message.
#[derive(Debug, Clone, Copy)]
struct Protection<'a> {
    e2e: E2eKind,
    /// Alive-counter signal.
    counter: Option<&'a str>,
    /// CRC signal.
    crc: Option<&'a str>,
    data_id: u16,
}

impl Protection<'_> {
    const NONE: Self = Self {
        e2e: E2eKind::None,
        counter: None,
        crc: None,
        data_id: 0,
    };
}

impl Config {
    /// The rig's outlines for drawing.
    pub fn rig_outline(&self) -> RigOutline {
        let v = &self.vehicle;
        let t = &self.trailer;
        RigOutline {
            geometry: self.geometry(),
            hitch_type: t.hitch_type,
            front_overhang_m: v.front_overhang_m,
            rear_overhang_m: v.rear_overhang_m,
            vehicle_width_m: v.width_m,
            vehicle_track_m: v.track_m,
            trailer_body_front_m: t.body_front_m,
            trailer_body_rear_m: t.body_rear_m,
            trailer_width_m: t.width_m,
            trailer_track_m: t.track_m,
            predicted_path_m: self.prediction.path_length_m,
        }
    }

    /// The hitch view's zones, with the thresholds of `[warning]`.
    pub fn jackknife_zones(&self) -> JackknifeZones {
        JackknifeZones {
            jackknife: self.geometry().jackknife_limit(),
            caution_margin_deg: self.warning.caution_margin_deg,
            imminent_margin_deg: self.warning.imminent_margin_deg,
            mechanical_limit_deg: self.trailer.mechanical_hitch_limit_deg,
        }
    }

    /// What the overlay's scenes are built from.
    pub fn scene_params(&self) -> Result<SceneParams, ConfigError> {
        Ok(SceneParams {
            rig_name: self.trailer.name.clone(),
            rig: self.rig_outline(),
            zones: self.jackknife_zones(),
            steering: self.steering_table()?,
            standstill_speed_mps: self.prediction.standstill_speed_mps,
            predictor: self.predictor(),
            learn: self.trailer_params().learn,
        })
    }

    /// A scene builder for this rig.
    pub fn scene_builder(&self) -> Result<SceneBuilder, ConfigError> {
        Ok(SceneBuilder::new(self.scene_params()?))
    }

    /// The scene of one still state (`render`, the golden images), through
    /// the advisor as the daemon runs it.
    pub fn still_scene(&self, state: StillState) -> Result<Scene, ConfigError> {
        Ok(state.scene(self.scene_params()?, self.advisor_params()?))
    }
}
