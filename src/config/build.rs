//! The parameter structs of the core, built from a validated configuration:
//! the advisor's, the pipeline's (decoding plan, `TRAILER_ADVISORY`
//! encoder, cycle schedule) and the encoders of the daemon's own messages.
//! The core never sees a [`Config`].

use super::can::{ConfigLocator, resolve_path};
use super::{Config, ConfigError};
use crate::can::{DbcFile, MessageEncoder, PlanError, PlanErrorKind, PlanErrors};
use crate::core::advisor::{Advisor, AdvisorParams};
use crate::core::pipeline::{AdvisoryEncoder, Pipeline, PipelineParams};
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
    #[error("{}: daemon.sync_message = {name:?}: expected one of the mapped messages ({mapped})", config.display())]
    SyncMessage {
        config: PathBuf,
        name: String,
        mapped: String,
    },
}

impl Config {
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
    /// `TRAILER_ADVISORY` encoder and the cycle schedule.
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
        Ok(PipelineParams {
            plan,
            advisor: self.advisor_params()?,
            output,
            cycle_ns: (1e9 / self.daemon.cycle_hz).round() as i64,
            sync_key,
            standstill_speed_mps: self.prediction.standstill_speed_mps,
        })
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
        let Some(output) = self.can.as_ref().and_then(|c| c.output.as_ref()) else {
            return Ok(None);
        };
        let Some(path) = self
            .output_dbc_path(dbc_override)
            .map_err(|e| PlanErrors::one(PlanErrorKind::Config, "", e.to_string()))?
        else {
            return Ok(None);
        };
        let dbc = DbcFile::load(&path)
            .map_err(|e| PlanErrors::one(PlanErrorKind::Dbc, "", e.to_string()))?;
        let locator = ConfigLocator::new(&self.source);
        MessageEncoder::new(
            &dbc,
            output.message.get_ref(),
            output.e2e,
            output.counter.as_ref().map(|s| s.get_ref().as_str()),
            output.crc.as_ref().map(|s| s.get_ref().as_str()),
            output.data_id.unwrap_or(0),
        )
        .map(Some)
        .map_err(|mut e: PlanError| {
            e.location = locator.at(&output.message);
            e.reason = format!("can.output: {}", e.reason);
            PlanErrors(vec![e])
        })
    }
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
