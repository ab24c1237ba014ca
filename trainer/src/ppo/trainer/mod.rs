//! The training loop: rollout on the frozen encoder's cached latents, PPO update, logging,
//! checkpoints and exact resume.

use super::buffer::Rollout;
pub use super::spec::{load_encoder, record_err, Backend, RunSpec, TrainError};
use super::update::{masked_log_probs, update};
use crate::checkpoint::{self, io_err, read_json, CheckpointError};
use crate::envs::EnvFactory;
use crate::fastnet::update::masked_log_probs as fast_log_probs;
use crate::fastnet::{Adam, FastHead, HeadLayout};
use crate::nn::init::Init;
use crate::nn::{infer_device, to_vec, train_device, Encoder, Head};
use crate::rollout::{EpisodeStat, FrameEncoder, SlotState, VecEnv};
use crate::train_log::{write_csv, write_sections_csv, UpdateRow};
use burn::optim::{AdamConfig, ModuleOptimizer};
use burn::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use runtime::actions::ActionConfig;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::time::Instant;

const STATE_VERSION: u32 = 1;

/// `state.json` of a checkpoint.
#[derive(Serialize, Deserialize)]
struct TrainState {
    version: u32,
    steps: u64,
    updates: u64,
    rng_episode: ChaCha8Rng,
    rng_action: ChaCha8Rng,
    rng_shuffle: ChaCha8Rng,
    slots: Vec<SlotState>,
    recent: Vec<EpisodeStat>,
    episodes: u64,
    rows: Vec<UpdateRow>,
}

pub struct Trainer {
    pub spec: RunSpec,
    pub action: ActionConfig,
    enc: FrameEncoder,
    pub head: Head,
    optim: ModuleOptimizer,
    venv: VecEnv,
    rng_episode: ChaCha8Rng,
    rng_action: ChaCha8Rng,
    rng_shuffle: ChaCha8Rng,
    pub steps: u64,
    pub updates: u64,
    pub recent: VecDeque<EpisodeStat>,
    pub episodes: u64,
    pub rows: Vec<UpdateRow>,
    train_dev: Device,
    infer_dev: Device,
    /// The head's weights and Adam state on the fast backend (`head` then mirrors its weights
    /// after every update, for checkpoints and export).
    fast: Option<FastHead>,
}

/// Independent streams per purpose, so e.g. changing the minibatch count leaves routes alone.
fn stream(seed: u64, k: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(k);
    r
}

fn optimizer() -> ModuleOptimizer {
    // SB3 builds Adam with eps 1e-5, burn's default too.
    AdamConfig::new().with_epsilon(1e-5).init()
}

impl Trainer {
    pub fn new(
        spec: RunSpec,
        encoder: &Encoder,
        factory: &EnvFactory,
    ) -> Result<Trainer, TrainError> {
        let action = spec.action_config()?;
        let (train_dev, infer_dev) = (train_device(), infer_device());
        let enc = frame_encoder(encoder, &spec, &infer_dev);
        let head = Head::new(
            &spec.arch,
            action.action_count(),
            &mut Init::new(stream(spec.seed, 1).gen(), &train_dev),
        );
        let fast = (spec.backend == Backend::Fast)
            .then(|| FastHead::from_burn(&spec.arch, action.action_count(), &head));
        let mut rng_episode = stream(spec.seed, 2);
        let mut venv = VecEnv::new(
            factory,
            spec.ppo.n_envs,
            action,
            spec.arch.stack as usize,
            &mut rng_episode,
            &enc,
        );
        venv.standstill_rule = spec.standstill_throttle;
        Ok(Trainer {
            action,
            enc,
            head,
            optim: optimizer(),
            venv,
            rng_episode,
            rng_action: stream(spec.seed, 3),
            rng_shuffle: stream(spec.seed, 4),
            steps: 0,
            updates: 0,
            recent: VecDeque::new(),
            episodes: 0,
            rows: Vec::new(),
            train_dev,
            infer_dev,
            fast,
            spec,
        })
    }

    pub fn finished(&self) -> bool {
        self.steps >= self.spec.total_steps
    }

    pub fn encoder(&self) -> &Encoder {
        &self.enc.encoder
    }

    /// Seconds spent stepping environments and encoding frames since the trainer was made.
    pub fn rollout_phases(&self) -> (f64, f64) {
        (self.venv.env_s, self.venv.encode_s)
    }

    /// The fast backend's update phases (None on burn).
    pub fn update_phases(&self) -> Option<crate::fastnet::FastTimes> {
        self.fast.as_ref().map(|f| f.times)
    }

    /// Collects one rollout with the current policy (sampling, not argmax).
    fn collect(&mut self) -> (Rollout, Vec<f32>) {
        let (ne, ns) = (self.spec.ppo.n_envs, self.spec.ppo.n_steps);
        let stack = self.spec.arch.stack as usize;
        let l = self.enc.latent;
        let n_actions = self.action.action_count();
        let head = self.head.valid();
        let mut buf = Rollout::new(ne, ns, stack * l);
        let infer_dev = self.infer_dev.clone();
        let forward = |venv: &VecEnv, fast: &mut Option<FastHead>, buf: &mut Rollout| {
            let (mut lat, mut sc, mut masks) = (Vec::new(), Vec::new(), Vec::new());
            venv.observe(&mut lat, &mut sc, &mut masks);
            let valid: Vec<_> = masks.iter().map(|m| m.valid).collect();
            let (logp, values) = if let Some(f) = fast {
                let (mut logits, mut values) = (Vec::new(), Vec::new());
                f.infer(&lat, &sc, &mut logits, &mut values);
                (fast_log_probs(&logits, &valid, n_actions), values)
            } else {
                let lt = Tensor::<3>::from_data(
                    TensorData::new(lat.clone(), [ne, stack, l]),
                    &infer_dev,
                );
                let flat: Vec<f32> = sc.iter().flatten().copied().collect();
                let st = Tensor::<2>::from_data(TensorData::new(flat, [ne, 5]), &infer_dev);
                let (logits, values) = head.forward(lt, st);
                (
                    to_vec(masked_log_probs(logits, &valid, n_actions)),
                    to_vec(values),
                )
            };
            buf.latents.extend_from_slice(&lat);
            buf.scalars.extend_from_slice(&sc);
            buf.masks.extend_from_slice(&valid);
            (logp, values)
        };
        for _ in 0..ns {
            let (logp, values) = forward(&self.venv, &mut self.fast, &mut buf);
            let mut actions = Vec::with_capacity(ne);
            for e in 0..ne {
                let row = &logp[e * n_actions..(e + 1) * n_actions];
                let a = sample(
                    row,
                    &buf.masks[buf.masks.len() - ne + e][..n_actions],
                    &mut self.rng_action,
                );
                actions.push(a);
                buf.logp.push(row[a]);
                buf.values.push(values[e]);
            }
            buf.actions.extend_from_slice(&actions);
            for s in self.venv.step(&actions, &mut self.rng_episode, &self.enc) {
                buf.rewards.push(s.reward * self.spec.ppo.reward_scale);
                buf.dones.push(s.done);
                if let Some(ep) = s.episode {
                    self.episodes += 1;
                    self.recent.push_back(ep);
                    if self.recent.len() > 100 {
                        self.recent.pop_front();
                    }
                }
            }
        }
        // Bootstrap values of the observation after the last step.
        let mut scratch = Rollout::new(ne, 1, stack * l);
        let (_, last_values) = forward(&self.venv, &mut self.fast, &mut scratch);
        self.steps += (ne * ns) as u64;
        (buf, last_values)
    }

    /// One rollout + one PPO update; returns the logged row.
    pub fn step_update(&mut self) -> UpdateRow {
        let t0 = Instant::now();
        let (mut buf, last_values) = self.collect();
        let cfg = self.spec.ppo.clone();
        buf.compute_gae(&last_values, cfg.gamma, cfg.gae_lambda);
        let rollout_s = t0.elapsed().as_secs_f64();
        // SB3: progress_remaining after this rollout's steps, lr decays linearly to 0.
        let progress = 1.0 - (self.steps as f64 / self.spec.total_steps as f64);
        let lr = cfg.lr * progress.max(0.0);
        let t1 = Instant::now();
        let head = std::mem::replace(
            &mut self.head,
            Head::new(&self.spec.arch, 1, &mut Init::new(0, &self.infer_dev)),
        );
        let (head, stats) = if let Some(f) = &mut self.fast {
            let stats = f.update(&buf, &cfg, lr, &mut self.rng_shuffle);
            (f.to_burn(head), stats)
        } else {
            update(
                head,
                &mut self.optim,
                &buf,
                &cfg,
                self.action.action_count(),
                self.spec.arch.stack as usize,
                lr,
                &mut self.rng_shuffle,
                &self.train_dev,
            )
        };
        self.head = head;
        let update_s = t1.elapsed().as_secs_f64();
        self.updates += 1;
        let n = self.recent.len() as f64;
        let mean = |f: &dyn Fn(&EpisodeStat) -> f64| {
            if n == 0.0 {
                f64::NAN
            } else {
                self.recent.iter().map(f).sum::<f64>() / n
            }
        };
        let row = UpdateRow {
            update: self.updates,
            steps: self.steps,
            mean_reward: mean(&|e| e.reward),
            mean_len: mean(&|e| e.len as f64),
            success_rate: mean(&|e| e.success as u8 as f64),
            episodes: self.episodes,
            policy_loss: stats.policy_loss,
            value_loss: stats.value_loss,
            entropy: stats.entropy,
            approx_kl: stats.approx_kl,
            clip_fraction: stats.clip_fraction,
            explained_variance: buf.explained_variance() as f64,
            lr,
            env_steps_per_s: buf.len() as f64 / (rollout_s + update_s),
            rollout_s,
            update_s,
            section_success: (0..self.venv.train_routes())
                .map(|k| {
                    let on: Vec<bool> = self
                        .recent
                        .iter()
                        .filter(|e| e.route == k)
                        .map(|e| e.success)
                        .collect();
                    (!on.is_empty())
                        .then(|| on.iter().filter(|s| **s).count() as f64 / on.len() as f64)
                })
                .collect(),
        };
        self.rows.push(row.clone());
        row
    }

    /// Writes `run.json` and the encoder once, at the start of a run.
    pub fn init_dir(&self, dir: &Path) -> Result<(), TrainError> {
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
        let p = dir.join("run.json");
        let json = serde_json::to_vec_pretty(&self.spec).expect("RunSpec serialises");
        checkpoint::write_atomic(&p, &json).map_err(io_err(&p))?;
        let p = dir.join("encoder.bpk");
        let tmp = dir.join(".encoder.bpk.tmp");
        self.enc
            .encoder
            .clone()
            .save_file(&tmp)
            .map_err(|e| record_err(&tmp, "the encoder", e))?;
        std::fs::rename(&tmp, &p).map_err(io_err(&p))?;
        Ok(())
    }

    /// Writes a checkpoint (atomically) and the CSV.
    pub fn checkpoint(&self, dir: &Path) -> Result<PathBuf, TrainError> {
        let tmp = checkpoint::begin(dir, self.updates)?;
        let p = tmp.join("head.bpk");
        self.head
            .clone()
            .save_file(&p)
            .map_err(|e| record_err(&p, "the policy head", e))?;
        if let Some(f) = &self.fast {
            let p = tmp.join(ADAM_FILE);
            std::fs::write(&p, f.adam.to_bytes()).map_err(io_err(&p))?;
        } else {
            let p = tmp.join("optim.bpk");
            self.optim
                .save(&p)
                .map_err(|e| record_err(&p, "the optimizer state", e))?;
        }
        let state = TrainState {
            version: STATE_VERSION,
            steps: self.steps,
            updates: self.updates,
            rng_episode: self.rng_episode.clone(),
            rng_action: self.rng_action.clone(),
            rng_shuffle: self.rng_shuffle.clone(),
            slots: self.venv.save(),
            recent: self.recent.iter().cloned().collect(),
            episodes: self.episodes,
            rows: self.rows.clone(),
        };
        let p = tmp.join("state.json");
        std::fs::write(&p, serde_json::to_vec(&state).expect("state serialises"))
            .map_err(io_err(&p))?;
        let done = checkpoint::commit(dir, &tmp, self.updates)?;
        let csv = dir.join("train.csv");
        write_csv(&csv, &self.rows).map_err(io_err(&csv))?;
        let sections = dir.join("sections.csv");
        write_sections_csv(&sections, &self.venv.route_names(), &self.rows)
            .map_err(io_err(&sections))?;
        Ok(done)
    }

    /// Continues a run from its newest checkpoint, exactly.
    pub fn resume(dir: &Path, factory: &EnvFactory) -> Result<Trainer, TrainError> {
        let spec: RunSpec = read_json(&dir.join("run.json"), "a run description (run.json)")?;
        let action = spec.action_config()?;
        let ck = checkpoint::latest(dir)?;
        let (train_dev, infer_dev) = (train_device(), infer_device());
        let encoder = load_encoder(&dir.join("encoder.bpk"), &spec.arch, &infer_dev)?;
        let enc = frame_encoder(&encoder, &spec, &infer_dev);
        let p = ck.join("head.bpk");
        let head = Head::new(
            &spec.arch,
            action.action_count(),
            &mut Init::new(0, &train_dev),
        )
        .try_load_file(&p)
        .map_err(|e| record_err(&p, "the policy head", e))?;
        let (optim, fast) = if spec.backend == Backend::Fast {
            let p = ck.join(ADAM_FILE);
            let layout = HeadLayout::new(&spec.arch, action.action_count());
            let bytes = std::fs::read(&p).map_err(io_err(&p))?;
            let adam = Adam::from_bytes(&bytes, layout.len, &p)?;
            let params = layout.flatten(&head);
            (
                optimizer(),
                Some(FastHead::with(layout, params, Some(adam))),
            )
        } else {
            let p = ck.join("optim.bpk");
            let optim = optimizer()
                .load(&p)
                .map_err(|e| record_err(&p, "the optimizer state", e))?;
            (optim, None)
        };
        let p = ck.join("state.json");
        let st: TrainState = read_json(&p, "a training state (state.json)")?;
        if st.version != STATE_VERSION {
            return Err(CheckpointError::Corrupt {
                path: p,
                expected: format!("state version {STATE_VERSION}"),
                found: format!("version {}", st.version),
            }
            .into());
        }
        let mut venv = VecEnv::restore(factory, action, spec.arch.stack as usize, &st.slots)
            .map_err(|detail| TrainError::EnvRestore {
                path: p.clone(),
                detail,
            })?;
        venv.standstill_rule = spec.standstill_throttle;
        Ok(Trainer {
            spec,
            action,
            enc,
            head,
            optim,
            venv,
            rng_episode: st.rng_episode,
            rng_action: st.rng_action,
            rng_shuffle: st.rng_shuffle,
            steps: st.steps,
            updates: st.updates,
            recent: st.recent.into(),
            episodes: st.episodes,
            rows: st.rows,
            train_dev,
            infer_dev,
            fast,
        })
    }
}

/// The fast backend's optimizer state in a checkpoint (burn's is `optim.bpk`).
const ADAM_FILE: &str = "adam.bin";

fn frame_encoder(encoder: &Encoder, spec: &RunSpec, dev: &Device) -> FrameEncoder {
    match spec.backend {
        Backend::Fast => FrameEncoder::fast(encoder, &spec.arch, dev),
        Backend::Burn => FrameEncoder::new(encoder, dev),
    }
}

/// Samples from the masked distribution given its log-probabilities.
fn sample(logp: &[f32], valid: &[bool], rng: &mut ChaCha8Rng) -> usize {
    let u: f64 = rng.gen();
    let mut acc = 0f64;
    let mut last = 0;
    for (i, (lp, ok)) in logp.iter().zip(valid).enumerate() {
        if !ok {
            continue;
        }
        acc += (*lp as f64).exp();
        last = i;
        if u < acc {
            return i;
        }
    }
    last
}

#[cfg(test)]
mod tests;
