//! The generalist environment, beyond the paper: every episode drives a seeded random route
//! through the lane graph (`sim::random_route`, 100-400 m, junction turns both ways) on one of
//! several maps. The paper's B1..B4 (`sim_env`) stay the default and what the study uses.
//!
//! In [`DrivingEnv`] terms a "training route" is a map: the rollout draws the map per episode
//! as it draws B1..B4, and the episode seed draws the route on it, so runs stay deterministic
//! and resume exactly (the state names the map and the route seed).
//!
//! The mixed variant (`--routes mixed`) drives, on one episode in [`SECTION_SHARE`] of a map
//! that has a route file, one of its paper sections B1..B4 instead. Random walks show any one
//! junction sequence rarely: Town07's roundabout, entered, passed and left as route A does,
//! is in about 1 % of its random routes (`cargo run -p sim --release --example coverage --
//! town07`), where the paper's B1 holds it on a quarter of all episodes.

use crate::envs::{DrivingEnv, EnvFactory, Obs, StepOut};
use crate::sim_env::{step_out, SimEnvError, TRAIN_ROUTES};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use sim::driver::PurePursuit;
use sim::random_route::{RandomRouteConfig, RandomRoutes};
use sim::{Command, Env, EnvConfig, EnvState, Route, RouteSet, VehicleParams};
use std::sync::Arc;

/// Seeds a map must yield a route for when the environment is made (a map without fitting
/// routes is an error at start, not a surprise in the middle of training).
const PROBE_SEEDS: u64 = 16;

/// Seeds tried past a failing one at reset.
const RESET_RETRIES: u64 = 64;

/// In the mixed variant, one episode in this many drives a paper section.
pub const SECTION_SHARE: u64 = 4;

/// The random stream of an episode seed that decides a mixed episode (apart from the walk's).
const MIX_STREAM: u64 = 1 << 40;

pub struct RandomSimEnv {
    /// One simulator per map.
    envs: Vec<Env>,
    gens: Arc<Vec<RandomRoutes>>,
    /// Per map, the paper sections a mixed run also drives (empty: random routes only).
    sections: Arc<Vec<Vec<Route>>>,
    current: usize,
    route_seed: u64,
    section: Option<usize>,
    driver: PurePursuit,
}

#[derive(Serialize, Deserialize)]
struct SavedState {
    map: usize,
    route_seed: u64,
    /// The paper section driven instead of the random route (mixed runs).
    #[serde(default)]
    section: Option<usize>,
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
        let secs = &self.sections[route];
        let mut mix = ChaCha8Rng::seed_from_u64(seed);
        mix.set_stream(MIX_STREAM);
        let section = (!secs.is_empty() && mix.gen_range(0..SECTION_SHARE) == 0)
            .then(|| mix.gen_range(0..secs.len()));
        let (s, r) = match section {
            Some(i) => (seed, secs[i].clone()),
            None => self.route(route, seed),
        };
        self.current = route;
        self.route_seed = s;
        self.section = section;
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
            section: self.section,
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
        let route = match st.section {
            Some(i) => self.sections[st.map].get(i).cloned().ok_or_else(|| {
                format!(
                    "state drives section {i} of map {}, which has {}; the run's --routes changed",
                    st.map,
                    self.sections[st.map].len()
                )
            })?,
            None => self.gens[st.map]
                .route(st.route_seed)
                .map_err(|e| format!("cannot rebuild the state's route: {e}"))?,
        };
        self.current = st.map;
        self.route_seed = st.route_seed;
        self.section = st.section;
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
/// `None` is the default map); `mixed` adds the paper sections of every map that has them
/// (module doc).
pub fn random_factory(maps: Option<&str>, mixed: bool) -> Result<Box<EnvFactory>, SimEnvError> {
    let names: Vec<String> = maps
        .unwrap_or("default")
        .split(',')
        .map(|m| m.trim().to_string())
        .filter(|m| !m.is_empty())
        .collect();
    let mut gens = Vec::new();
    let mut sections = Vec::new();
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
        let secs = if mixed {
            paper_sections(name, g.map())?
        } else {
            Vec::new()
        };
        sections.push(secs);
        gens.push(g);
    }
    let gens = Arc::new(gens);
    let sections = Arc::new(sections);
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
            sections: sections.clone(),
            current: 0,
            route_seed: 0,
            section: None,
            driver: PurePursuit::default(),
        }) as Box<dyn DrivingEnv>
    }))
}

/// The paper's training sections B1..B4 of map `name`, or none where its route set lacks them
/// (a map without a route file trains on random routes only).
fn paper_sections(name: &str, map: &Arc<sim::Map>) -> Result<Vec<Route>, SimEnvError> {
    let set = match RouteSet::default_for(map) {
        Ok(set) => set,
        Err(sim::SimError::NoRoutes { .. }) => return Ok(Vec::new()),
        Err(source) => {
            return Err(SimEnvError::Map {
                map: name.to_string(),
                source: Box::new(source),
            })
        }
    };
    Ok(TRAIN_ROUTES
        .iter()
        .map(|r| set.get(r).cloned())
        .collect::<Option<Vec<_>>>()
        .unwrap_or_default())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn random_routes_differ_per_episode_and_restore_exactly() {
        let f = random_factory(Some("default"), false).unwrap();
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
    fn a_mixed_run_drives_paper_sections_on_a_quarter_of_episodes_and_restores_them() {
        let f = random_factory(Some("default"), true).unwrap();
        let mut env = f(0);
        let mut on_section = Vec::new();
        for seed in 0..80 {
            env.reset(0, seed);
            if env.save_state()["section"].is_u64() {
                on_section.push(seed);
            }
        }
        assert!(
            (10..=32).contains(&on_section.len()),
            "{} of 80 episodes on a section: {on_section:?}",
            on_section.len()
        );
        // Without mixing, never.
        let mut plain = random_factory(Some("default"), false).unwrap()(0);
        plain.reset(0, on_section[0]);
        assert!(plain.save_state()["section"].is_null());
        // A section episode resumes on its section.
        env.reset(0, on_section[0]);
        for _ in 0..25 {
            env.step(0.05, 0.2);
        }
        let mid = env.save_state();
        let ahead: Vec<f32> = (0..20).map(|_| env.step(0.0, 0.2).reward).collect();
        let mut other = f(1);
        other.restore(&mid).unwrap();
        let again: Vec<f32> = (0..20).map(|_| other.step(0.0, 0.2).reward).collect();
        assert_eq!(ahead, again);
    }

    #[test]
    fn a_mixed_run_on_a_map_without_route_file_drives_random_routes_only() {
        let dir = tempfile::tempdir().unwrap();
        let xodr = dir.path().join("unlisted.xodr");
        let src =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures/maps/default.xodr");
        std::fs::copy(src, &xodr).unwrap();
        let f = random_factory(Some(xodr.to_str().unwrap()), true).unwrap();
        let mut env = f(0);
        for seed in 0..40 {
            env.reset(0, seed);
            assert!(env.save_state()["section"].is_null(), "seed {seed}");
        }
    }

    #[test]
    fn an_unknown_map_in_the_list_is_an_error_naming_it() {
        let e = random_factory(Some("default,nowhere.xodr"), false)
            .err()
            .unwrap();
        assert!(e.to_string().contains("nowhere.xodr"), "{e}");
    }
}
