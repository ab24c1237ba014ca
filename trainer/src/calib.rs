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

pub use crate::export::float_policy::{push_latent, FloatPolicy};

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
) -> (CalibEpisode, bool) {
    let mut policy = FloatPolicy::new(net, rules);
    let mut obs = env.reset(route, seed);
    let mut ep = CalibEpisode::default();
    for _ in 0..max_steps {
        ep.steps.push((obs.frame.clone(), obs.scalars));
        let d = policy.step(&obs.frame[..], &obs.scalars);
        let s = env.step(d.command.steer(), d.command.throttle());
        if let Some(out) = s.done {
            return (ep, out.success);
        }
        obs = s.obs;
    }
    (ep, false)
}
