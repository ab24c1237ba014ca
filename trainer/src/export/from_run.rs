//! Exporting a trained run: load its newest checkpoint, calibrate on deterministic rollouts
//! of the float policy on the training routes, quantize, and measure how closely the integer
//! runtime follows the float network on held-out episodes.
//!
//! Everything after loading the weights runs on the plain-Rust float reference and the integer
//! runtime, both sequential, so the same checkpoint gives the same file on any machine, with
//! any SIMD support and any thread count (the golden test `trainer/tests/golden.rs` pins it).

use std::path::{Path, PathBuf};

use burn::module::Module;
use runtime::actions::ActionConfig;

use super::float_net::FloatNet;
use super::{export_policy_with, CalibEpisode, ExportError, ProvenanceInfo};
use crate::calib::{run_episode, FloatPolicy, Rules};
use crate::checkpoint::{latest, read_json, CheckpointError};
use crate::envs::DrivingEnv;
use crate::nn::init::Init;
use crate::nn::{infer_device, to_float_net, Head};
use crate::ppo::{load_encoder, RunSpec, TrainError};

/// The fewest calibration observations an export accepts: fewer leave activation ranges
/// fitted to a few stretches of road.
pub const MIN_CALIB_STEPS: usize = 1000;
/// First environment seed of the calibration episodes; held-out episodes start at
/// [`HOLDOUT_SEED`], so the two sets start from different noise.
pub const CALIB_SEED: u64 = 10_000;
pub const HOLDOUT_SEED: u64 = 20_000;
/// A float top-2 logit gap (nats) above which a step counts as a clear choice: a few times the
/// int8-activation logit error of a typical export, so what rounding changes below it are
/// near-ties.
pub const CLEAR_MARGIN: f32 = 0.25;

#[derive(Clone, Debug)]
pub struct ExportOptions {
    pub calib_steps: usize,
    pub holdout_steps: usize,
    pub max_episode_steps: usize,
    /// Written into the file's provenance.
    pub revision: String,
    /// Activation type and weight rounding (int16 and GPTQ by default).
    pub quant: super::QuantOptions,
}

impl Default for ExportOptions {
    fn default() -> Self {
        ExportOptions {
            calib_steps: 1200,
            holdout_steps: 600,
            max_episode_steps: 400,
            revision: "unknown".into(),
            quant: super::QuantOptions::default(),
        }
    }
}

/// The file and how well it agrees with the float network.
#[derive(Clone, Debug)]
pub struct ExportReport {
    pub bytes: Vec<u8>,
    pub calib_observations: usize,
    pub calib_episodes: usize,
    pub check: Agreement,
}

/// How closely the integer runtime follows the float network on held-out episodes.
#[derive(Clone, Copy, Debug)]
pub struct Agreement {
    /// Share of held-out steps where the integer and float most probable valid actions match.
    pub agreement: f64,
    /// The same over the steps where the float policy's best valid action leads the second
    /// by at least [`CLEAR_MARGIN`] (a clear choice; NaN if none was), and their share.
    pub agreement_clear: f64,
    pub clear_share: f64,
    pub holdout_observations: usize,
    /// Mean and largest |float logit - dequantized integer logit| over held-out steps and all
    /// actions, in logit units (nats).
    pub mean_logit_error: f64,
    pub max_logit_error: f64,
    /// Mean |float logit| over the same entries, to read the error against.
    pub mean_abs_logit: f64,
}

#[derive(Debug, thiserror::Error)]
pub enum ExportRunError {
    #[error(
        "calibration needs at least {min} observations, asked for {asked}; raise --calib-steps"
    )]
    TooFewCalibration { asked: usize, min: usize },
    #[error(transparent)]
    Train(#[from] TrainError),
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error("{path}: cannot load the policy head: {detail}")]
    Head { path: PathBuf, detail: String },
    #[error("{path}: the run's environment cannot be built: {detail}")]
    Env { path: PathBuf, detail: String },
    #[error(transparent)]
    Export(#[from] ExportError),
    #[error("the runtime refused the exported file: {detail}")]
    Runtime { detail: String },
}

/// Loads the float network of the newest checkpoint of `run`, with its run description.
pub fn load_float_net(run: &Path) -> Result<(RunSpec, FloatNet, u64), ExportRunError> {
    let spec: RunSpec = read_json(&run.join("run.json"), "a run description (run.json)")?;
    let config = spec.action_config()?;
    let ck = latest(run)?;
    let dev = infer_device();
    let encoder = load_encoder(&run.join("encoder.bpk"), &spec.arch, &dev)?;
    let p = ck.join("head.bpk");
    let head = Head::new(&spec.arch, config.action_count(), &mut Init::new(0, &dev))
        .try_load_file(&p)
        .map_err(|e| ExportRunError::Head {
            path: p.clone(),
            detail: e.to_string(),
        })?;
    let st: serde_json::Value = read_json(&ck.join("state.json"), "a training state (state.json)")?;
    let steps = st.get("steps").and_then(|s| s.as_u64()).unwrap_or(0);
    let net = to_float_net(&spec.arch, &encoder, &head);
    Ok((spec, net, steps))
}

/// Deterministic episodes on the training routes until `need` observations are collected.
pub fn collect(
    env: &mut dyn DrivingEnv,
    net: &FloatNet,
    rules: impl Into<Rules>,
    need: usize,
    seed0: u64,
    max_steps: usize,
) -> Vec<CalibEpisode> {
    let rules = rules.into();
    let routes = env.train_routes().max(1);
    let (mut eps, mut n, mut i) = (Vec::new(), 0, 0u64);
    while n < need {
        let (ep, _) = run_episode(env, i as usize % routes, seed0 + i, max_steps, net, rules);
        n += ep.steps.len();
        eps.push(ep);
        i += 1;
    }
    eps
}

/// Exports the newest checkpoint of `run` and checks it against the float network.
pub fn export_run(run: &Path, o: &ExportOptions) -> Result<ExportReport, ExportRunError> {
    if o.calib_steps < MIN_CALIB_STEPS {
        return Err(ExportRunError::TooFewCalibration {
            asked: o.calib_steps,
            min: MIN_CALIB_STEPS,
        });
    }
    let (spec, net, steps) = load_float_net(run)?;
    let config = spec.action_config()?;
    let factory = crate::envs_select::factory(&spec.env, spec.map.as_deref()).map_err(|e| {
        ExportRunError::Env {
            path: run.join("run.json"),
            detail: e.to_string(),
        }
    })?;
    let mut env = factory(0);
    let rules = Rules {
        config,
        standstill: spec.standstill_throttle,
    };
    let calib = collect(
        &mut *env,
        &net,
        rules,
        o.calib_steps,
        CALIB_SEED,
        o.max_episode_steps,
    );
    let held = collect(
        &mut *env,
        &net,
        rules,
        o.holdout_steps,
        HOLDOUT_SEED,
        o.max_episode_steps,
    );
    let prov = ProvenanceInfo {
        steps,
        seed: spec.seed,
        source_revision: o.revision.clone(),
        note: format!("config={} preset={}", spec.config, spec.arch.preset),
        standstill_throttle: spec.standstill_throttle,
    };
    let bytes = export_policy_with(&net, config, &calib, &prov, o.quant)?;
    let check = agreement(&bytes, &net, config, &held)?;
    Ok(ExportReport {
        bytes,
        calib_observations: calib.iter().map(|e| e.steps.len()).sum(),
        calib_episodes: calib.len(),
        check,
    })
}

/// Runs the integer runtime beside the float network on `held`, with the float path's steering
/// state given to both so they choose under the same mask.
pub fn agreement(
    bytes: &[u8],
    net: &FloatNet,
    config: ActionConfig,
    held: &[CalibEpisode],
) -> Result<Agreement, ExportRunError> {
    let rt = |e: runtime::Error| ExportRunError::Runtime {
        detail: format!("{e:?}"),
    };
    let file = model_format::PolicyFile::parse(bytes).map_err(|e| ExportRunError::Runtime {
        detail: format!("{e:?}"),
    })?;
    let lt = file.tensors()[file.header.io.logits as usize];
    let arena_len = runtime::Policy::arena_bytes(bytes).map_err(rt)?;
    let mut arena = vec![0u8; arena_len];
    let mut policy = runtime::Policy::new(bytes, &mut arena).map_err(rt)?;
    // The float path masks as the file says the runtime will.
    let mut float = FloatPolicy::new(
        net,
        Rules {
            config,
            standstill: policy.standstill_rule(),
        },
    );
    let (mut same, mut total) = (0usize, 0usize);
    let (mut same_clear, mut clear) = (0usize, 0usize);
    let (mut err_sum, mut err_max, mut abs_sum, mut entries) = (0f64, 0f64, 0f64, 0usize);
    for ep in held {
        policy.reset();
        float.reset();
        for (frame, scalars) in &ep.steps {
            // Both decide from the same steering state: the float policy's, which drove
            // these episodes.
            policy.set_steer_state(float.steer_state());
            let f = float.step(&frame[..], scalars);
            let (logits, mask, fa) = (f.logits, f.mask, f.action);
            let d = policy.step(frame, scalars);
            for (f, q) in logits.iter().zip(d.logits()) {
                let deq = lt.scale as f64 * (*q as f64 - lt.zero_point as f64);
                let e = (*f as f64 - deq).abs();
                err_sum += e;
                err_max = err_max.max(e);
                abs_sum += (*f as f64).abs();
                entries += 1;
            }
            same += (d.action as usize == fa) as usize;
            if top2_gap(&logits, mask.as_slice()) >= CLEAR_MARGIN {
                clear += 1;
                same_clear += (d.action as usize == fa) as usize;
            }
            total += 1;
        }
    }
    Ok(Agreement {
        agreement: same as f64 / total.max(1) as f64,
        // NaN when no step was a clear choice (an untrained network).
        agreement_clear: if clear == 0 {
            f64::NAN
        } else {
            same_clear as f64 / clear as f64
        },
        clear_share: clear as f64 / total.max(1) as f64,
        holdout_observations: total,
        mean_logit_error: err_sum / entries.max(1) as f64,
        max_logit_error: err_max,
        mean_abs_logit: abs_sum / entries.max(1) as f64,
    })
}

/// Best minus second-best valid logit (infinite with fewer than two valid actions).
pub fn top2_gap(logits: &[f32], valid: &[bool]) -> f32 {
    let (mut a, mut b) = (f32::NEG_INFINITY, f32::NEG_INFINITY);
    for (l, ok) in logits.iter().zip(valid) {
        if *ok {
            if *l > a {
                b = a;
                a = *l;
            } else if *l > b {
                b = *l;
            }
        }
    }
    a - b
}

#[cfg(test)]
mod tests {
    use super::top2_gap;

    #[test]
    fn top2_gap_ignores_masked_actions() {
        let l = [3.0, 1.0, 2.5, 0.0];
        assert_eq!(top2_gap(&l, &[true, true, true, true]), 0.5);
        assert_eq!(top2_gap(&l, &[true, true, false, true]), 2.0);
        assert_eq!(top2_gap(&l, &[false, false, false, true]), f32::INFINITY);
    }
}
