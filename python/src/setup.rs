//! What `make_env` is given, checked and loaded once: the map, where each episode's route
//! comes from, and the action space. Shared (read-only) by every environment of a `VecEnv`.

use std::path::Path;
use std::sync::Arc;

use runtime::actions::ActionConfig;
use sim::random_route::{RandomRouteConfig, RandomRoutes};
use sim::{Map, Route, RouteSet, SimError};

/// SPEC §7: the training route A split into four sections, one drawn per episode (the
/// trainer's `sim_env::TRAIN_ROUTES`).
pub const TRAIN_ROUTES: [&str; 4] = ["B1", "B2", "B3", "B4"];

/// Seeds a map must give a random route for when the environment is made, as the trainer's
/// random-route environment checks: a map without fitting routes fails at once.
const PROBE_SEEDS: u64 = 16;

/// Seeds tried past a failing one at reset (the trainer's `random_env` does the same).
const RESET_RETRIES: u64 = 64;

/// Where each episode's route comes from.
pub enum RouteSource {
    /// One of these, drawn per episode (a single route is always that route).
    Named(Vec<Route>),
    /// A seeded random route through the lane graph, new each episode.
    Random(RandomRoutes),
}

impl RouteSource {
    /// How many choices the per-episode draw picks from (random routes: one map).
    pub fn choices(&self) -> usize {
        match self {
            RouteSource::Named(r) => r.len(),
            RouteSource::Random(_) => 1,
        }
    }

    /// The route of choice `k` for an episode seeded with `seed`.
    pub fn route(&self, k: usize, seed: u64) -> Result<Route, SimError> {
        match self {
            RouteSource::Named(r) => Ok(r[k.min(r.len() - 1)].clone()),
            RouteSource::Random(g) => {
                let mut err = match g.route(seed) {
                    Ok(r) => return Ok(r),
                    Err(e) => e,
                };
                for i in 1..RESET_RETRIES {
                    match g.route(seed.wrapping_add(i)) {
                        Ok(r) => return Ok(r),
                        Err(e) => err = e,
                    }
                }
                Err(err)
            }
        }
    }

    /// The route names the environment drives (`["random"]` for random routes).
    pub fn names(&self) -> Vec<String> {
        match self {
            RouteSource::Named(r) => r.iter().map(|r| r.name.clone()).collect(),
            RouteSource::Random(_) => vec!["random".into()],
        }
    }
}

/// A bad `make_env` argument or a file that would not load.
#[derive(Debug)]
pub enum SetupError {
    /// An argument outside what is accepted (Python `ValueError`).
    Value(String),
    /// A file that should exist does not (Python `FileNotFoundError`).
    NotFound(String),
    /// A file that exists but is not usable (`reins.ReinsError`).
    Invalid(String),
}

/// Everything the environments of one `make_env`/`make_vec_env` share.
pub struct World {
    pub map: Arc<Map>,
    pub routes: RouteSource,
    pub config: ActionConfig,
    /// Start episodes off the lane centre (the trainer does on B1..B4 and random routes).
    pub start_noise: bool,
    /// The standstill rule (`reins train --standstill-throttle`): below 1 km/h the coasting
    /// actions are masked. Off after `load`, as in the paper.
    pub standstill_throttle: bool,
}

impl World {
    /// Loads `map` and resolves `routes` ("train", "random", or route names separated by
    /// commas) and `action_space` (a label such as `rel-0.5`, case-insensitive).
    /// `start_noise: None` takes the trainer's choice: on for "train" and "random", off for
    /// named routes (evaluation and `reins run` start on the lane centre).
    pub fn load(
        map: &str,
        routes: &str,
        action_space: &str,
        start_noise: Option<bool>,
    ) -> Result<World, SetupError> {
        let config = parse_action_space(action_space)?;
        let map = Arc::new(load_map(map)?);
        let spec = routes.trim();
        let (source, noise) = match spec.to_ascii_lowercase().as_str() {
            "train" => (named(&map, &TRAIN_ROUTES, "train")?, true),
            "random" => (random(&map)?, true),
            _ => {
                let names: Vec<&str> = spec.split(',').map(str::trim).collect();
                if names.iter().any(|n| n.is_empty()) {
                    return Err(SetupError::Value(format!(
                        "routes: expected \"train\", \"random\" or route names separated by \
                         commas, found {routes:?}"
                    )));
                }
                (named(&map, &names, spec)?, false)
            }
        };
        Ok(World {
            map,
            routes: source,
            config,
            start_noise: start_noise.unwrap_or(noise),
            standstill_throttle: false,
        })
    }
}

/// Parses an action-space label.
pub fn parse_action_space(label: &str) -> Result<ActionConfig, SetupError> {
    ActionConfig::from_label(label.trim()).ok_or_else(|| {
        let known: Vec<&str> = ActionConfig::ALL.iter().map(|c| c.label()).collect();
        SetupError::Value(format!(
            "action_space: expected one of {}, found {label:?}",
            known.join(", ")
        ))
    })
}

/// `default`, a CARLA town name (from the shared maps folder) or a path to a `.xodr`.
fn load_map(name: &str) -> Result<Map, SetupError> {
    let key = name.trim().to_ascii_lowercase();
    let known = key == "default" || sim::maps::TOWNS.iter().any(|(n, _)| *n == key);
    if !known && !Path::new(name).is_file() {
        let towns: Vec<&str> = sim::maps::TOWNS.iter().map(|(n, _)| *n).collect();
        return Err(SetupError::Value(format!(
            "map: expected default, {} or the path of a .xodr file, found {name:?} (no such file)",
            towns.join(", ")
        )));
    }
    sim::maps::load(name).map_err(|e| match e {
        SimError::MapNotFound { .. } => SetupError::NotFound(e.to_string()),
        e => SetupError::Invalid(e.to_string()),
    })
}

/// The map's shipped route set.
fn route_set(map: &Map) -> Result<RouteSet, SetupError> {
    RouteSet::default_for(map).map_err(|e| match e {
        SimError::NoRoutes { .. } => SetupError::Value(format!(
            "routes: map {:?} has no route set; use routes=\"random\" ({e})",
            map.name()
        )),
        e => SetupError::Invalid(e.to_string()),
    })
}

fn named(map: &Map, names: &[&str], spec: &str) -> Result<RouteSource, SetupError> {
    let set = route_set(map)?;
    let mut routes = Vec::with_capacity(names.len());
    for &n in names {
        // Route names are matched as written in the routes file, then case-insensitively.
        let r = set
            .get(n)
            .or_else(|| set.routes().iter().find(|r| r.name.eq_ignore_ascii_case(n)));
        let Some(r) = r else {
            let have: Vec<&str> = set.routes().iter().map(|r| r.name.as_str()).collect();
            return Err(SetupError::Value(format!(
                "routes {spec:?}: map {:?} has no route {n:?}; expected \"train\", \"random\" \
                 or some of: {}",
                map.name(),
                have.join(", ")
            )));
        };
        routes.push(r.clone());
    }
    Ok(RouteSource::Named(routes))
}

fn random(map: &Arc<Map>) -> Result<RouteSource, SetupError> {
    let g = RandomRoutes::new(map.clone(), RandomRouteConfig::default());
    for seed in 0..PROBE_SEEDS {
        g.route(seed)
            .map_err(|e| SetupError::Invalid(format!("routes \"random\": {e}")))?;
    }
    Ok(RouteSource::Random(g))
}
