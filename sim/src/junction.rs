//! Junctions along a route: where the route passes one, and which way it
//! goes there (left, right or straight across).
//!
//! A junction pass is a maximal stretch of the route's path on junction
//! connector lanes (OpenDRIVE roads with a `junction` attribute). Its turn
//! is the heading change from entry to exit: more than
//! [`TURN_THRESHOLD_DEG`] to the left (counter-clockwise) is a left turn, to
//! the right a right turn, anything smaller straight across.

use std::collections::{BTreeMap, BTreeSet};

use serde::Serialize;

use crate::map::Map;
use crate::track::{wrap, RoutePath};

/// Heading change (degrees) from which a junction pass is a turn.
pub const TURN_THRESHOLD_DEG: f64 = 45.0;

/// Which way a route leaves a junction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Turn {
    /// Counter-clockwise by more than the threshold.
    Left,
    /// Clockwise by more than the threshold.
    Right,
    /// Across the junction.
    Straight,
}

impl Turn {
    /// A short stable name for tables.
    pub fn name(self) -> &'static str {
        match self {
            Turn::Left => "left",
            Turn::Right => "right",
            Turn::Straight => "straight",
        }
    }
}

impl std::fmt::Display for Turn {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One junction a route passes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct JunctionPass {
    /// Arc length along the route where it enters the junction (m).
    pub s_in: f64,
    /// Arc length where it leaves (m).
    pub s_out: f64,
    /// Which way it goes.
    pub turn: Turn,
    /// Heading change from entry to exit (degrees, + left).
    pub heading_change_deg: f64,
    /// Entry point (x, y).
    pub entry: [f64; 2],
    /// Exit point (x, y).
    pub exit: [f64; 2],
}

/// Every junction pass of `path`, in driving order. A pass cut by the
/// path's start or end (a route that starts or ends inside a junction) is
/// kept with the part that is on the path.
pub fn junction_passes(path: &RoutePath) -> Vec<JunctionPass> {
    path.junction_spans()
        .into_iter()
        .map(|(s_in, s_out)| {
            let change = wrap(path.heading_at(s_out) - path.heading_at(s_in)).to_degrees();
            let turn = if change > TURN_THRESHOLD_DEG {
                Turn::Left
            } else if change < -TURN_THRESHOLD_DEG {
                Turn::Right
            } else {
                Turn::Straight
            };
            JunctionPass {
                s_in,
                s_out,
                turn,
                heading_change_deg: change,
                entry: path.point_at(s_in),
                exit: path.point_at(s_out),
            }
        })
        .collect()
}

/// The most junction passes a route that never drives a road twice can have on `map`: each
/// pass enters by one arm (road) and leaves by another, so a junction with `n` arms can be
/// passed at most `n / 2` times. What a route file's A can be asked for on a small map.
pub fn max_junction_passes(map: &Map) -> usize {
    let lanes = map.lanes();
    let junction_of = |road: &str| {
        map.network()
            .road_by_od_id(road)
            .and_then(|r| r.junction())
            .map(str::to_string)
    };
    let mut arms: BTreeMap<String, BTreeSet<&str>> = BTreeMap::new();
    for l in lanes.iter().filter(|l| l.is_drivable()) {
        for m in l.successors.iter().map(|&s| &lanes[s]) {
            let (connector, arm) = match (l.in_junction, m.in_junction) {
                (false, true) => (m, l),
                (true, false) => (l, m),
                _ => continue,
            };
            if let Some(j) = junction_of(&connector.road) {
                arms.entry(j).or_default().insert(arm.road.as_str());
            }
        }
    }
    arms.values().map(|a| a.len() / 2).sum()
}
