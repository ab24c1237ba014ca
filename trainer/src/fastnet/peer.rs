//! `reins bench --peer`: the figures `../shared/peers/torch_head.py` measures in PyTorch, on
//! the same `paper` network through the fast path, timed the same way (median of repeated
//! runs after warm-up), so `scripts/peer-torch.sh` can put them side by side.

use super::update::FastHead;
use super::FastEncoder;
use crate::arch::ArchSpec;
use crate::export::float_net::FloatNet;
use crate::nn::init::Init;
use crate::nn::{infer_device, Head};
use crate::ppo::buffer::Rollout;
use crate::ppo::PpoConfig;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use runtime::actions::MAX_ACTIONS;
use std::time::Instant;

/// The peer's action count (torch_head.py's `Head(actions=10)`).
const PEER_ACTIONS: usize = 10;

/// `n` random samples for `fast`'s network with random masks (at least one valid action),
/// valid actions, old log-probabilities near the head's own (so some ratios clip), and spread
/// advantages and returns.
pub fn random_rollout(fast: &mut FastHead, n: usize, seed: u64) -> Rollout {
    let l = fast.layout.clone();
    let a = l.n_actions;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut r = Rollout::new(n, 1, l.obs_len());
    for _ in 0..n {
        r.latents
            .extend((0..l.obs_len()).map(|_| rng.gen_range(0.0f32..1.0)));
        r.scalars
            .push(std::array::from_fn(|_| rng.gen_range(-1.0f32..1.0)));
        let mut m = [false; MAX_ACTIONS];
        for v in m.iter_mut().take(a) {
            *v = rng.gen_bool(0.6);
        }
        m[rng.gen_range(0..a)] = true;
        r.masks.push(m);
        let valid: Vec<usize> = (0..a).filter(|&j| m[j]).collect();
        r.actions.push(valid[rng.gen_range(0..valid.len())]);
    }
    let (mut logits, mut values) = (Vec::new(), Vec::new());
    fast.infer(&r.latents, &r.scalars, &mut logits, &mut values);
    let logp = super::update::masked_log_probs(&logits, &r.masks, a);
    for i in 0..n {
        r.logp
            .push(logp[i * a + r.actions[i]] + rng.gen_range(-0.4f32..0.4));
        r.values.push(values[i]);
        r.advantages.push(rng.gen_range(-2.0f32..3.0));
        r.returns.push(values[i] + rng.gen_range(-1.0f32..1.0));
        r.rewards.push(0.0);
        r.dones.push(false);
    }
    r
}

/// Median milliseconds of `reps` runs of `f` after `warm` runs.
fn median_ms(mut f: impl FnMut(), reps: usize, warm: usize) -> f64 {
    for _ in 0..warm {
        f();
    }
    let mut ts: Vec<f64> = (0..reps)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    ts.sort_by(f64::total_cmp);
    ts[ts.len() / 2]
}

/// `peer_head_minibatch256_ms`, `peer_encoder_fwd_b{1,8,64}_ms`, `peer_policy_step_b1_ms`
/// on the current rayon pool.
pub fn peer_figures() -> Vec<(String, f64)> {
    let arch = ArchSpec::paper();
    let head = Head::new(&arch, PEER_ACTIONS, &mut Init::new(1, &infer_device()));
    let mut fast = FastHead::from_burn(&arch, PEER_ACTIONS, &head);
    let buf = random_rollout(&mut fast, 256, 2);
    let mb: Vec<usize> = (0..256).collect();
    let cfg = PpoConfig::paper();
    let mut out = vec![(
        "peer_head_minibatch256_ms".to_string(),
        median_ms(
            || {
                fast.train_minibatch(&buf, &mb, &cfg, 3e-4);
            },
            30,
            3,
        ),
    )];
    let enc = FastEncoder::new(FloatNet::random(&arch, 3));
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let frames: Vec<Vec<u8>> = (0..64)
        .map(|_| (0..64 * 64 * 3).map(|_| rng.gen()).collect())
        .collect();
    for b in [1usize, 8, 64] {
        let refs: Vec<&[u8]> = frames[..b].iter().map(|f| f.as_slice()).collect();
        out.push((
            format!("peer_encoder_fwd_b{b}_ms"),
            median_ms(
                || {
                    enc.encode(&refs);
                },
                20,
                3,
            ),
        ));
    }
    // One policy step in float: encode a frame, stack it four times, run the head.
    let sc = [[0.3f32; 5]];
    out.push((
        "peer_policy_step_b1_ms".to_string(),
        median_ms(
            || {
                let z = enc.encode_one(&frames[0]);
                let lat: Vec<f32> = (0..arch.stack).flat_map(|_| z.iter().copied()).collect();
                let (mut l, mut v) = (Vec::new(), Vec::new());
                fast.infer(&lat, &sc, &mut l, &mut v);
            },
            50,
            3,
        ),
    ));
    out
}
