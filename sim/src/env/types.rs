//! The data that goes in and out of [`Env`](super::Env): settings, commands,
//! observations, step results and the snapshot.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::bev::Frame;
use crate::dynamics::VehicleState;
use crate::reward::{RewardTerms, Termination};
use crate::route::Pose;

/// Episode settings. Defaults are the paper's (SPEC §5-6).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EnvConfig {
    /// Fixed step (s); 0.1 = CARLA synchronous mode at 10 Hz.
    pub dt: f32,
    /// Speed that normalises the speed scalar to 1 (km/h).
    pub max_speed_kmh: f32,
    /// Start with a small random lateral offset and yaw (training only).
    pub start_noise: bool,
    /// Largest start offset, uniform in ±this (m).
    pub start_noise_offset_m: f32,
    /// Largest start yaw error, uniform in ±this (rad).
    pub start_noise_yaw_rad: f32,
    /// "Excessive offset": |lane offset| above this ends the episode (m).
    pub offset_limit_m: f32,
    /// "Overspeed": speed above this ends the episode (km/h); 2x the band's 25.
    pub overspeed_kmh: f32,
    /// Episode time limit (s).
    pub time_limit_s: f32,
    /// Steps without a new minimum distance to goal before "passed goal".
    pub passed_goal_steps: u32,
    /// Goal radius (m).
    pub goal_radius_m: f32,
    /// The footprint, shrunk by this on every side, must stay on drivable
    /// cells; a corner off them is a collision (m).
    pub collision_margin_m: f32,
    /// Pay the lane, heading and goal-progress terms below 1 km/h, as the paper
    /// does (`true`); reins' default (`false`) pays only the stall penalty
    /// there, so standing still never pays (see [`crate::reward::reward`]).
    #[serde(default)]
    pub pay_while_stopped: bool,
}

impl Default for EnvConfig {
    fn default() -> Self {
        EnvConfig {
            dt: 0.1,
            max_speed_kmh: 50.0,
            start_noise: false,
            start_noise_offset_m: 0.5,
            start_noise_yaw_rad: 0.1,
            offset_limit_m: 3.0,
            overspeed_kmh: 50.0,
            time_limit_s: 600.0,
            passed_goal_steps: 500,
            goal_radius_m: 2.0,
            collision_margin_m: 0.3,
            pay_while_stopped: false,
        }
    }
}

/// A continuous command: steer in [-1, 1] (+1 full right), throttle in [0, 1].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Command {
    /// Steer, [-1, 1]; +1 is full right.
    pub steer: f32,
    /// Throttle, [0, 1].
    pub throttle: f32,
}

/// What the policy sees (SPEC §2). The frame stack is the caller's.
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    /// The BEV frame, 64x64x3 HWC RGB8.
    pub frame: Frame,
    /// In SPEC §2's order: throttle in `[0, 1]`; speed / max speed in
    /// `[0, 1]`; steer in `[-1, 1]`; lane offset / 3 m clipped to `[-1, 1]`;
    /// heading error (car minus road) / pi in `[-1, 1]`. The last two are
    /// signed, + left (the paper uses their magnitudes).
    pub scalars: [f32; 5],
}

/// Measurements of one step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepInfo {
    /// Signed lateral offset from the route lane's centre (m), + left.
    pub lane_offset_m: f32,
    /// Signed heading error, car minus road (rad), + = car turned left.
    pub heading_err_rad: f32,
    /// Speed (km/h).
    pub speed_kmh: f32,
    /// Remaining distance along the route to the goal (m).
    pub distance_to_goal_m: f32,
    /// Lane invasions so far this episode.
    pub lane_invasions: u32,
    /// Whether the footprint left the drivable surface this step.
    pub collision: bool,
    /// Pose after the step.
    pub pose: Pose,
    /// Steps taken this episode (this one included).
    pub steps: u32,
}

/// The result of one step.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// The observation after the step.
    pub obs: Observation,
    /// Every reward term, and the total.
    pub reward: RewardTerms,
    /// Why the episode ended, if it did.
    pub done: Option<Termination>,
    /// Measurements.
    pub info: StepInfo,
}

/// The RNG's exact position, for checkpoints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RngState {
    seed: [u8; 32],
    stream: u64,
    word_pos: u128,
}

impl RngState {
    pub(crate) fn of(rng: &ChaCha8Rng) -> Self {
        RngState {
            seed: rng.get_seed(),
            stream: rng.get_stream(),
            word_pos: rng.get_word_pos(),
        }
    }

    pub(crate) fn rng(&self) -> ChaCha8Rng {
        let mut r = ChaCha8Rng::from_seed(self.seed);
        r.set_stream(self.stream);
        r.set_word_pos(self.word_pos);
        r
    }
}

/// Everything that changes during an episode. `state()` then `restore()`
/// continues bit for bit as if never stopped.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EnvState {
    /// The route's name (the route itself must be the one passed to reset).
    pub route: String,
    /// The car.
    pub vehicle: VehicleState,
    /// Route cursor (segment index).
    pub cursor: usize,
    /// Steps taken.
    pub steps: u32,
    /// Consecutive steps below 1 km/h.
    pub slow_steps: u32,
    /// Distance to goal at the start (m).
    pub d0: f64,
    /// Smallest distance to goal so far (m).
    pub d_min: f64,
    /// Steps since `d_min` last improved.
    pub since_min: u32,
    /// Lane invasions so far.
    pub invasions: u32,
    /// Whether the footprint is over a lane boundary now.
    pub crossing: bool,
    /// The RNG.
    pub rng: RngState,
}
