//! `reins.Policy`: a policy file run by the integer runtime, exactly as `reins run` runs it
//! (`runtime::Policy::step` on the newest frame and the scalars; the runtime keeps the
//! frame history and the steering state).

use std::path::PathBuf;

use numpy::prelude::*;
use numpy::{PyArray1, PyReadonlyArrayDyn};
use ouroboros::self_referencing;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use runtime::{Decision, Policy, FRAME_BYTES, FRAME_SHAPE, SCALARS};

use crate::errors::{self, ReinsError};

/// The runtime borrows its file and arena; this keeps all three together.
#[self_referencing]
struct Loaded {
    file: Vec<u8>,
    arena: Vec<u8>,
    #[borrows(file, mut arena)]
    #[covariant]
    policy: Policy<'this>,
}

/// A loaded policy file.
#[pyclass(name = "Policy", module = "reins._reins")]
pub struct PyPolicy {
    loaded: Loaded,
    path: PathBuf,
}

#[pymethods]
impl PyPolicy {
    /// Loads and validates the policy file at `path`.
    #[new]
    fn new(path: PathBuf) -> PyResult<Self> {
        let file = std::fs::read(&path).map_err(|e| errors::read(&path, "policy file", e))?;
        let bad = |e: runtime::Error| {
            ReinsError::new_err(format!(
                "{}: not a usable reins policy file: {e}",
                path.display()
            ))
        };
        let arena = vec![0u8; Policy::arena_bytes(&file).map_err(bad)?];
        let loaded = LoadedTryBuilder {
            file,
            arena,
            policy_builder: |file: &Vec<u8>, arena: &mut Vec<u8>| Policy::new(file, arena),
        }
        .try_build()
        .map_err(bad)?;
        Ok(PyPolicy { loaded, path })
    }

    /// One control step on the newest `frame` (uint8, 64 x 64 x 3) and the five `scalars`;
    /// returns `(action, mask, logits, value)`: the chosen action, the valid actions it was
    /// chosen from, the raw int32 logits and the value estimate.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        frame: PyReadonlyArrayDyn<'py, u8>,
        scalars: Vec<f32>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let shape = frame.shape();
        let expected = FRAME_SHAPE.map(usize::from);
        if shape != expected {
            return Err(PyValueError::new_err(format!(
                "frame: expected a uint8 array of shape {}, found shape {}",
                tuple(&expected),
                tuple(shape)
            )));
        }
        let mut pixels = Box::new([0u8; FRAME_BYTES]);
        for (d, s) in pixels.iter_mut().zip(frame.as_array().iter()) {
            *d = *s;
        }
        let scalars: [f32; SCALARS] = scalars.as_slice().try_into().map_err(|_| {
            PyValueError::new_err(format!(
                "scalars: expected {SCALARS} numbers (throttle, speed, steer, lane offset, \
                 heading), found {}",
                scalars.len()
            ))
        })?;
        let d = self
            .loaded
            .with_policy_mut(|p| py.detach(|| p.step(&pixels, &scalars)));
        decision_tuple(py, &d)
    }

    /// The frame latent the encoder computed at the last `step` (dequantized float32, one
    /// value per latent channel; zeros before the first step): the frozen encoder's features,
    /// for a features extractor trained elsewhere (the SB3 cross-check).
    fn latent<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        let p = self.loaded.borrow_policy();
        let id = p.file().header.io.latent;
        let t = p.file().tensors()[id as usize];
        let bytes = p.tensor_bytes(id).unwrap_or(&[]);
        let zp = t.zero_point as f32;
        let v: Vec<f32> = match t.dtype {
            model_format::DType::I16 => bytes
                .chunks_exact(2)
                .map(|b| (f32::from(i16::from_le_bytes([b[0], b[1]])) - zp) * t.scale)
                .collect(),
            model_format::DType::I32 => bytes
                .chunks_exact(4)
                .map(|b| (i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f32 - zp) * t.scale)
                .collect(),
            model_format::DType::I8 => bytes
                .iter()
                .map(|&b| (f32::from(b as i8) - zp) * t.scale)
                .collect(),
        };
        PyArray1::from_vec(py, v)
    }

    /// Starts a new episode: steering back to 0.0, and the next frame fills the history.
    fn reset(&mut self) {
        self.loaded.with_policy_mut(|p| p.reset());
    }

    /// The action space's label (`rel-0.5`, ...).
    #[getter]
    fn action_space(&self) -> &'static str {
        self.loaded.borrow_policy().config().label()
    }

    /// Number of actions.
    #[getter]
    fn n_actions(&self) -> usize {
        self.loaded.borrow_policy().config().action_count()
    }

    /// The steering the next mask is computed from, in tenths.
    #[getter]
    fn steer_tenths(&self) -> i8 {
        self.loaded.borrow_policy().steer_state().steer_tenths
    }

    /// The file's CRC-32 (what a log records as `policy_crc`).
    #[getter]
    fn crc(&self) -> u32 {
        self.loaded.borrow_policy().file().crc
    }

    #[getter]
    fn path(&self) -> PathBuf {
        self.path.clone()
    }

    fn __repr__(&self) -> String {
        format!(
            "Policy({:?}, action_space={:?}, crc={:#010x})",
            self.path.display().to_string(),
            self.action_space(),
            self.crc()
        )
    }
}

fn tuple(dims: &[usize]) -> String {
    let parts: Vec<String> = dims.iter().map(usize::to_string).collect();
    if parts.len() == 1 {
        format!("({},)", parts[0])
    } else {
        format!("({})", parts.join(", "))
    }
}

/// `(action, mask, logits, value)` of a decision.
fn decision_tuple<'py>(py: Python<'py>, d: &Decision) -> PyResult<Bound<'py, PyTuple>> {
    (
        d.action,
        PyArray1::from_slice(py, d.mask.as_slice()),
        PyArray1::from_slice(py, d.logits()),
        d.value_f32(),
    )
        .into_pyobject(py)
}
