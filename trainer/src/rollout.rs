//! Parallel environments with a per-frame latent cache: each frame is encoded once (the
//! encoder is frozen), each environment keeps its last `stack` latents, and a new episode
//! starts with its first frame's latent repeated `stack` times (as the runtime does).
//!
//! Environments step in parallel on the rayon pool; everything random (routes, episode seeds)
//! is drawn sequentially in environment order, so results do not depend on scheduling.

use crate::arch::ArchSpec;
use crate::envs::{DrivingEnv, EnvFactory, Obs, Outcome};
use crate::export::float_policy::push_latent;
use crate::fastnet::FastEncoder;
use crate::nn::init::Init;
use crate::nn::{frames_to_tensor, to_float_net, to_vec, Encoder, Head};
use burn::prelude::*;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use runtime::actions::{ActionConfig, Mask, MaskRules, SteerState};
use serde::{Deserialize, Serialize};

/// The frozen encoder on the inference device, and optionally its fast forward pass (the
/// same function on folded batch norm, several times quicker than burn's per-op kernels).
pub struct FrameEncoder {
    pub encoder: Encoder,
    pub device: Device,
    pub latent: usize,
    fast: Option<FastEncoder>,
}

impl FrameEncoder {
    /// burn's forward pass (the reference).
    pub fn new(encoder: &Encoder, device: &Device) -> FrameEncoder {
        let encoder = encoder.valid().to_device(device);
        let [_, latent] = encoder.latent.weight.dims();
        FrameEncoder {
            encoder,
            device: device.clone(),
            latent,
            fast: None,
        }
    }

    /// The fast forward pass on `arch`'s folded weights.
    pub fn fast(encoder: &Encoder, arch: &ArchSpec, device: &Device) -> FrameEncoder {
        let mut e = FrameEncoder::new(encoder, device);
        // The head is not used: `to_float_net` converts a whole policy, the encoder is enough.
        let head = Head::new(arch, 1, &mut Init::new(0, device));
        e.fast = Some(FastEncoder::new(to_float_net(arch, &e.encoder, &head)));
        e
    }

    /// Encodes frames (burn: in batches of at most 64); one latent per frame.
    pub fn encode(&self, frames: &[&[u8]]) -> Vec<Vec<f32>> {
        if let Some(f) = &self.fast {
            return f.encode(frames);
        }
        let mut out = Vec::with_capacity(frames.len());
        for chunk in frames.chunks(64) {
            let z = to_vec(self.encoder.forward(frames_to_tensor(
                chunk,
                [64, 64, 3],
                &self.device,
            )));
            out.extend(z.chunks(self.latent).map(|c| c.to_vec()));
        }
        out
    }
}

struct Slot {
    env: Box<dyn DrivingEnv>,
    stack: Vec<Vec<f32>>,
    scalars: [f32; 5],
    steer: SteerState,
    ep_reward: f64,
    ep_len: u64,
    route: usize,
}

/// What a slot needs to continue exactly after a restore.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SlotState {
    pub env: serde_json::Value,
    pub stack: Vec<Vec<f32>>,
    pub scalars: [f32; 5],
    pub steer_tenths: i8,
    pub ep_reward: f64,
    pub ep_len: u64,
    pub route: usize,
}

/// A finished episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeStat {
    pub reward: f64,
    pub len: u64,
    pub success: bool,
    pub route: usize,
    pub reason: String,
}

/// The result of one parallel step for one environment.
pub struct SlotStep {
    pub reward: f32,
    pub done: bool,
    pub episode: Option<EpisodeStat>,
}

pub struct VecEnv {
    slots: Vec<Slot>,
    pub config: ActionConfig,
    /// Masks follow the standstill rule (`ActionConfig::mask_in`); off after `new`.
    pub standstill_rule: bool,
    stack: usize,
    /// Wall seconds spent stepping environments (simulator + BEV + reward) and encoding
    /// their frames, since creation: the rollout's phases for `reins bench`.
    pub env_s: f64,
    pub encode_s: f64,
}

impl VecEnv {
    /// Makes `n` environments and starts an episode in each.
    pub fn new(
        factory: &EnvFactory,
        n: usize,
        config: ActionConfig,
        stack: usize,
        rng: &mut ChaCha8Rng,
        enc: &FrameEncoder,
    ) -> VecEnv {
        let mut slots: Vec<Slot> = (0..n)
            .map(|i| Slot {
                env: factory(i),
                stack: Vec::new(),
                scalars: [0.0; 5],
                steer: config.initial_state(),
                ep_reward: 0.0,
                ep_len: 0,
                route: 0,
            })
            .collect();
        let obs: Vec<Obs> = slots
            .iter_mut()
            .map(|s| start_episode(s, config, rng))
            .collect();
        let frames: Vec<&[u8]> = obs.iter().map(|o| o.frame.as_slice()).collect();
        for ((s, z), o) in slots.iter_mut().zip(enc.encode(&frames)).zip(&obs) {
            s.stack.clear();
            push_latent(&mut s.stack, z, stack);
            s.scalars = o.scalars;
        }
        VecEnv {
            slots,
            config,
            standstill_rule: false,
            stack,
            env_s: 0.0,
            encode_s: 0.0,
        }
    }

    pub fn len(&self) -> usize {
        self.slots.len()
    }

    /// How many training routes an episode is drawn from (every slot has the same).
    pub fn train_routes(&self) -> usize {
        self.slots.first().map_or(0, |s| s.env.train_routes())
    }

    /// The training routes' names, in the order of [`EpisodeStat::route`].
    pub fn route_names(&self) -> Vec<String> {
        self.slots.first().map_or_else(Vec::new, |s| {
            (0..s.env.train_routes())
                .map(|k| s.env.route_name(k))
                .collect()
        })
    }

    pub fn is_empty(&self) -> bool {
        self.slots.is_empty()
    }

    /// Appends every environment's stacked latents (oldest first) to `latents`, its scalars and
    /// its mask.
    pub fn observe(
        &self,
        latents: &mut Vec<f32>,
        scalars: &mut Vec<[f32; 5]>,
        masks: &mut Vec<Mask>,
    ) {
        for s in &self.slots {
            for z in &s.stack {
                latents.extend_from_slice(z);
            }
            scalars.push(s.scalars);
            let rules = MaskRules {
                config: self.config,
                standstill: self.standstill_rule,
            };
            masks.push(rules.mask(s.steer, &s.scalars));
        }
    }

    /// Applies one action per environment, in parallel; finished episodes restart at once
    /// (route and seed from `rng`, in environment order); new frames are encoded in one batch.
    pub fn step(
        &mut self,
        actions: &[usize],
        rng: &mut ChaCha8Rng,
        enc: &FrameEncoder,
    ) -> Vec<SlotStep> {
        let config = self.config;
        let t0 = std::time::Instant::now();
        let results: Vec<(Obs, f32, Option<Outcome>)> = self
            .slots
            .par_iter_mut()
            .zip(actions.par_iter())
            .map(|(s, &a)| {
                let (d, next) = config.apply(s.steer, a);
                s.steer = next;
                let out = s.env.step(d.steer(), d.throttle());
                s.ep_reward += out.reward as f64;
                s.ep_len += 1;
                (out.obs, out.reward, out.done)
            })
            .collect();
        let mut steps = Vec::with_capacity(results.len());
        let mut obs = Vec::with_capacity(results.len());
        let mut restarted = Vec::with_capacity(results.len());
        for (s, (o, reward, done)) in self.slots.iter_mut().zip(results) {
            let episode = done.map(|out| EpisodeStat {
                reward: s.ep_reward,
                len: s.ep_len,
                success: out.success,
                route: s.route,
                reason: out.reason,
            });
            let o = if episode.is_some() {
                start_episode(s, config, rng)
            } else {
                o
            };
            restarted.push(episode.is_some());
            steps.push(SlotStep {
                reward,
                done: episode.is_some(),
                episode,
            });
            obs.push(o);
        }
        let t1 = std::time::Instant::now();
        self.env_s += (t1 - t0).as_secs_f64();
        let frames: Vec<&[u8]> = obs.iter().map(|o| o.frame.as_slice()).collect();
        let latents = enc.encode(&frames);
        self.encode_s += t1.elapsed().as_secs_f64();
        for (((s, z), o), fresh) in self.slots.iter_mut().zip(latents).zip(&obs).zip(restarted) {
            if fresh {
                s.stack.clear();
            }
            push_latent(&mut s.stack, z, self.stack);
            s.scalars = o.scalars;
        }
        steps
    }

    pub fn save(&self) -> Vec<SlotState> {
        self.slots
            .iter()
            .map(|s| SlotState {
                env: s.env.save_state(),
                stack: s.stack.clone(),
                scalars: s.scalars,
                steer_tenths: s.steer.steer_tenths,
                ep_reward: s.ep_reward,
                ep_len: s.ep_len,
                route: s.route,
            })
            .collect()
    }

    /// Makes the environments and restores them from `states` (no episode is started).
    pub fn restore(
        factory: &EnvFactory,
        config: ActionConfig,
        stack: usize,
        states: &[SlotState],
    ) -> Result<VecEnv, String> {
        let mut slots = Vec::with_capacity(states.len());
        for (i, st) in states.iter().enumerate() {
            let mut env = factory(i);
            env.restore(&st.env)
                .map_err(|e| format!("environment {i}: {e}"))?;
            if st.stack.len() != stack {
                return Err(format!(
                    "environment {i}: {} latents in the stack, expected {stack}",
                    st.stack.len()
                ));
            }
            slots.push(Slot {
                env,
                stack: st.stack.clone(),
                scalars: st.scalars,
                steer: SteerState {
                    steer_tenths: st.steer_tenths,
                },
                ep_reward: st.ep_reward,
                ep_len: st.ep_len,
                route: st.route,
            });
        }
        Ok(VecEnv {
            slots,
            config,
            standstill_rule: false,
            stack,
            env_s: 0.0,
            encode_s: 0.0,
        })
    }
}

fn start_episode(s: &mut Slot, config: ActionConfig, rng: &mut ChaCha8Rng) -> Obs {
    // SPEC §7: each training episode samples one of the training sections.
    s.route = rng.gen_range(0..s.env.train_routes());
    let seed: u64 = rng.gen();
    s.steer = config.initial_state();
    s.ep_reward = 0.0;
    s.ep_len = 0;
    s.env.reset(s.route, seed)
}
