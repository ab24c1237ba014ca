//! `reins eval`: the paper's evaluation (SPEC §7) of a policy file through the runtime.
//!
//! The 11 test routes (A, C..L) x N deterministic episodes: the runtime's most probable valid
//! action, evaluation start (no random offset). Metrics per route and per category: success
//! rate, mean episode reward, mean episode length, mean lane deviation (mean |offset|).
//!
//! And per junction a route passes, what the policy did there (`sim::junction_outcome`: took
//! the route's exit, another exit, left the road, stopped, or never got there), with the four
//! BEV frames it saw on entering every junction it failed, for the pictures.

use std::collections::BTreeMap;
use std::sync::Arc;

use runtime::Policy;
use serde::Serialize;
use sim::junction::Turn;
use sim::junction_outcome::{classify, JunctionOutcome, TrackPoint};
use sim::{Command, Env, EnvConfig, Map, Route, RouteSet, VehicleParams};

use crate::envs::FRAME_LEN;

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
    /// What the policy did at each junction of the route, in driving order.
    pub junctions: Vec<JunctionEpisode>,
    #[serde(skip)]
    pub trajectory: Vec<[f64; 2]>,
    /// For each failed junction: what the policy saw on entering it.
    #[serde(skip)]
    pub evidence: Vec<JunctionEvidence>,
}

/// One junction of one episode.
#[derive(Clone, Debug, Serialize)]
pub struct JunctionEpisode {
    /// Index among the route's junctions.
    pub index: usize,
    /// Where the route enters it (m along the route).
    pub s_in: f64,
    pub turn: Turn,
    pub heading_change_deg: f64,
    pub outcome: JunctionOutcome,
    /// For `other_exit`: the lane taken, `"road:lane"`.
    pub other_lane: Option<String>,
    /// The episode step at which the car entered it.
    pub entry_step: Option<usize>,
}

/// The inputs of a failed junction, for its picture.
#[derive(Clone, Debug)]
pub struct JunctionEvidence {
    /// Index among the route's junctions.
    pub index: usize,
    /// Where the car was on entering.
    pub entry: [f64; 2],
    /// The junction's entry and exit points on the route.
    pub junction: [[f64; 2]; 2],
    /// The frame stack the policy saw on entering, oldest first.
    pub frames: Vec<Box<[u8; FRAME_LEN]>>,
}

/// Whether an outcome counts against the policy (it reached the junction and did not follow
/// the route out).
fn failed(o: JunctionOutcome) -> bool {
    !matches!(o, JunctionOutcome::RouteExit | JunctionOutcome::NotReached)
}

/// Per junction of a route: how the episodes went there.
#[derive(Clone, Debug, Default, Serialize, PartialEq)]
pub struct JunctionStats {
    pub route: String,
    pub index: usize,
    pub turn: String,
    pub heading_change_deg: f64,
    pub episodes: u32,
    pub route_exit: u32,
    pub other_exit: u32,
    pub left_road: u32,
    pub stopped: u32,
    pub not_reached: u32,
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
    /// Per route and junction, in route then driving order.
    pub junctions: Vec<JunctionStats>,
    pub episodes: Vec<EpisodeOutcome>,
}

#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error("policy file refused by the runtime: {0}")]
    Policy(#[from] runtime::Error),
    #[error(transparent)]
    Observation(#[from] crate::obs_check::ObservationMismatch),
    #[error("map {map} has none of the test routes {} in its routes file", TEST_ROUTES.join(", "))]
    NoTestRoute { map: String },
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
    let mut track: Vec<TrackPoint> = TrackPoint::of(env).into_iter().collect();
    // Every frame of the episode, so the ones before a failed junction can be shown; an
    // episode is at most a few thousand steps (tens of MB), dropped when it is judged.
    let mut frames = vec![obs.frame.clone()];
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
        track.extend(TrackPoint::of(env));
        frames.push(s.obs.frame.clone());
        obs = s.obs;
        if let Some(t) = s.done {
            break t;
        }
    };
    let mut junctions = Vec::new();
    let mut evidence = Vec::new();
    for (index, j) in classify(env.map(), route, &track, Some(termination))
        .into_iter()
        .enumerate()
    {
        if failed(j.outcome) {
            let at = j.entry_step.unwrap_or(0).min(frames.len() - 1);
            evidence.push(JunctionEvidence {
                index,
                entry: trajectory[at.min(trajectory.len() - 1)],
                junction: [j.pass.entry, j.pass.exit],
                frames: frames[at.saturating_sub(3)..=at]
                    .iter()
                    .map(|f| Box::new(**f))
                    .collect(),
            });
        }
        junctions.push(JunctionEpisode {
            index,
            s_in: j.pass.s_in,
            turn: j.pass.turn,
            heading_change_deg: j.pass.heading_change_deg,
            outcome: j.outcome,
            other_lane: j.other_lane,
            entry_step: j.entry_step,
        });
    }
    EpisodeOutcome {
        route: route.name.clone(),
        category: route.category.name().to_string(),
        episode,
        success: termination.is_success(),
        termination: format!("{termination:?}"),
        steps,
        reward,
        lane_dev_m: dev / steps.max(1) as f64,
        junctions,
        trajectory,
        evidence,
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
    crate::obs_check::check(policy.file().header.observation.features)?;
    let label = policy.file().header.provenance.label.to_string();
    let crc = format!("{:#010x}", policy.file().crc);
    let cfg = EnvConfig {
        start_noise: false,
        ..EnvConfig::default()
    };
    let mut env = Env::new(map.clone(), vehicle, cfg);
    let mut all = Vec::new();
    // A town's file may hold only some of the paper's routes: evaluate those it has.
    let present: Vec<&Route> = TEST_ROUTES.iter().filter_map(|n| routes.get(n)).collect();
    if present.is_empty() {
        return Err(EvalError::NoTestRoute {
            map: map.name().to_string(),
        });
    }
    for route in present {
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
    let junctions = junction_stats(&episodes);
    EvalReport {
        policy_label,
        policy_crc,
        map,
        routes,
        categories,
        junctions,
        episodes,
    }
}

/// Counts the outcomes at each junction of each route over its episodes.
pub fn junction_stats(episodes: &[EpisodeOutcome]) -> Vec<JunctionStats> {
    let mut out: Vec<JunctionStats> = Vec::new();
    for name in TEST_ROUTES {
        for e in episodes.iter().filter(|e| e.route == name) {
            for j in &e.junctions {
                let at = match out
                    .iter()
                    .position(|s| s.route == name && s.index == j.index)
                {
                    Some(i) => i,
                    None => {
                        out.push(JunctionStats {
                            route: name.to_string(),
                            index: j.index,
                            turn: j.turn.name().to_string(),
                            heading_change_deg: j.heading_change_deg,
                            ..JunctionStats::default()
                        });
                        out.len() - 1
                    }
                };
                let s = &mut out[at];
                s.episodes += 1;
                match j.outcome {
                    JunctionOutcome::RouteExit => s.route_exit += 1,
                    JunctionOutcome::OtherExit => s.other_exit += 1,
                    JunctionOutcome::LeftRoad => s.left_road += 1,
                    JunctionOutcome::Stopped => s.stopped += 1,
                    JunctionOutcome::NotReached => s.not_reached += 1,
                }
            }
        }
    }
    out
}
