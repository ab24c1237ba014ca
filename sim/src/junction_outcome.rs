//! What a driver did at each junction its route passes: followed the route
//! out, took another exit, left the road, or stopped there.
//!
//! Input: the route, the episode's trajectory as [`TrackPoint`]s (the car's
//! position and heading, and its projection on the route through the env's
//! cursor) and how the episode ended. The passes ([`Route::junctions`]) are
//! judged in driving order; once one is not a [`JunctionOutcome::RouteExit`]
//! the car has left the route, and every later pass is `NotReached`.
//!
//! Rules, for one pass from `s_in` to `s_out`:
//! - **NotReached**: no step has `s >= s_in - REACH_M` with
//!   `|offset| <= REACH_M` ([`REACH_M`] = 3 m, the env's offset limit).
//! - **RouteExit**: a step after reaching it has `s >= s_out + EXIT_M`
//!   ([`EXIT_M`] = 5 m) with `|offset|` within half the route's lane width
//!   there; nearer the next junction's `s_in` or [`END_SLACK_M`] from the
//!   goal (the episode ends 2 m from it), that point is the bar instead. An
//!   episode that ends in `GoalReached` passed every junction it reached the
//!   route's way.
//! - **OtherExit**: failing that, a step after reaching it on a drivable
//!   lane that is not the route's: the nearest lane centreline heading
//!   within [`ALIGNED_DEG`] (30 degrees) of the car, within half that lane's
//!   width, at least [`CLOSER_M`] (0.5 m) nearer than the route's
//!   centreline, with the car at least [`OFF_ROUTE_M`] (1.5 m) off the
//!   route. Lanes of the route, other
//!   lanes of its roads in the same direction, and junction connectors that
//!   lead into those count as the route's. It holds whatever ends the episode
//!   later (a crash on the wrong road is still a wrong exit), unless the car
//!   comes back and makes the route's exit after all.
//! - Otherwise the episode ended there, by how it ended: **LeftRoad** for
//!   `Collision` or `OffsetExceeded`; **Stopped** for `Stalled`,
//!   `TimeLimit`, `PassedGoal`, `Overspeed` or a trajectory cut short
//!   (`None`).
//!
//! Each report carries the step where the car entered the junction (the
//! first step reached with `s >= s_in`, else its nearest approach to the
//! entry point) so a caller can show what the policy saw there.

use serde::{Deserialize, Serialize};

use crate::env::Env;
use crate::junction::JunctionPass;
use crate::map::{dist, Map};
use crate::reward::Termination;
use crate::route::{Pose, Route};
use crate::track::wrap;

/// A pass counts as reached within this of its entry along the route, and
/// this close to the centreline (m).
pub const REACH_M: f64 = 3.0;
/// How far past a junction's exit the car must get on the route (m).
pub const EXIT_M: f64 = 5.0;
/// An exit this close to the goal is judged at `length - END_SLACK_M` (m).
pub const END_SLACK_M: f64 = 3.0;
/// Least distance from the route's centreline to be on another lane (m).
pub const OFF_ROUTE_M: f64 = 1.5;
/// How much nearer another lane's centreline must be than the route's (m).
pub const CLOSER_M: f64 = 0.5;
/// Largest heading difference to another lane that counts as driving on it (degrees).
pub const ALIGNED_DEG: f64 = 30.0;

/// Junction lanes followed to see where one leads (CARLA chains up to ten).
const MAX_CONNECTORS: usize = 16;

/// One step of a trajectory.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrackPoint {
    /// East (m).
    pub x: f64,
    /// North (m).
    pub y: f64,
    /// Heading (rad), counter-clockwise from +x.
    pub yaw: f64,
    /// Arc length of the car's projection on the route (m).
    pub s: f64,
    /// Signed lateral offset from the route's centreline (m), + left.
    pub offset: f64,
}

impl TrackPoint {
    /// The env's car now; `None` before the first [`Env::reset`].
    pub fn of(env: &Env) -> Option<TrackPoint> {
        env.route()?;
        let (pose, proj) = (env.pose(), env.project());
        Some(TrackPoint {
            x: pose.x,
            y: pose.y,
            yaw: pose.yaw,
            s: proj.s,
            offset: proj.offset,
        })
    }
}

/// Projects logged poses (from the reset pose on) onto `route` as the env
/// does, each query starting from the previous answer.
pub fn track_of_poses(route: &Route, poses: &[Pose]) -> Vec<TrackPoint> {
    let mut cursor = 0;
    poses
        .iter()
        .map(|p| {
            let proj = route.path.project_near([p.x, p.y], cursor);
            cursor = proj.segment;
            TrackPoint {
                x: p.x,
                y: p.y,
                yaw: p.yaw,
                s: proj.s,
                offset: proj.offset,
            }
        })
        .collect()
}

/// What the car did at one junction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum JunctionOutcome {
    /// Left the junction the route's way.
    RouteExit,
    /// Left it onto another lane.
    OtherExit,
    /// Crashed or strayed off the route there.
    LeftRoad,
    /// The episode ended there for another reason (stalled, out of time).
    Stopped,
    /// Never got there.
    NotReached,
}

impl JunctionOutcome {
    /// A short stable name for tables (as serialised).
    pub fn name(self) -> &'static str {
        match self {
            JunctionOutcome::RouteExit => "route_exit",
            JunctionOutcome::OtherExit => "other_exit",
            JunctionOutcome::LeftRoad => "left_road",
            JunctionOutcome::Stopped => "stopped",
            JunctionOutcome::NotReached => "not_reached",
        }
    }
}

impl std::fmt::Display for JunctionOutcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The verdict on one junction pass.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JunctionReport {
    /// The pass.
    pub pass: JunctionPass,
    /// What the car did there.
    pub outcome: JunctionOutcome,
    /// Trajectory index where the car entered the junction, or came nearest
    /// to its entry; `None` for an empty trajectory.
    pub entry_step: Option<usize>,
    /// Trajectory index that decided the outcome (the exit, the step on the
    /// other lane, the last step); `None` when not reached.
    pub decided_step: Option<usize>,
    /// For `OtherExit`, the lane the car took, `"road:lane"`.
    pub other_lane: Option<String>,
}

/// Judges every junction pass of `route` for one episode's trajectory and
/// how it ended (rules in the module doc).
pub fn classify(
    map: &Map,
    route: &Route,
    track: &[TrackPoint],
    end: Option<Termination>,
) -> Vec<JunctionReport> {
    let lanes = RouteLanes::new(map, route);
    let length = route.length_m();
    let mut from = 0;
    let mut off_route = false;
    let mut out = Vec::new();
    let passes = route.junctions();
    for (i, &pass) in passes.iter().enumerate() {
        let nearest = nearest_approach(track, pass.entry);
        let reach = (from..track.len())
            .find(|&k| track[k].s >= pass.s_in - REACH_M && track[k].offset.abs() <= REACH_M);
        let (Some(r), false) = (reach, off_route) else {
            out.push(report(
                pass,
                JunctionOutcome::NotReached,
                nearest,
                None,
                None,
            ));
            continue;
        };
        let entry = (r..track.len())
            .find(|&k| track[k].s >= pass.s_in && track[k].offset.abs() <= REACH_M)
            .or(nearest);
        let next_in = passes.get(i + 1).map_or(f64::INFINITY, |n| n.s_in);
        let exit_s = (pass.s_out + EXIT_M)
            .min(next_in)
            .min(length - END_SLACK_M)
            .max(pass.s_in);
        let exit_half_w = route.path.project_global(route.path.point_at(exit_s)).width / 2.0;
        let mut verdict = None;
        let mut other = None;
        for (k, t) in track.iter().enumerate().skip(r) {
            if t.s >= exit_s && t.offset.abs() <= exit_half_w {
                verdict = Some((JunctionOutcome::RouteExit, k, None));
                break;
            }
            if other.is_none() {
                other = lanes.other_lane(t).map(|l| (k, l));
            }
        }
        if let (None, Some((k, l))) = (&verdict, other) {
            let ml = &map.lanes()[l];
            let key = format!("{}:{}", ml.road, ml.lane);
            verdict = Some((JunctionOutcome::OtherExit, k, Some(key)));
        }
        let last = track.len() - 1;
        let (outcome, decided, other) = verdict.unwrap_or(match end {
            Some(Termination::GoalReached) => (JunctionOutcome::RouteExit, last, None),
            Some(Termination::Collision | Termination::OffsetExceeded) => {
                (JunctionOutcome::LeftRoad, last, None)
            }
            _ => (JunctionOutcome::Stopped, last, None),
        });
        off_route = outcome != JunctionOutcome::RouteExit;
        // The next pass may begin before this one's deciding step: search it
        // from where this one was reached.
        from = r;
        out.push(report(pass, outcome, entry, Some(decided), other));
    }
    out
}

fn report(
    pass: JunctionPass,
    outcome: JunctionOutcome,
    entry_step: Option<usize>,
    decided_step: Option<usize>,
    other_lane: Option<String>,
) -> JunctionReport {
    JunctionReport {
        pass,
        outcome,
        entry_step,
        decided_step,
        other_lane,
    }
}

fn nearest_approach(track: &[TrackPoint], p: [f64; 2]) -> Option<usize> {
    (0..track.len()).min_by(|&a, &b| {
        let da = dist([track[a].x, track[a].y], p);
        let db = dist([track[b].x, track[b].y], p);
        da.total_cmp(&db)
    })
}

/// The map's lanes, each marked as the route's or not.
struct RouteLanes<'a> {
    map: &'a Map,
    route_like: Vec<bool>,
}

impl<'a> RouteLanes<'a> {
    fn new(map: &'a Map, route: &Route) -> Self {
        let ls = map.lanes();
        let on_route_road = |i: usize| {
            route.lanes.contains(&i)
                || (!ls[i].in_junction
                    && route.lanes.iter().any(|&r| {
                        ls[r].road == ls[i].road && ls[r].lane.signum() == ls[i].lane.signum()
                    }))
        };
        let direct: Vec<bool> = (0..ls.len()).map(on_route_road).collect();
        let route_like = (0..ls.len())
            .map(|i| direct[i] || (ls[i].in_junction && leads_into(map, i, &direct)))
            .collect();
        RouteLanes { map, route_like }
    }

    /// The lane `t` is on when it is clearly not the route's (module doc).
    fn other_lane(&self, t: &TrackPoint) -> Option<usize> {
        let off = t.offset.abs();
        if off < OFF_ROUTE_M {
            return None;
        }
        let (lane, d) = self.nearest_aligned([t.x, t.y], t.yaw)?;
        (!self.route_like[lane] && d + CLOSER_M <= off).then_some(lane)
    }

    /// The drivable lane whose centreline is nearest `p` among those within
    /// half their width of it and heading within [`ALIGNED_DEG`] of `yaw`.
    fn nearest_aligned(&self, p: [f64; 2], yaw: f64) -> Option<(usize, f64)> {
        let mut best: Option<(usize, f64)> = None;
        for (i, l) in self.map.lanes().iter().enumerate() {
            if !l.is_drivable() || l.points.len() < 2 {
                continue;
            }
            // Every point of a lane lies within its length of its first point.
            if dist(p, l.points[0]) > l.length() + 10.0 {
                continue;
            }
            for (j, w) in l.points.windows(2).enumerate() {
                let (d, t) = seg_dist(p, w[0], w[1]);
                let half_w = (l.widths[j] + (l.widths[j + 1] - l.widths[j]) * t) / 2.0;
                let heading = crate::math::atan2(w[1][1] - w[0][1], w[1][0] - w[0][0]);
                let aligned = wrap(yaw - heading).abs() <= ALIGNED_DEG.to_radians();
                if d <= half_w && aligned && best.is_none_or(|(_, b)| d < b) {
                    best = Some((i, d));
                }
            }
        }
        best
    }
}

/// Whether junction lane `from` leads, through junction lanes, into a lane
/// marked in `target`.
fn leads_into(map: &Map, from: usize, target: &[bool]) -> bool {
    let ls = map.lanes();
    let mut stack = vec![(from, 0)];
    while let Some((at, depth)) = stack.pop() {
        for &s in &ls[at].successors {
            if target[s] {
                return true;
            }
            if ls[s].in_junction && depth < MAX_CONNECTORS {
                stack.push((s, depth + 1));
            }
        }
    }
    false
}

/// Distance from `p` to segment `a`-`b`, and where along it (0..1) the
/// nearest point lies.
fn seg_dist(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> (f64, f64) {
    let ab = [b[0] - a[0], b[1] - a[1]];
    let l2 = ab[0] * ab[0] + ab[1] * ab[1];
    let t = if l2 > 1e-12 {
        (((p[0] - a[0]) * ab[0] + (p[1] - a[1]) * ab[1]) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (dist(p, [a[0] + ab[0] * t, a[1] + ab[1] * t]), t)
}
