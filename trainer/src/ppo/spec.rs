//! What defines a run ([`RunSpec`], stored as `run.json`), its [`Backend`], and the ways
//! training can fail ([`TrainError`]).

use crate::arch::ArchSpec;
use crate::checkpoint::CheckpointError;
use crate::nn::init::Init;
use crate::nn::Encoder;
use crate::ppo::config::PpoConfig;
use burn::prelude::*;
use runtime::actions::ActionConfig;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Everything that defines a run; stored as `run.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunSpec {
    pub arch: ArchSpec,
    /// Action-space label (`rel-0.5`, ...).
    pub config: String,
    pub ppo: PpoConfig,
    pub total_steps: u64,
    pub seed: u64,
    pub threads: usize,
    /// The map the environments run on (None: the built-in default map).
    pub map: Option<String>,
    /// `sim` (the simulator) or `toy` (`envs::ToyLane`, for tests).
    pub env: String,
    /// Which implementation trains the head. A run description without one predates the
    /// fast path and was trained by burn, so it resumes with burn.
    #[serde(default = "Backend::reference")]
    pub backend: Backend,
    /// The standstill rule (`runtime::actions::ActionConfig::mask_in`): below 1 km/h the
    /// coasting actions are masked, in training and in the exported file. Not the paper's;
    /// off unless asked for (a run description without it predates it: off).
    #[serde(default)]
    pub standstill_throttle: bool,
}

/// The implementation of the rollout's forward passes and the PPO update. Both compute SB3
/// MaskablePPO's update; they differ in floating-point rounding, so a run keeps its backend.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    /// `fastnet`: hand-written kernels, no autodiff tape; weights independent of the thread
    /// count.
    Fast,
    /// burn's autodiff and Adam, the reference the fast path is tested against; its
    /// weights depend on the thread count.
    Burn,
}

impl Backend {
    pub fn reference() -> Backend {
        Backend::Burn
    }

    pub fn from_name(s: &str) -> Option<Backend> {
        match s {
            "fast" => Some(Backend::Fast),
            "burn" => Some(Backend::Burn),
            _ => None,
        }
    }
}

impl RunSpec {
    pub fn action_config(&self) -> Result<ActionConfig, TrainError> {
        ActionConfig::from_label(&self.config)
            .ok_or_else(|| TrainError::UnknownConfig(self.config.clone()))
    }
}

#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error("unknown action configuration {0:?}; expected one of f-0.5, f-1.0, fix-101, fix-202, fix-21012, dyn-0.5, dyn-1.0, rel-0.5, rel-1.0")]
    UnknownConfig(String),
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error("{path}: cannot load {what}: {detail}")]
    Record {
        path: PathBuf,
        what: String,
        detail: String,
    },
    #[error("{path}: the saved environments cannot be restored: {detail}")]
    EnvRestore { path: PathBuf, detail: String },
    #[error("{0}")]
    Plot(String),
    #[error("environment: {0}")]
    Env(String),
}

pub fn record_err(path: &Path, what: &str, e: impl std::fmt::Display) -> TrainError {
    TrainError::Record {
        path: path.to_path_buf(),
        what: what.to_string(),
        detail: e.to_string(),
    }
}

/// Loads a saved encoder of architecture `arch`.
pub fn load_encoder(path: &Path, arch: &ArchSpec, device: &Device) -> Result<Encoder, TrainError> {
    if !path.exists() {
        return Err(CheckpointError::NotARun {
            path: path.to_path_buf(),
            missing: "the encoder file".into(),
        }
        .into());
    }
    Encoder::new(arch, &mut Init::new(0, device))
        .try_load_file(path)
        .map_err(|e| record_err(path, &format!("an encoder of preset {}", arch.preset), e))
}
