//! The generalist environment, beyond the paper: every episode drives a seeded random route
//! through the lane graph (`sim::random_route`, 100-400 m, junction turns both ways) on one of
//! several maps. The paper's B1..B4 (`sim_env`) stay the default and what the study uses.
//!
//! In [`DrivingEnv`] terms a "training route" is a map: the rollout draws the map per episode
//! as it draws B1..B4, and the episode seed draws the route on it, so runs stay deterministic
//! and resume exactly (the state names the map and the route seed).

use crate::envs::{DrivingEnv, EnvFactory, Obs, StepOut};
use crate::sim_env::{step_out, SimEnvError};
use serde::{Deserialize, Serialize};
use sim::driver::PurePursuit;
use sim::random_route::{RandomRouteConfig, RandomRoutes};
use sim::{Command, Env, EnvConfig, EnvState, Route, VehicleParams};
use std::sync::Arc;

/// Seeds a map must yield a route for when the environment is made (a map without fitting
/// routes is an error at start, not a surprise in the middle of training).
const PROBE_SEEDS: u64 = 16;

/// Seeds tried past a failing one at reset.
const RESET_RETRIES: u64 = 64;

pub struct RandomSimEnv {
    /// One simulator per map.
    envs: Vec<Env>,
    gens: Arc<Vec<RandomRoutes>>,
    current: usize,
    route_seed: u64,
    driver: PurePursuit,
}

#[derive(Serialize, Deserialize)]
struct SavedState {
    map: usize,
    route_seed: u64,
    env: EnvState,
}

impl RandomSimEnv {
    /// The route of `seed` on map `map`; a seed whose walks all fail gives way to the next
    /// (the factory checked that the map has routes).
    fn route(&self, map: usize, seed: u64) -> (u64, Route) {
        for k in 0..RESET_RETRIES {
            let s = seed.wrapping_add(k);
            if let Ok(r) = self.gens[map].route(s) {
                return (s, r);
            }
        }
        panic!(
            "map {}: no random route for seeds {seed}..{}; the factory's probe passed, so the \
             route generator is broken",
            self.gens[map].map().name(),
            seed.wrapping_add(RESET_RETRIES)
        )
    }
}

impl DrivingEnv for RandomSimEnv {
    fn train_routes(&self) -> usize {
        self.gens.len()
    }

    fn route_name(&self, route: usize) -> String {
        format!("random:{}", self.gens[route].map().name())
    }

    fn reset(&mut self, route: usize, seed: u64) -> Obs {
        let (s, r) = self.route(route, seed);
        self.current = route;
        self.route_seed = s;
        let o = self.envs[route].reset(&r, seed);
        Obs {
            frame: o.frame,
            scalars: o.scalars,
        }
    }

    fn step(&mut self, steer: f32, throttle: f32) -> StepOut {
        step_out(self.envs[self.current].step(Command { steer, throttle }))
    }

    fn save_state(&self) -> serde_json::Value {
        serde_json::to_value(SavedState {
            map: self.current,
            route_seed: self.route_seed,
            env: self.envs[self.current].state(),
        })
        .expect("state serialises")
    }

    fn restore(&mut self, state: &serde_json::Value) -> Result<(), String> {
        let st: SavedState = serde_json::from_value(state.clone())
            .map_err(|e| format!("not a random-route simulator state: {e}"))?;
        if st.map >= self.envs.len() {
            return Err(format!(
                "state is on map {} of {}; the run's --map list changed",
                st.map,
                self.envs.len()
            ));
        }
        let route = self.gens[st.map]
            .route(st.route_seed)
            .map_err(|e| format!("cannot rebuild the state's route: {e}"))?;
        self.current = st.map;
        self.route_seed = st.route_seed;
        // `Env::restore` continues an episode of the same route, so start one first.
        self.envs[st.map].reset(&route, 0);
        self.envs[st.map].restore(&st.env);
        Ok(())
    }

    fn expert(&self) -> (f32, f32) {
        let c = self.driver.command(&self.envs[self.current]);
        (c.steer, c.throttle)
    }
}

/// Environments on random routes over `maps` (comma-separated: `default,town01,town02`;
/// `None` is the default map).
pub fn random_factory(maps: Option<&str>) -> Result<Box<EnvFactory>, SimEnvError> {
    let names: Vec<String> = maps
        .unwrap_or("default")
        .split(',')
        .map(|m| m.trim().to_string())
        .filter(|m| !m.is_empty())
        .collect();
    let mut gens = Vec::new();
    for name in &names {
        let m = sim::maps::load(name).map_err(|source| SimEnvError::Map {
            map: name.clone(),
            source: Box::new(source),
        })?;
        let g = RandomRoutes::new(Arc::new(m), RandomRouteConfig::default());
        for seed in 0..PROBE_SEEDS {
            g.route(seed).map_err(|source| SimEnvError::Map {
                map: name.clone(),
                source: Box::new(source),
            })?;
        }
        gens.push(g);
    }
    let gens = Arc::new(gens);
    let vehicle = VehicleParams::default();
    // As on B1..B4: training starts slightly off the lane centre.
    let cfg = EnvConfig {
        start_noise: true,
        ..EnvConfig::default()
    };
    Ok(Box::new(move |_i| {
        Box::new(RandomSimEnv {
            envs: gens
                .iter()
                .map(|g| Env::new(g.map().clone(), vehicle, cfg))
                .collect(),
            gens: gens.clone(),
            current: 0,
            route_seed: 0,
            driver: PurePursuit::default(),
        }) as Box<dyn DrivingEnv>
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn random_routes_differ_per_episode_and_restore_exactly() {
        let f = random_factory(Some("default")).unwrap();
        let mut env = f(0);
        assert_eq!(env.train_routes(), 1);
        assert_eq!(env.route_name(0), "random:default");
        env.reset(0, 1);
        let a = env.save_state();
        env.reset(0, 2);
        let b = env.save_state();
        assert_ne!(a["route_seed"], b["route_seed"]);
        // Drive a few steps, save, drive on; a fresh env restored from the save drives the same.
        for _ in 0..30 {
            env.step(0.1, 0.2);
        }
        let mid = env.save_state();
        let ahead: Vec<f32> = (0..20).map(|_| env.step(-0.1, 0.2).reward).collect();
        let mut other = f(1);
        other.restore(&mid).unwrap();
        let again: Vec<f32> = (0..20).map(|_| other.step(-0.1, 0.2).reward).collect();
        assert_eq!(ahead, again);
    }

    #[test]
    fn an_unknown_map_in_the_list_is_an_error_naming_it() {
        let e = random_factory(Some("default,nowhere.xodr")).err().unwrap();
        assert!(e.to_string().contains("nowhere.xodr"), "{e}");
    }
}
