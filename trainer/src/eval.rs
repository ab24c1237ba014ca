//! `reins eval`: the paper's evaluation (SPEC §7) of a policy file through the runtime.
//!
//! The 11 test routes (A, C..L) x N deterministic episodes: the runtime's most probable valid
//! action, evaluation start (no random offset). Metrics per route and per category: success
//! rate, mean episode reward, mean episode length, mean lane deviation (mean |offset|).

use std::collections::BTreeMap;
use std::sync::Arc;

use runtime::Policy;
use serde::Serialize;
use sim::{Command, Env, EnvConfig, Map, Route, RouteSet, VehicleParams};

/// Routes of the evaluation, in the paper's table order.
pub const TEST_ROUTES: [&str; 11] = ["A", "C", "D", "E", "F", "G", "H", "I", "J", "K", "L"];

/// The category rows of the paper's tables, in its order.
pub const CATEGORY_ORDER: [&str; 4] = ["Multi-Turn", "One-Turn", "Straight", "Full Route"];

/// One episode of a policy on a route.
#[derive(Clone, Debug, Serialize)]
pub struct EpisodeOutcome {
    pub route: String,
    pub category: String,
    pub episode: u32,
    pub success: bool,
    pub termination: String,
    pub steps: u32,
    pub reward: f64,
    pub lane_dev_m: f64,
    #[serde(skip)]
    pub trajectory: Vec<[f64; 2]>,
}

/// Means over a group of episodes.
#[derive(Clone, Debug, Default, Serialize, PartialEq)]
pub struct Stats {
    pub name: String,
    pub episodes: u32,
    pub success_rate_pct: f64,
    pub mean_reward: f64,
    pub mean_length: f64,
    pub mean_lane_dev_m: f64,
}

impl Stats {
    pub fn of<'a>(name: &str, eps: impl IntoIterator<Item = &'a EpisodeOutcome>) -> Stats {
        let eps: Vec<&EpisodeOutcome> = eps.into_iter().collect();
        let n = eps.len().max(1) as f64;
        Stats {
            name: name.to_string(),
            episodes: eps.len() as u32,
            success_rate_pct: 100.0 * eps.iter().filter(|e| e.success).count() as f64 / n,
            mean_reward: eps.iter().map(|e| e.reward).sum::<f64>() / n,
            mean_length: eps.iter().map(|e| e.steps as f64).sum::<f64>() / n,
            mean_lane_dev_m: eps.iter().map(|e| e.lane_dev_m).sum::<f64>() / n,
        }
    }
}

/// Everything `reins eval` reports.
#[derive(Clone, Debug, Serialize)]
pub struct EvalReport {
    pub policy_label: String,
    pub policy_crc: String,
    pub map: String,
    pub routes: Vec<Stats>,
    pub categories: Vec<Stats>,
    pub episodes: Vec<EpisodeOutcome>,
}

#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error("policy file refused by the runtime: {0}")]
    Policy(#[from] runtime::Error),
    #[error("map {map} has no route {route} (its routes file must define A and C..L)")]
    MissingRoute { map: String, route: String },
}

/// Drives one episode with the runtime and returns its outcome. The policy is reset first.
pub fn run_episode(
    policy: &mut Policy<'_>,
    env: &mut Env,
    route: &Route,
    episode: u32,
    seed: u64,
) -> EpisodeOutcome {
    policy.reset();
    let mut obs = env.reset(route, seed);
    let (mut reward, mut dev, mut steps) = (0f64, 0f64, 0u32);
    let mut trajectory = vec![[env.pose().x, env.pose().y]];
    let termination = loop {
        let d = policy.step(&obs.frame, &obs.scalars);
        let s = env.step(Command {
            steer: d.steer,
            throttle: d.throttle,
        });
        reward += s.reward.total as f64;
        dev += s.info.lane_offset_m.abs() as f64;
        steps += 1;
        trajectory.push([s.info.pose.x, s.info.pose.y]);
        obs = s.obs;
        if let Some(t) = s.done {
            break t;
        }
    };
    EpisodeOutcome {
        route: route.name.clone(),
        category: route.category.name().to_string(),
        episode,
        success: termination.is_success(),
        termination: format!("{termination:?}"),
        steps,
        reward,
        lane_dev_m: dev / steps.max(1) as f64,
        trajectory,
    }
}

/// Evaluates `policy_bytes` on the test routes of `routes`, `episodes` times each.
pub fn evaluate(
    policy_bytes: &[u8],
    map: Arc<Map>,
    routes: &RouteSet,
    vehicle: VehicleParams,
    episodes: u32,
    mut progress: impl FnMut(&EpisodeOutcome),
) -> Result<EvalReport, EvalError> {
    let mut arena = vec![0u8; Policy::arena_bytes(policy_bytes)?];
    let mut policy = Policy::new(policy_bytes, &mut arena)?;
    let label = policy.file().header.provenance.label.to_string();
    let crc = format!("{:#010x}", policy.file().crc);
    let cfg = EnvConfig {
        start_noise: false,
        ..EnvConfig::default()
    };
    let mut env = Env::new(map.clone(), vehicle, cfg);
    let mut all = Vec::new();
    for name in TEST_ROUTES {
        let route = routes.get(name).ok_or_else(|| EvalError::MissingRoute {
            map: map.name().to_string(),
            route: name.to_string(),
        })?;
        for ep in 0..episodes {
            let o = run_episode(&mut policy, &mut env, route, ep, ep as u64);
            progress(&o);
            all.push(o);
        }
    }
    Ok(report(label, crc, map.name().to_string(), all))
}

/// Groups episodes into the per-route and per-category tables.
pub fn report(
    policy_label: String,
    policy_crc: String,
    map: String,
    episodes: Vec<EpisodeOutcome>,
) -> EvalReport {
    let mut by_route: BTreeMap<&str, Vec<&EpisodeOutcome>> = BTreeMap::new();
    for e in &episodes {
        by_route.entry(e.route.as_str()).or_default().push(e);
    }
    let routes = TEST_ROUTES
        .iter()
        .filter_map(|r| by_route.get(r).map(|v| Stats::of(r, v.iter().copied())))
        .collect();
    let categories = CATEGORY_ORDER
        .iter()
        .map(|c| Stats::of(c, episodes.iter().filter(|e| e.category == *c)))
        .filter(|s| s.episodes > 0)
        .collect();
    EvalReport {
        policy_label,
        policy_crc,
        map,
        routes,
        categories,
        episodes,
    }
}
