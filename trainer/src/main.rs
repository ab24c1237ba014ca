//! `reins`: the command-line program. Each subcommand lives in `cli/<name>.rs`.
use clap::{Parser, Subcommand};

mod cli;

#[derive(Parser)]
#[command(
    name = "reins",
    version,
    about = "Train, export, run and replay driving policies with reduced and masked steering action spaces."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Pretrain the image encoder as an autoencoder on BEV frames of the training sections.
    #[cfg(feature = "train")]
    Pretrain(cli::pretrain::Args),
    /// Train a policy with masked PPO on one of the nine action spaces.
    #[cfg(feature = "train")]
    Train(cli::train::Args),
    /// Quantize a trained run into an integer policy file (int8 weights, int16 activations)
    /// and check float-vs-integer agreement.
    #[cfg(feature = "train")]
    Export(cli::export::Args),
    /// Print a policy file's header, ops, arena, MACs, provenance and CRC.
    Inspect(cli::inspect::Args),
    /// Drive routes with the reference pure-pursuit driver; print success, steps, lane deviation, collisions.
    Drive(cli::drive::Args),
    /// Draw a map with every route coloured by category and labelled, as a PNG.
    Map(cli::map::Args),
    /// Evaluate a policy file on the 11 test routes: the paper's tables as md, csv, json and a picture.
    Eval(cli::eval::Args),
    /// Run a policy file in the fixed-rate loop on the simulator, optionally logging MCAP.
    Run(cli::run::Args),
    /// Replay an MCAP log through the runtime; exit 0 iff every decision matches.
    Replay(cli::replay::Args),
    /// The paper's study: train, export and evaluate every (configuration, seed), then report.
    #[cfg(feature = "train")]
    Study(cli::study::Args),
    /// Measure simulator, runtime and trainer throughput.
    Bench(cli::bench::Args),
    /// Overlay training curves of several runs in one picture.
    Curves(cli::curves::Args),
}

fn main() -> std::process::ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    #[cfg(not(feature = "train"))]
    if let Some(code) = refuse_training_command() {
        return code;
    }
    let cli = Cli::parse();
    let result = match cli.command {
        #[cfg(feature = "train")]
        Command::Pretrain(a) => cli::pretrain::run(a),
        #[cfg(feature = "train")]
        Command::Train(a) => cli::train::run(a),
        #[cfg(feature = "train")]
        Command::Export(a) => cli::export::run(a),
        Command::Inspect(a) => cli::inspect::run(a),
        Command::Run(a) => cli::run::run(a),
        Command::Replay(a) => cli::replay::run(a),
        #[cfg(feature = "train")]
        Command::Study(a) => cli::study::run(a),
        Command::Drive(a) => cli::drive::run(a),
        Command::Map(a) => cli::map::run(a),
        Command::Eval(a) => cli::eval::run(a),
        Command::Bench(a) => cli::bench::run(a),
        Command::Curves(a) => cli::curves::run(a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::from(2)
        }
    }
}

/// The deploy build (no `train` feature) has no pretrain, train, export or study: say so and
/// how to get them, rather than clap's "unrecognized subcommand".
#[cfg(not(feature = "train"))]
fn refuse_training_command() -> Option<std::process::ExitCode> {
    let cmd = std::env::args().nth(1)?;
    if !["pretrain", "train", "export", "study"].contains(&cmd.as_str()) {
        return None;
    }
    eprintln!(
        "error: `reins {cmd}` is not in this build: it is the deploy build of reins (built \
         with --no-default-features: run, replay, eval, inspect, drive, map, curves, bench \
         without burn). Build the full program with `cargo build --release -p trainer --bin \
         reins` (the `train` feature is on by default)."
    );
    Some(std::process::ExitCode::from(2))
}
