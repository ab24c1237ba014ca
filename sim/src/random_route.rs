//! Random routes for a generalist policy: a seeded walk through the map's
//! lane graph instead of a fixed route file.
//!
//! A walk starts [`RandomRouteConfig::start_m`] into a random road (a chain
//! of the non-junction lanes of one road and lane, as route files resolve
//! them) and, at the end of each road, takes one of the junction's exits
//! into a road it has not driven yet, uniformly among them, so left and right
//! turns and straight crossings all occur as often as the map has them. It
//! stops on the road where a length drawn uniformly in
//! [`RandomRouteConfig::min_m`, `max_m`] falls, with the goal at least
//! [`AFTER_JUNCTION_M`] past the last junction and at least
//! [`RandomRouteConfig::end_m`] before the road's end (never inside a
//! junction). Only drivable lanes are driven, never where one is narrower
//! than [`MIN_LANE_WIDTH_M`] (the map keeps only successor
//! links where the lanes meet, [`crate::map::JOIN_M`]). A walk that dead-ends,
//! would revisit a road or overshoots is dropped and the next one is drawn
//! from a derived stream of the same seed.
//! The route's category counts its junction turns: none Straight, one
//! One-Turn, more Multi-Turn.

use std::collections::BTreeSet;
use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::SimError;
use crate::junction::{junction_passes, Turn};
use crate::map::Map;
use crate::route::{build, chain_on_road, Route, RouteCategory};
use crate::track::RoutePath;

/// The goal lies at least this far past the last junction's exit (m), so a
/// junction is always driven out of before the episode ends.
pub const AFTER_JUNCTION_M: f64 = 15.0;

/// Junction lanes one exit may chain: CARLA towns split a connector into up
/// to ten short lanes.
const MAX_CONNECTORS: usize = 16;

/// A start road has at least this much road past the start (m).
const MIN_RUN_M: f64 = 5.0;

/// A route never drives a lane narrower than this (m): a lane that widens
/// from nothing or merges away (CARLA's entry and exit lanes) is only
/// driven where a car fits in it.
pub const MIN_LANE_WIDTH_M: f64 = 2.5;

/// A junction move: the road lane driven into a junction and the one out.
pub type Move = (usize, usize);

/// What random routes look like.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RandomRouteConfig {
    /// Shortest route (m).
    pub min_m: f64,
    /// Longest route (m).
    pub max_m: f64,
    /// The start lies this far into the first road (m).
    pub start_m: f64,
    /// The goal lies at least this far before the end of the last road (m).
    pub end_m: f64,
    /// Walks tried per seed before giving up.
    pub tries: u32,
}

impl Default for RandomRouteConfig {
    fn default() -> Self {
        RandomRouteConfig {
            min_m: 100.0,
            max_m: 400.0,
            start_m: 5.0,
            end_m: 5.0,
            tries: 256,
        }
    }
}

/// One way out of a road's last lane: the junction connectors driven and
/// the first lane of the next road.
#[derive(Debug, Clone)]
struct Exit {
    via: Vec<usize>,
    target: usize,
}

/// Seeded random routes on one map.
#[derive(Debug, Clone)]
pub struct RandomRoutes {
    map: Arc<Map>,
    cfg: RandomRouteConfig,
    /// First lanes of every drivable road chain (where a walk may start).
    starts: Vec<usize>,
}

/// Why one walk was dropped (for the error when every walk is).
#[derive(Debug, Default)]
struct Misses {
    dead_end: u32,
    overshoot: u32,
    narrow: u32,
    longest_m: f64,
}

impl RandomRoutes {
    /// Random routes on `map` shaped by `cfg`.
    pub fn new(map: Arc<Map>, cfg: RandomRouteConfig) -> RandomRoutes {
        let lanes = map.lanes();
        let mut has_same_road_pred = vec![false; lanes.len()];
        for l in lanes {
            for &s in &l.successors {
                if lanes[s].road == l.road {
                    has_same_road_pred[s] = true;
                }
            }
        }
        // Roads too short to start on would put the start in the junction.
        let starts = (0..lanes.len())
            .filter(|&i| lanes[i].is_drivable() && !lanes[i].in_junction && !has_same_road_pred[i])
            .filter(|&i| chain_length(&map, &chain_on_road(&map, i)) >= cfg.start_m + MIN_RUN_M)
            .collect();
        RandomRoutes { map, cfg, starts }
    }

    /// The map.
    pub fn map(&self) -> &Arc<Map> {
        &self.map
    }

    /// The settings.
    pub fn config(&self) -> &RandomRouteConfig {
        &self.cfg
    }

    /// The route for `seed`, named `rand-<seed>`: the same for the same map,
    /// settings and seed.
    pub fn route(&self, seed: u64) -> Result<Route, SimError> {
        let c = &self.cfg;
        let expected = || {
            format!(
                "a drivable route of {}-{} m starting {} m into a road and ending {} m before one",
                c.min_m, c.max_m, c.start_m, c.end_m
            )
        };
        let err = |found: String| SimError::NoRandomRoute {
            map: self.map.name().to_string(),
            expected: expected(),
            found,
        };
        let sane = c.min_m.is_finite()
            && c.max_m.is_finite()
            && c.start_m.is_finite()
            && c.end_m.is_finite()
            && c.min_m > 0.0
            && c.min_m <= c.max_m
            && c.start_m >= 0.0
            && c.end_m >= 0.0;
        if !sane {
            return Err(err(format!(
                "settings min_m {} max_m {} start_m {} end_m {}",
                c.min_m, c.max_m, c.start_m, c.end_m
            )));
        }
        if self.starts.is_empty() {
            return Err(err("no drivable road outside junctions".into()));
        }
        let mut misses = Misses::default();
        for attempt in 0..c.tries {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            // Each retry is its own stream of the seed: deterministic, and
            // independent of how far the failed walk got.
            rng.set_stream(u64::from(attempt));
            if let Some(route) = self.walk(&mut rng, seed, &mut misses) {
                return Ok(route);
            }
        }
        Err(err(format!(
            "no fitting walk in {} tries ({} dead ends, {} overshot the longest length, {} through a lane narrower than {MIN_LANE_WIDTH_M} m; longest reached {:.1} m)",
            c.tries, misses.dead_end, misses.overshoot, misses.narrow, misses.longest_m
        )))
    }

    /// One walk; `None` when it dead-ends or cannot place the goal in range.
    fn walk(&self, rng: &mut ChaCha8Rng, seed: u64, misses: &mut Misses) -> Option<Route> {
        let c = &self.cfg;
        let map = &*self.map;
        let ls = map.lanes();
        let target = rng.gen_range(c.min_m..=c.max_m);
        let first = self.starts[rng.gen_range(0..self.starts.len())];
        let mut lanes = chain_on_road(map, first);
        let mut roads: BTreeSet<&str> = BTreeSet::new();
        roads.insert(&ls[first].road);
        // Arc lengths along the lanes from the route's start (m).
        let mut road_end = chain_length(map, &lanes) - c.start_m;
        let mut last_junction_exit: Option<f64> = None;
        loop {
            if !lanes.iter().all(|&l| ls[l].is_drivable()) {
                misses.dead_end += 1;
                return None;
            }
            let goal = target.max(last_junction_exit.map_or(0.0, |s| s + AFTER_JUNCTION_M));
            misses.longest_m = misses.longest_m.max(road_end - c.end_m);
            if goal <= road_end - c.end_m {
                if goal > c.max_m {
                    misses.overshoot += 1;
                    return None;
                }
                return self.finish(seed, lanes, goal, misses);
            }
            let at = *lanes.last().expect("a chain has its first lane");
            let exits: Vec<Exit> = exits(map, at)
                .into_iter()
                .filter(|e| !roads.contains(ls[e.target].road.as_str()))
                .collect();
            if exits.is_empty() {
                misses.dead_end += 1;
                return None;
            }
            let e = &exits[rng.gen_range(0..exits.len())];
            let chain = chain_on_road(map, e.target);
            roads.insert(&ls[e.target].road);
            let road_start = road_end + chain_length(map, &e.via);
            if !e.via.is_empty() {
                last_junction_exit = Some(road_start);
            }
            road_end = road_start + chain_length(map, &chain);
            lanes.extend_from_slice(&e.via);
            lanes.extend(chain);
        }
    }

    /// The route from `start_m` into `lanes` to `goal` metres past the start.
    fn finish(
        &self,
        seed: u64,
        lanes: Vec<usize>,
        goal: f64,
        misses: &mut Misses,
    ) -> Option<Route> {
        let c = &self.cfg;
        let full = RoutePath::from_lanes(&self.map, &lanes);
        let room = full.length() - c.end_m - c.start_m;
        // The lanes' own lengths place the goal; the joined polyline may
        // differ by millimetres, so clamp into the promised range.
        let mut len = goal.clamp(c.min_m, c.max_m);
        let mut path = full.slice(c.start_m, c.start_m + len);
        let mut passes = junction_passes(&path);
        // The path's junction stretches can reach a segment past the lanes'
        // joint; keep the goal clear of the last one as measured on it.
        if let Some(last) = passes.last() {
            let want = last.s_out + AFTER_JUNCTION_M;
            if want > len {
                if want > c.max_m {
                    misses.overshoot += 1;
                    return None;
                }
                len = want;
                path = full.slice(c.start_m, c.start_m + len);
                passes = junction_passes(&path);
            }
        }
        let in_range = path.length() >= c.min_m - 1e-6 && path.length() <= c.max_m + 1e-6;
        let clear_start = passes.first().is_none_or(|p| p.s_in > 0.0);
        if len > room + 1e-6 || !in_range || !clear_start {
            misses.overshoot += 1;
            return None;
        }
        if path.min_width() < MIN_LANE_WIDTH_M {
            misses.narrow += 1;
            return None;
        }
        let turns = passes.iter().filter(|j| j.turn != Turn::Straight).count();
        let category = match turns {
            0 => RouteCategory::Straight,
            1 => RouteCategory::OneTurn,
            _ => RouteCategory::MultiTurn,
        };
        Some(build(format!("rand-{seed}"), category, lanes, path))
    }
}

/// The junction moves a lane sequence drives, in order (roads that join
/// without a junction make no move).
pub fn moves_of(map: &Map, lanes: &[usize]) -> Vec<Move> {
    let ls = map.lanes();
    let mut out = Vec::new();
    let mut before: Option<usize> = None;
    let mut inside = false;
    for &l in lanes {
        if ls[l].in_junction {
            inside = true;
            continue;
        }
        if let (true, Some(b)) = (inside, before) {
            out.push((b, l));
        }
        inside = false;
        before = Some(l);
    }
    out
}

fn chain_length(map: &Map, chain: &[usize]) -> f64 {
    chain.iter().map(|&l| map.lanes()[l].length()).sum()
}

/// The ways out of the end of lane `from` onto another road: through up to
/// [`MAX_CONNECTORS`] drivable junction lanes (or none, where two roads
/// join directly), one per next lane reached (the shortest way to it), in
/// lane order.
fn exits(map: &Map, from: usize) -> Vec<Exit> {
    let ls = map.lanes();
    let mut best: std::collections::BTreeMap<usize, (f64, Vec<usize>)> = Default::default();
    let mut stack: Vec<(Vec<usize>, f64)> = vec![(Vec::new(), 0.0)];
    while let Some((via, len)) = stack.pop() {
        let at = via.last().copied().unwrap_or(from);
        for &s in &ls[at].successors {
            if !ls[s].is_drivable() || via.contains(&s) || s == from {
                continue;
            }
            if !ls[s].in_junction {
                if ls[s].road != ls[from].road && best.get(&s).is_none_or(|(b, _)| len < *b - 1e-9)
                {
                    best.insert(s, (len, via.clone()));
                }
            } else if via.len() < MAX_CONNECTORS {
                let mut v = via.clone();
                v.push(s);
                stack.push((v, len + ls[s].length()));
            }
        }
    }
    best.into_iter()
        .map(|(target, (_, via))| Exit { via, target })
        .collect()
}
