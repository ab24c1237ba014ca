//! PPO hyper-parameters per preset. `paper` is SPEC §4 exactly (SB3 MaskablePPO defaults where
//! the paper is silent); `small` keeps them but collects shorter rollouts; `tiny` is for tests.

use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PpoConfig {
    /// Environments stepped in parallel.
    pub n_envs: usize,
    /// Steps per environment per rollout (rollout size = n_envs * n_steps).
    pub n_steps: usize,
    pub minibatch: usize,
    pub epochs: usize,
    /// Initial learning rate, decayed linearly to 0 over the run (SB3's progress_remaining).
    pub lr: f64,
    pub gamma: f32,
    pub gae_lambda: f32,
    pub clip: f32,
    pub ent_coef: f32,
    pub vf_coef: f32,
    /// Global L2 norm over all gradients (torch's clip_grad_norm_).
    pub max_grad_norm: f32,
    /// Rewards are multiplied by this before GAE (1 = the paper's raw reward). Episode
    /// statistics always report the raw reward.
    pub reward_scale: f32,
    /// A checkpoint is written every this many updates (and at the end).
    pub checkpoint_every: u64,
}

impl PpoConfig {
    pub fn paper() -> PpoConfig {
        PpoConfig {
            n_envs: 8,
            n_steps: 1024,
            minibatch: 256,
            epochs: 15,
            lr: 3e-4,
            gamma: 0.99,
            gae_lambda: 0.95,
            clip: 0.2,
            ent_coef: 0.01,
            vf_coef: 0.5,
            max_grad_norm: 0.5,
            reward_scale: 1.0,
            checkpoint_every: 5,
        }
    }

    pub fn small() -> PpoConfig {
        PpoConfig {
            n_envs: 8,
            n_steps: 256,
            // A step earns about 100 raw reward, so returns reach ~1e4 and the value loss's
            // gradient swamps the policy's under the global norm clip of 0.5.
            reward_scale: 0.001,
            ..PpoConfig::paper()
        }
    }

    pub fn tiny() -> PpoConfig {
        PpoConfig {
            n_envs: 2,
            n_steps: 64,
            minibatch: 64,
            epochs: 3,
            checkpoint_every: 2,
            ..PpoConfig::paper()
        }
    }

    pub fn by_name(name: &str) -> Option<PpoConfig> {
        match name {
            "paper" => Some(Self::paper()),
            "small" => Some(Self::small()),
            "tiny" => Some(Self::tiny()),
            _ => None,
        }
    }

    pub fn rollout(&self) -> usize {
        self.n_envs * self.n_steps
    }
}
