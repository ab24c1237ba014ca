//! Deterministic rollouts of a trained policy (the most probable valid action, SPEC §4):
//! the observation sequences export calibrates on and checks float-vs-integer agreement with.
//!
//! The rollouts run the plain-Rust float reference ([`FloatNet`]), not burn: its arithmetic
//! is sequential scalar f32, so the episodes (and the calibrated file) do not depend on SIMD
//! dispatch or thread count.

use crate::envs::DrivingEnv;
use crate::export::float_net::FloatNet;
use crate::export::CalibEpisode;

/// The most probable valid action, by the runtime's own rule (ties to the lowest index).
pub use runtime::actions::argmax_valid;

/// A sliding window of the last `stack` latents; the first latent fills it (SPEC §2).
pub fn push_latent(hist: &mut Vec<Vec<f32>>, z: Vec<f32>, stack: usize) {
    if hist.is_empty() {
        *hist = vec![z; stack];
    } else {
        hist.remove(0);
        hist.push(z);
    }
}

/// How a float policy's choices are masked: the runtime's rules, as the run was trained.
pub use runtime::actions::MaskRules as Rules;

/// Runs one deterministic episode of at most `max_steps` steps on `route` and returns its
/// observations (the first one included) and whether it ended in success.
pub fn run_episode(
    env: &mut dyn DrivingEnv,
    route: usize,
    seed: u64,
    max_steps: usize,
    net: &FloatNet,
    rules: impl Into<Rules>,
    stack: usize,
) -> (CalibEpisode, bool) {
    let rules = rules.into();
    let config = rules.config;
    let mut obs = env.reset(route, seed);
    let mut state = config.initial_state();
    let mut hist: Vec<Vec<f32>> = Vec::new();
    let mut ep = CalibEpisode::default();
    for _ in 0..max_steps {
        ep.steps.push((obs.frame.clone(), obs.scalars));
        push_latent(&mut hist, net.encode(&obs.frame[..]), stack);
        let (logits, _) = net.head(&hist, &obs.scalars);
        let mask = rules.mask(state, &obs.scalars);
        let a = argmax_valid(&logits, mask.as_slice());
        let (d, next) = config.apply(state, a);
        state = next;
        let s = env.step(d.steer(), d.throttle());
        if let Some(out) = s.done {
            return (ep, out.success);
        }
        obs = s.obs;
    }
    (ep, false)
}
