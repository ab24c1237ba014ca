//! `reins bench [--json]`: simulator, runtime and trainer throughput on this machine.
use std::process::ExitCode;
use std::sync::Arc;

/// Measure simulator steps/s (one thread, BEV + reward, Town07 if ../shared/maps has it,
/// else the default map), the runtime's step latency on a paper-architecture policy (random
/// weights, single thread, after warm-up) and trainer throughput. `--json` prints one object;
/// both say which build profile was measured (a debug build warns loudly).
#[derive(clap::Args)]
pub struct Args {
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Runtime steps to time (after 50 warm-up steps).
    #[arg(long, default_value_t = 2000)]
    pub runtime_steps: usize,
    /// Simulator steps to time.
    #[arg(long, default_value_t = 200_000)]
    pub sim_steps: u64,
    /// Skip the trainer measurement (it takes the longest).
    #[arg(long)]
    pub no_trainer: bool,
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
    let policy = trainer::golden::policy_for(
        &trainer::arch::ArchSpec::paper(),
        runtime::actions::ActionConfig::Rel05,
        1,
    )?;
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
    if !a.no_trainer {
        out.extend(trainer_fields()?);
    }
    if a.json {
        println!("{}", serde_json::Value::Object(out));
    } else {
        for (k, v) in &out {
            println!("{k:<32} {v}");
        }
    }
    Ok(ExitCode::SUCCESS)
}
/// The paper preset's end-to-end training throughput and where its time goes.
fn trainer_fields() -> anyhow::Result<serde_json::Map<String, serde_json::Value>> {
    let b = trainer::ppo::bench::trainer_env_steps_per_s(2)?;
    match serde_json::to_value(&b)? {
        serde_json::Value::Object(m) => Ok(m
            .into_iter()
            .map(|(k, v)| {
                (
                    if k.starts_with("trainer_") {
                        k
                    } else {
                        format!("trainer_{k}")
                    },
                    v,
                )
            })
            .collect()),
        _ => unreachable!("a struct serialises to an object"),
    }
}
