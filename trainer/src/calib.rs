//! Deterministic rollouts of a trained policy (the most probable valid action, SPEC §4):
//! the observation sequences export calibrates on and checks float-vs-int8 agreement with.

use crate::envs::DrivingEnv;
use crate::export::CalibEpisode;
use crate::nn::{frames_to_tensor, to_vec, Encoder, Head};
use crate::ppo::update::masked_log_probs;
use burn::prelude::*;
use runtime::actions::ActionConfig;

/// The most probable valid action; ties go to the lowest index (the runtime's rule).
pub fn argmax_valid(logits: &[f32], valid: &[bool]) -> usize {
    let mut best = None;
    for (i, (l, ok)) in logits.iter().zip(valid).enumerate() {
        if *ok && best.is_none_or(|(_, b)| *l > b) {
            best = Some((i, *l));
        }
    }
    best.map(|b| b.0).unwrap_or(0)
}

/// Runs one deterministic episode of at most `max_steps` steps on `route` and returns its
/// observations (the first one included) and whether it ended in success.
#[allow(clippy::too_many_arguments)]
pub fn run_episode(
    env: &mut dyn DrivingEnv,
    route: usize,
    seed: u64,
    max_steps: usize,
    encoder: &Encoder,
    head: &Head,
    config: ActionConfig,
    stack: usize,
    device: &Device,
) -> (CalibEpisode, bool) {
    let encoder = encoder.valid();
    let head = head.valid();
    let mut obs = env.reset(route, seed);
    let mut state = config.initial_state();
    let mut hist: Vec<Vec<f32>> = Vec::new();
    let mut ep = CalibEpisode::default();
    let n = config.action_count();
    for _ in 0..max_steps {
        ep.steps.push((obs.frame.clone(), obs.scalars));
        let z = to_vec(encoder.forward(frames_to_tensor(
            &[obs.frame.as_slice()],
            [64, 64, 3],
            device,
        )));
        if hist.is_empty() {
            hist = vec![z; stack];
        } else {
            hist.remove(0);
            hist.push(z);
        }
        let l = hist[0].len();
        let lt = Tensor::<3>::from_data(TensorData::new(hist.concat(), [1, stack, l]), device);
        let st = Tensor::<2>::from_data(TensorData::new(obs.scalars.to_vec(), [1, 5]), device);
        let (logits, _) = head.forward(lt, st);
        let mask = config.mask(state);
        let lp = to_vec(masked_log_probs(logits, &[mask.valid], n));
        let a = argmax_valid(&lp, mask.as_slice());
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
