//! Picks the environment family of a run by name (`sim` or `toy`).

use crate::envs::{DrivingEnv, EnvFactory, ToyLane};
use crate::sim_env::{sim_factory, SimEnvError};

#[derive(Debug, thiserror::Error)]
pub enum EnvSelectError {
    #[error("unknown environment {0:?}; expected sim or toy")]
    Unknown(String),
    #[error(transparent)]
    Sim(#[from] SimEnvError),
}

pub fn factory(env: &str, map: Option<&str>) -> Result<Box<EnvFactory>, EnvSelectError> {
    match env {
        "sim" => Ok(sim_factory(map)?),
        "toy" => Ok(Box::new(|_i| {
            Box::new(ToyLane::default()) as Box<dyn DrivingEnv>
        })),
        other => Err(EnvSelectError::Unknown(other.to_string())),
    }
}
