//! One PPO update over a collected rollout, SB3 MaskablePPO's `train()`: shuffled minibatches
//! for `epochs` passes; masked log-prob and entropy; per-minibatch advantage normalisation;
//! clipped surrogate; unclipped value MSE; entropy bonus; global gradient-norm clipping; Adam.

use super::buffer::Rollout;
use super::config::PpoConfig;
use crate::nn::{to_vec, Head};
use burn::module::{ModuleVisitor, Param};
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use burn::tensor::activation::{log_softmax, softmax};
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use runtime::actions::MAX_ACTIONS;

/// The masked-logit value (SB3's); -inf would make the entropy NaN.
pub const MASKED_LOGIT: f32 = -1e8;

/// Means over every minibatch of the update (SB3 logs the same).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct UpdateStats {
    pub policy_loss: f64,
    pub value_loss: f64,
    pub entropy: f64,
    pub approx_kl: f64,
    pub clip_fraction: f64,
}

impl UpdateStats {
    /// Adds one minibatch's figures (both backends sum in minibatch order, then divide).
    pub fn add(&mut self, s: &UpdateStats) {
        self.policy_loss += s.policy_loss;
        self.value_loss += s.value_loss;
        self.entropy += s.entropy;
        self.approx_kl += s.approx_kl;
        self.clip_fraction += s.clip_fraction;
    }

    /// The sums divided by the number of minibatches (at least 1).
    pub fn mean_of(mut self, count: usize) -> UpdateStats {
        let c = count.max(1) as f64;
        self.policy_loss /= c;
        self.value_loss /= c;
        self.entropy /= c;
        self.approx_kl /= c;
        self.clip_fraction /= c;
        self
    }
}

/// Logits with the invalid actions replaced by [`MASKED_LOGIT`], `[B, A]`.
pub fn masked_logits(
    logits: Tensor<2>,
    valid: &[[bool; MAX_ACTIONS]],
    n_actions: usize,
) -> Tensor<2> {
    let device = logits.device();
    let invalid: Vec<bool> = valid
        .iter()
        .flat_map(|m| m[..n_actions].iter().map(|v| !v))
        .collect();
    let invalid =
        Tensor::<2, Bool>::from_data(TensorData::new(invalid, [valid.len(), n_actions]), &device);
    logits.mask_fill(invalid, MASKED_LOGIT)
}

/// Masked log-probabilities of every action, `[B, A]`.
pub fn masked_log_probs(
    logits: Tensor<2>,
    valid: &[[bool; MAX_ACTIONS]],
    n_actions: usize,
) -> Tensor<2> {
    log_softmax(masked_logits(logits, valid, n_actions), 1)
}

struct GradNorm<'a> {
    grads: &'a GradientsParams,
    sumsq: f64,
}

impl ModuleVisitor for GradNorm<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = self.grads.get::<D>(param.id) {
            // On the CPU in f64, sequentially: burn's parallel full-tensor sum could reorder
            // additions between runs.
            self.sumsq += to_vec(g)
                .iter()
                .map(|v| (*v as f64) * (*v as f64))
                .sum::<f64>();
        }
    }
}

struct GradScale<'a> {
    grads: &'a mut GradientsParams,
    coef: f32,
}

impl ModuleVisitor for GradScale<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = self.grads.remove::<D>(param.id) {
            self.grads.register(param.id, g.mul_scalar(self.coef));
        }
    }
}

/// torch's `clip_grad_norm_` over all parameters: returns the norm before clipping.
pub fn clip_global_norm(head: &Head, grads: &mut GradientsParams, max_norm: f32) -> f32 {
    let mut n = GradNorm { grads, sumsq: 0.0 };
    head.visit(&mut n);
    let norm = n.sumsq.sqrt() as f32;
    let coef = max_norm / (norm + 1e-6);
    if coef < 1.0 {
        head.visit(&mut GradScale { grads, coef });
    }
    norm
}

fn gather<T: Copy>(v: &[T], idx: &[usize]) -> Vec<T> {
    idx.iter().map(|&i| v[i]).collect()
}

/// The burn graph of the PPO loss on the minibatch `mb` of `buf` (advantages `adv`, already
/// normalised): the total loss to differentiate and its three parts and log-ratios, detached.
#[allow(clippy::too_many_arguments)]
pub fn minibatch_loss(
    head: &Head,
    buf: &Rollout,
    mb: &[usize],
    adv: &[f32],
    cfg: &PpoConfig,
    n_actions: usize,
    stack: usize,
    device: &Device,
) -> (Tensor<1>, UpdateStats, Vec<f32>) {
    let b = mb.len();
    let per = buf.latent_len; // the whole stack of one step
    let l = per / stack;
    let mut lat = Vec::with_capacity(b * per);
    for &i in mb {
        lat.extend_from_slice(&buf.latents[i * per..(i + 1) * per]);
    }
    let lat = Tensor::<3>::from_data(TensorData::new(lat, [b, stack, l]), device);
    let sc: Vec<f32> = mb.iter().flat_map(|&i| buf.scalars[i]).collect();
    let sc = Tensor::<2>::from_data(TensorData::new(sc, [b, 5]), device);
    let masks = gather(&buf.masks, mb);
    let acts: Vec<i64> = mb.iter().map(|&i| buf.actions[i] as i64).collect();
    let acts = Tensor::<2, Int>::from_data(TensorData::new(acts, [b, 1]), device);
    let old_logp = gather(&buf.logp, mb);
    let ret = gather(&buf.returns, mb);

    let (logits, values) = head.forward(lat, sc);
    // No tensor of the graph feeds more than two others: burn sums a node's incoming
    // gradients in an order that can vary between runs, and only a sum of two is
    // order-independent in floating point (resume must be bit-identical).
    let masked = masked_logits(logits, &masks, n_actions);
    let probs = softmax(masked.clone(), 1);
    let logp_all = log_softmax(masked, 1);
    let logp = logp_all.clone().gather(1, acts).reshape([b]);
    // Masked entries have p == 0 exactly, so they add 0 * (-1e8) = 0.
    let entropy = (probs * logp_all).sum_dim(1).reshape([b]).neg();
    let old = Tensor::<1>::from_data(TensorData::new(old_logp, [b]), device);
    let log_ratio = logp.clone() - old;
    let ratio = log_ratio.clone().exp();
    let adv_t = Tensor::<1>::from_data(TensorData::new(adv.to_vec(), [b]), device);
    let surr1 = ratio.clone() * adv_t.clone();
    let surr2 = ratio.clone().clamp(1.0 - cfg.clip, 1.0 + cfg.clip) * adv_t;
    let policy_loss = surr1.min_pair(surr2).mean().neg();
    let ret_t = Tensor::<1>::from_data(TensorData::new(ret, [b]), device);
    let value_loss = (ret_t - values).square().mean();
    let entropy_mean = entropy.mean();
    let loss = policy_loss.clone() + value_loss.clone().mul_scalar(cfg.vf_coef)
        - entropy_mean.clone().mul_scalar(cfg.ent_coef);
    let parts = UpdateStats {
        policy_loss: to_vec(policy_loss.detach())[0] as f64,
        value_loss: to_vec(value_loss.detach())[0] as f64,
        entropy: to_vec(entropy_mean.detach())[0] as f64,
        ..UpdateStats::default()
    };
    (loss, parts, to_vec(log_ratio.detach()))
}

/// Runs the update, returning the trained head and the stats.
#[allow(clippy::too_many_arguments)]
pub fn update(
    mut head: Head,
    optim: &mut ModuleOptimizer,
    buf: &Rollout,
    cfg: &PpoConfig,
    n_actions: usize,
    stack: usize,
    lr: f64,
    rng: &mut ChaCha8Rng,
    device: &Device,
) -> (Head, UpdateStats) {
    let n = buf.len();
    let mut stats = UpdateStats::default();
    let mut count = 0usize;
    let mut order: Vec<usize> = (0..n).collect();
    let mut adv = Vec::new();
    for _ in 0..cfg.epochs {
        order.shuffle(rng);
        for mb in order.chunks(cfg.minibatch) {
            let b = mb.len();
            crate::fastnet::update::normalised_advantages(buf, mb, &mut adv);
            let (loss, parts, lr_v) =
                minibatch_loss(&head, buf, mb, &adv, cfg, n_actions, stack, device);
            let kl: f64 = lr_v
                .iter()
                .map(|r| ((*r as f64).exp() - 1.0) - *r as f64)
                .sum::<f64>()
                / b as f64;
            let clipped = lr_v
                .iter()
                .filter(|r| ((**r as f64).exp() - 1.0).abs() > cfg.clip as f64)
                .count();
            stats.add(&UpdateStats {
                approx_kl: kl,
                clip_fraction: clipped as f64 / b as f64,
                ..parts
            });
            count += 1;

            let mut grads = GradientsParams::from_grads(loss.backward(), &head);
            clip_global_norm(&head, &mut grads, cfg.max_grad_norm);
            head = optim.step(lr, head, grads);
        }
    }
    (head, stats.mean_of(count))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::infer_device;

    #[test]
    fn masked_actions_get_exactly_zero_probability_and_a_finite_entropy() {
        let dev = infer_device();
        let logits =
            Tensor::<2>::from_data(TensorData::new(vec![3.0f32, 1.0, -2.0, 0.5], [1, 4]), &dev);
        let mut valid = [false; MAX_ACTIONS];
        valid[1] = true;
        valid[2] = true;
        let lp = to_vec(masked_log_probs(logits, &[valid], 4));
        let p: Vec<f32> = lp.iter().map(|l| l.exp()).collect();
        assert_eq!(p[0], 0.0);
        assert_eq!(p[3], 0.0);
        assert!((p[1] + p[2] - 1.0).abs() < 1e-6, "{p:?}");
        // softmax over the valid pair only: e^1 / (e^1 + e^-2)
        assert!((p[1] - 1.0 / (1.0 + (-3.0f32).exp())).abs() < 1e-6);
        let h: f32 = -lp.iter().zip(&p).map(|(l, p)| l * p).sum::<f32>();
        assert!(h.is_finite() && h > 0.0, "entropy {h}");
    }
}
