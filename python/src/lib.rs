//! `reins._reins`: the Rust half of the `reins` Python package (the Python half, in
//! `reins/`, makes the gymnasium and SB3 classes from it).
//!
//! - [`env_py::PyEnv`] / [`vec_env_py::PyVecEnv`]: the simulator as the trainer's
//!   environment ([`driving::Driving`]: action index -> `runtime::actions` -> `sim::Env`),
//!   one, or N stepped in parallel with the GIL released;
//! - [`policy_py::PyPolicy`]: a policy file run by the integer runtime;
//! - [`log_py`]: `read_log` and `replay` over the `mcap_log` crate;
//! - [`errors`]: Rust errors as `ValueError`, `FileNotFoundError` or `reins.ReinsError`.
// No unsafe code of its own: what PyO3 generates it allows itself.
#![forbid(unsafe_code)]

mod convert;
mod driving;
mod env_py;
mod errors;
mod log_py;
mod policy_py;
mod setup;
mod vec_env_py;

use pyo3::prelude::*;

#[pymodule]
fn _reins(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<env_py::PyEnv>()?;
    m.add_class::<vec_env_py::PyVecEnv>()?;
    m.add_class::<policy_py::PyPolicy>()?;
    m.add_class::<log_py::PyDivergence>()?;
    m.add_function(wrap_pyfunction!(log_py::replay, m)?)?;
    m.add_function(wrap_pyfunction!(log_py::read_log, m)?)?;
    m.add("ReinsError", m.py().get_type::<errors::ReinsError>())?;
    let labels: Vec<&str> = runtime::actions::ActionConfig::ALL
        .iter()
        .map(|c| c.label())
        .collect();
    m.add("ACTION_SPACES", labels)?;
    let maps: Vec<&str> = std::iter::once("default")
        .chain(sim::maps::TOWNS.iter().map(|(n, _)| *n))
        .collect();
    m.add("MAPS", maps)?;
    m.add("STACK", driving::STACK)?;
    Ok(())
}
