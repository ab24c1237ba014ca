//! `trainer_env_steps_per_s` for `reins bench`: end-to-end environment steps per second of a
//! preset's real training loop (its network, environments, rollout length, epochs and
//! minibatch size), measured over whole updates after one warm-up update, with the share of
//! each phase.

use super::config::PpoConfig;
use super::trainer::{Backend, RunSpec, TrainError, Trainer};
use crate::arch::ArchSpec;
use crate::envs::EnvFactory;
use crate::nn::encoder::Encoder;
use crate::nn::infer_device;
use crate::nn::init::Init;
use serde::Serialize;

/// Microseconds per environment step of the real loop, by phase.
#[derive(Clone, Debug, Default, Serialize)]
pub struct PhaseUs {
    /// Simulator step, BEV render and reward, all environments in parallel.
    pub env_step: f64,
    /// The frozen encoder on each new frame.
    pub encode: f64,
    /// The rest of the rollout: head forward, sampling, buffer copies, GAE.
    pub rollout_other: f64,
    /// The minibatch gradients, wall time (gather, forward, loss, backward, in parallel).
    pub minibatch_grad: f64,
    /// Thread time in the head's forward and backward passes (fast backend).
    pub forward_thread: f64,
    pub backward_thread: f64,
    /// Summing chunk gradients, clipping and Adam (fast backend).
    pub reduce: f64,
    pub adam: f64,
    /// The rest of the update: shuffles, advantage normalisation, copying the weights back to
    /// burn, thread hand-offs.
    pub update_other: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct TrainerBench {
    pub preset: String,
    pub backend: String,
    pub threads: usize,
    /// End-to-end steps per second over the measured updates.
    pub trainer_env_steps_per_s: f64,
    pub measured_updates: usize,
    pub measured_steps: u64,
    pub rollout_share: f64,
    pub update_share: f64,
    /// One minibatch's gradient + clip + Adam, milliseconds.
    pub update_ms_per_minibatch: f64,
    pub phase_us_per_step: PhaseUs,
}

/// Runs one warm-up update and then `updates` real updates of `preset`.
pub fn trainer_bench(
    preset: &str,
    factory: &EnvFactory,
    threads: usize,
    backend: Backend,
    updates: usize,
) -> Result<TrainerBench, TrainError> {
    let unknown = || TrainError::UnknownConfig(format!("preset {preset}"));
    let arch = ArchSpec::by_name(preset).ok_or_else(unknown)?;
    let ppo = PpoConfig::by_name(preset).ok_or_else(unknown)?;
    let spec = RunSpec {
        arch: arch.clone(),
        config: "rel-0.5".into(),
        ppo: ppo.clone(),
        total_steps: u64::MAX / 2,
        seed: 0,
        threads,
        map: None,
        env: "bench".into(),
        backend,
        standstill_throttle: false,
    };
    let encoder = Encoder::new(&arch, &mut Init::new(1, &infer_device()));
    let mut tr = Trainer::new(spec, &encoder, factory)?;
    tr.step_update(); // warm-up: allocations, first touch, the pool's threads
    let (env0, enc0) = tr.rollout_phases();
    let fast0 = tr.update_phases().unwrap_or_default();
    let (mut rollout_s, mut update_s) = (0.0, 0.0);
    for _ in 0..updates.max(1) {
        let row = tr.step_update();
        rollout_s += row.rollout_s;
        update_s += row.update_s;
    }
    let steps = (updates.max(1) * ppo.rollout()) as u64;
    let (env1, enc1) = tr.rollout_phases();
    let f = tr.update_phases().unwrap_or_default();
    let us = |s: f64| s * 1e6 / steps as f64;
    let minibatches = updates.max(1) * ppo.epochs * ppo.rollout().div_ceil(ppo.minibatch);
    let grad = f.grad_wall_s - fast0.grad_wall_s;
    let (reduce, adam) = (f.reduce_s - fast0.reduce_s, f.adam_s - fast0.adam_s);
    let fast = backend == Backend::Fast;
    let phases = PhaseUs {
        env_step: us(env1 - env0),
        encode: us(enc1 - enc0),
        rollout_other: us(rollout_s - (env1 - env0) - (enc1 - enc0)),
        minibatch_grad: us(grad),
        forward_thread: us(f.forward_s - fast0.forward_s),
        backward_thread: us(f.backward_s - fast0.backward_s),
        reduce: us(reduce),
        adam: us(adam),
        update_other: if fast {
            us(update_s - grad - reduce - adam)
        } else {
            f64::NAN
        },
    };
    let total = rollout_s + update_s;
    Ok(TrainerBench {
        preset: preset.to_string(),
        backend: format!("{backend:?}").to_lowercase(),
        threads,
        trainer_env_steps_per_s: steps as f64 / total,
        measured_updates: updates.max(1),
        measured_steps: steps,
        rollout_share: rollout_s / total,
        update_share: update_s / total,
        update_ms_per_minibatch: update_s * 1e3 / minibatches as f64,
        phase_us_per_step: phases,
    })
}

/// The bench on `map` (a name or path; None: the built-in default map).
pub fn trainer_env_steps_per_s(
    preset: &str,
    map: Option<&str>,
    threads: usize,
    backend: Backend,
    updates: usize,
) -> Result<TrainerBench, TrainError> {
    let factory = crate::sim_env::sim_factory(map).map_err(|e| TrainError::Env(e.to_string()))?;
    trainer_bench(preset, &*factory, threads, backend, updates)
}
