//! `reins._reins.VecEnv`: N simulators stepped in parallel on rayon's threads with the GIL
//! released, resetting finished episodes at once (the SB3 `VecEnv` contract; the final
//! observation goes into that environment's info as `terminal_observation`).

use std::sync::Arc;

use numpy::{PyArray1, PyArray2, PyReadonlyArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};
use rayon::prelude::*;
use sim::bev::FRAME_BYTES;

use crate::convert;
use crate::driving::{Driving, StepOut, SCALARS, STACK};
use crate::errors;
use crate::setup::World;

const OBS_BYTES: usize = STACK * FRAME_BYTES;

/// What one environment's step left behind for the Python side.
struct Stepped {
    out: StepOut,
    /// The route and seed of the episode the step belongs to.
    route: (String, u64),
    /// The episode ended: its final observation, return and length (the environment has
    /// already started the next one).
    ended: Option<(Vec<u8>, [f32; SCALARS], f64, u32)>,
}

/// N environments on one map: `reset`, `step(actions)`, `action_masks()`.
#[pyclass(name = "VecEnv", module = "reins._reins")]
pub struct PyVecEnv {
    envs: Vec<Driving>,
}

#[pymethods]
impl PyVecEnv {
    /// `n` environments; environment `i`'s RNG starts from `seed + i`.
    #[new]
    #[pyo3(signature = (n, map, routes, action_space, seed, start_noise=None, standstill_throttle=false))]
    fn new(
        py: Python<'_>,
        n: usize,
        map: &str,
        routes: &str,
        action_space: &str,
        seed: u64,
        start_noise: Option<bool>,
        standstill_throttle: bool,
    ) -> PyResult<Self> {
        if n == 0 {
            return Err(PyValueError::new_err(
                "n: expected at least one environment, found 0",
            ));
        }
        let mut world = py
            .detach(|| World::load(map, routes, action_space, start_noise))
            .map_err(errors::setup)?;
        world.standstill_throttle = standstill_throttle;
        let world = Arc::new(world);
        let envs = (0..n)
            .map(|i| Driving::new(world.clone(), seed.wrapping_add(i as u64)))
            .collect();
        Ok(PyVecEnv { envs })
    }

    /// Resets every environment (`seeds[i]`, where given, restarts environment `i`'s RNG);
    /// returns `(observations, infos)`.
    #[pyo3(signature = (seeds=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seeds: Option<Vec<Option<u64>>>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let n = self.envs.len();
        let seeds = seeds.unwrap_or_else(|| vec![None; n]);
        if seeds.len() != n {
            return Err(PyValueError::new_err(format!(
                "seeds: expected {n} (one per environment), found {}",
                seeds.len()
            )));
        }
        let envs = &mut self.envs;
        py.detach(|| {
            envs.par_iter_mut()
                .zip(seeds)
                .try_for_each(|(e, s)| e.reset(s))
        })
        .map_err(|e| errors::sim(&e))?;
        let infos = PyList::empty(py);
        for e in &self.envs {
            infos.append(convert::reset_info(py, e)?)?;
        }
        (self.observations(py)?, infos).into_pyobject(py)
    }

    /// Takes one action per environment; returns `(observations, rewards, terminated,
    /// truncated, infos)`. Every action is checked before any environment steps: a masked or
    /// out-of-range one raises `ValueError` naming the environment, and nothing moves.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray1<'py, i64>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let n = self.envs.len();
        let actions = actions.as_array().to_vec();
        if actions.len() != n {
            return Err(PyValueError::new_err(format!(
                "actions: expected {n} (one per environment), found {}",
                actions.len()
            )));
        }
        for (i, (e, &a)) in self.envs.iter().zip(&actions).enumerate() {
            e.check(a)
                .map_err(|err| PyValueError::new_err(format!("environment {i}: {err}")))?;
        }
        let envs = &mut self.envs;
        let stepped: Vec<Result<Stepped, String>> = py.detach(|| {
            envs.par_iter_mut()
                .zip(actions)
                .map(|(e, a)| step_one(e, a))
                .collect()
        });
        let mut rewards = Vec::with_capacity(n);
        let mut terminated = Vec::with_capacity(n);
        let mut truncated = Vec::with_capacity(n);
        let infos = PyList::empty(py);
        for (i, (r, e)) in stepped.into_iter().zip(&self.envs).enumerate() {
            let s = r.map_err(|m| errors::ReinsError::new_err(format!("environment {i}: {m}")))?;
            let (term, trunc) = convert::ending(&s.out);
            rewards.push(s.out.reward.total);
            terminated.push(term);
            truncated.push(trunc);
            let info = convert::step_info(py, Some((&s.route.0, s.route.1)), &s.out)?;
            if let Some((frames, scalars, ret, len)) = s.ended {
                info.set_item(
                    "terminal_observation",
                    convert::obs_dict(py, frames, scalars.to_vec())?,
                )?;
                let ep = PyDict::new(py);
                ep.set_item("r", ret)?;
                ep.set_item("l", len)?;
                info.set_item("episode", ep)?;
                info.set_item("reset_info", convert::reset_info(py, e)?)?;
            }
            infos.append(info)?;
        }
        (
            self.observations(py)?,
            PyArray1::from_vec(py, rewards),
            PyArray1::from_vec(py, terminated),
            PyArray1::from_vec(py, truncated),
            infos,
        )
            .into_pyobject(py)
    }

    /// The valid actions of every environment, `(n, actions)` bools.
    fn action_masks<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<bool>>> {
        let rows: Vec<Vec<bool>> = self
            .envs
            .iter()
            .map(|e| e.mask().as_slice().to_vec())
            .collect();
        PyArray2::from_vec2(py, &rows).map_err(|e| errors::ReinsError::new_err(e.to_string()))
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.envs.len()
    }

    #[getter]
    fn n_actions(&self) -> usize {
        self.world().config.action_count()
    }

    #[getter]
    fn action_space(&self) -> &'static str {
        self.world().config.label()
    }

    #[getter]
    fn map_name(&self) -> String {
        self.world().map.name().to_string()
    }

    #[getter]
    fn route_names(&self) -> Vec<String> {
        self.world().routes.names()
    }
}

impl PyVecEnv {
    fn world(&self) -> &Arc<World> {
        // `new` refuses n = 0.
        self.envs[0].world()
    }

    fn observations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let n = self.envs.len();
        let mut f = Vec::with_capacity(n * OBS_BYTES);
        let mut s = Vec::with_capacity(n * SCALARS);
        for e in &self.envs {
            f.extend_from_slice(e.frames());
            s.extend_from_slice(&e.scalars());
        }
        let o = PyDict::new(py);
        o.set_item("frames", convert::frames(py, f, Some(n))?)?;
        o.set_item("scalars", convert::scalars(py, s, Some(n))?)?;
        Ok(o)
    }
}

/// Steps one environment (its action was checked) and restarts it if the episode ended.
fn step_one(e: &mut Driving, action: i64) -> Result<Stepped, String> {
    let out = e.step(action).map_err(|err| err.to_string())?;
    let route = e
        .episode_route()
        .map_or((String::new(), 0), |(r, s)| (r.to_string(), s));
    let ended = if out.termination.is_some() {
        let (ret, len) = e.episode_stats();
        let last = (e.frames().to_vec(), e.scalars(), ret, len);
        e.reset(None).map_err(|err| errors::chain(&err))?;
        Some(last)
    } else {
        None
    };
    Ok(Stepped { out, route, ended })
}
