//! `reins pretrain`: autoencoder pretraining of the encoder on reference-driver frames.

use anyhow::Context;
use burn::module::Module;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use trainer::arch::ArchSpec;
use trainer::autoencoder::{collect_frames, pretrain, write_reconstructions, AeBackend, AeConfig};
use trainer::checkpoint::write_atomic;
use trainer::envs::EnvFactory;
use trainer::nn::Encoder;

/// Collect BEV frames with the reference driver plus steering noise on B1..B4, train the
/// encoder/decoder of SPEC §3 with MSE and save the encoder, the loss curve (CSV + PNG) and a
/// picture of frames beside their reconstructions. Prints the route recall (the share of route
/// pixels the reconstructions keep) on held-out frames.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Network preset: paper, small or tiny.
    #[arg(long, default_value = "small")]
    pub preset: String,
    /// Frames to collect [default per preset: paper 20000, small 8000, tiny 200].
    #[arg(long)]
    pub frames: Option<usize>,
    /// Training steps (minibatches of 64) [default per preset: paper 3000, small 1500, tiny 6].
    #[arg(long)]
    pub steps: Option<usize>,
    /// Weight of route pixels in the loss [default: 10].
    #[arg(long)]
    pub route_weight: Option<f32>,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Map: default, a town name or an .xodr path; with `--routes random`, a comma-separated
    /// list.
    #[arg(long)]
    pub map: Option<String>,
    /// Where the frames come from: `paper` (B1..B4), `random` or `mixed` (as `reins train
    /// --routes random|mixed` trains on).
    #[arg(long, default_value = "paper", value_parser = ["paper", "random", "mixed"])]
    pub routes: String,
    /// Environment: sim (the simulator) or toy (a tiny test task).
    #[arg(long, default_value = "sim")]
    pub env: String,
    /// Worker threads. With `--backend fast` the trained weights do not depend on it (the
    /// frames never do); with `burn` they are identical only for the same seed and thread
    /// count.
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// The training implementation: `fast` (hand-written passes, the default) or `burn` (the
    /// reference, slower). Both compute the same loss, batch norm and Adam.
    #[arg(long, default_value = "fast", value_parser = ["fast", "burn"])]
    pub backend: String,
    /// Output folder: encoder.bpk, ae_loss.csv, ae_loss.png, recon.png.
    #[arg(long)]
    pub out: PathBuf,
}

pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    trainer::nn::set_threads(a.threads);
    let arch = ArchSpec::by_name(&a.preset).with_context(|| {
        format!(
            "unknown preset {:?}; expected paper, small or tiny",
            a.preset
        )
    })?;
    let mut cfg = AeConfig::for_preset(&a.preset);
    if let Some(f) = a.frames {
        cfg.frames = f;
    }
    if let Some(s) = a.steps {
        cfg.steps = s;
    }
    if let Some(w) = a.route_weight {
        cfg.route_weight = w;
    }
    cfg.backend = AeBackend::from_name(&a.backend).expect("clap checks --backend");
    let factory = trainer::envs_select::factory(
        &trainer::envs_select::family(&a.env, &a.routes)?,
        a.map.as_deref(),
    )?;
    pretrain_into(&arch, &cfg, &*factory, a.seed, &a.out, true)?;
    Ok(ExitCode::SUCCESS)
}

/// Runs pretraining and writes its outputs into `out`; returns the trained encoder.
pub fn pretrain_into(
    arch: &ArchSpec,
    cfg: &AeConfig,
    factory: &EnvFactory,
    seed: u64,
    out: &Path,
    progress: bool,
) -> anyhow::Result<Encoder> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let t0 = std::time::Instant::now();
    let frames = collect_frames(factory, cfg, seed);
    tracing::info!(
        "collected {} frames in {:.1}s",
        frames.len(),
        t0.elapsed().as_secs_f64()
    );
    let bar = if progress {
        indicatif::ProgressBar::new(cfg.steps as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "pretrain {bar:30} {pos}/{len} steps {per_sec} ETA {eta} {msg}",
        )
        .expect("valid template"),
    );
    let rep = pretrain(arch, &frames, cfg, seed, |_, l| {
        bar.inc(1);
        bar.set_message(format!("mse {l:.5}"));
    });
    bar.finish();
    tracing::info!(
        "autoencoder: final train loss {:.5}, held-out mse {:.5}",
        rep.curve.last().map(|c| c.1).unwrap_or(f32::NAN),
        rep.val_loss
    );
    let rr = rep.val_route_recall;
    println!(
        "route recall on held-out frames: {:.1} % ({} of {} route pixels kept){}",
        100.0 * rr.recall(),
        rr.kept,
        rr.route_px,
        if rr.recall() < 0.9 {
            "  -- below 90 %: the policy will not see the route well; train longer (--steps)"
        } else {
            ""
        }
    );

    let mut csv = String::from("step,mse\n");
    for (s, l) in &rep.curve {
        csv.push_str(&format!("{s},{l:.6}\n"));
    }
    let p = out.join("ae_loss.csv");
    write_atomic(&p, csv.as_bytes()).with_context(|| p.display().to_string())?;
    let pts: Vec<(f64, f64)> = rep
        .curve
        .iter()
        .map(|(s, l)| (*s as f64, *l as f64))
        .collect();
    trainer::train_log::plot_lines(
        &out.join("ae_loss.png"),
        "autoencoder loss (route-weighted MSE)",
        "step",
        "loss",
        &[("train", pts)],
    )
    .map_err(anyhow::Error::msg)?;
    let held: Vec<&[u8]> = rep.held_out.iter().map(|f| f.as_slice()).collect();
    let p = out.join("recon.png");
    write_reconstructions(&p, &rep.model, &held).with_context(|| p.display().to_string())?;
    let p = out.join("encoder.bpk");
    let tmp = out.join(".encoder.bpk.tmp");
    rep.model
        .encoder
        .clone()
        .save_file(&tmp)
        .map_err(|e| anyhow::anyhow!("{}: {e}", tmp.display()))?;
    std::fs::rename(&tmp, &p).with_context(|| p.display().to_string())?;
    let summary = serde_json::json!({
        "preset": arch.preset,
        "config": cfg,
        "frames": frames.len(),
        "final_train_mse": rep.curve.last().map(|c| c.1),
        "held_out_mse": rep.val_loss,
        "held_out_route_recall": rr.recall(),
        "held_out_route_px": rr.route_px,
        "seconds": t0.elapsed().as_secs_f64(),
    });
    let p = out.join("ae.json");
    write_atomic(&p, serde_json::to_string_pretty(&summary)?.as_bytes())?;
    Ok(rep.model.encoder)
}
