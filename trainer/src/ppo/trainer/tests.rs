//! The training loop's tests: masks, resume, backends.

use super::*;
use crate::arch::ArchSpec;
use crate::envs::{DrivingEnv, ToyLane};
use crate::ppo::PpoConfig;

#[test]
fn rollout_actions_are_valid_under_the_stored_masks_of_the_runtime_rules() {
    for label in ["dyn-0.5", "rel-1.0"] {
        let arch = ArchSpec::tiny();
        let spec = RunSpec {
            arch: arch.clone(),
            config: label.into(),
            ppo: PpoConfig::tiny(),
            total_steps: 128,
            seed: 1,
            threads: 2,
            map: None,
            env: "toy".into(),
            backend: Backend::Fast,
            standstill_throttle: false,
        };
        let enc = Encoder::new(&arch, &mut Init::new(2, &infer_device()));
        let factory = |_i: usize| Box::new(ToyLane::default()) as Box<dyn DrivingEnv>;
        let mut t = Trainer::new(spec, &enc, &factory).unwrap();
        let (buf, _) = t.collect();
        let cfg = ActionConfig::from_label(label).unwrap();
        // Replay env 0's steering state with the runtime's rules: the stored mask must be
        // exactly `cfg.mask(state)`, and each action valid under it.
        let mut state = cfg.initial_state();
        let mut restricted = 0;
        for s in 0..buf.n_steps {
            let i = s * buf.n_envs;
            assert_eq!(buf.masks[i], cfg.mask(state).valid, "{label} step {s}");
            assert!(
                buf.masks[i][buf.actions[i]],
                "{label} step {s}: masked action taken"
            );
            restricted += (cfg.mask(state).count() < cfg.action_count()) as usize;
            state = if buf.dones[i] {
                cfg.initial_state()
            } else {
                cfg.apply(state, buf.actions[i]).1
            };
        }
        assert!(restricted > 0, "{label}: no step had a restricted mask");
    }
}

#[test]
fn with_the_standstill_rule_no_rollout_step_coasts_at_rest() {
    let arch = ArchSpec::tiny();
    let spec = RunSpec {
        arch: arch.clone(),
        config: "rel-0.5".into(),
        ppo: PpoConfig::tiny(),
        total_steps: 128,
        seed: 1,
        threads: 2,
        map: None,
        env: "sim".into(),
        backend: Backend::Fast,
        standstill_throttle: true,
    };
    let enc = Encoder::new(&arch, &mut Init::new(2, &infer_device()));
    let factory = crate::envs_select::factory("sim", None).unwrap();
    let mut t = Trainer::new(spec, &enc, &*factory).unwrap();
    let (buf, _) = t.collect();
    let mut at_rest = 0;
    for i in 0..buf.masks.len() {
        let speed = buf.scalars[i][model_format::ScalarKind::Speed as usize];
        if runtime::actions::at_standstill(speed) {
            at_rest += 1;
            // Coasting actions are the even indices (throttle index 0).
            assert!(
                (0..buf.masks[i].len()).step_by(2).all(|a| !buf.masks[i][a]),
                "step {i}: a coasting action is valid at {speed}"
            );
            assert_eq!(buf.actions[i] % 2, 1, "step {i}: coasted at rest");
        }
    }
    // Every episode starts at rest, and the car needs a few steps to reach 1 km/h.
    assert!(at_rest >= 2, "no rollout step at a standstill");
}
