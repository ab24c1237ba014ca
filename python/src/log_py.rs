//! `reins.read_log` and `reins.replay`: the MCAP logs of `reins run`, read and replayed by
//! the `mcap_log` crate (the same code as `reins replay`).

use std::collections::HashMap;
use std::path::PathBuf;

use mcap_log::read::Msg;
use mcap_log::schema::{DecisionMsg, RewardMsg, ScalarsMsg};
use mcap_log::{LogError, LogEvent, LogReader, ReplayOptions, RunMeta};
use numpy::prelude::*;
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use runtime::FRAME_BYTES;

use crate::convert::SIDE;
use crate::errors::{self, ReinsError};

/// The first decision a replay got differently, and how many did.
#[pyclass(name = "Divergence", module = "reins._reins", frozen, get_all)]
pub struct PyDivergence {
    /// Episode and step within it of the first divergence.
    episode: u32,
    index: u32,
    /// Decisions replayed before it, over all episodes.
    step: u64,
    /// The first field that differs (`action`, `mask`, `logits`, `value`, ...).
    field: &'static str,
    logged: String,
    replayed: String,
    /// Decisions that diverged, and decisions replayed, in the whole log.
    count: u64,
    decisions: u64,
}

#[pymethods]
impl PyDivergence {
    fn __repr__(&self) -> String {
        format!(
            "Divergence(episode={}, index={}, step={}, field={}, logged={}, replayed={}, \
             count={}, decisions={})",
            self.episode,
            self.index,
            self.step,
            py_str(self.field),
            py_str(&self.logged),
            py_str(&self.replayed),
            self.count,
            self.decisions
        )
    }
}

/// `s` as Python's `repr` of a str writes it (single quotes).
fn py_str(s: &str) -> String {
    format!("'{}'", s.replace('\\', "\\\\").replace('\'', "\\'"))
}

/// Replays `log` through the runtime (its attached policy, or `policy`); returns the first
/// divergence, or `None` when every decision matched. A log cut short raises `ReinsError`
/// (its complete part is not the whole run), as does a policy other than the log's unless
/// `force`.
#[pyfunction]
#[pyo3(signature = (log, policy=None, force=false))]
pub fn replay(
    py: Python<'_>,
    log: PathBuf,
    policy: Option<PathBuf>,
    force: bool,
) -> PyResult<Option<PyDivergence>> {
    let policy = match policy {
        Some(p) => {
            let bytes = std::fs::read(&p).map_err(|e| errors::read(&p, "policy file", e))?;
            Some((p, bytes))
        }
        None => None,
    };
    let rep = py
        .detach(|| {
            LogReader::open(&log).and_then(|r| mcap_log::replay(r, ReplayOptions { policy, force }))
        })
        .map_err(|e| errors::log(&e))?;
    if let Some(d) = rep.divergences.first() {
        return Ok(Some(PyDivergence {
            episode: d.episode,
            index: d.index,
            step: d.step,
            field: d.field,
            logged: d.logged.clone(),
            replayed: d.replayed.clone(),
            count: rep.diverged,
            decisions: rep.decisions,
        }));
    }
    if let Some(c) = &rep.cut {
        return Err(ReinsError::new_err(format!(
            "{}: log cut short at byte {} ({}): the {} decisions before the cut matched, the \
             rest of the run is missing",
            log.display(),
            c.offset,
            c.reason,
            rep.decisions
        )));
    }
    Ok(None)
}

/// One logged step as it is assembled from its messages.
#[derive(Default)]
struct Step {
    episode: u32,
    index: u32,
    frame: Option<Box<[u8; FRAME_BYTES]>>,
    scalars: Option<ScalarsMsg>,
    decision: Option<DecisionMsg>,
    reward: Option<RewardMsg>,
}

/// Reads a whole log: `{"meta": {...}, "steps": [...], "complete": bool, "cut": str|None}`.
/// Each step holds what the runtime was given (`frame`, `scalars`: exact bits), what it
/// decided (`action`, `steer_tenths`, `throttle_milli`, `mask`, `logits`, `value`,
/// `value_raw`) and what the simulator returned (`reward`, `reward_terms`, `termination`).
/// A log cut short gives its complete steps, `complete=False` and where it was cut.
#[pyfunction]
pub fn read_log<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let (meta, summary, steps, cut) = py.detach(|| collect(&path)).map_err(|e| errors::log(&e))?;
    let out = PyDict::new(py);
    let m = PyDict::new(py);
    if let Some(meta) = &meta {
        for (k, v) in meta.to_map() {
            m.set_item(k, v)?;
        }
    }
    out.set_item("meta", m)?;
    out.set_item("summary", summary)?;
    let list = PyList::empty(py);
    for s in steps {
        if let Some(d) = step_dict(py, s)? {
            list.append(d)?;
        }
    }
    out.set_item("steps", list)?;
    out.set_item("complete", cut.is_none())?;
    out.set_item("cut", cut)?;
    Ok(out)
}

type Collected = (
    Option<RunMeta>,
    Option<std::collections::BTreeMap<String, String>>,
    Vec<Step>,
    Option<String>,
);

fn collect(path: &std::path::Path) -> Result<Collected, LogError> {
    let mut r = LogReader::open(path)?;
    let (mut meta, mut summary) = (None, None);
    let mut steps: Vec<Step> = Vec::new();
    let mut at: HashMap<(u32, u32), usize> = HashMap::new();
    let mut slot = |steps: &mut Vec<Step>, e: u32, i: u32| -> usize {
        *at.entry((e, i)).or_insert_with(|| {
            steps.push(Step {
                episode: e,
                index: i,
                ..Step::default()
            });
            steps.len() - 1
        })
    };
    loop {
        let ev = match r.next_event() {
            Ok(Some(ev)) => ev,
            Ok(None) => return Ok((meta, summary, steps, None)),
            Err(LogError::Truncated { offset, reason, .. }) => {
                let cut = format!("at byte {offset}: {reason}");
                return Ok((meta, summary, steps, Some(cut)));
            }
            Err(e) => return Err(e),
        };
        match ev {
            LogEvent::Run(m) => meta = Some(m),
            LogEvent::Summary(s) => summary = Some(s),
            LogEvent::Policy(_) => {}
            LogEvent::Message { msg, .. } => match msg {
                Msg::Frame {
                    episode,
                    index,
                    pixels,
                } => {
                    let k = slot(&mut steps, episode, index);
                    steps[k].frame = Some(pixels);
                }
                Msg::Scalars(s) => {
                    let k = slot(&mut steps, s.episode, s.index);
                    steps[k].scalars = Some(s);
                }
                Msg::Decision(d) => {
                    let k = slot(&mut steps, d.episode, d.index);
                    steps[k].decision = Some(d);
                }
                Msg::Reward(w) => {
                    let k = slot(&mut steps, w.episode, w.index);
                    steps[k].reward = Some(w);
                }
                Msg::Pose(_) | Msg::Episode(_) => {}
            },
        }
    }
}

/// A complete step (frame, scalars and decision) as a dict; `None` for a partial one.
fn step_dict<'py>(py: Python<'py>, s: Step) -> PyResult<Option<Bound<'py, PyDict>>> {
    let (Some(frame), Some(sc), Some(d)) = (s.frame, s.scalars, s.decision) else {
        return Ok(None);
    };
    let out = PyDict::new(py);
    out.set_item("episode", s.episode)?;
    out.set_item("index", s.index)?;
    let f = PyArray1::from_vec(py, frame.to_vec()).reshape(vec![SIDE, SIDE, 3])?;
    out.set_item("frame", f)?;
    out.set_item("scalars", PyArray1::from_slice(py, &sc.values()))?;
    out.set_item("action", d.action)?;
    out.set_item("steer_tenths", d.steer_tenths)?;
    out.set_item("throttle_milli", d.throttle_milli)?;
    let mask: Vec<bool> = (0..d.logits.len())
        .map(|i| (d.mask >> i) & 1 == 1)
        .collect();
    out.set_item("mask", PyArray1::from_vec(py, mask))?;
    out.set_item("logits", PyArray1::from_slice(py, &d.logits))?;
    // As `runtime::Decision::value_f32` computes it, so it compares exactly.
    out.set_item("value", d.value as f32 * f32::from_bits(d.value_scale_bits))?;
    out.set_item("value_raw", d.value)?;
    match s.reward {
        Some(w) => {
            out.set_item("reward", w.total)?;
            let t = PyDict::new(py);
            t.set_item("lane", w.lane)?;
            t.set_item("heading", w.heading)?;
            t.set_item("speed", w.speed)?;
            t.set_item("lane_invasion", w.lane_invasion)?;
            t.set_item("goal_progress", w.goal_progress)?;
            t.set_item("goal_bonus", w.goal_bonus)?;
            t.set_item("overridden", w.overridden)?;
            t.set_item("total", w.total)?;
            out.set_item("reward_terms", t)?;
            out.set_item("termination", w.termination)?;
        }
        None => {
            out.set_item("reward", None::<f32>)?;
            out.set_item("reward_terms", None::<f32>)?;
            out.set_item("termination", None::<String>)?;
        }
    }
    Ok(Some(out))
}
