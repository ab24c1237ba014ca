//! [`FastHead`]: the head's parameters, Adam state and workspaces, with the rollout's forward
//! pass and SB3 MaskablePPO's update (the same mathematics as the burn path in
//! `ppo/update.rs`, which is its reference).
//!
//! Determinism: a minibatch is cut into chunks of [`CHUNK`] samples whatever the thread
//! count; each chunk's gradient is computed on its own and the chunks are summed in order,
//! so a run's weights do not depend on how many threads the pool has or how it schedules.

use super::adam::Adam;
use super::backward::backward;
use super::forward::forward;
use super::layout::HeadLayout;
use super::loss::{masked_log_softmax, sample_grad, LossCoefs, SampleStats, Target};
use super::workspace::Workspace;
use crate::arch::ArchSpec;
use crate::nn::Head;
use crate::ppo::buffer::Rollout;
use crate::ppo::config::PpoConfig;
use crate::ppo::update::UpdateStats;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use runtime::actions::MAX_ACTIONS;
use std::time::Instant;

/// Samples per chunk of a minibatch (the unit of parallel work and of the fixed summation).
pub const CHUNK: usize = 64;

/// Parameters per block of the element-wise passes (gradient sum, norm, Adam) on the pool.
const BLOCK: usize = 16 * 1024;

struct ChunkWork {
    ws: Workspace,
    stats: Vec<SampleStats>,
    /// Seconds of this chunk's last forward and backward pass.
    fwd_s: f64,
    bwd_s: f64,
}

/// Where the update's time went, summed since creation (`reins bench` reports them).
#[derive(Clone, Copy, Debug, Default)]
pub struct FastTimes {
    /// Wall time of the parallel gradient of each minibatch (gather, forward, loss, backward).
    pub grad_wall_s: f64,
    /// Thread time in forward and backward passes, over every chunk.
    pub forward_s: f64,
    pub backward_s: f64,
    /// Summing the chunks' gradients, the norm clip and Adam.
    pub reduce_s: f64,
    pub adam_s: f64,
}

impl ChunkWork {
    fn new(l: &HeadLayout) -> ChunkWork {
        ChunkWork {
            ws: Workspace::new(l, CHUNK),
            stats: vec![SampleStats::default(); CHUNK],
            fwd_s: 0.0,
            bwd_s: 0.0,
        }
    }
}

pub struct FastHead {
    pub layout: HeadLayout,
    pub params: Vec<f32>,
    pub adam: Adam,
    work: Vec<ChunkWork>,
    grad: Vec<f32>,
    adv: Vec<f32>,
    pub times: FastTimes,
}

impl FastHead {
    /// Takes `head`'s weights and a fresh Adam state.
    pub fn from_burn(arch: &ArchSpec, n_actions: usize, head: &Head) -> FastHead {
        let layout = HeadLayout::new(arch, n_actions);
        let params = layout.flatten(head);
        FastHead::with(layout, params, None)
    }

    /// From flat parameters and, when resuming, their Adam state.
    pub fn with(layout: HeadLayout, params: Vec<f32>, adam: Option<Adam>) -> FastHead {
        let n = layout.len;
        FastHead {
            adam: adam.unwrap_or_else(|| Adam::new(n)),
            work: vec![ChunkWork::new(&layout)],
            grad: vec![0.0; n],
            adv: Vec::new(),
            times: FastTimes::default(),
            params,
            layout,
        }
    }

    /// `head` carrying these weights (for checkpoints and export).
    pub fn to_burn(&self, head: Head) -> Head {
        self.layout.unflatten(&self.params, head)
    }

    /// Logits `[b, actions]` and values `[b]` of `b` observations (latents `[b, stack *
    /// latent]`), appended to `logits` and `values`.
    pub fn infer(
        &mut self,
        latents: &[f32],
        scalars: &[[f32; 5]],
        logits: &mut Vec<f32>,
        values: &mut Vec<f32>,
    ) {
        let per = self.layout.obs_len();
        let a = self.layout.n_actions;
        let ws = &mut self.work[0].ws;
        for (lat, sc) in latents.chunks(CHUNK * per).zip(scalars.chunks(CHUNK)) {
            ws.load(lat, sc);
            forward(&self.params, &self.layout, ws);
            logits.extend_from_slice(&ws.logits[..sc.len() * a]);
            values.extend_from_slice(&ws.value[..sc.len()]);
        }
    }

    /// The gradient of the PPO loss over the samples `mb` of `buf` with advantages `adv`
    /// (already normalised), left in `self.grad`; returns the minibatch's statistics.
    pub fn minibatch_grad(
        &mut self,
        buf: &Rollout,
        mb: &[usize],
        adv: &[f32],
        cfg: &PpoConfig,
    ) -> UpdateStats {
        let b = mb.len();
        let (l, per, a) = (&self.layout, self.layout.obs_len(), self.layout.n_actions);
        let n_chunks = b.div_ceil(CHUNK);
        while self.work.len() < n_chunks {
            self.work.push(ChunkWork::new(l));
        }
        let coefs = LossCoefs {
            clip: cfg.clip,
            ent: cfg.ent_coef,
            vf: cfg.vf_coef,
            inv_b: 1.0 / b as f32,
        };
        let params = &self.params;
        let t0 = Instant::now();
        self.work[..n_chunks]
            .par_iter_mut()
            .zip(mb.par_chunks(CHUNK).zip(adv.par_chunks(CHUNK)))
            .for_each(|(cw, (idx, adv))| {
                let ws = &mut cw.ws;
                ws.b = idx.len();
                for (r, &i) in idx.iter().enumerate() {
                    ws.x[0][r * per..(r + 1) * per]
                        .copy_from_slice(&buf.latents[i * per..(i + 1) * per]);
                    ws.s[r * 5..r * 5 + 5].copy_from_slice(&buf.scalars[i]);
                }
                let tf = Instant::now();
                forward(params, l, ws);
                cw.fwd_s = tf.elapsed().as_secs_f64();
                let mut logp = [0f32; MAX_ACTIONS];
                for (r, &i) in idx.iter().enumerate() {
                    let t = Target {
                        valid: &buf.masks[i][..a],
                        action: buf.actions[i],
                        old_logp: buf.logp[i],
                        adv: adv[r],
                        ret: buf.returns[i],
                    };
                    let (dv, st) = sample_grad(
                        &ws.logits[r * a..(r + 1) * a],
                        ws.value[r],
                        &t,
                        &coefs,
                        &mut logp[..a],
                        &mut ws.dlogits[r * a..(r + 1) * a],
                    );
                    ws.dvalue[r] = dv;
                    cw.stats[r] = st;
                }
                let tb = Instant::now();
                backward(params, l, ws);
                cw.bwd_s = tb.elapsed().as_secs_f64();
            });
        let t1 = Instant::now();
        self.times.grad_wall_s += (t1 - t0).as_secs_f64();
        for cw in &self.work[..n_chunks] {
            self.times.forward_s += cw.fwd_s;
            self.times.backward_s += cw.bwd_s;
        }
        // Each element sums the chunks in chunk order, however the elements are split.
        let work = &self.work[..n_chunks];
        self.grad
            .par_chunks_mut(BLOCK)
            .enumerate()
            .for_each(|(k, g)| {
                let at = k * BLOCK;
                g.copy_from_slice(&work[0].ws.grad[at..at + g.len()]);
                for cw in &work[1..] {
                    g.iter_mut()
                        .zip(&cw.ws.grad[at..])
                        .for_each(|(a, v)| *a += v);
                }
            });
        self.times.reduce_s += t1.elapsed().as_secs_f64();
        let mut s = UpdateStats::default();
        let mut clipped = 0usize;
        for (cw, idx) in self.work.iter().zip(mb.chunks(CHUNK)) {
            for st in &cw.stats[..idx.len()] {
                s.policy_loss -= st.surrogate as f64;
                s.value_loss += st.value_sq as f64;
                s.entropy += st.entropy as f64;
                let r = st.log_ratio as f64;
                s.approx_kl += (r.exp() - 1.0) - r;
                clipped += ((r.exp() - 1.0).abs() > cfg.clip as f64) as usize;
            }
        }
        let bf = b as f64;
        s.policy_loss /= bf;
        s.value_loss /= bf;
        s.entropy /= bf;
        s.approx_kl /= bf;
        s.clip_fraction = clipped as f64 / bf;
        s
    }

    /// The parameter gradient of the last [`minibatch_grad`](Self::minibatch_grad).
    pub fn grad(&self) -> &[f32] {
        &self.grad
    }

    /// torch's `clip_grad_norm_` factor for `self.grad` (1 when the norm is within bounds).
    /// The squares are summed per fixed block, then the blocks in order: the same sum on any
    /// number of threads.
    fn clip_coef(&self, max_norm: f32) -> f32 {
        let blocks: Vec<f64> = self
            .grad
            .par_chunks(BLOCK)
            .map(|g| g.iter().map(|v| (*v as f64) * (*v as f64)).sum::<f64>())
            .collect();
        let norm = blocks.iter().sum::<f64>().sqrt() as f32;
        let coef = max_norm / (norm + 1e-6);
        coef.min(1.0)
    }

    /// One minibatch step: advantage normalisation, the gradient, the norm clip and Adam.
    pub fn train_minibatch(
        &mut self,
        buf: &Rollout,
        mb: &[usize],
        cfg: &PpoConfig,
        lr: f64,
    ) -> UpdateStats {
        let mut adv = std::mem::take(&mut self.adv);
        normalised_advantages(buf, mb, &mut adv);
        let s = self.minibatch_grad(buf, mb, &adv, cfg);
        self.adv = adv;
        let t = Instant::now();
        let coef = self.clip_coef(cfg.max_grad_norm);
        self.adam
            .step_scaled(&mut self.params, &self.grad, coef, lr as f32);
        self.times.adam_s += t.elapsed().as_secs_f64();
        s
    }

    /// One PPO update over `buf`: `epochs` shuffled passes of minibatches, each a gradient,
    /// a global-norm clip and an Adam step. Draws the shuffles from `rng` as the burn path does.
    pub fn update(
        &mut self,
        buf: &Rollout,
        cfg: &PpoConfig,
        lr: f64,
        rng: &mut ChaCha8Rng,
    ) -> UpdateStats {
        let n = buf.len();
        let mut total = UpdateStats::default();
        let mut count = 0usize;
        let mut order: Vec<usize> = (0..n).collect();
        for _ in 0..cfg.epochs {
            order.shuffle(rng);
            for mb in order.chunks(cfg.minibatch) {
                total.add(&self.train_minibatch(buf, mb, cfg, lr));
                count += 1;
            }
        }
        total.mean_of(count)
    }
}

/// Per-minibatch advantage normalisation, as `ppo/update.rs` (torch's unbiased std, eps 1e-8).
pub fn normalised_advantages(buf: &Rollout, mb: &[usize], out: &mut Vec<f32>) {
    out.clear();
    out.extend(mb.iter().map(|&i| buf.advantages[i]));
    let b = mb.len();
    if b > 1 {
        let m = out.iter().map(|a| *a as f64).sum::<f64>() / b as f64;
        let var = out.iter().map(|a| (*a as f64 - m).powi(2)).sum::<f64>() / (b - 1) as f64;
        let sd = var.sqrt();
        out.iter_mut()
            .for_each(|a| *a = ((*a as f64 - m) / (sd + 1e-8)) as f32);
    }
}

/// Masked log-probabilities of each row of `logits` (`[b, a]`), for sampling in the rollout.
pub fn masked_log_probs(logits: &[f32], valid: &[[bool; MAX_ACTIONS]], a: usize) -> Vec<f32> {
    let mut out = vec![0.0; logits.len()];
    for ((z, m), o) in logits.chunks(a).zip(valid).zip(out.chunks_mut(a)) {
        masked_log_softmax(z, &m[..a], o);
    }
    out
}
