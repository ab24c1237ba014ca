//! `reins bench [--json]`: simulator, runtime and trainer throughput on this machine.
use std::process::ExitCode;
use std::sync::Arc;

/// Measure simulator steps/s (one thread, BEV + reward, Town07 if ../shared/maps has it,
/// else the default map), the runtime's step latency on a paper-architecture policy (random
/// weights, single thread, after warm-up) and the trainer's end-to-end steps per second on
/// whole updates of `--preset` with the share of each phase. `--json` prints one object;
/// both say which build profile was measured (a debug build warns loudly).
#[derive(clap::Args)]
pub struct Args {
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Runtime steps to time (after 100 warm-up steps, pinned to one CPU).
    #[arg(long, default_value_t = 2000)]
    pub runtime_steps: usize,
    /// Simulator steps to time.
    #[arg(long, default_value_t = 200_000)]
    pub sim_steps: u64,
    /// Skip the trainer measurement (it takes the longest).
    #[arg(long)]
    pub no_trainer: bool,
    /// The trainer measurement's preset: paper (8,192-step updates) or small (2,048).
    #[arg(long, default_value = "paper", value_parser = ["paper", "small"])]
    pub preset: String,
    /// The trainer's implementation of the head's training: fast or burn (the reference).
    #[arg(long, default_value = "fast", value_parser = ["fast", "burn"])]
    pub backend: String,
    /// Whole PPO updates to time after one warm-up [default: paper 2, small 6].
    #[arg(long)]
    pub updates: Option<usize>,
    /// Worker threads for the trainer (and the peer figures).
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Only the figures of the PyTorch peer (../shared/peers/torch_head.py) on the paper
    /// network's fast path: minibatch of 256, encoder forward at batch 1/8/64, one policy
    /// step in float, and the integer runtime's step on the paper file. `scripts/peer-torch.sh`
    /// runs both and prints the ratios.
    #[arg(long)]
    pub peer: bool,
}

/// The cargo profile this binary was built with: figures from a debug build are several times
/// slower and not the project's.
pub const BUILD_PROFILE: &str = if cfg!(debug_assertions) {
    "debug"
} else {
    "release"
};

pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    let mut out = serde_json::Map::new();
    out.insert("build_profile".into(), BUILD_PROFILE.into());
    if cfg!(debug_assertions) {
        eprintln!(
            "!!!!! WARNING: reins bench is a debug build: its figures are several times slower \
             than the project's. Measure with `cargo run --release -p trainer --bin reins -- bench` !!!!!"
        );
    }
    #[cfg(not(feature = "train"))]
    if a.peer || !a.no_trainer {
        eprintln!(
            "note: this is the deploy build of reins (no `train` feature): the trainer and \
             peer figures need the full build (`cargo build --release -p trainer --bin reins`); \
             measuring the runtime and the simulator only"
        );
        out.insert("trainer".into(), "not built (deploy build)".into());
    }
    #[cfg(feature = "train")]
    if a.peer {
        trainer::nn::set_threads(a.threads);
        out.insert("threads".into(), a.threads.into());
        for (k, v) in trainer::fastnet::peer::peer_figures() {
            out.insert(k, v.into());
        }
        // The deployed step beside the float one: the integer runtime on the paper file.
        let policy = trainer::golden::paper_policy(model_format::DType::I16)?;
        let rb = super::bench_runtime::runtime_bench(&policy, a.runtime_steps)?;
        out.extend(rb.json_fields());
        print_out(&out, a.json);
        return Ok(ExitCode::SUCCESS);
    }
    // The paper preset as the exporter writes it: the bytes of fixtures/embedded/paper-rel-0.5.rpol.
    let policy = trainer::golden::paper_policy(model_format::DType::I16)?;
    let rb = super::bench_runtime::runtime_bench(&policy, a.runtime_steps)?;
    out.extend(rb.json_fields());
    let (map_name, map) = match sim::maps::load("town07") {
        Ok(m) => ("town07", m),
        Err(e) => {
            eprintln!("note: Town07 unavailable ({e}); measuring the simulator on the default map");
            ("default", sim::Map::default_map())
        }
    };
    let sps = sim::bench::sim_steps_per_second(Arc::new(map), a.sim_steps)?;
    out.insert("sim_steps_per_s".into(), sps.into());
    out.insert("sim_map".into(), map_name.into());
    #[cfg(feature = "train")]
    if !a.no_trainer {
        trainer::nn::set_threads(a.threads);
        let updates = a.updates.unwrap_or(if a.preset == "paper" { 2 } else { 6 });
        let backend = trainer::ppo::Backend::from_name(&a.backend).expect("clap checks it");
        let map = (map_name != "default").then_some(map_name);
        let b = trainer::ppo::bench::trainer_env_steps_per_s(
            &a.preset, map, a.threads, backend, updates,
        )?;
        out.insert("trainer_map".into(), map_name.into());
        out.extend(trainer_fields(&b)?);
    }
    print_out(&out, a.json);
    Ok(ExitCode::SUCCESS)
}

fn print_out(out: &serde_json::Map<String, serde_json::Value>, json: bool) {
    if json {
        println!("{}", serde_json::Value::Object(out.clone()));
    } else {
        for (k, v) in out {
            println!("{k:<40} {v}");
        }
    }
}
/// The trainer's figures, each key prefixed `trainer_` (phases flattened).
#[cfg(feature = "train")]
fn trainer_fields(
    b: &trainer::ppo::bench::TrainerBench,
) -> anyhow::Result<serde_json::Map<String, serde_json::Value>> {
    let mut out = serde_json::Map::new();
    let serde_json::Value::Object(m) = serde_json::to_value(b)? else {
        unreachable!("a struct serialises to an object")
    };
    for (k, v) in m {
        match v {
            serde_json::Value::Object(phases) => {
                for (p, us) in phases {
                    out.insert(format!("trainer_{k}_{p}"), us);
                }
            }
            v => {
                let k = if k.starts_with("trainer_") {
                    k
                } else {
                    format!("trainer_{k}")
                };
                out.insert(k, v);
            }
        }
    }
    Ok(out)
}
