//! `reins study`: trains, exports and evaluates every (configuration, seed), then reports.
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context};
use runtime::actions::ActionConfig;
use trainer::study::convergence::CurvePoint;
use trainer::study::report::{self, RunResult};

/// Train, export and evaluate every (configuration, seed) of the paper's comparison, each
/// in DIR/runs/<config>-s<seed>/, then write DIR/report/: curves.png and curves.svg (mean and
/// 95 % band over seeds), report.md (convergence table, evaluation tables with seed spread,
/// and a summary against the paper's headline claims). A finished run is skipped and a run
/// cut off resumes from its checkpoint, so the study can be stopped and restarted at any
/// time. `--shard i/n` runs only runs i, i+n, i+2n, ...: several processes or machines can
/// share DIR, and `reins study --report --out DIR` merges what they wrote.
#[derive(clap::Args)]
pub struct Args {
    /// `all` or a comma-separated list of labels (rel-0.5,f-0.5,...).
    #[arg(long, default_value = "all")]
    pub configs: String,
    /// Seeds per configuration (0..K).
    #[arg(long, default_value_t = 3)]
    pub seeds: u64,
    /// Environment steps per run [default: the preset's].
    #[arg(long)]
    pub steps: Option<u64>,
    /// Network and PPO preset: paper, small or tiny.
    #[arg(long, default_value = "small")]
    pub preset: String,
    /// Map for training and evaluation: default, town07 or an .xodr path.
    #[arg(long, default_value = "default")]
    pub map: String,
    /// Evaluation episodes per test route.
    #[arg(long, default_value_t = 5)]
    pub episodes: u32,
    /// Worker threads per run.
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Run only this share of the runs: `i/n` (0-based).
    #[arg(long)]
    pub shard: Option<String>,
    /// Only merge what DIR holds into the report; train nothing.
    #[arg(long)]
    pub report: bool,
    /// A pretrained encoder (`reins pretrain`'s encoder.bpk, same preset and map) for every
    /// run; without it the study pretrains one into DIR/encoder/ first.
    #[arg(long)]
    pub encoder: Option<PathBuf>,
    /// Study folder.
    #[arg(long)]
    pub out: PathBuf,
}

fn parse_shard(s: &str) -> anyhow::Result<(usize, usize)> {
    let (i, n) = s
        .split_once('/')
        .with_context(|| format!("--shard {s:?}: expected i/n, e.g. 0/4"))?;
    let (i, n): (usize, usize) = (i.trim().parse()?, n.trim().parse()?);
    if n == 0 || i >= n {
        bail!("--shard {s:?}: need 0 <= i < n");
    }
    Ok((i, n))
}

/// The study's runs in a fixed order: configurations as listed (or SPEC's order), seeds inner.
pub fn plan(configs: &str, seeds: u64) -> anyhow::Result<Vec<(ActionConfig, u64)>> {
    let list: Vec<ActionConfig> = if configs == "all" {
        ActionConfig::ALL.to_vec()
    } else {
        configs
            .split(',')
            .map(|c| {
                ActionConfig::from_label(c.trim())
                    .with_context(|| format!("unknown configuration {c:?} in --configs"))
            })
            .collect::<anyhow::Result<_>>()?
    };
    Ok(list
        .into_iter()
        .flat_map(|c| (0..seeds).map(move |s| (c, s)))
        .collect())
}

fn run_dir(out: &Path, c: ActionConfig, seed: u64) -> PathBuf {
    out.join("runs").join(format!("{}-s{seed}", c.label()))
}

fn one_run(a: &Args, c: ActionConfig, seed: u64, encoder: &Path) -> anyhow::Result<()> {
    let dir = run_dir(&a.out, c, seed);
    let done = dir.join("train.done");
    if !done.exists() {
        // A folder with run.json but no checkpoint was cut off while starting: start again.
        let resume = dir.join("ckpt").join("LATEST").exists();
        let args = super::train::Args {
            config: (!resume).then(|| c.label().to_string()),
            preset: a.preset.clone(),
            steps: a.steps,
            seed,
            map: Some(a.map.clone()),
            threads: a.threads,
            encoder: (!resume).then(|| encoder.to_path_buf()),
            env: "sim".into(),
            routes: "paper".into(),
            reward_scale: None,
            ent_coef: None,
            out: (!resume).then(|| dir.clone()),
            resume: resume.then(|| dir.clone()),
            quiet: false,
        };
        super::train::run(args).with_context(|| format!("training {}", dir.display()))?;
        std::fs::write(&done, b"")?;
    }
    let policy = dir.join("policy.rpol");
    if !policy.exists() {
        super::export::run(super::export::Args {
            run: dir.clone(),
            out: policy.clone(),
            calib_steps: 1200,
            holdout_steps: 600,
            max_episode_steps: 400,
            activations: super::export::Activations::Int16,
            rounding: super::export::WeightRounding::Gptq,
        })?;
    }
    let eval_json = dir.join("eval").join("eval.json");
    if !eval_json.exists() {
        super::eval::run(super::eval::Args {
            policy,
            map: a.map.clone(),
            routes: None,
            episodes: a.episodes,
            out: dir.join("eval"),
        })?;
    }
    Ok(())
}

fn read_curve(path: &Path) -> anyhow::Result<Vec<CurvePoint>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |n: &str| {
        head.iter()
            .position(|h| *h == n)
            .with_context(|| format!("{}: no column {n:?}", path.display()))
    };
    let (cs, cr) = (col("steps")?, col("mean_reward")?);
    lines
        .filter(|l| !l.is_empty())
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            Ok(CurvePoint {
                steps: f.get(cs).context("short row")?.parse()?,
                mean_reward: f.get(cr).context("short row")?.parse().unwrap_or(f64::NAN),
            })
        })
        .collect()
}

fn write_report(a: &Args) -> anyhow::Result<()> {
    let mut runs = Vec::new();
    for (c, seed) in plan(&a.configs, a.seeds)? {
        let dir = run_dir(&a.out, c, seed);
        let csv = dir.join("train.csv");
        if !csv.exists() {
            eprintln!(
                "note: {} has no train.csv yet; left out of the report",
                dir.display()
            );
            continue;
        }
        let eval = std::fs::read_to_string(dir.join("eval").join("eval.json"))
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .and_then(|v| eval_from_json(&v));
        runs.push(RunResult {
            config: c.label().to_string(),
            seed,
            curve: read_curve(&csv)?,
            eval,
        });
    }
    let rdir = a.out.join("report");
    std::fs::create_dir_all(&rdir)?;
    let curves = report::mean_curves(&runs);
    report::draw_curves(&curves, &rdir.join("curves.png"), &rdir.join("curves.svg"))
        .map_err(anyhow::Error::msg)?;
    let (conv, rates) = report::convergence_md(&curves);
    let md = format!(
        "# reins study: {} runs ({} preset, map {})\n\n![curves](curves.png)\n\n{}\n{}\n{}",
        runs.len(),
        a.preset,
        a.map,
        conv,
        report::eval_md(&runs, &rates),
        report::summary_md(&runs, &rates)
    );
    trainer::eval_report::write_atomic(&rdir.join("report.md"), md.as_bytes())?;
    print!("{md}");
    println!("wrote {}", rdir.display());
    Ok(())
}

/// Rebuilds the category tables from an `eval.json` (episodes are not needed here).
fn eval_from_json(v: &serde_json::Value) -> Option<trainer::eval::EvalReport> {
    let stats = |arr: &serde_json::Value| -> Option<Vec<trainer::eval::Stats>> {
        arr.as_array()?
            .iter()
            .map(|s| {
                Some(trainer::eval::Stats {
                    name: s["name"].as_str()?.to_string(),
                    episodes: s["episodes"].as_u64()? as u32,
                    success_rate_pct: s["success_rate_pct"].as_f64()?,
                    mean_reward: s["mean_reward"].as_f64()?,
                    mean_length: s["mean_length"].as_f64()?,
                    mean_lane_dev_m: s["mean_lane_dev_m"].as_f64()?,
                })
            })
            .collect()
    };
    Some(trainer::eval::EvalReport {
        policy_label: v["policy_label"].as_str()?.to_string(),
        policy_crc: v["policy_crc"].as_str()?.to_string(),
        map: v["map"].as_str()?.to_string(),
        routes: stats(&v["routes"])?,
        categories: stats(&v["categories"])?,
        junctions: Vec::new(),
        episodes: Vec::new(),
    })
}

pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    if !a.report {
        let (i, n) = a
            .shard
            .as_deref()
            .map(parse_shard)
            .transpose()?
            .unwrap_or((0, 1));
        let plan = plan(&a.configs, a.seeds)?;
        // One encoder for the whole study (same preset, map and seed): every run compares
        // action spaces on the same features. Pretraining is deterministic, so shards that
        // race to write it write the same bytes.
        let enc_dir = a.out.join("encoder");
        let encoder = a
            .encoder
            .clone()
            .unwrap_or_else(|| enc_dir.join("encoder.bpk"));
        if a.encoder.is_some() && !encoder.exists() {
            bail!(
                "--encoder {}: no such file; pretrain one with `reins pretrain --preset {} --out DIR`",
                encoder.display(),
                a.preset
            );
        }
        if !encoder.exists() {
            super::pretrain::run(super::pretrain::Args {
                preset: a.preset.clone(),
                frames: None,
                steps: None,
                route_weight: None,
                routes: "paper".into(),
                seed: 0,
                map: Some(a.map.clone()),
                env: "sim".into(),
                threads: a.threads,
                out: enc_dir.clone(),
            })?;
        }
        for (k, (c, seed)) in plan.iter().enumerate().filter(|(k, _)| k % n == i) {
            eprintln!(
                "study: run {}/{}: {} seed {}",
                k + 1,
                plan.len(),
                c.label(),
                seed
            );
            one_run(&a, *c, *seed, &encoder)?;
        }
    }
    write_report(&a)?;
    Ok(ExitCode::SUCCESS)
}
