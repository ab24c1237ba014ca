//! `reins export RUN --out FILE`: fold BN, calibrate on deterministic rollouts of the trained
//! policy, quantize, write the policy file, and check float-vs-int8 agreement on held-out steps.

use anyhow::{bail, Context};
use burn::module::Module;
use std::path::PathBuf;
use std::process::ExitCode;
use trainer::calib::{argmax_valid, run_episode};
use trainer::checkpoint::{latest, read_json, write_atomic};
use trainer::export::{export_policy, CalibEpisode, ProvenanceInfo};
use trainer::nn::init::Init;
use trainer::nn::{infer_device, to_float_net, Head};
use trainer::ppo::{load_encoder, RunSpec};

/// Quantize a trained run (its newest checkpoint) into an int8 policy file. Calibrates
/// activation ranges on >= --calib-steps observations from deterministic rollouts on B1..B4,
/// then runs the int8 runtime beside the float network on held-out episodes and prints how
/// often the most probable valid action matches (the target is >= 99 %).
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The run folder written by `reins train --out`.
    pub run: PathBuf,
    /// The policy file to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Calibration observations (at least 1000).
    #[arg(long, default_value_t = 1200)]
    pub calib_steps: usize,
    /// Held-out observations for the agreement check.
    #[arg(long, default_value_t = 600)]
    pub holdout_steps: usize,
    /// Longest episode used for calibration or agreement.
    #[arg(long, default_value_t = 400)]
    pub max_episode_steps: usize,
}

pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    if a.calib_steps < 1000 {
        bail!(
            "--calib-steps {} is too few: calibration needs at least 1000 observations",
            a.calib_steps
        );
    }
    let spec: RunSpec = read_json(&a.run.join("run.json"), "a run description (run.json)")?;
    let config = spec.action_config()?;
    let ck = latest(&a.run)?;
    let dev = infer_device();
    let encoder = load_encoder(&a.run.join("encoder.bpk"), &spec.arch, &dev)?;
    let p = ck.join("head.bpk");
    let head = Head::new(&spec.arch, config.action_count(), &mut Init::new(0, &dev))
        .try_load_file(&p)
        .map_err(|e| anyhow::anyhow!("{}: cannot load the policy head: {e}", p.display()))?;
    let net = to_float_net(&spec.arch, &encoder, &head);
    let stack = spec.arch.stack as usize;

    let factory = trainer::envs_select::factory(&spec.env, spec.map.as_deref())?;
    let mut env = factory(0);
    let routes = env.train_routes();
    // Calibration and held-out episodes start from different seeds (different noise).
    let mut collect = |need: usize, seed0: u64| {
        let mut eps: Vec<CalibEpisode> = Vec::new();
        let mut n = 0;
        let mut i = 0u64;
        while n < need {
            let (ep, _) = run_episode(
                &mut *env,
                (i as usize) % routes,
                seed0 + i,
                a.max_episode_steps,
                &encoder,
                &head,
                config,
                stack,
                &dev,
            );
            n += ep.steps.len();
            eps.push(ep);
            i += 1;
        }
        eps
    };
    let calib = collect(a.calib_steps, 10_000);
    let held = collect(a.holdout_steps, 20_000);

    let revision = std::env::var("REINS_REVISION").unwrap_or_else(|_| "unknown".into());
    let st: serde_json::Value = read_json(&ck.join("state.json"), "a training state (state.json)")?;
    let prov = ProvenanceInfo {
        steps: st.get("steps").and_then(|s| s.as_u64()).unwrap_or(0),
        seed: spec.seed,
        source_revision: revision,
        note: format!("config={} preset={}", spec.config, spec.arch.preset),
    };
    let bytes = export_policy(&net, config, &calib, &prov)?;
    write_atomic(&a.out, &bytes).with_context(|| a.out.display().to_string())?;

    // Agreement: the runtime and the float network on the same observations, with the same
    // steering state (the float path's), so both choose under the same mask.
    let arena_len = runtime::Policy::arena_bytes(&bytes).map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let mut arena = vec![0u8; arena_len];
    let mut policy =
        runtime::Policy::new(&bytes, &mut arena).map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let (mut same, mut total) = (0usize, 0usize);
    for ep in &held {
        policy.reset();
        let mut state = config.initial_state();
        let mut hist: Vec<Vec<f32>> = Vec::new();
        for (frame, scalars) in &ep.steps {
            let z = net.encode(&frame[..]);
            if hist.is_empty() {
                hist = vec![z; stack];
            } else {
                hist.remove(0);
                hist.push(z);
            }
            let (logits, _) = net.head(&hist, scalars);
            let mask = config.mask(state);
            let fa = argmax_valid(&logits, mask.as_slice());
            policy.set_steer_state(state);
            let d = policy.step(frame, scalars);
            same += (d.action as usize == fa) as usize;
            total += 1;
            state = config.apply(state, fa).1;
        }
    }
    let agreement = same as f64 / total.max(1) as f64;
    println!(
        "{}: {} bytes, calibrated on {} observations ({} episodes); float-vs-int8 action agreement {:.2}% on {} held-out steps",
        a.out.display(),
        bytes.len(),
        calib.iter().map(|e| e.steps.len()).sum::<usize>(),
        calib.len(),
        agreement * 100.0,
        total
    );
    Ok(if agreement >= 0.99 {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
