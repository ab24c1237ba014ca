//! `reins run`: a policy file in the fixed-rate loop on the simulator, optionally logged.
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use anyhow::Context;
use trainer::fixed_loop::session::{run_session, RunSpec};
use trainer::fixed_loop::LoopConfig;

/// Shown by `--help` (the subcommand's one-line doc in main.rs replaces this struct's doc).
const AFTER_HELP: &str = "\
Prints, at the end: the runtime step time (min, mean, p50/p90/p99, max, histogram), the whole
cycle's time (runtime + simulator + log), and deadline misses: cycles longer than one period
(with --realtime: cycles that end after their wall-clock deadline). The same figures go into
the log's reins.summary metadata record.

The log is written in place (not via a temp file) so that a crash leaves every finished chunk
readable; Ctrl-C ends the episode in progress and finishes the log properly.

Exit status: 0 the run completed, 1 Ctrl-C cut it short (the log is finished), 2 an error.";

/// Drive the simulator with the integer runtime (not the trainer's float network) at a fixed
/// rate, and print the deadline accounting at the end: runtime step time (min, mean,
/// percentiles, histogram), the whole cycle's time, and deadline misses (a cycle longer than
/// one period; with --realtime, one that ends after its wall-clock deadline).
///
/// With --log the run is recorded as MCAP (zstd; Foxglove-readable) for `reins replay`. The
/// log is written in place, not via a temp file, so that a crash leaves every finished chunk
/// readable; Ctrl-C ends the episode in progress and finishes the log properly.
///
/// Exit status: 0 when the run completed, 1 when Ctrl-C cut it short, 2 on an error.
#[derive(clap::Args)]
#[command(after_help = AFTER_HELP)]
pub struct Args {
    /// The policy file (.rpol).
    pub policy: PathBuf,
    /// The route to drive (e.g. A, B1..B4, C..L on the default map).
    #[arg(long)]
    pub route: String,
    /// The map: `default`, a feature map (`overpass`, `widening`, `roundabout`, `parking`),
    /// `town01`, `town02`, `town07` (from $REINS_SHARED/maps, default ../shared/maps) or a
    /// path to a .xodr.
    #[arg(long, default_value = "default")]
    pub map: String,
    /// A routes TOML for the map (default: the one shipped in fixtures/routes/<map>.toml).
    #[arg(long)]
    pub routes: Option<PathBuf>,
    /// Control rate in Hz (the simulator steps one period per decision).
    #[arg(long, default_value_t = 10.0)]
    pub hz: f64,
    /// Episodes to run; episode e starts with seed SEED + e.
    #[arg(long, default_value_t = 1)]
    pub episodes: u32,
    /// Cut each episode after this many steps (default: the simulator's own endings only).
    #[arg(long)]
    pub max_steps: Option<u32>,
    /// Wait for each step's wall-clock deadline (default: as fast as possible, simulated time).
    #[arg(long)]
    pub realtime: bool,
    /// Seed of the first episode.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Record the run as MCAP to FILE (replaced if it exists).
    #[arg(long, value_name = "FILE")]
    pub log: Option<PathBuf>,
}

pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    let policy = std::fs::read(&a.policy)
        .with_context(|| format!("cannot read policy file {}", a.policy.display()))?;
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        // A second Ctrl-C while the log finishes is ignored: finishing is quick.
        ctrlc::set_handler(move || stop.store(true, Ordering::Relaxed))
            .context("cannot install the Ctrl-C handler")?;
    }
    let spec = RunSpec {
        policy_path: a.policy.clone(),
        policy,
        map: a.map,
        routes: a.routes,
        route: a.route,
        cfg: LoopConfig {
            hz: a.hz,
            episodes: a.episodes,
            max_steps: a.max_steps,
            realtime: a.realtime,
            seed: a.seed,
        },
        log: a.log.clone(),
    };
    let bar = indicatif::ProgressBar::new_spinner().with_style(
        indicatif::ProgressStyle::with_template("{spinner} {elapsed} {msg}")
            .expect("a fixed template"),
    );
    let episodes = spec.cfg.episodes;
    let out = run_session(&spec, &stop, |steps, ep| {
        // Drawing every step would cost more than the runtime step itself.
        if steps % 50 == 0 {
            bar.set_message(format!("episode {}/{episodes}, {steps} steps", ep + 1));
            bar.tick();
        }
    })?;
    bar.finish_and_clear();

    let m = &out.meta;
    println!(
        "policy {} ({}, CRC {:#010x}, {} bytes) on map {} route {} at {} Hz{}",
        a.policy.display(),
        m.label,
        m.policy_crc,
        m.policy_len,
        m.map,
        m.route,
        m.hz,
        if m.realtime {
            ", realtime"
        } else {
            ", simulated time"
        }
    );
    println!("{:>7} {:>6} {:>9}  ending", "episode", "steps", "return");
    for e in &out.report.episodes {
        println!(
            "{:>7} {:>6} {:>9.1}  {}",
            e.episode, e.steps, e.episode_return, e.ending
        );
    }
    print!("{}", out.summary.render());
    if let Some(p) = &a.log {
        println!("log: {} ({} decisions)", p.display(), out.summary.steps);
    }
    if out.report.interrupted {
        println!("interrupted by Ctrl-C; the log was finished");
        return Ok(ExitCode::from(1));
    }
    Ok(ExitCode::SUCCESS)
}
