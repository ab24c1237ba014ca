//! `reins train`: masked PPO on the frozen, pretrained encoder, with checkpoints and resume.

use anyhow::{bail, Context};
use std::path::PathBuf;
use std::process::ExitCode;
use trainer::arch::ArchSpec;
use trainer::autoencoder::AeConfig;
use trainer::nn::infer_device;
use trainer::ppo::{load_encoder, Backend, PpoConfig, RunSpec, Trainer};
use trainer::train_log::plot_reward;

/// Train a policy with masked PPO (SPEC §4) on the training sections B1..B4. Pretrains the
/// encoder first (into OUT/pretrain/) unless --encoder names one. Writes OUT/train.csv (one
/// row per update), OUT/reward.png, and checkpoints under OUT/ckpt/ every few updates;
/// `--resume OUT` continues a killed run exactly (same result as never stopping).
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Action space: f-0.5, f-1.0, fix-101, fix-202, fix-21012, dyn-0.5, dyn-1.0, rel-0.5, rel-1.0.
    #[arg(long, required_unless_present = "resume")]
    pub config: Option<String>,
    /// Network and PPO preset: paper (SPEC's sizes), small (quick runs), tiny (tests).
    #[arg(long, default_value = "small")]
    pub preset: String,
    /// Total environment steps [default per preset: paper 4000000, small 300000, tiny 4096].
    #[arg(long)]
    pub steps: Option<u64>,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Map: default, a town name or an .xodr path; with `--routes random`, a comma-separated
    /// list (`default,town01,town02`), one drawn per episode.
    #[arg(long)]
    pub map: Option<String>,
    /// Training routes: `paper` (the map's sections B1..B4, SPEC §7) or `random` (a seeded
    /// random 100-400 m route through the lane graph every episode: the generalist mode) or
    /// `mixed` (random routes, and on one episode in four the map's B1..B4 where it has them).
    #[arg(long, default_value = "paper", value_parser = ["paper", "random", "mixed"])]
    pub routes: String,
    /// Worker threads. With `--backend fast` a run's weights do not depend on it; with
    /// `burn` they are identical only for the same seed and thread count.
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// The head's training implementation: `fast` (hand-written kernels, the default) or
    /// `burn` (the reference, several times slower). Both are SB3 MaskablePPO's update.
    #[arg(long, default_value = "fast", value_parser = ["fast", "burn"])]
    pub backend: String,
    /// A pretrained encoder (encoder.bpk from `reins pretrain`) of the same preset.
    #[arg(long)]
    pub encoder: Option<PathBuf>,
    /// Environment: sim (the simulator) or toy (a tiny test task).
    #[arg(long, default_value = "sim")]
    pub env: String,
    /// Multiply rewards by this before GAE [default per preset: paper 1 (the paper's raw
    /// reward), small 0.001]. Episode rewards in the logs stay raw.
    #[arg(long)]
    pub reward_scale: Option<f32>,
    /// Entropy bonus coefficient [default per preset: 0.01, SPEC §4].
    #[arg(long)]
    pub ent_coef: Option<f32>,
    /// Output run folder.
    #[arg(long, required_unless_present = "resume")]
    pub out: Option<PathBuf>,
    /// Continue the run in this folder from its newest checkpoint.
    #[arg(long, conflicts_with_all = ["config", "out", "encoder", "reward_scale", "ent_coef", "routes", "backend", "standstill_throttle"])]
    pub resume: Option<PathBuf>,
    /// The standstill rule, beyond the paper: below 1 km/h the coasting (throttle 0) actions
    /// are masked, so the car always drives off from rest; recorded in the exported file,
    /// whose runtime applies it. Without it a policy whose most probable action at rest
    /// coasts never starts under deterministic evaluation.
    #[arg(long)]
    pub standstill_throttle: bool,
    /// No progress bar (logs only).
    #[arg(long)]
    pub quiet: bool,
}

fn default_steps(preset: &str) -> u64 {
    match preset {
        "paper" => 4_000_000,
        "small" => 300_000,
        _ => 4096,
    }
}

pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    let (mut tr, dir) = if let Some(dir) = &a.resume {
        let spec: RunSpec =
            trainer::checkpoint::read_json(&dir.join("run.json"), "a run description (run.json)")?;
        trainer::nn::set_threads(spec.threads);
        let factory = trainer::envs_select::factory(&spec.env, spec.map.as_deref())?;
        let tr = Trainer::resume(dir, &*factory)?;
        tracing::info!(
            "resuming {} at update {} ({} steps)",
            dir.display(),
            tr.updates,
            tr.steps
        );
        (tr, dir.clone())
    } else {
        let label = a.config.clone().expect("clap requires --config");
        let out = a.out.clone().expect("clap requires --out");
        let arch = ArchSpec::by_name(&a.preset).with_context(|| {
            format!(
                "unknown preset {:?}; expected paper, small or tiny",
                a.preset
            )
        })?;
        let mut ppo = PpoConfig::by_name(&a.preset).expect("every arch preset has a PPO preset");
        if let Some(k) = a.reward_scale {
            if !(k.is_finite() && k > 0.0) {
                bail!("--reward-scale {k} must be a positive number");
            }
            ppo.reward_scale = k;
        }
        if let Some(k) = a.ent_coef {
            if !(k.is_finite() && k >= 0.0) {
                bail!("--ent-coef {k} must be zero or a positive number");
            }
            ppo.ent_coef = k;
        }
        if runtime::actions::ActionConfig::from_label(&label).is_none() {
            bail!("unknown --config {label:?}; expected one of f-0.5, f-1.0, fix-101, fix-202, fix-21012, dyn-0.5, dyn-1.0, rel-0.5, rel-1.0");
        }
        if out.join("ckpt").exists() {
            bail!(
                "{} already holds a run; use --resume {} to continue it or pick another --out",
                out.display(),
                out.display()
            );
        }
        trainer::nn::set_threads(a.threads);
        let spec = RunSpec {
            arch: arch.clone(),
            config: label,
            ppo,
            total_steps: a.steps.unwrap_or_else(|| default_steps(&a.preset)),
            seed: a.seed,
            threads: a.threads,
            map: a.map.clone(),
            env: trainer::envs_select::family(&a.env, &a.routes)?,
            backend: Backend::from_name(&a.backend).expect("clap checks --backend"),
            standstill_throttle: a.standstill_throttle,
        };
        let factory = trainer::envs_select::factory(&spec.env, spec.map.as_deref())?;
        let encoder = match &a.encoder {
            Some(p) => load_encoder(p, &arch, &infer_device())?,
            None => super::pretrain::pretrain_into(
                &arch,
                &AeConfig::for_preset(&a.preset),
                &*factory,
                a.seed,
                &out.join("pretrain"),
                !a.quiet,
            )?,
        };
        let tr = Trainer::new(spec, &encoder, &*factory)?;
        tr.init_dir(&out)?;
        // A checkpoint of the untouched start, so a run killed before its first periodic
        // checkpoint still resumes (and `reins study` can always resume a started run).
        tr.checkpoint(&out)?;
        (tr, out)
    };

    let label = tr.spec.config.clone();
    // Without a terminal (a batch job, a redirected log) the bar is invisible: log each
    // update's row instead, so progress still shows.
    let log_rows = a.quiet || !std::io::IsTerminal::is_terminal(&std::io::stderr());
    let bar = if a.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(tr.spec.total_steps)
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{prefix} {bar:30} {pos}/{len} steps {per_sec} ETA {eta} {msg}",
        )
        .expect("valid template"),
    );
    bar.set_prefix(label.clone());
    bar.set_position(tr.steps);
    bar.reset_eta();
    let every = tr.spec.ppo.checkpoint_every.max(1);
    while !tr.finished() {
        let row = tr.step_update();
        bar.set_position(row.steps);
        bar.set_message(format!(
            "reward {:.1} success {:.0}% ep_len {:.0}",
            row.mean_reward,
            row.success_rate * 100.0,
            row.mean_len
        ));
        if log_rows {
            tracing::info!("{}", row.csv());
        }
        if tr.updates % every == 0 || tr.finished() {
            tr.checkpoint(&dir)?;
        }
    }
    bar.finish();
    if tr.rows.iter().any(|r| r.mean_reward.is_finite()) {
        plot_reward(&dir.join("reward.png"), &label, &tr.rows).map_err(anyhow::Error::msg)?;
    } else {
        tracing::warn!("no episode finished: reward.png not written");
    }
    if let Some(last) = tr.rows.last() {
        println!(
            "{}: {} steps, {} updates, mean reward {:.1}, success {:.0}%, {:.0} env steps/s",
            dir.display(),
            last.steps,
            last.update,
            last.mean_reward,
            last.success_rate * 100.0,
            last.env_steps_per_s
        );
    }
    Ok(ExitCode::SUCCESS)
}
