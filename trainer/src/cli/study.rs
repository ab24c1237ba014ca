//! `reins study`: trains, exports and evaluates every (configuration, seed), then reports.
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context};
use runtime::actions::ActionConfig;
use trainer::study::claims;
use trainer::study::convergence::CurvePoint;
use trainer::study::report::{self, RunResult};

/// Train, export and evaluate every (configuration, seed) of the paper's comparison, then
/// write the report. Two folders: WORK (`--work`) holds what training needs (checkpoints,
/// the pretrained encoder); OUT (`--out`, meant to be committed) gets, per finished run,
/// OUT/runs/<config>-s<seed>/ with run.json, train.csv, sections.csv, policy.rpol, eval.json
/// and eval.md, moved in whole once the run is evaluated, plus OUT/encoder/encoder.bpk,
/// OUT/command.txt, OUT/report.md, OUT/curves.png and OUT/curves.svg (mean and 95 % band over
/// seeds). A run is done when OUT has it, so a study continues from a fresh clone of OUT; a run cut off resumes
/// from its checkpoint in WORK. `--shard i/n` runs only runs i, i+n, i+2n, ...: several
/// processes or machines can share the plan, and `reins study --report --out OUT` rebuilds the
/// report from OUT alone.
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
    /// The head's training implementation for new runs: fast or burn (see `reins train`).
    #[arg(long, default_value = "fast", value_parser = ["fast", "burn"])]
    pub backend: String,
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
    /// The results folder (small files only; see above).
    #[arg(long)]
    pub out: PathBuf,
    /// The working folder for checkpoints [default: runs/study/<name of --out>].
    #[arg(long)]
    pub work: Option<PathBuf>,
}

impl Args {
    fn work_dir(&self) -> PathBuf {
        self.work.clone().unwrap_or_else(|| {
            let name = self
                .out
                .file_name()
                .map(|n| n.to_os_string())
                .unwrap_or_else(|| "study".into());
            PathBuf::from("runs").join("study").join(name)
        })
    }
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

/// What a finished run leaves in the results folder.
const PUBLISHED: [&str; 5] = [
    "run.json",
    "train.csv",
    "policy.rpol",
    "eval.json",
    "eval.md",
];

/// A run is done when the results folder has all of it.
fn published(out: &Path, c: ActionConfig, seed: u64) -> bool {
    let d = run_dir(out, c, seed);
    PUBLISHED.iter().all(|f| d.join(f).exists())
}

/// Copies a finished run's small files into OUT/runs/<id>/ through a temporary folder and a
/// rename, so the results folder never holds half a run.
fn publish(work_run: &Path, out: &Path, c: ActionConfig, seed: u64) -> anyhow::Result<()> {
    let dst = run_dir(out, c, seed);
    let parent = dst.parent().expect("runs/<id> has a parent");
    std::fs::create_dir_all(parent)?;
    let tmp = parent.join(format!(".{}-s{seed}.tmp", c.label()));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp)?;
    }
    std::fs::create_dir_all(&tmp)?;
    for (src, name) in [
        (work_run.join("run.json"), "run.json"),
        (work_run.join("train.csv"), "train.csv"),
        (work_run.join("policy.rpol"), "policy.rpol"),
        (work_run.join("eval").join("eval.json"), "eval.json"),
        (work_run.join("eval").join("eval.md"), "eval.md"),
    ] {
        std::fs::copy(&src, tmp.join(name))
            .with_context(|| format!("publishing {}", src.display()))?;
    }
    // Per-section success over time; runs trained before it was logged have none.
    let sections = work_run.join("sections.csv");
    if sections.exists() {
        std::fs::copy(&sections, tmp.join("sections.csv"))
            .with_context(|| format!("publishing {}", sections.display()))?;
    }
    if dst.exists() {
        std::fs::remove_dir_all(&dst)?;
    }
    std::fs::rename(&tmp, &dst)?;
    Ok(())
}

fn one_run(a: &Args, c: ActionConfig, seed: u64, encoder: &Path) -> anyhow::Result<()> {
    if published(&a.out, c, seed) {
        return Ok(());
    }
    let dir = run_dir(&a.work_dir(), c, seed);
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
            backend: a.backend.clone(),
            encoder: (!resume).then(|| encoder.to_path_buf()),
            env: "sim".into(),
            routes: "paper".into(),
            reward_scale: None,
            ent_coef: None,
            out: (!resume).then(|| dir.clone()),
            resume: resume.then(|| dir.clone()),
            // The study compares the paper's action spaces under the paper's rules.
            standstill_throttle: false,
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
    publish(&dir, &a.out, c, seed)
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

/// The published runs in OUT, in the paper's order of configurations, seeds ascending; the
/// report is a function of the results folder alone, whatever `--configs` trained them.
fn published_runs(out: &Path) -> anyhow::Result<Vec<(ActionConfig, u64)>> {
    let mut found = Vec::new();
    let runs = out.join("runs");
    if !runs.exists() {
        return Ok(found);
    }
    for e in std::fs::read_dir(&runs).with_context(|| format!("reading {}", runs.display()))? {
        let name = e?.file_name().to_string_lossy().into_owned();
        let Some((label, seed)) = name.rsplit_once("-s") else {
            continue;
        };
        let (Some(c), Ok(seed)) = (ActionConfig::from_label(label), seed.parse::<u64>()) else {
            continue;
        };
        if published(out, c, seed) {
            found.push((c, seed));
        } else {
            eprintln!(
                "note: {} is incomplete; left out of the report",
                runs.join(&name).display()
            );
        }
    }
    found.sort_by_key(|(c, s)| (c.id(), *s));
    Ok(found)
}

fn write_report(a: &Args) -> anyhow::Result<()> {
    let mut runs = Vec::new();
    // (preset, map) of the runs: one study compares action spaces on one preset and map.
    let mut setting: Option<(String, String, PathBuf)> = None;
    for (c, seed) in published_runs(&a.out)? {
        let dir = run_dir(&a.out, c, seed);
        let spec_path = dir.join("run.json");
        let spec: trainer::ppo::RunSpec = serde_json::from_str(
            &std::fs::read_to_string(&spec_path)
                .with_context(|| format!("cannot read {}", spec_path.display()))?,
        )
        .with_context(|| format!("{}: not a run description", spec_path.display()))?;
        let this = (
            spec.arch.preset.clone(),
            spec.map.clone().unwrap_or_else(|| "default".into()),
        );
        match &setting {
            None => setting = Some((this.0, this.1, spec_path.clone())),
            Some((p, m, first)) if (p, m) != (&this.0, &this.1) => bail!(
                "{} is preset {} on map {}, but {} is preset {p} on map {m}: one study folder \
                 holds one preset and map",
                spec_path.display(),
                this.0,
                this.1,
                first.display()
            ),
            Some(_) => {}
        }
        let eval_path = dir.join("eval.json");
        let eval = std::fs::read_to_string(&eval_path)
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .and_then(|v| eval_from_json(&v))
            .with_context(|| format!("{}: not an evaluation report", eval_path.display()))?;
        runs.push(RunResult {
            config: c.label().to_string(),
            seed,
            curve: read_curve(&dir.join("train.csv"))?,
            eval: Some(eval),
            sections: {
                let p = dir.join("sections.csv");
                p.exists()
                    .then(|| trainer::study::sections::read_sections(&p))
                    .transpose()?
            },
        });
    }
    let Some((preset, map, _)) = setting else {
        bail!(
            "{} holds no finished run (OUT/runs/<config>-s<seed>/ with {}); train some with \
             `reins study --out {}`",
            a.out.display(),
            PUBLISHED.join(", "),
            a.out.display()
        );
    };
    let rdir = a.out.clone();
    let curves = report::mean_curves(&runs);
    report::draw_curves(&curves, &rdir.join("curves.png"), &rdir.join("curves.svg"))
        .map_err(anyhow::Error::msg)?;
    let (conv, rates) = report::convergence_md(&curves);
    let (target, by_seed) = claims::seed_targets(&runs, &curves);
    let order = report::paper_order(curves.keys());
    let per_method: Vec<String> = order
        .iter()
        .map(|c| {
            let n = runs.iter().filter(|r| &r.config == c).count();
            format!(
                "{} x{n}",
                ActionConfig::from_label(c).map_or(c.as_str(), |a| a.paper_label())
            )
        })
        .collect();
    let steps: Vec<u64> = runs
        .iter()
        .filter_map(|r| r.curve.last().map(|p| p.steps))
        .collect();
    let (lo, hi) = (
        steps.iter().min().copied().unwrap_or(0),
        steps.iter().max().copied().unwrap_or(0),
    );
    let budget = if lo == hi {
        format!("{lo} env steps each")
    } else {
        format!("{lo} to {hi} env steps")
    };
    let md = format!(
        "# reins study ({preset} preset, map {map})\n\n{} runs ({}; seeds per method), {budget}. \
         The commands that trained them are in command.txt; `reins study --report --out DIR` \
         rebuilds this file from DIR.\n\n![curves](curves.png)\n\n{}\n{}\n{}\n{}\n{}\n{}",
        runs.len(),
        per_method.join(", "),
        conv,
        claims::seed_spread_md(target, &by_seed, &order),
        report::eval_md(&runs, &rates),
        trainer::study::sections::sections_md(&runs),
        trainer::study::endings::endings_md(&runs, sim::EnvConfig::default().dt),
        claims::claims_md(&runs, &rates, &by_seed)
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
        // Each episode's ending (termination and length) for the endings table; an older
        // eval.json without episodes gives none.
        episodes: v["episodes"]
            .as_array()
            .map(|a| a.iter().filter_map(episode_from_json).collect())
            .unwrap_or_default(),
    })
}

fn episode_from_json(e: &serde_json::Value) -> Option<trainer::eval::EpisodeOutcome> {
    Some(trainer::eval::EpisodeOutcome {
        route: e["route"].as_str()?.to_string(),
        category: e["category"].as_str()?.to_string(),
        episode: e["episode"].as_u64()? as u32,
        success: e["success"].as_bool()?,
        termination: e["termination"].as_str()?.to_string(),
        steps: e["steps"].as_u64()? as u32,
        reward: e["reward"].as_f64()?,
        lane_dev_m: e["lane_dev_m"].as_f64()?,
        junctions: Vec::new(),
        trajectory: Vec::new(),
        evidence: Vec::new(),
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
        let enc_dir = a.work_dir().join("encoder");
        let shipped = a.out.join("encoder").join("encoder.bpk");
        // A results folder carries its encoder: a fresh clone continues with the same one.
        let encoder = a.encoder.clone().unwrap_or_else(|| {
            if shipped.exists() {
                shipped.clone()
            } else {
                enc_dir.join("encoder.bpk")
            }
        });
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
                backend: "fast".into(),
                out: enc_dir.clone(),
            })?;
        }
        std::fs::create_dir_all(&a.out)?;
        if !shipped.exists() {
            std::fs::create_dir_all(shipped.parent().expect("encoder/ has a parent"))?;
            std::fs::copy(&encoder, &shipped)
                .with_context(|| format!("copying the encoder to {}", shipped.display()))?;
        }
        // Every invocation that trained into OUT (one per shard or machine), each once.
        let line = format!(
            "reins {}",
            std::env::args().skip(1).collect::<Vec<_>>().join(" ")
        );
        let cmd_path = a.out.join("command.txt");
        let mut cmds = std::fs::read_to_string(&cmd_path).unwrap_or_default();
        if !cmds.lines().any(|l| l == line) {
            cmds.push_str(&line);
            cmds.push('\n');
            trainer::eval_report::write_atomic(&cmd_path, cmds.as_bytes())?;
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
