//! The environment interface PPO and pretraining drive: [`DrivingEnv`], implemented by the
//! simulator adapter (`sim_env`) and by [`ToyLane`], a tiny lane-keeping task that runs in
//! microseconds and so keeps the trainer's tests fast and independent of the simulator.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// One BEV frame: 64 x 64 x 3, HWC, u8.
pub const FRAME_LEN: usize = 64 * 64 * 3;

#[derive(Clone, Debug, PartialEq)]
pub struct Obs {
    pub frame: Box<[u8; FRAME_LEN]>,
    /// SPEC §2: throttle, speed, steer, lane offset, heading (normalised; offset and heading
    /// signed, see `sim::Observation`).
    pub scalars: [f32; 5],
}

/// How an episode ended.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Outcome {
    pub success: bool,
    pub reason: String,
}

#[derive(Clone, Debug)]
pub struct StepOut {
    pub obs: Obs,
    pub reward: f32,
    pub done: Option<Outcome>,
}

/// A driving task with exact save/restore (checkpoints resume bit-identically).
pub trait DrivingEnv: Send {
    /// Number of training routes (`reset` takes an index below it): B1..B4 for the simulator.
    fn train_routes(&self) -> usize;
    fn route_name(&self, route: usize) -> String;
    fn reset(&mut self, route: usize, seed: u64) -> Obs;
    fn step(&mut self, steer: f32, throttle: f32) -> StepOut;
    /// The full state, enough for `restore` to continue exactly.
    fn save_state(&self) -> serde_json::Value;
    fn restore(&mut self, state: &serde_json::Value) -> Result<(), String>;
    /// A reference controller's command for the current state (pretraining frame collection).
    fn expert(&self) -> (f32, f32);
}

/// Makes the `i`-th environment of a run.
pub type EnvFactory = dyn Fn(usize) -> Box<dyn DrivingEnv> + Sync;

/// A toy lane-keeping task: the car drifts, steering corrects its heading, the frame shows the
/// lane as a vertical band shifted by the offset. Learnable in a few thousand steps.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ToyLane {
    offset: f32,
    heading: f32,
    drift: f32,
    steer: f32,
    throttle: f32,
    t: u32,
    route: usize,
    /// Episode length that counts as success.
    pub horizon: u32,
}

impl Default for ToyLane {
    fn default() -> Self {
        ToyLane {
            offset: 0.0,
            heading: 0.0,
            drift: 0.0,
            steer: 0.0,
            throttle: 0.0,
            t: 0,
            route: 0,
            horizon: 100,
        }
    }
}

/// The toy lane's sine through the simulator's (platform-independent) maths, like every
/// observation.
fn sin(x: f32) -> f32 {
    sim::math::sin(f64::from(x)) as f32
}

impl ToyLane {
    fn obs(&self) -> Obs {
        let mut frame = Box::new([0u8; FRAME_LEN]);
        let centre = (32.0 - self.offset * 10.0).round() as i32;
        for y in 0..64usize {
            let x0 = centre + ((y as f32 - 32.0) * sin(self.heading) * 2.0) as i32;
            for dx in -6..=6 {
                let x = x0 + dx;
                if (0..64).contains(&x) {
                    let i = (y * 64 + x as usize) * 3;
                    frame[i] = 200;
                    frame[i + 1] = if dx.abs() <= 1 { 255 } else { 60 };
                }
            }
        }
        Obs {
            frame,
            scalars: [
                self.throttle,
                self.throttle,
                self.steer,
                (self.offset / 3.0).clamp(-1.0, 1.0),
                (self.heading / std::f32::consts::PI).clamp(-1.0, 1.0),
            ],
        }
    }
}

impl DrivingEnv for ToyLane {
    fn train_routes(&self) -> usize {
        4
    }

    fn route_name(&self, route: usize) -> String {
        format!("toy{}", route + 1)
    }

    fn reset(&mut self, route: usize, seed: u64) -> Obs {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        *self = ToyLane {
            offset: rng.gen_range(-0.5..0.5),
            heading: rng.gen_range(-0.1..0.1),
            // Each "route" curves its own way, so the policy must look at the frame.
            drift: [-0.03, -0.01, 0.01, 0.03][route % 4],
            route,
            horizon: self.horizon,
            ..ToyLane::default()
        };
        self.obs()
    }

    fn step(&mut self, steer: f32, throttle: f32) -> StepOut {
        self.steer = steer;
        self.throttle = throttle;
        self.heading += 0.3 * steer + self.drift;
        self.offset += (0.5 + throttle) * sin(self.heading);
        self.t += 1;
        let mut reward = 1.0 - self.offset.abs().min(2.0) + throttle;
        let done = if self.offset.abs() > 2.0 {
            reward = -10.0;
            Some(Outcome {
                success: false,
                reason: "offset".into(),
            })
        } else if self.t >= self.horizon {
            Some(Outcome {
                success: true,
                reason: "horizon".into(),
            })
        } else {
            None
        };
        StepOut {
            obs: self.obs(),
            reward,
            done,
        }
    }

    fn save_state(&self) -> serde_json::Value {
        serde_json::to_value(self).expect("ToyLane serialises")
    }

    fn restore(&mut self, state: &serde_json::Value) -> Result<(), String> {
        *self = serde_json::from_value(state.clone()).map_err(|e| e.to_string())?;
        Ok(())
    }

    fn expert(&self) -> (f32, f32) {
        (
            (-0.5 * self.offset - 2.0 * self.heading).clamp(-1.0, 1.0),
            0.2,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn toy_restore_continues_exactly() {
        let mut a = ToyLane::default();
        a.reset(2, 9);
        a.step(0.1, 0.2);
        let saved = a.save_state();
        let ra = a.step(-0.2, 0.0);
        let mut b = ToyLane::default();
        b.restore(&saved).unwrap();
        let rb = b.step(-0.2, 0.0);
        assert_eq!(ra.obs, rb.obs);
        assert_eq!(ra.reward, rb.reward);
    }

    #[test]
    fn toy_expert_keeps_the_lane() {
        let mut e = ToyLane::default();
        e.reset(3, 1);
        for _ in 0..99 {
            let (s, t) = e.expert();
            assert!(e.step(s, t).done.is_none(), "expert left the lane");
        }
    }
}
