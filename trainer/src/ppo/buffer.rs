//! The rollout buffer (index `step * n_envs + env`) and GAE, as SB3's RolloutBuffer.

use runtime::actions::MAX_ACTIONS;

pub struct Rollout {
    pub n_envs: usize,
    pub n_steps: usize,
    /// Per step: the `stack` latents oldest first, flattened.
    pub latents: Vec<f32>,
    /// Floats per step in `latents` (stack * latent).
    pub latent_len: usize,
    pub scalars: Vec<[f32; 5]>,
    /// The mask the action was sampled under, re-applied in the update.
    pub masks: Vec<[bool; MAX_ACTIONS]>,
    pub actions: Vec<usize>,
    pub logp: Vec<f32>,
    pub values: Vec<f32>,
    pub rewards: Vec<f32>,
    /// The episode ended with this step (no bootstrap across it).
    pub dones: Vec<bool>,
    pub advantages: Vec<f32>,
    pub returns: Vec<f32>,
}

impl Rollout {
    pub fn new(n_envs: usize, n_steps: usize, latent_len: usize) -> Rollout {
        let n = n_envs * n_steps;
        Rollout {
            n_envs,
            n_steps,
            latents: Vec::with_capacity(n * latent_len),
            latent_len,
            scalars: Vec::with_capacity(n),
            masks: Vec::with_capacity(n),
            actions: Vec::with_capacity(n),
            logp: Vec::with_capacity(n),
            values: Vec::with_capacity(n),
            rewards: Vec::with_capacity(n),
            dones: Vec::with_capacity(n),
            advantages: Vec::new(),
            returns: Vec::new(),
        }
    }

    pub fn len(&self) -> usize {
        self.actions.len()
    }

    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    /// GAE(lambda) with `last_values` bootstrapping the step after the rollout.
    pub fn compute_gae(&mut self, last_values: &[f32], gamma: f32, lambda: f32) {
        let (ne, ns) = (self.n_envs, self.n_steps);
        assert_eq!(self.len(), ne * ns, "rollout incomplete");
        self.advantages = vec![0.0; ne * ns];
        for (e, &last) in last_values.iter().enumerate().take(ne) {
            let mut gae = 0f32;
            for s in (0..ns).rev() {
                let i = s * ne + e;
                let next_value = if s + 1 == ns {
                    last
                } else {
                    self.values[i + ne]
                };
                let non_terminal = if self.dones[i] { 0.0 } else { 1.0 };
                let delta = self.rewards[i] + gamma * next_value * non_terminal - self.values[i];
                gae = delta + gamma * lambda * non_terminal * gae;
                self.advantages[i] = gae;
            }
        }
        self.returns = self
            .advantages
            .iter()
            .zip(&self.values)
            .map(|(a, v)| a + v)
            .collect();
    }

    /// 1 - Var(returns - values) / Var(returns), SB3's explained variance.
    pub fn explained_variance(&self) -> f32 {
        let var = |x: &mut dyn Iterator<Item = f64>| {
            let v: Vec<f64> = x.collect();
            let m = v.iter().sum::<f64>() / v.len() as f64;
            v.iter().map(|a| (a - m) * (a - m)).sum::<f64>() / v.len() as f64
        };
        let vy = var(&mut self.returns.iter().map(|r| *r as f64));
        if vy == 0.0 {
            return f32::NAN;
        }
        let vd = var(&mut self
            .returns
            .iter()
            .zip(&self.values)
            .map(|(r, v)| (*r - *v) as f64));
        (1.0 - vd / vy) as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gae_matches_hand_computation_and_stops_at_done() {
        // One env, three steps, done at step 1: step 2 starts a new episode.
        let mut r = Rollout::new(1, 3, 0);
        r.values = vec![1.0, 2.0, 3.0];
        r.rewards = vec![1.0, 1.0, 1.0];
        r.dones = vec![false, true, false];
        r.actions = vec![0; 3];
        r.compute_gae(&[4.0], 0.5, 0.5);
        // step 2: delta = 1 + 0.5*4 - 3 = 0
        // step 1: delta = 1 - 2 = -1 (terminal), gae = -1
        // step 0: delta = 1 + 0.5*2 - 1 = 1, gae = 1 + 0.25*(-1) = 0.75
        assert_eq!(r.advantages, vec![0.75, -1.0, 0.0]);
        assert_eq!(r.returns, vec![1.75, 1.0, 3.0]);
    }
}
