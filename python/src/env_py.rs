//! `reins._reins.Env`: one simulator, wrapped by `reins.ReinsEnv` (the gymnasium class).

use std::sync::Arc;

use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use crate::convert;
use crate::driving::Driving;
use crate::errors;
use crate::setup::World;

/// One driving environment: `reset(seed)`, `step(action)`, `action_mask()`.
#[pyclass(name = "Env", module = "reins._reins")]
pub struct PyEnv {
    inner: Driving,
}

#[pymethods]
impl PyEnv {
    #[new]
    #[pyo3(signature = (map, routes, action_space, seed, start_noise=None, standstill_throttle=false))]
    fn new(
        py: Python<'_>,
        map: &str,
        routes: &str,
        action_space: &str,
        seed: u64,
        start_noise: Option<bool>,
        standstill_throttle: bool,
    ) -> PyResult<Self> {
        let mut world = py
            .detach(|| World::load(map, routes, action_space, start_noise))
            .map_err(errors::setup)?;
        world.standstill_throttle = standstill_throttle;
        Ok(PyEnv {
            inner: Driving::new(Arc::new(world), seed),
        })
    }

    /// Starts an episode (`seed` restarts the RNG); returns `(observation, info)`.
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> PyResult<Bound<'py, PyTuple>> {
        let inner = &mut self.inner;
        py.detach(|| inner.reset(seed))
            .map_err(|e| errors::sim(&e))?;
        let obs = convert::observation(py, &self.inner)?;
        let info = convert::reset_info(py, &self.inner)?;
        PyTuple::new(py, [obs.into_any(), info.into_any()])
    }

    /// Takes `action`; returns `(observation, reward, terminated, truncated, info)`.
    /// A masked or out-of-range action raises `ValueError` and steps nothing.
    fn step<'py>(&mut self, py: Python<'py>, action: i64) -> PyResult<Bound<'py, PyTuple>> {
        let inner = &mut self.inner;
        let out = py.detach(|| inner.step(action)).map_err(errors::action)?;
        let obs = convert::observation(py, &self.inner)?;
        let info = convert::step_info(py, self.inner.episode_route(), &out)?;
        let (terminated, truncated) = convert::ending(&out);
        (obs, out.reward.total, terminated, truncated, info).into_pyobject(py)
    }

    /// The valid actions now, one bool per action.
    fn action_mask<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        convert::mask(py, &self.inner.mask())
    }

    /// Number of actions.
    #[getter]
    fn n_actions(&self) -> usize {
        self.inner.world().config.action_count()
    }

    /// The action space's label (`rel-0.5`, ...).
    #[getter]
    fn action_space(&self) -> &'static str {
        self.inner.world().config.label()
    }

    /// The loaded map's name.
    #[getter]
    fn map_name(&self) -> String {
        self.inner.world().map.name().to_string()
    }

    /// The routes episodes are drawn from (`["random"]` for random routes).
    #[getter]
    fn route_names(&self) -> Vec<String> {
        self.inner.world().routes.names()
    }

    /// Whether episodes start off the lane centre.
    #[getter]
    fn start_noise(&self) -> bool {
        self.inner.world().start_noise
    }

    /// The current absolute steering, in tenths.
    #[getter]
    fn steer_tenths(&self) -> i8 {
        self.inner.steer_tenths()
    }

    /// The current episode's return and length so far, as a dict `{"r", "l"}`.
    fn episode_stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let (r, l) = self.inner.episode_stats();
        let d = PyDict::new(py);
        d.set_item("r", r)?;
        d.set_item("l", l)?;
        Ok(d)
    }
}
