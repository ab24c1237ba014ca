//! Environment data as Python objects: observations as numpy arrays, steps as `info` dicts.

use numpy::prelude::*;
use numpy::{PyArray1, PyArrayDyn};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use runtime::actions::Mask;
use sim::bev::FRAME_BYTES;
use sim::RewardTerms;

use crate::driving::{is_truncation, Driving, StepOut, SCALARS, STACK};

/// Side of a BEV frame in pixels.
pub const SIDE: usize = 64;

/// `n` stacked observations' frames, `(n, STACK, 64, 64, 3)` (`n = None`: one, unbatched).
pub fn frames<'py>(
    py: Python<'py>,
    data: Vec<u8>,
    n: Option<usize>,
) -> PyResult<Bound<'py, PyArrayDyn<u8>>> {
    let a = PyArray1::from_vec(py, data);
    match n {
        Some(n) => a.reshape(vec![n, STACK, SIDE, SIDE, 3]),
        None => a.reshape(vec![STACK, SIDE, SIDE, 3]),
    }
}

/// Scalars, `(n, 5)` or `(5,)`.
pub fn scalars<'py>(
    py: Python<'py>,
    data: Vec<f32>,
    n: Option<usize>,
) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
    let a = PyArray1::from_vec(py, data);
    match n {
        Some(n) => a.reshape(vec![n, SCALARS]),
        None => a.reshape(vec![SCALARS]),
    }
}

/// One environment's observation as the `{"frames", "scalars"}` dict.
pub fn observation<'py>(py: Python<'py>, d: &Driving) -> PyResult<Bound<'py, PyDict>> {
    obs_dict(py, d.frames().to_vec(), d.scalars().to_vec())
}

pub fn obs_dict<'py>(py: Python<'py>, f: Vec<u8>, s: Vec<f32>) -> PyResult<Bound<'py, PyDict>> {
    debug_assert_eq!(f.len(), STACK * FRAME_BYTES);
    let o = PyDict::new(py);
    o.set_item("frames", frames(py, f, None)?)?;
    o.set_item("scalars", scalars(py, s, None)?)?;
    Ok(o)
}

pub fn mask<'py>(py: Python<'py>, m: &Mask) -> Bound<'py, PyArray1<bool>> {
    PyArray1::from_slice(py, m.as_slice())
}

pub fn reward_terms<'py>(py: Python<'py>, r: &RewardTerms) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("lane", r.lane)?;
    d.set_item("heading", r.heading)?;
    d.set_item("speed", r.speed)?;
    d.set_item("lane_invasion", r.lane_invasion)?;
    d.set_item("goal_progress", r.goal_progress)?;
    d.set_item("goal_bonus", r.goal_bonus)?;
    d.set_item("overridden", r.overridden)?;
    d.set_item("total", r.total)?;
    Ok(d)
}

/// The `info` of `reset`: the episode's route and seed.
pub fn reset_info<'py>(py: Python<'py>, d: &Driving) -> PyResult<Bound<'py, PyDict>> {
    episode_info(py, d.episode_route())
}

fn episode_info<'py>(py: Python<'py>, ep: Option<(&str, u64)>) -> PyResult<Bound<'py, PyDict>> {
    let info = PyDict::new(py);
    if let Some((route, seed)) = ep {
        info.set_item("route", route)?;
        info.set_item("episode_seed", seed)?;
    }
    Ok(info)
}

/// The `info` of `step` in episode `ep` (route, seed): reward terms, termination reason,
/// command and measurements.
pub fn step_info<'py>(
    py: Python<'py>,
    ep: Option<(&str, u64)>,
    s: &StepOut,
) -> PyResult<Bound<'py, PyDict>> {
    let info = episode_info(py, ep)?;
    info.set_item("reward_terms", reward_terms(py, &s.reward)?)?;
    info.set_item("termination", s.termination.map(|t| t.name()))?;
    info.set_item("is_success", s.termination.is_some_and(|t| t.is_success()))?;
    info.set_item("steer", s.command.steer())?;
    info.set_item("throttle", s.command.throttle())?;
    let m = &s.info;
    info.set_item("speed_kmh", m.speed_kmh)?;
    info.set_item("lane_offset_m", m.lane_offset_m)?;
    info.set_item("heading_err_rad", m.heading_err_rad)?;
    info.set_item("distance_to_goal_m", m.distance_to_goal_m)?;
    info.set_item("lane_invasions", m.lane_invasions)?;
    info.set_item("collision", m.collision)?;
    info.set_item("steps", m.steps)?;
    info.set_item("pose", (m.pose.x, m.pose.y, m.pose.yaw))?;
    Ok(info)
}

/// gymnasium's `(terminated, truncated)` of a step.
pub fn ending(s: &StepOut) -> (bool, bool) {
    match s.termination {
        Some(t) if is_truncation(t) => (false, true),
        Some(_) => (true, false),
        None => (false, false),
    }
}
