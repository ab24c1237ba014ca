//! The paper's reward (SPEC §5) and termination (SPEC §6), as pure functions
//! of what the sensors measured this step.

use serde::{Deserialize, Serialize};

/// Why an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Termination {
    /// Within the goal radius (2 m): the only success.
    GoalReached,
    /// The footprint left the drivable surface.
    Collision,
    /// Simulated time passed the limit (600 s).
    TimeLimit,
    /// The distance to the goal has not improved on its minimum for more
    /// than the limit (500 steps).
    PassedGoal,
    /// Below 1 km/h for 10 s.
    Stalled,
    /// |lane offset| above the limit (3 m).
    OffsetExceeded,
    /// Speed above the limit (50 km/h).
    Overspeed,
}

impl Termination {
    /// Whether this ending counts as a success.
    pub fn is_success(self) -> bool {
        self == Termination::GoalReached
    }

    /// A short stable name for tables and logs.
    pub fn name(self) -> &'static str {
        match self {
            Termination::GoalReached => "goal_reached",
            Termination::Collision => "collision",
            Termination::TimeLimit => "time_limit",
            Termination::PassedGoal => "passed_goal",
            Termination::Stalled => "stalled",
            Termination::OffsetExceeded => "offset_exceeded",
            Termination::Overspeed => "overspeed",
        }
    }
}

impl std::fmt::Display for Termination {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Every reward term of one step, and their total.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct RewardTerms {
    /// `max(0, 1.5 - |offset|) * 40`.
    pub lane: f32,
    /// `max(0, 0.2 - |heading err| / pi) * 100`.
    pub heading: f32,
    /// +10 in 1..=25 km/h, `-2 (v - 25)` above, `-2 t` below 1 km/h (t < 10 s).
    pub speed: f32,
    /// `-(lane invasions so far) / 4`.
    pub lane_invasion: f32,
    /// `max(0, (d0 - d) / d0) * 60`.
    pub goal_progress: f32,
    /// +200 within the goal radius.
    pub goal_bonus: f32,
    /// -50 when a collision or 10 s below 1 km/h overrides the sum.
    pub overridden: Option<f32>,
    /// The step's reward: the sum, or the override.
    pub total: f32,
}

/// What the reward needs to know about one step.
#[derive(Debug, Clone, Copy)]
pub struct RewardInput {
    /// |lateral offset| (m).
    pub abs_offset_m: f64,
    /// |heading error| (rad).
    pub abs_heading_err: f64,
    /// Speed (km/h).
    pub speed_kmh: f64,
    /// Seconds spent continuously below 1 km/h, including this step.
    pub slow_s: f64,
    /// Lane invasions counted so far in the episode.
    pub invasions: u32,
    /// Distance to goal at the start and now (m).
    pub d0: f64,
    /// Distance to goal now (m).
    pub d: f64,
    /// Within the goal radius.
    pub at_goal: bool,
    /// A collision this step.
    pub collision: bool,
    /// Whether the lane, heading and goal-progress terms are paid below 1 km/h
    /// ([`crate::EnvConfig::pay_while_stopped`]).
    pub pay_while_stopped: bool,
}

/// Speed band edges (km/h) and the stall limit (s).
pub const SPEED_LOW_KMH: f64 = 1.0;
/// Upper edge of the rewarded speed band (km/h).
pub const SPEED_HIGH_KMH: f64 = 25.0;
/// Seconds below [`SPEED_LOW_KMH`] after which the episode ends with -50.
pub const STALL_S: f64 = 10.0;

/// SPEC §5, with one departure unless `pay_while_stopped`: below 1 km/h the lane, heading and
/// goal-progress terms are not paid. The paper pays them, so a car standing still near its
/// goal earns about 130 a step until the 10 s stall limit (about 12,000 in all) where driving
/// the last metres earns the +200 bonus: PPO learns to stop short of every goal, and a car
/// standing at the start earns 80 a step less the stall penalty, which lets a deterministic
/// policy sit there.
pub fn reward(i: &RewardInput) -> RewardTerms {
    let v = i.speed_kmh;
    let pay = i.pay_while_stopped || v >= SPEED_LOW_KMH;
    let lane = if pay {
        (1.5 - i.abs_offset_m).max(0.0) * 40.0
    } else {
        0.0
    };
    let heading = if pay {
        (0.2 - i.abs_heading_err / std::f64::consts::PI).max(0.0) * 100.0
    } else {
        0.0
    };
    let stalled = v < SPEED_LOW_KMH && i.slow_s >= STALL_S;
    let speed = if v > SPEED_HIGH_KMH {
        -2.0 * (v - SPEED_HIGH_KMH)
    } else if v >= SPEED_LOW_KMH {
        10.0
    } else if !stalled {
        -2.0 * i.slow_s
    } else {
        -50.0
    };
    let lane_invasion = -f64::from(i.invasions) / 4.0;
    let goal_progress = if i.d0 > 0.0 && pay {
        ((i.d0 - i.d) / i.d0).max(0.0) * 60.0
    } else {
        0.0
    };
    let goal_bonus = if i.at_goal { 200.0 } else { 0.0 };
    let overridden = if i.collision || stalled {
        Some(-50.0f32)
    } else {
        None
    };
    let sum = lane + heading + speed + lane_invasion + goal_progress + goal_bonus;
    RewardTerms {
        lane: lane as f32,
        heading: heading as f32,
        speed: speed as f32,
        lane_invasion: lane_invasion as f32,
        goal_progress: goal_progress as f32,
        goal_bonus: goal_bonus as f32,
        overridden,
        total: overridden.unwrap_or(sum as f32),
    }
}
