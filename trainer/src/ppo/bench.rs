//! `trainer_env_steps_per_s` for `reins bench`: end-to-end environment steps per second of a
//! preset's training loop (rollout + its epochs of minibatch updates), from a short window.
//!
//! A full `paper` update is 8192 steps and 480 minibatch steps (about a minute here), so the
//! bench runs the preset's real network, environments and minibatch size on a shorter
//! rollout, times rollout per step and update per minibatch separately, and combines them
//! with the preset's real ratio (epochs * rollout / minibatch minibatches per rollout).

use super::config::PpoConfig;
use super::trainer::{RunSpec, TrainError, Trainer};
use crate::arch::ArchSpec;
use crate::envs::EnvFactory;
use crate::nn::encoder::Encoder;
use crate::nn::infer_device;
use crate::nn::init::Init;
use serde::Serialize;

#[derive(Clone, Debug, Serialize)]
pub struct TrainerBench {
    pub preset: String,
    /// End-to-end steps per second of the preset's real loop.
    pub trainer_env_steps_per_s: f64,
    /// Rollout only (sim step, frame encode, head forward, sampling), per env step.
    pub rollout_ms_per_step: f64,
    /// One minibatch forward + backward + clip + Adam.
    pub update_ms_per_minibatch: f64,
    /// Shares of the time per env step of the real loop.
    pub rollout_share: f64,
    pub update_share: f64,
    pub measured_steps: usize,
    pub measured_minibatches: usize,
}

/// Measures `preset` with `steps_per_env` rollout steps per environment and two epochs.
pub fn trainer_bench(
    preset: &str,
    factory: &EnvFactory,
    steps_per_env: usize,
    threads: usize,
) -> Result<TrainerBench, TrainError> {
    let arch = ArchSpec::by_name(preset)
        .ok_or_else(|| TrainError::UnknownConfig(format!("preset {preset}")))?;
    let real = PpoConfig::by_name(preset)
        .ok_or_else(|| TrainError::UnknownConfig(format!("preset {preset}")))?;
    let mut ppo = real.clone();
    ppo.n_steps = steps_per_env;
    ppo.epochs = 2;
    let spec = RunSpec {
        arch: arch.clone(),
        config: "rel-0.5".into(),
        ppo: ppo.clone(),
        total_steps: u64::MAX / 2,
        seed: 0,
        threads,
        map: None,
        env: "bench".into(),
    };
    let encoder = Encoder::new(&arch, &mut Init::new(1, &infer_device()));
    let mut tr = Trainer::new(spec, &encoder, factory)?;
    tr.step_update(); // warm-up: allocations, first-touch
    let row = tr.step_update();
    let steps = ppo.rollout();
    let minibatches = ppo.epochs * steps.div_ceil(ppo.minibatch);
    let r = row.rollout_s / steps as f64;
    let m = row.update_s / minibatches as f64;
    let update_per_step = real.epochs as f64 * m / real.minibatch as f64;
    let per_step = r + update_per_step;
    Ok(TrainerBench {
        preset: preset.to_string(),
        trainer_env_steps_per_s: 1.0 / per_step,
        rollout_ms_per_step: r * 1e3,
        update_ms_per_minibatch: m * 1e3,
        rollout_share: r / per_step,
        update_share: update_per_step / per_step,
        measured_steps: steps,
        measured_minibatches: minibatches,
    })
}

/// `trainer_env_steps_per_s` of the paper preset on the simulator's default map.
pub fn trainer_env_steps_per_s(threads: usize) -> Result<TrainerBench, TrainError> {
    let factory = crate::sim_env::sim_factory(None).map_err(|e| TrainError::Env(e.to_string()))?;
    trainer_bench("paper", &*factory, 64, threads)
}
