//! Routes: a start pose, a goal and a lane path on a map, read from a TOML
//! file per map and resolved with the map's lane graph.
//!
//! ```toml
//! [[route]]
//! name = "D"
//! category = "Straight"          # Straight | One-Turn | Multi-Turn | Full Route | Training Section
//! path = ["12:-1", "7:1"]        # OpenDRIVE "road:lane" in driving order; junction connectors between
//!                                # consecutive entries are found in the lane graph
//! start_m = 5.0                  # start this far into the first entry (default 5)
//! end_m = 5.0                    # goal this far before the end of the last entry (default 5)
//!
//! [[route]]
//! name = "B1"
//! category = "Training Section"
//! section_of = "A"               # part `part` of `parts` equal-length parts of route A
//! part = 1
//! parts = 4
//! ```

use std::path::Path;

use serde::Deserialize;

use crate::error::SimError;
use crate::map::Map;
use crate::track::RoutePath;

/// The paper's route categories (SPEC §7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum RouteCategory {
    /// No turns.
    Straight,
    /// Exactly one turn.
    OneTurn,
    /// Two or more turns.
    MultiTurn,
    /// The whole training route A.
    FullRoute,
    /// One of the training sections B1..B4.
    TrainingSection,
}

impl RouteCategory {
    /// The name the paper's tables use.
    pub fn name(self) -> &'static str {
        match self {
            RouteCategory::Straight => "Straight",
            RouteCategory::OneTurn => "One-Turn",
            RouteCategory::MultiTurn => "Multi-Turn",
            RouteCategory::FullRoute => "Full Route",
            RouteCategory::TrainingSection => "Training Section",
        }
    }

    fn parse(s: &str) -> Option<Self> {
        [
            RouteCategory::Straight,
            RouteCategory::OneTurn,
            RouteCategory::MultiTurn,
            RouteCategory::FullRoute,
            RouteCategory::TrainingSection,
        ]
        .into_iter()
        .find(|c| c.name().eq_ignore_ascii_case(s))
    }
}

/// Serialises as the paper's name (`"One-Turn"`), as tables and JSON print it.
impl serde::Serialize for RouteCategory {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl std::fmt::Display for RouteCategory {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A pose in the map frame: x, y (m) and yaw (rad, counter-clockwise from +x).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Pose {
    /// East (m).
    pub x: f64,
    /// North (m).
    pub y: f64,
    /// Heading (rad), counter-clockwise from +x.
    pub yaw: f64,
}

/// A resolved route.
#[derive(Debug, Clone)]
pub struct Route {
    /// Name (`A`, `B1`, `D`, ...).
    pub name: String,
    /// Category.
    pub category: RouteCategory,
    /// Indices into [`Map::lanes`] of the lanes driven, in order.
    pub lanes: Vec<usize>,
    /// The lane path's centreline from start to goal.
    pub path: RoutePath,
    /// Where an episode starts.
    pub start: Pose,
    /// The goal (x, y).
    pub goal: [f64; 2],
}

impl Route {
    /// Length of the lane path from start to goal (m).
    pub fn length_m(&self) -> f64 {
        self.path.length()
    }

    /// Turns along the route: stretches of one road (or one junction
    /// connector) whose heading changes by more than 45 degrees.
    pub fn turns(&self) -> usize {
        self.path.turns()
    }

    /// The junctions the route passes, with the way it turns at each.
    pub fn junctions(&self) -> Vec<crate::junction::JunctionPass> {
        crate::junction::junction_passes(&self.path)
    }

    /// The largest heading deviation from the start heading (degrees).
    pub fn max_heading_deviation_deg(&self) -> f64 {
        self.path.max_heading_deviation().to_degrees()
    }
}

/// The routes of one map.
#[derive(Debug, Clone)]
pub struct RouteSet {
    routes: Vec<Route>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileDef {
    route: Vec<RouteDef>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RouteDef {
    name: String,
    category: String,
    #[serde(default)]
    path: Vec<String>,
    start_m: Option<f64>,
    end_m: Option<f64>,
    section_of: Option<String>,
    part: Option<usize>,
    parts: Option<usize>,
}

const FIXTURES: [(&str, &str); 8] = [
    (
        "default",
        include_str!("../../fixtures/routes/default.toml"),
    ),
    ("town07", include_str!("../../fixtures/routes/town07.toml")),
    ("town01", include_str!("../../fixtures/routes/town01.toml")),
    ("town02", include_str!("../../fixtures/routes/town02.toml")),
    (
        "overpass",
        include_str!("../../fixtures/routes/overpass.toml"),
    ),
    (
        "widening",
        include_str!("../../fixtures/routes/widening.toml"),
    ),
    (
        "roundabout",
        include_str!("../../fixtures/routes/roundabout.toml"),
    ),
    (
        "parking",
        include_str!("../../fixtures/routes/parking.toml"),
    ),
];

impl RouteSet {
    /// Reads and resolves a routes file against `map`.
    pub fn load(path: &Path, map: &Map) -> Result<RouteSet, SimError> {
        let text = std::fs::read_to_string(path).map_err(|source| SimError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_str(&text, path, map)
    }

    /// The embedded routes file `fixtures/routes/<map name>.toml`, if the
    /// project ships one for this map.
    pub fn default_for(map: &Map) -> Result<RouteSet, SimError> {
        let (name, text) = FIXTURES
            .iter()
            .find(|(n, _)| *n == map.name())
            .ok_or_else(|| SimError::NoRoutes {
                map: map.name().to_string(),
            })?;
        Self::from_str(
            text,
            Path::new(&format!("embedded:fixtures/routes/{name}.toml")),
            map,
        )
    }

    /// Parses routes TOML; `path` names the source in errors.
    #[allow(clippy::should_implement_trait)]
    pub fn from_str(text: &str, path: &Path, map: &Map) -> Result<RouteSet, SimError> {
        let def: FileDef = toml::from_str(text).map_err(|e| SimError::toml(path, text, &e))?;
        let err = |route: &str, reason: String| SimError::Route {
            path: path.to_path_buf(),
            route: route.to_string(),
            reason,
        };
        let mut routes: Vec<Route> = Vec::new();
        for d in &def.route {
            if routes.iter().any(|r| r.name == d.name) {
                return Err(err(&d.name, "defined twice".into()));
            }
            let category = RouteCategory::parse(&d.category).ok_or_else(|| {
                err(
                    &d.name,
                    format!(
                        "category: expected one of Straight, One-Turn, Multi-Turn, Full Route, Training Section; found {:?}",
                        d.category
                    ),
                )
            })?;
            let route = if let Some(parent) = &d.section_of {
                let p = routes.iter().find(|r| &r.name == parent).ok_or_else(|| {
                    err(
                        &d.name,
                        format!("section_of {parent:?}: no such route defined above it"),
                    )
                })?;
                let (part, parts) = (d.part.unwrap_or(0), d.parts.unwrap_or(0));
                if parts == 0 || part == 0 || part > parts {
                    return Err(err(
                        &d.name,
                        format!("part/parts: expected 1 <= part <= parts, found part {part} parts {parts}"),
                    ));
                }
                let len = p.path.length();
                let (a, b) = (
                    len * (part - 1) as f64 / parts as f64,
                    len * part as f64 / parts as f64,
                );
                let path = p.path.slice(a, b);
                build(d.name.clone(), category, p.lanes.clone(), path)
            } else {
                let lanes = resolve_path(map, &d.path).map_err(|r| err(&d.name, r))?;
                let full = RoutePath::from_lanes(map, &lanes);
                let (start, end) = (d.start_m.unwrap_or(5.0), d.end_m.unwrap_or(5.0));
                let first = road_run_length(map, lanes.iter());
                let last = road_run_length(map, lanes.iter().rev());
                if !(start >= 0.0 && start < first && end >= 0.0 && end < last) {
                    return Err(err(
                        &d.name,
                        format!(
                            "start_m/end_m: expected within the first ({first:.1} m) and last ({last:.1} m) lanes, found {start} and {end}"
                        ),
                    ));
                }
                let path = full.slice(start, full.length() - end);
                if path.length() < 10.0 {
                    return Err(err(
                        &d.name,
                        format!(
                            "expected at least 10 m of route, found {:.1} m",
                            path.length()
                        ),
                    ));
                }
                build(d.name.clone(), category, lanes, path)
            };
            routes.push(route);
        }
        Ok(RouteSet { routes })
    }

    /// No routes (to draw a map that has none).
    pub fn empty() -> RouteSet {
        RouteSet { routes: Vec::new() }
    }

    /// The route called `name`.
    pub fn get(&self, name: &str) -> Option<&Route> {
        self.routes.iter().find(|r| r.name == name)
    }

    /// Every route, in file order.
    pub fn routes(&self) -> &[Route] {
        &self.routes
    }
}

pub(crate) fn build(
    name: String,
    category: RouteCategory,
    lanes: Vec<usize>,
    path: RoutePath,
) -> Route {
    let p0 = path.point(0);
    let t0 = path.tangent(0);
    let goal = path.point(path.len() - 1);
    Route {
        name,
        category,
        lanes,
        start: Pose {
            x: p0[0],
            y: p0[1],
            yaw: crate::math::atan2(t0[1], t0[0]),
        },
        goal,
        path,
    }
}

/// Length of the leading lanes that share the first one's road.
fn road_run_length<'a>(map: &Map, mut lanes: impl Iterator<Item = &'a usize>) -> f64 {
    let ls = map.lanes();
    let Some(&first) = lanes.next() else {
        return 0.0;
    };
    ls[first].length()
        + lanes
            .take_while(|&&l| ls[l].road == ls[first].road)
            .map(|&l| ls[l].length())
            .sum::<f64>()
}

fn parse_key(key: &str) -> Option<(&str, i32)> {
    let (road, lane) = key.split_once(':')?;
    Some((road.trim(), lane.trim().parse().ok()?))
}

/// Follows successors from `start` while they stay on the same road and lane
/// number (the lane sections of one road), returning the chain.
pub(crate) fn chain_on_road(map: &Map, start: usize) -> Vec<usize> {
    let lanes = map.lanes();
    let mut chain = vec![start];
    let mut at = start;
    while let Some(&next) = lanes[at]
        .successors
        .iter()
        .find(|&&s| lanes[s].road == lanes[at].road && !chain.contains(&s))
    {
        chain.push(next);
        at = next;
    }
    chain
}

/// Resolves `"road:lane"` keys to a connected chain of lane indices.
fn resolve_path(map: &Map, keys: &[String]) -> Result<Vec<usize>, String> {
    if keys.is_empty() {
        return Err("path: expected at least one \"road:lane\" entry, found none".into());
    }
    let lanes = map.lanes();
    let mut out: Vec<usize> = Vec::new();
    for (k, key) in keys.iter().enumerate() {
        let (road, lane) = parse_key(key).ok_or_else(|| {
            format!("path[{k}]: expected \"road:lane\" like \"12:-1\", found {key:?}")
        })?;
        let candidates: Vec<usize> = map.find_lanes(road, lane).collect();
        if candidates.is_empty() {
            return Err(format!(
                "path[{k}]: road {road:?} has no lane {lane} on this map"
            ));
        }
        if let Some(&c) = candidates.iter().find(|&&c| !lanes[c].is_drivable()) {
            return Err(format!(
                "path[{k}]: road {road} lane {lane} is a {} lane, not drivable",
                lanes[c].kind
            ));
        }
        let entry = if out.is_empty() {
            // Where traffic enters the road: the candidate no other candidate leads into.
            *candidates
                .iter()
                .find(|&&c| !candidates.iter().any(|&o| lanes[o].successors.contains(&c)))
                .unwrap_or(&candidates[0])
        } else {
            let from = *out.last().expect("non-empty");
            let via = connect(map, from, &candidates).ok_or_else(|| {
                format!(
                    "path[{}] -> path[{k}]: no lane-graph connection from road {} lane {} to road {road} lane {lane} through at most 3 other roads",
                    k - 1,
                    lanes[from].road,
                    lanes[from].lane
                )
            })?;
            let entry = *via.last().expect("non-empty");
            out.extend_from_slice(&via[..via.len() - 1]);
            entry
        };
        out.extend(chain_on_road(map, entry));
    }
    Ok(out)
}

/// Shortest (by length) connection from the end of lane `from` into any of
/// `targets`, through lanes of at most three intermediate roads (a junction
/// connector may be cut into many lane sections, all of one road). Returns
/// the intermediate lanes followed by the target reached. Deterministic: ties
/// keep the first found in successor order.
fn connect(map: &Map, from: usize, targets: &[usize]) -> Option<Vec<usize>> {
    const MAX_ROADS: usize = 3;
    // Bounds the search on maps whose connectors have very many sections.
    const MAX_LANES: usize = 40;
    let lanes = map.lanes();
    let mut best: Option<(f64, Vec<usize>)> = None;
    let mut stack: Vec<(Vec<usize>, f64, usize)> = vec![(vec![from], 0.0, 0)];
    while let Some((path, len, roads)) = stack.pop() {
        let at = *path.last().expect("non-empty");
        for &s in &lanes[at].successors {
            if path.contains(&s) {
                continue;
            }
            if targets.contains(&s) {
                if best.as_ref().is_none_or(|(b, _)| len < *b - 1e-9) {
                    let mut p = path[1..].to_vec();
                    p.push(s);
                    best = Some((len, p));
                }
                continue;
            }
            let roads = roads + usize::from(path.len() == 1 || lanes[s].road != lanes[at].road);
            if roads <= MAX_ROADS && path.len() <= MAX_LANES && lanes[s].is_drivable() {
                let mut p = path.clone();
                p.push(s);
                stack.push((p, len + lanes[s].length(), roads));
            }
        }
    }
    best.map(|(_, p)| p)
}
