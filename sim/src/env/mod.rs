//! The environment: `reset(route, seed)` and `step(command)`, with the
//! sensors, reward and termination of SPEC §2, §5 and §6.

mod types;

pub use types::{Command, EnvConfig, EnvState, Observation, RngState, Step, StepInfo};

use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::bev;
use crate::dynamics::{self, VehicleState};
use crate::map::Map;
use crate::reward::{self, RewardInput, Termination};
use crate::route::{Pose, Route};
use crate::track::{wrap, Projection};
use crate::vehicle::VehicleParams;

struct Episode {
    route: Route,
    st: EnvState,
}

/// The simulator. Single-threaded and deterministic: the same route and
/// seed give the same trajectory bit for bit.
pub struct Env {
    map: Arc<Map>,
    vehicle: VehicleParams,
    cfg: EnvConfig,
    ego_px: Vec<usize>,
    ep: Option<Episode>,
    rng: ChaCha8Rng,
}

impl Env {
    /// A simulator on `map` with `vehicle`.
    pub fn new(map: Arc<Map>, vehicle: VehicleParams, cfg: EnvConfig) -> Env {
        let ego_px = bev::ego_pixels(f64::from(vehicle.length_m), f64::from(vehicle.width_m));
        Env {
            map,
            vehicle,
            cfg,
            ego_px,
            ep: None,
            rng: ChaCha8Rng::seed_from_u64(0),
        }
    }

    /// The map.
    pub fn map(&self) -> &Arc<Map> {
        &self.map
    }

    /// The vehicle.
    pub fn vehicle(&self) -> &VehicleParams {
        &self.vehicle
    }

    /// The settings.
    pub fn config(&self) -> &EnvConfig {
        &self.cfg
    }

    /// The route of the current episode.
    pub fn route(&self) -> Option<&Route> {
        self.ep.as_ref().map(|e| &e.route)
    }

    /// Starts an episode at the route's start (plus noise if configured).
    pub fn reset(&mut self, route: &Route, seed: u64) -> Observation {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        let mut pose = route.start;
        if self.cfg.start_noise {
            let off = f64::from(self.cfg.start_noise_offset_m);
            let yaw = f64::from(self.cfg.start_noise_yaw_rad);
            let lateral = if off > 0.0 {
                self.rng.gen_range(-off..=off)
            } else {
                0.0
            };
            let dyaw = if yaw > 0.0 {
                self.rng.gen_range(-yaw..=yaw)
            } else {
                0.0
            };
            pose.x -= crate::math::sin(pose.yaw) * lateral;
            pose.y += crate::math::cos(pose.yaw) * lateral;
            pose.yaw = wrap(pose.yaw + dyaw);
        }
        let vehicle = VehicleState::at_rest([pose.x, pose.y], pose.yaw);
        let d0 = route.path.length();
        let st = EnvState {
            route: route.name.clone(),
            vehicle,
            cursor: 0,
            steps: 0,
            slow_steps: 0,
            d0,
            d_min: d0,
            since_min: 0,
            invasions: 0,
            crossing: false,
            rng: RngState::of(&self.rng),
        };
        self.ep = Some(Episode {
            route: route.clone(),
            st,
        });
        let proj = self.project();
        self.ep.as_mut().expect("just set").st.cursor = proj.segment;
        self.observe(&proj)
    }

    /// Advances one fixed step. Panics if called before [`Env::reset`].
    /// After a step that reports `done`, the caller resets; stepping on keeps
    /// simulating and reports whatever termination holds then.
    pub fn step(&mut self, cmd: Command) -> Step {
        let dt = f64::from(self.cfg.dt);
        {
            let ep = self
                .ep
                .as_mut()
                .expect("Env::step called before Env::reset");
            dynamics::step(
                &mut ep.st.vehicle,
                &self.vehicle,
                f64::from(cmd.steer),
                f64::from(cmd.throttle),
                dt,
            );
        }
        let proj = self.project();
        let cfg = self.cfg;
        let collision = self.off_road(self.height(&proj));
        let ep = self.ep.as_mut().expect("checked above");
        let st = &mut ep.st;
        st.cursor = proj.segment;
        st.steps += 1;
        let v = st.vehicle;
        let speed_kmh = v.speed * 3.6;
        if speed_kmh < reward::SPEED_LOW_KMH {
            st.slow_steps += 1;
        } else {
            st.slow_steps = 0;
        }
        let heading_err = wrap(v.yaw - proj.heading);

        // Lane invasion: the footprint's lateral extent passes the route
        // lane's edge; counted once per crossing, not inside junctions (no
        // markings there).
        let (hl, hw) = (
            f64::from(self.vehicle.length_m) / 2.0,
            f64::from(self.vehicle.width_m) / 2.0,
        );
        let extent = proj.offset.abs()
            + hw * crate::math::cos(heading_err).abs()
            + hl * crate::math::sin(heading_err).abs();
        let crossing = !proj.in_junction && extent > proj.width / 2.0;
        if crossing && !st.crossing {
            st.invasions += 1;
        }
        st.crossing = crossing;

        let goal = ep.route.goal;
        let to_goal =
            ((v.position[0] - goal[0]).powi(2) + (v.position[1] - goal[1]).powi(2)).sqrt();
        let length = ep.route.path.length();
        // Along the route, so winding routes make monotone progress; past the
        // end of the path, the straight distance to the goal.
        let d = if proj.s < length - 1e-6 {
            length - proj.s
        } else {
            to_goal
        };
        if d < st.d_min - 1e-9 {
            st.d_min = d;
            st.since_min = 0;
        } else {
            st.since_min += 1;
        }
        let at_goal = to_goal <= f64::from(cfg.goal_radius_m);
        let slow_s = f64::from(st.slow_steps) * dt;
        let terms = reward::reward(&RewardInput {
            abs_offset_m: proj.offset.abs(),
            abs_heading_err: heading_err.abs(),
            speed_kmh,
            slow_s,
            invasions: st.invasions,
            d0: st.d0,
            d,
            at_goal,
            collision,
            pay_while_stopped: cfg.pay_while_stopped,
        });
        let time_s = f64::from(st.steps) * dt;
        let done = if collision {
            Some(Termination::Collision)
        } else if at_goal {
            Some(Termination::GoalReached)
        } else if speed_kmh < reward::SPEED_LOW_KMH && slow_s >= reward::STALL_S - 1e-9 {
            Some(Termination::Stalled)
        } else if proj.offset.abs() > f64::from(cfg.offset_limit_m) {
            Some(Termination::OffsetExceeded)
        } else if speed_kmh > f64::from(cfg.overspeed_kmh) {
            Some(Termination::Overspeed)
        } else if st.since_min > cfg.passed_goal_steps {
            Some(Termination::PassedGoal)
        } else if time_s > f64::from(cfg.time_limit_s) - 1e-9 {
            Some(Termination::TimeLimit)
        } else {
            None
        };
        let info = StepInfo {
            lane_offset_m: proj.offset as f32,
            heading_err_rad: heading_err as f32,
            speed_kmh: speed_kmh as f32,
            distance_to_goal_m: d as f32,
            lane_invasions: st.invasions,
            collision,
            pose: Pose {
                x: v.position[0],
                y: v.position[1],
                yaw: v.yaw,
            },
            steps: st.steps,
        };
        let obs = self.observe(&proj);
        Step {
            obs,
            reward: terms,
            done,
            info,
        }
    }

    /// A snapshot of the episode for checkpoints. Panics before [`Env::reset`].
    pub fn state(&self) -> EnvState {
        let mut st = self
            .ep
            .as_ref()
            .expect("Env::state called before Env::reset")
            .st
            .clone();
        st.rng = RngState::of(&self.rng);
        st
    }

    /// Continues from a snapshot taken on the current episode's route.
    /// Panics before [`Env::reset`] or if the snapshot is from another route;
    /// in a fresh process use [`Env::resume`].
    pub fn restore(&mut self, state: &EnvState) {
        let ep = self
            .ep
            .as_mut()
            .expect("Env::restore called before Env::reset");
        assert_eq!(ep.route.name, state.route, "EnvState is from another route");
        ep.st = state.clone();
        self.rng = state.rng.rng();
    }

    /// Continues a snapshot on `route` (the route named in it), as a fresh
    /// process resuming from a checkpoint does. Returns the observation the
    /// snapshot's state produces.
    pub fn resume(&mut self, route: &Route, state: &EnvState) -> Observation {
        self.ep = Some(Episode {
            route: route.clone(),
            st: state.clone(),
        });
        self.ep.as_mut().expect("just set").st.route = route.name.clone();
        self.rng = state.rng.rng();
        let proj = self.project();
        self.observe(&proj)
    }

    /// The car's pose.
    pub fn pose(&self) -> Pose {
        let v = &self
            .ep
            .as_ref()
            .expect("Env::pose called before Env::reset")
            .st
            .vehicle;
        Pose {
            x: v.position[0],
            y: v.position[1],
            yaw: v.yaw,
        }
    }

    /// The car's speed (km/h).
    pub fn speed_kmh(&self) -> f32 {
        self.vehicle_state().speed as f32 * 3.6
    }

    /// The car's full dynamic state.
    pub fn vehicle_state(&self) -> &VehicleState {
        &self
            .ep
            .as_ref()
            .expect("Env::vehicle_state called before Env::reset")
            .st
            .vehicle
    }

    /// The car's projection on the route (through the cursor).
    pub fn project(&self) -> Projection {
        let ep = self
            .ep
            .as_ref()
            .expect("Env::project called before Env::reset");
        ep.route
            .path
            .project_near(ep.st.vehicle.position, ep.st.cursor)
    }

    /// The car's height (m): the route's at the car's projection. The car
    /// keeps within a few metres of its route (the offset limit), so this is
    /// the level it drives on where an overpass crosses a street.
    fn height(&self, proj: &Projection) -> f64 {
        self.ep
            .as_ref()
            .expect("reset")
            .route
            .path
            .height_at(proj.s)
    }

    fn off_road(&self, z: f64) -> bool {
        let st = &self.ep.as_ref().expect("reset").st;
        let raster = self.map.raster();
        st.vehicle
            .corners(&self.vehicle, f64::from(self.cfg.collision_margin_m))
            .iter()
            .any(|c| !raster.class_at_height(c[0], c[1], z).is_drivable())
    }

    fn observe(&self, proj: &Projection) -> Observation {
        let ep = self.ep.as_ref().expect("reset");
        let v = &ep.st.vehicle;
        let mut frame = bev::blank_frame();
        let z = self.height(proj);
        bev::render_raster(self.map.raster(), v.position, z, v.yaw, &mut frame);
        bev::draw_overlays(
            &mut frame,
            &ep.route.path,
            proj.segment,
            proj.s,
            v.position,
            v.yaw,
            &self.ego_px,
        );
        let heading_err = wrap(v.yaw - proj.heading);
        // Offset and heading keep their sign (+ left): SPEC §2 gives their
        // magnitudes only, which leaves a policy unable to tell which way to
        // correct from the scalars.
        let scalars = [
            v.throttle as f32,
            ((v.speed * 3.6) as f32 / self.cfg.max_speed_kmh).clamp(0.0, 1.0),
            v.steer as f32,
            (proj.offset / 3.0).clamp(-1.0, 1.0) as f32,
            (heading_err / std::f64::consts::PI) as f32,
        ];
        Observation { frame, scalars }
    }
}
