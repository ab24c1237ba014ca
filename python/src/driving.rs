//! One simulator seen as the trainer's rollout sees it (`trainer/src/rollout.rs` on
//! `trainer/src/sim_env.rs`), without Python: an action index goes through
//! `runtime::actions` (mask, decode, steering state: the code the deployed runtime runs) to
//! a `sim::Command`; each episode draws its route and then its seed from the environment's
//! RNG, as the rollout does; the observation is the last [`STACK`] frames, oldest first, with
//! the first frame repeated at an episode start (as the runtime's history is), and the five
//! scalars as the simulator gives them.

use std::fmt;
use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use runtime::actions::{Decoded, Mask, MaskRules, SteerState};
use sim::bev::FRAME_BYTES;
use sim::{Command, Env, EnvConfig, RewardTerms, SimError, StepInfo, Termination, VehicleParams};

use crate::setup::World;

/// Frames in an observation (SPEC §2).
pub const STACK: usize = 4;
/// Scalars in an observation (SPEC §2).
pub const SCALARS: usize = 5;

/// The episode in progress.
struct Episode {
    route: String,
    seed: u64,
    ret: f64,
    len: u32,
    ended: Option<Termination>,
}

/// An action the environment refuses; nothing was stepped.
#[derive(Debug, Clone, PartialEq)]
pub enum ActionError {
    NotStarted,
    Ended(Termination),
    OutOfRange {
        action: i64,
        actions: usize,
    },
    Masked {
        action: usize,
        label: &'static str,
        steer_tenths: i8,
        valid: Vec<usize>,
    },
}

impl fmt::Display for ActionError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ActionError::NotStarted => f.write_str("step before reset: call reset() first"),
            ActionError::Ended(t) => {
                write!(
                    f,
                    "the episode ended ({t}); call reset() before stepping again"
                )
            }
            ActionError::OutOfRange { action, actions } => write!(
                f,
                "action: expected an index in 0..{actions}, found {action}"
            ),
            ActionError::Masked {
                action,
                label,
                steer_tenths,
                valid,
            } => write!(
                f,
                "action {action} is masked ({label} at steering {:.1}): expected one of {valid:?} \
                 (action_masks() gives them)",
                *steer_tenths as f32 / 10.0
            ),
        }
    }
}

/// What one step gave.
pub struct StepOut {
    pub reward: RewardTerms,
    pub termination: Option<Termination>,
    pub info: StepInfo,
    /// The command the action decoded to (absolute steering, throttle).
    pub command: Decoded,
}

/// One environment.
pub struct Driving {
    world: Arc<World>,
    env: Env,
    rng: ChaCha8Rng,
    steer: SteerState,
    /// `STACK` frames, oldest first, each `FRAME_BYTES` (64 x 64 x 3, HWC).
    frames: Vec<u8>,
    scalars: [f32; SCALARS],
    episode: Option<Episode>,
}

impl Driving {
    /// An environment on `world` whose RNG starts from `seed`; call [`Driving::reset`] first.
    pub fn new(world: Arc<World>, seed: u64) -> Driving {
        let cfg = EnvConfig {
            start_noise: world.start_noise,
            ..EnvConfig::default()
        };
        let env = Env::new(world.map.clone(), VehicleParams::default(), cfg);
        Driving {
            steer: world.config.initial_state(),
            world,
            env,
            rng: ChaCha8Rng::seed_from_u64(seed),
            frames: vec![0; STACK * FRAME_BYTES],
            scalars: [0.0; SCALARS],
            episode: None,
        }
    }

    /// Starts an episode; `seed` restarts the RNG first (gymnasium's `reset(seed=...)`).
    pub fn reset(&mut self, seed: Option<u64>) -> Result<(), SimError> {
        if let Some(s) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(s);
        }
        // As the trainer's rollout: the route first, then the episode seed.
        let k = self.rng.gen_range(0..self.world.routes.choices());
        let ep_seed: u64 = self.rng.gen();
        let route = self.world.routes.route(k, ep_seed)?;
        let obs = self.env.reset(&route, ep_seed);
        self.steer = self.world.config.initial_state();
        for slot in self.frames.chunks_exact_mut(FRAME_BYTES) {
            slot.copy_from_slice(&obs.frame[..]);
        }
        self.scalars = obs.scalars;
        self.episode = Some(Episode {
            route: route.name,
            seed: ep_seed,
            ret: 0.0,
            len: 0,
            ended: None,
        });
        Ok(())
    }

    /// Checks that `action` may be taken now; returns it as an index.
    pub fn check(&self, action: i64) -> Result<usize, ActionError> {
        let ep = self.episode.as_ref().ok_or(ActionError::NotStarted)?;
        if let Some(t) = ep.ended {
            return Err(ActionError::Ended(t));
        }
        let cfg = self.world.config;
        let a = usize::try_from(action)
            .ok()
            .filter(|&a| a < cfg.action_count())
            .ok_or(ActionError::OutOfRange {
                action,
                actions: cfg.action_count(),
            })?;
        let mask = self.mask();
        if !mask.as_slice()[a] {
            return Err(ActionError::Masked {
                action: a,
                label: cfg.label(),
                steer_tenths: self.steer.steer_tenths,
                valid: (0..cfg.action_count())
                    .filter(|&i| mask.as_slice()[i])
                    .collect(),
            });
        }
        Ok(a)
    }

    /// Takes `action`, refusing it as [`Driving::check`] does (nothing is stepped then).
    pub fn step(&mut self, action: i64) -> Result<StepOut, ActionError> {
        let a = self.check(action)?;
        let (d, next) = self.world.config.apply(self.steer, a);
        self.steer = next;
        let s = self.env.step(Command {
            steer: d.steer(),
            throttle: d.throttle(),
        });
        self.frames.copy_within(FRAME_BYTES.., 0);
        self.frames[(STACK - 1) * FRAME_BYTES..].copy_from_slice(&s.obs.frame[..]);
        self.scalars = s.obs.scalars;
        if let Some(ep) = self.episode.as_mut() {
            ep.ret += f64::from(s.reward.total);
            ep.len += 1;
            ep.ended = s.done;
        }
        Ok(StepOut {
            reward: s.reward,
            termination: s.done,
            info: s.info,
            command: d,
        })
    }

    /// The valid actions now (before a reset: those of the episode start).
    pub fn mask(&self) -> Mask {
        let rules = MaskRules {
            config: self.world.config,
            standstill: self.world.standstill_throttle,
        };
        rules.mask(self.steer, &self.scalars)
    }

    /// The stacked frames, oldest first (`STACK * FRAME_BYTES`).
    pub fn frames(&self) -> &[u8] {
        &self.frames
    }

    pub fn scalars(&self) -> [f32; SCALARS] {
        self.scalars
    }

    pub fn steer_tenths(&self) -> i8 {
        self.steer.steer_tenths
    }

    /// The current episode's route name and seed.
    pub fn episode_route(&self) -> Option<(&str, u64)> {
        self.episode.as_ref().map(|e| (e.route.as_str(), e.seed))
    }

    /// The current episode's return and length so far.
    pub fn episode_stats(&self) -> (f64, u32) {
        self.episode.as_ref().map_or((0.0, 0), |e| (e.ret, e.len))
    }

    pub fn world(&self) -> &Arc<World> {
        &self.world
    }
}

/// The episode ran out of simulated time: gymnasium's `truncated`, not `terminated`.
pub fn is_truncation(t: Termination) -> bool {
    t == Termination::TimeLimit
}
