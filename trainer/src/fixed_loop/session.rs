//! One whole `reins run`: load the policy and the map, open the log, run the loop, finish
//! the log with the latency summary. The CLI, the fixture regeneration and the end-to-end
//! test all go through [`run_session`].

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use runtime::Policy;

use super::{run_loop, LatencySummary, LoopConfig, LoopReport, NoLog};
use crate::mcap_log::{LogError, LogWriter, RunMeta};

/// What to run.
#[derive(Clone, Debug)]
pub struct RunSpec {
    /// The policy file's path (named in errors and nothing else) and bytes.
    pub policy_path: PathBuf,
    pub policy: Vec<u8>,
    /// `default`, a town name or a `.xodr` path (`sim::maps::load`).
    pub map: String,
    /// A routes TOML for the map; `None` takes the one shipped for it.
    pub routes: Option<PathBuf>,
    pub route: String,
    pub cfg: LoopConfig,
    /// Where to write the MCAP log, if anywhere.
    pub log: Option<PathBuf>,
}

/// What a run did.
#[derive(Clone, Debug)]
pub struct RunOutcome {
    pub report: LoopReport,
    pub summary: LatencySummary,
    pub meta: RunMeta,
}

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Sim(#[from] sim::SimError),
    #[error("map {map} has no route {route:?} (it has: {available})")]
    NoRoute {
        map: String,
        route: String,
        available: String,
    },
    #[error("{}: cannot load the policy", file.display())]
    Policy {
        file: PathBuf,
        #[source]
        source: runtime::Error,
    },
    #[error("{}: {source}", file.display())]
    Observation {
        file: PathBuf,
        #[source]
        source: crate::obs_check::ObservationMismatch,
    },
    #[error("--hz must be a positive finite rate, found {hz}")]
    BadRate { hz: f64 },
    #[error(transparent)]
    Log(#[from] LogError),
}

/// Runs `spec`; `stop` ends it early (the log is still finished).
pub fn run_session(
    spec: &RunSpec,
    stop: &AtomicBool,
    progress: impl FnMut(u64, u32),
) -> Result<RunOutcome, RunError> {
    let hz = spec.cfg.hz;
    if !(hz.is_finite() && hz > 0.0) {
        return Err(RunError::BadRate { hz });
    }
    let perr = |source| RunError::Policy {
        file: spec.policy_path.clone(),
        source,
    };
    let mut arena = vec![0u8; Policy::arena_bytes(&spec.policy).map_err(perr)?];
    let mut policy = Policy::new(&spec.policy, &mut arena).map_err(perr)?;
    crate::obs_check::check(policy.file().header.observation.features).map_err(|source| {
        RunError::Observation {
            file: spec.policy_path.clone(),
            source,
        }
    })?;
    let (crc, len, label) = {
        let f = policy.file();
        (f.crc, f.len, f.header.provenance.label.to_string())
    };

    let map = Arc::new(sim::maps::load(&spec.map)?);
    let routes = match &spec.routes {
        Some(p) => sim::RouteSet::load(p, &map)?,
        None => sim::RouteSet::default_for(&map)?,
    };
    let route = routes
        .get(&spec.route)
        .ok_or_else(|| RunError::NoRoute {
            map: map.name().to_string(),
            route: spec.route.clone(),
            available: routes
                .routes()
                .iter()
                .map(|r| r.name.as_str())
                .collect::<Vec<_>>()
                .join(", "),
        })?
        .clone();
    // One simulator step per control period, so simulated time runs at the control rate.
    let env_cfg = sim::EnvConfig {
        dt: (1.0 / hz) as f32,
        ..sim::EnvConfig::default()
    };
    let mut env = sim::Env::new(map, sim::VehicleParams::default(), env_cfg);

    let meta = RunMeta {
        policy_crc: crc,
        policy_len: len,
        label,
        map: spec.map.clone(),
        route: route.name.clone(),
        seed: spec.cfg.seed,
        hz,
        episodes: spec.cfg.episodes,
        max_steps: spec.cfg.max_steps,
        realtime: spec.cfg.realtime,
        reins_version: env!("CARGO_PKG_VERSION").to_string(),
    };
    let report = match &spec.log {
        Some(path) => {
            let mut w = LogWriter::create(path, &meta, &spec.policy)?;
            let report = run_loop(
                &mut env,
                &route,
                &mut policy,
                &spec.cfg,
                stop,
                &mut w,
                progress,
            )?;
            let mut summary = report.latency.summary().to_map();
            summary.insert("interrupted".into(), report.interrupted.to_string());
            summary.insert("episodes".into(), report.episodes.len().to_string());
            w.finish(summary)?;
            report
        }
        None => match run_loop(
            &mut env,
            &route,
            &mut policy,
            &spec.cfg,
            stop,
            &mut NoLog,
            progress,
        ) {
            Ok(r) => r,
            Err(never) => match never {},
        },
    };
    Ok(RunOutcome {
        summary: report.latency.summary(),
        report,
        meta,
    })
}
