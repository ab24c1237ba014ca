//! Rust errors as Python exceptions: a bad argument is a `ValueError`, a missing file a
//! `FileNotFoundError`, a file or log that is not what it should be a `reins.ReinsError`.
//! Every message names the file (where there is one), what was expected and what was found.

use std::error::Error;
use std::path::Path;

use pyo3::exceptions::{PyException, PyFileNotFoundError, PyValueError};
use pyo3::PyErr;

use crate::driving::ActionError;
use crate::setup::SetupError;

pyo3::create_exception!(
    reins,
    ReinsError,
    PyException,
    "A reins file, log or simulator failure: the message names the file and the problem."
);

/// `e` and its sources, `: `-separated (the sources carry the OS or parser detail).
pub fn chain(e: &dyn Error) -> String {
    let mut s = e.to_string();
    let mut src = e.source();
    while let Some(c) = src {
        let t = c.to_string();
        // thiserror messages often repeat their source's text already.
        if !s.contains(&t) {
            s.push_str(": ");
            s.push_str(&t);
        }
        src = c.source();
    }
    s
}

pub fn setup(e: SetupError) -> PyErr {
    match e {
        SetupError::Value(m) => PyValueError::new_err(m),
        SetupError::NotFound(m) => PyFileNotFoundError::new_err(m),
        SetupError::Invalid(m) => ReinsError::new_err(m),
    }
}

pub fn action(e: ActionError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

pub fn sim(e: &sim::SimError) -> PyErr {
    ReinsError::new_err(chain(e))
}

/// Reading `path` (a `what`, e.g. "policy file") failed.
pub fn read(path: &Path, what: &str, e: std::io::Error) -> PyErr {
    let msg = format!("{}: cannot read the {what}: {e}", path.display());
    if e.kind() == std::io::ErrorKind::NotFound {
        PyFileNotFoundError::new_err(msg)
    } else {
        ReinsError::new_err(msg)
    }
}

/// A log error; an I/O error that is a missing file is a `FileNotFoundError`.
pub fn log(e: &mcap_log::LogError) -> PyErr {
    if let mcap_log::LogError::Io { source, .. } = e {
        if source.kind() == std::io::ErrorKind::NotFound {
            return PyFileNotFoundError::new_err(chain(e));
        }
    }
    ReinsError::new_err(chain(e))
}
