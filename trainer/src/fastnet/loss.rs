//! SB3 MaskablePPO's loss for one sample and its gradient with respect to the head's outputs,
//! in closed form (the reference is the burn graph in `ppo/update.rs`).
//!
//! With `p = softmax(masked logits)`, `H` the entropy, `r = exp(logp_a - old)` and `A` the
//! normalised advantage, over a minibatch of `B`:
//! - policy: `-min(r A, clip(r) A) / B`, so `d/dz_j = g (1[j = a] - p_j)` with `g = -A r / B`
//!   where the unclipped term is the smaller (or the clip is inactive), else 0;
//! - entropy bonus: `-c_ent H / B`, `d/dz_j = c_ent p_j (log p_j + H) / B`;
//! - value: `c_vf (ret - v)^2 / B`, `d/dv = 2 c_vf (v - ret) / B`.
//!
//! Invalid actions get no gradient (burn's `mask_fill` gives them none either).

use crate::ppo::update::MASKED_LOGIT;

/// `logp[j]` for every action; invalid ones get [`MASKED_LOGIT`]'s log-probability, as the
/// burn path's `log_softmax` of the masked logits does.
pub fn masked_log_softmax(z: &[f32], valid: &[bool], logp: &mut [f32]) {
    let masked = |j: usize| if valid[j] { z[j] } else { MASKED_LOGIT };
    let m = (0..z.len()).map(masked).fold(f32::NEG_INFINITY, f32::max);
    let s: f32 = (0..z.len()).map(|j| (masked(j) - m).exp()).sum();
    let ls = s.ln();
    for (j, out) in logp.iter_mut().enumerate().take(z.len()) {
        *out = masked(j) - m - ls;
    }
}

/// What one sample contributes to the update's logged statistics.
#[derive(Clone, Copy, Debug, Default)]
pub struct SampleStats {
    /// `min(r A, clip(r) A)`.
    pub surrogate: f32,
    pub value_sq: f32,
    pub entropy: f32,
    pub log_ratio: f32,
}

/// One sample's targets.
#[derive(Clone, Copy, Debug)]
pub struct Target<'a> {
    pub valid: &'a [bool],
    pub action: usize,
    pub old_logp: f32,
    pub adv: f32,
    pub ret: f32,
}

/// The coefficients of the loss.
#[derive(Clone, Copy, Debug)]
pub struct LossCoefs {
    pub clip: f32,
    pub ent: f32,
    pub vf: f32,
    /// 1 / minibatch size.
    pub inv_b: f32,
}

/// Writes `dz` (one row of logit gradients) and returns `d/dv` and the sample's statistics.
pub fn sample_grad(
    z: &[f32],
    v: f32,
    t: &Target,
    c: &LossCoefs,
    logp: &mut [f32],
    dz: &mut [f32],
) -> (f32, SampleStats) {
    masked_log_softmax(z, t.valid, logp);
    let mut h = 0f32;
    for (j, lp) in logp.iter().enumerate().take(z.len()) {
        if t.valid[j] {
            h -= lp.exp() * lp;
        }
    }
    let log_ratio = logp[t.action] - t.old_logp;
    let r = log_ratio.exp();
    let surr1 = r * t.adv;
    let surr2 = r.clamp(1.0 - c.clip, 1.0 + c.clip) * t.adv;
    let inside = (1.0 - c.clip..=1.0 + c.clip).contains(&r);
    let g = if surr1 <= surr2 || inside {
        -t.adv * r * c.inv_b
    } else {
        0.0
    };
    for (j, d) in dz.iter_mut().enumerate().take(z.len()) {
        *d = if t.valid[j] {
            let p = logp[j].exp();
            let onehot = if j == t.action { 1.0 } else { 0.0 };
            g * (onehot - p) + c.ent * c.inv_b * p * (logp[j] + h)
        } else {
            0.0
        };
    }
    let err = v - t.ret;
    let dv = 2.0 * c.vf * err * c.inv_b;
    (
        dv,
        SampleStats {
            surrogate: surr1.min(surr2),
            value_sq: err * err,
            entropy: h,
            log_ratio,
        },
    )
}
