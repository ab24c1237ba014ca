//! The reference driver: pure pursuit on the route's centreline (from the
//! rear axle, where its geometry is exact) plus a feed-forward + proportional
//! speed controller. It is the baseline every route must pass (100 % success,
//! no collisions, mean lane deviation under 0.3 m).

use serde::Serialize;

use crate::env::{Command, Env, Step};
use crate::reward::Termination;
use crate::route::{Route, RouteCategory};

/// Pure pursuit + speed controller.
#[derive(Debug, Clone, Copy)]
pub struct PurePursuit {
    /// Lookahead at standstill (m).
    pub lookahead_min_m: f64,
    /// Lookahead added per m/s of speed (s).
    pub lookahead_per_mps: f64,
    /// Cruise speed (km/h), inside the reward's band.
    pub target_kmh: f64,
    /// Throttle per m/s of speed error.
    pub kp: f64,
}

impl Default for PurePursuit {
    fn default() -> Self {
        PurePursuit {
            lookahead_min_m: 2.5,
            lookahead_per_mps: 0.35,
            target_kmh: 15.0,
            kp: 0.15,
        }
    }
}

impl PurePursuit {
    /// The default controller for `route` (the route is read from the env).
    pub fn new(_route: &Route) -> Self {
        Self::default()
    }

    /// The command for the env's current state.
    pub fn command(&self, env: &Env) -> Command {
        let route = env.route().expect("PurePursuit::command before Env::reset");
        let v = env.vehicle_state();
        let p = env.vehicle();
        let proj = env.project();
        let lr = f64::from(p.rear_axle_to_centre_m);
        let (s, c) = crate::math::sin_cos(v.yaw);
        let rear = [v.position[0] - c * lr, v.position[1] - s * lr];
        let ld = self.lookahead_min_m + self.lookahead_per_mps * v.speed;
        // Rear-axle lookahead: the centre's arc length plus the lookahead less lr.
        let target = route.path.point_at(proj.s + ld - lr);
        let (dx, dy) = (target[0] - rear[0], target[1] - rear[1]);
        let dist = (dx * dx + dy * dy).sqrt().max(0.5);
        // Lateral component of the target in the car frame (+ left).
        let lat = -s * dx + c * dy;
        let curvature = 2.0 * lat / (dist * dist);
        let delta = crate::math::atan(curvature * f64::from(p.wheelbase_m));
        let steer = (-delta / f64::from(p.steer_limit_rad)).clamp(-1.0, 1.0);

        let vt = self.target_kmh / 3.6;
        let ff = f64::from(p.resistance_n(vt as f32)) / f64::from(p.longitudinal.max_drive_force_n);
        let throttle = (ff + self.kp * (vt - v.speed)).clamp(0.0, 1.0);
        Command {
            steer: steer as f32,
            throttle: throttle as f32,
        }
    }
}

/// One episode of the reference driver.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DriveReport {
    /// Route name.
    pub route: String,
    /// Route category.
    pub category: RouteCategory,
    /// Reached the goal.
    pub success: bool,
    /// Episode length (steps).
    pub steps: u32,
    /// Mean |lateral offset| over the episode (m).
    pub lane_dev_m: f64,
    /// Collisions (0 or 1: a collision ends the episode).
    pub collisions: u32,
    /// Lane invasions.
    pub lane_invasions: u32,
    /// Sum of the step rewards.
    pub reward: f64,
    /// Why it ended.
    pub termination: Termination,
}

/// Drives `route` with the reference driver.
pub fn drive(env: &mut Env, route: &Route, seed: u64) -> DriveReport {
    drive_with(env, route, seed, |_| {})
}

/// As [`drive`], calling `each` with every step (to write frames or logs).
pub fn drive_with(
    env: &mut Env,
    route: &Route,
    seed: u64,
    mut each: impl FnMut(&Step),
) -> DriveReport {
    let driver = PurePursuit::new(route);
    env.reset(route, seed);
    let (mut dev, mut reward) = (0.0, 0.0);
    loop {
        let cmd = driver.command(env);
        let step = env.step(cmd);
        dev += f64::from(step.info.lane_offset_m.abs());
        reward += f64::from(step.reward.total);
        each(&step);
        if let Some(t) = step.done {
            return DriveReport {
                route: route.name.clone(),
                category: route.category,
                success: t.is_success(),
                steps: step.info.steps,
                lane_dev_m: dev / f64::from(step.info.steps.max(1)),
                collisions: u32::from(step.info.collision),
                lane_invasions: step.info.lane_invasions,
                reward,
                termination: t,
            };
        }
    }
}
