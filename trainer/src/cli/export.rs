//! `reins export RUN --out FILE`: fold BN, calibrate on deterministic rollouts of the trained
//! policy, quantize, write the policy file, and check float-vs-integer agreement on held-out steps.

use anyhow::Context;
use std::path::PathBuf;
use std::process::ExitCode;
use trainer::checkpoint::write_atomic;
use trainer::export::from_run::{export_run, ExportOptions};
use trainer::export::{QuantOptions, Rounding};

/// Quantize a trained run (its newest checkpoint) into an integer policy file: int8 weights,
/// int16 activations by default (--activations int8 for half the arena). Calibrates
/// activation ranges on >= --calib-steps observations from deterministic rollouts on B1..B4,
/// then runs the integer runtime beside the float network on held-out episodes and prints
/// how often the most probable valid action matches (the target is >= 99 %) and the mean
/// logit error. Exits 3 when agreement is below 99 % (the file is still written); an error
/// exits 2, as for every command, and leaves no file.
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
    /// Activation type: int16 (int8 weights, the 16x8 scheme; keeps the float policy's
    /// choices) or int8 (half the arena, ~5 % of choices differ on a trained policy).
    #[arg(long, value_enum, default_value_t = Activations::Int16)]
    pub activations: Activations,
    /// Weight rounding onto the per-channel int8 grid: gptq (calibration-aware, a few seconds
    /// more) or nearest (plain rounding, for comparison).
    #[arg(long, value_enum, default_value_t = WeightRounding::Gptq)]
    pub rounding: WeightRounding,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum WeightRounding {
    Gptq,
    Nearest,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Activations {
    Int8,
    Int16,
}

pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    let opts = ExportOptions {
        calib_steps: a.calib_steps,
        holdout_steps: a.holdout_steps,
        max_episode_steps: a.max_episode_steps,
        revision: std::env::var("REINS_REVISION").unwrap_or_else(|_| "unknown".into()),
        quant: QuantOptions {
            activations: match a.activations {
                Activations::Int8 => model_format::DType::I8,
                Activations::Int16 => model_format::DType::I16,
            },
            rounding: match a.rounding {
                WeightRounding::Gptq => Rounding::Gptq,
                WeightRounding::Nearest => Rounding::Nearest,
            },
        },
    };
    let r = export_run(&a.run, &opts).with_context(|| format!("exporting {}", a.run.display()))?;
    write_atomic(&a.out, &r.bytes).with_context(|| a.out.display().to_string())?;
    println!(
        "{}: {} bytes, {} activations, calibrated on {} observations ({} episodes)\n\
         float-vs-integer on {} held-out steps: action agreement {:.2}%, \
         mean logit error {:.4} (max {:.4}; mean |logit| {:.3})\n\
         on the {:.1}% of steps with a clear float choice (best leads by >= {} nats): \
         agreement {:.2}%",
        a.out.display(),
        r.bytes.len(),
        match a.activations {
            Activations::Int8 => "int8",
            Activations::Int16 => "int16",
        },
        r.calib_observations,
        r.calib_episodes,
        r.check.holdout_observations,
        r.check.agreement * 100.0,
        r.check.mean_logit_error,
        r.check.max_logit_error,
        r.check.mean_abs_logit,
        r.check.clear_share * 100.0,
        trainer::export::from_run::CLEAR_MARGIN,
        r.check.agreement_clear * 100.0,
    );
    if r.check.agreement < 0.99 {
        use std::io::Write;
        std::io::stdout().flush().ok();
        eprintln!(
            "agreement {:.2}% is below the 99% target (exit code 3; the file is written and \
             runs). The misses are steps where the float policy's two best actions differ by \
             less than the logit error (with --activations int8, try int16); `cargo run --release -p trainer --example \
             quant_sensitivity -- RUN` shows the margins and which tensors flip them",
            r.check.agreement * 100.0
        );
        return Ok(ExitCode::from(3));
    }
    Ok(ExitCode::SUCCESS)
}
