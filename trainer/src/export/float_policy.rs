//! [`FloatPolicy`]: the float reference network driven as `runtime::Policy` drives the integer
//! one (frame stack, steering state, masked argmax), so every float-side episode loop
//! (calibration rollouts, the export's agreement check, the sensitivity studies) steps the
//! same way the deployed policy does.

use runtime::actions::{argmax_valid, Decoded, Mask, MaskRules, SteerState};

use super::float_net::{FloatNet, Probe};

/// A sliding window of the last `stack` latents, oldest first; the first latent of an
/// episode fills it (SPEC §2: the first frame repeated, as gymnasium's `FrameStack` does).
pub fn push_latent(hist: &mut Vec<Vec<f32>>, z: Vec<f32>, stack: usize) {
    if hist.is_empty() {
        *hist = vec![z; stack];
    } else {
        hist.remove(0);
        hist.push(z);
    }
}

/// What one float step chose.
#[derive(Clone, Debug, PartialEq)]
pub struct FloatDecision {
    /// The most probable valid action (ties to the lowest index, the runtime's rule).
    pub action: usize,
    /// The valid actions this step (from the steering state before it).
    pub mask: Mask,
    pub logits: Vec<f32>,
    pub value: f32,
    /// The command the action decodes to (steer, throttle).
    pub command: Decoded,
}

/// The float network with its episode state.
pub struct FloatPolicy<'n> {
    net: &'n FloatNet,
    rules: MaskRules,
    hist: Vec<Vec<f32>>,
    state: SteerState,
}

impl<'n> FloatPolicy<'n> {
    /// A policy at the start of an episode, masking by `rules`.
    pub fn new(net: &'n FloatNet, rules: impl Into<MaskRules>) -> FloatPolicy<'n> {
        let rules = rules.into();
        FloatPolicy {
            net,
            rules,
            hist: Vec::new(),
            state: rules.config.initial_state(),
        }
    }

    /// Forgets the history and the steering state (a new episode).
    pub fn reset(&mut self) {
        self.hist.clear();
        self.state = self.rules.config.initial_state();
    }

    pub fn steer_state(&self) -> SteerState {
        self.state
    }

    pub fn rules(&self) -> MaskRules {
        self.rules
    }

    /// Encodes the frame, pushes its latent, runs the head and takes the best valid action;
    /// updates the steering state.
    pub fn step(&mut self, frame: &[u8], scalars: &[f32; 5]) -> FloatDecision {
        self.step_probed(frame, scalars, &mut |_, _| {})
    }

    /// [`FloatPolicy::step`], showing every intermediate tensor to `probe` (which may change
    /// it: fake quantization).
    pub fn step_probed(
        &mut self,
        frame: &[u8],
        scalars: &[f32; 5],
        probe: Probe<'_>,
    ) -> FloatDecision {
        let z = self.net.encode_probed(frame, probe);
        push_latent(&mut self.hist, z, self.net.arch.stack as usize);
        let (logits, value) = self.net.head_probed(&self.hist, scalars, probe);
        let mask = self.rules.mask(self.state, scalars);
        let action = argmax_valid(&logits, mask.as_slice());
        let (command, next) = self.rules.config.apply(self.state, action);
        self.state = next;
        FloatDecision {
            action,
            mask,
            logits,
            value,
            command,
        }
    }

    /// Overrides the steering state for the next step (to follow another policy's choices,
    /// as the agreement check follows the float one's).
    pub fn set_steer_state(&mut self, s: SteerState) {
        self.state = s;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arch::ArchSpec;
    use runtime::actions::ActionConfig;

    #[test]
    fn the_first_latent_fills_the_stack_then_slides() {
        let mut h = Vec::new();
        push_latent(&mut h, vec![1.0], 3);
        assert_eq!(h, vec![vec![1.0]; 3]);
        push_latent(&mut h, vec![2.0], 3);
        assert_eq!(h, vec![vec![1.0], vec![1.0], vec![2.0]]);
    }

    #[test]
    fn a_step_takes_a_valid_action_and_reset_restores_the_first_step() {
        let config = ActionConfig::Rel05;
        let net = FloatNet::random(&ArchSpec::tiny(), 7).with_actions(config.action_count());
        let mut p = FloatPolicy::new(&net, config);
        let frame = vec![90u8; 64 * 64 * 3];
        let scalars = [0.3, 0.0, 0.1, -0.2, 0.5];
        let first = p.step(&frame, &scalars);
        assert!(first.mask.as_slice()[first.action]);
        let mut frame2 = frame.clone();
        frame2[7] = 250;
        p.step(&frame2, &scalars);
        p.reset();
        assert_eq!(p.steer_state(), config.initial_state());
        assert_eq!(p.step(&frame, &scalars), first);
    }
}
