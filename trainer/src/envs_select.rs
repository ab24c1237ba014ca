//! Picks the environment family of a run by name: `sim` (the paper's training sections B1..B4
//! of one map), `random` (random routes over a comma-separated list of maps, the generalist
//! mode), `mixed` (the same with the maps' paper sections on one episode in four) or `toy`.

use crate::envs::{DrivingEnv, EnvFactory, ToyLane};
use crate::sim_env::{sim_factory, SimEnvError};

#[derive(Debug, thiserror::Error)]
pub enum EnvSelectError {
    #[error("unknown environment {0:?}; expected sim, random, mixed or toy")]
    Unknown(String),
    #[error("--routes {routes} needs --env sim, found --env {env}")]
    RoutesNeedSim { env: String, routes: String },
    #[error(transparent)]
    Sim(#[from] SimEnvError),
}

pub fn factory(env: &str, map: Option<&str>) -> Result<Box<EnvFactory>, EnvSelectError> {
    match env {
        "sim" => Ok(sim_factory(map)?),
        "random" => Ok(crate::random_env::random_factory(map, false)?),
        "mixed" => Ok(crate::random_env::random_factory(map, true)?),
        "toy" => Ok(Box::new(|_i| {
            Box::new(ToyLane::default()) as Box<dyn DrivingEnv>
        })),
        other => Err(EnvSelectError::Unknown(other.to_string())),
    }
}

/// The environment family for the command line's `--env` and `--routes`: random routes are a
/// simulator family of their own (`random`), so a run's `run.json` says which it trained on.
pub fn family(env: &str, routes: &str) -> Result<String, EnvSelectError> {
    match (env, routes) {
        (e, "paper") => Ok(e.to_string()),
        ("sim", r @ ("random" | "mixed")) => Ok(r.into()),
        (e, r) => Err(EnvSelectError::RoutesNeedSim {
            env: e.to_string(),
            routes: r.to_string(),
        }),
    }
}
