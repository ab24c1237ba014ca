//! [`DrivingEnv`] over the simulator: one `sim::Env` on the training sections B1..B4 of a
//! map's route set, the reference pure-pursuit driver as the expert.

use crate::envs::{DrivingEnv, EnvFactory, Obs, Outcome, StepOut};
use sim::driver::PurePursuit;
use sim::{Command, Env, EnvConfig, EnvState, Map, Route, RouteSet, VehicleParams};
use std::sync::Arc;

/// SPEC §7: the training route A split into four sections, one sampled per episode.
pub const TRAIN_ROUTES: [&str; 4] = ["B1", "B2", "B3", "B4"];

#[derive(Debug, thiserror::Error)]
pub enum SimEnvError {
    #[error("map {map:?}: {source}")]
    Map {
        map: String,
        #[source]
        source: Box<sim::SimError>,
    },
    #[error("map {map:?}: route {route} is missing from its route set (expected the training sections B1..B4)")]
    MissingRoute { map: String, route: String },
}

pub struct SimEnv {
    env: Env,
    routes: Arc<Vec<Route>>,
    driver: PurePursuit,
}

impl DrivingEnv for SimEnv {
    fn train_routes(&self) -> usize {
        self.routes.len()
    }

    fn route_name(&self, route: usize) -> String {
        self.routes[route].name.clone()
    }

    fn reset(&mut self, route: usize, seed: u64) -> Obs {
        let o = self.env.reset(&self.routes[route], seed);
        Obs {
            frame: o.frame,
            scalars: o.scalars,
        }
    }

    fn step(&mut self, steer: f32, throttle: f32) -> StepOut {
        step_out(self.env.step(Command { steer, throttle }))
    }

    fn save_state(&self) -> serde_json::Value {
        serde_json::to_value(self.env.state()).expect("EnvState serialises")
    }

    fn restore(&mut self, state: &serde_json::Value) -> Result<(), String> {
        let st: EnvState = serde_json::from_value(state.clone())
            .map_err(|e| format!("not a simulator state: {e}"))?;
        let route = self
            .routes
            .iter()
            .find(|r| r.name == st.route)
            .ok_or_else(|| format!("state is on route {:?}, not a training route", st.route))?;
        // `Env::restore` continues an episode of the same route, so start one first.
        self.env.reset(route, 0);
        self.env.restore(&st);
        Ok(())
    }

    fn expert(&self) -> (f32, f32) {
        let c = self.driver.command(&self.env);
        (c.steer, c.throttle)
    }
}

/// A simulator step as the trainer sees it.
pub(crate) fn step_out(s: sim::Step) -> StepOut {
    StepOut {
        obs: Obs {
            frame: s.obs.frame,
            scalars: s.obs.scalars,
        },
        reward: s.reward.total,
        done: s.done.map(|t| Outcome {
            success: t.is_success(),
            reason: format!("{t:?}"),
        }),
    }
}

/// Loads the map (`None` or "default": the built-in default map; a town name or a path
/// otherwise) and its route set; returns a factory of environments on B1..B4.
pub fn sim_factory(map: Option<&str>) -> Result<Box<EnvFactory>, SimEnvError> {
    sim_factory_on(map, &TRAIN_ROUTES)
}

/// Like [`sim_factory`], with `reset(i, ..)` starting on `route_names[i]`.
pub fn sim_factory_on(
    map: Option<&str>,
    route_names: &[&str],
) -> Result<Box<EnvFactory>, SimEnvError> {
    let name = map.unwrap_or("default").to_string();
    let m = sim::maps::load(&name).map_err(|source| SimEnvError::Map {
        map: name.clone(),
        source: Box::new(source),
    })?;
    let set = RouteSet::default_for(&m).map_err(|source| SimEnvError::Map {
        map: name.clone(),
        source: Box::new(source),
    })?;
    let mut routes = Vec::new();
    for &r in route_names {
        let route = set.get(r).ok_or_else(|| SimEnvError::MissingRoute {
            map: name.clone(),
            route: r.to_string(),
        })?;
        routes.push(route.clone());
    }
    let map = Arc::new(m);
    let routes = Arc::new(routes);
    let vehicle = VehicleParams::default();
    // Training (and the export's calibration rollouts) start each episode slightly off the
    // lane centre: without it every episode of a route is the same until the policy samples
    // differently, and the policy never sees how to recover.
    let cfg = EnvConfig {
        start_noise: true,
        ..EnvConfig::default()
    };
    Ok(Box::new(move |_i| {
        Box::new(SimEnv {
            env: Env::new(map.clone(), vehicle, cfg),
            routes: routes.clone(),
            driver: PurePursuit::default(),
        }) as Box<dyn DrivingEnv>
    }))
}

/// The map's full route set (evaluation and calibration use the held-out routes).
pub fn load_map(map: Option<&str>) -> Result<(Arc<Map>, RouteSet), SimEnvError> {
    let name = map.unwrap_or("default").to_string();
    let m = sim::maps::load(&name).map_err(|source| SimEnvError::Map {
        map: name.clone(),
        source: Box::new(source),
    })?;
    let set = RouteSet::default_for(&m).map_err(|source| SimEnvError::Map {
        map: name.clone(),
        source: Box::new(source),
    })?;
    Ok((Arc::new(m), set))
}
