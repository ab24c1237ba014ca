//! The shipped route files against the route rules, checked from each map's
//! lane graph: the training route A turns at junctions both ways and crosses
//! one straight, never drives a road twice, and each of its quarters B1..B4
//! turns at a junction; the test routes keep off A's roads and are what their
//! category says; the reference driver completes every route. Every map is
//! held to the same rules, the default map included (its district of eight
//! junctions exists for them).
mod common;

use std::collections::BTreeSet;
use std::sync::Arc;

use sim::junction::Turn;
use sim::{Map, Route, RouteCategory, RouteSet};

/// Every shipped route file, by map name.
const FILES: [&str; 4] = ["default", "town07", "town01", "town02"];

const A_LEFT: usize = 3;
const A_RIGHT: usize = 3;
const A_STRAIGHT: usize = 1;
const A_LEN_M: (f64, f64) = (700.0, 1400.0);
const MIN_TEST_ROUTES: usize = 8;
const MAX_DEV_M: f64 = 0.3;
const STRAIGHT_MAX_DEG: f64 = 30.0;

fn count(r: &Route, t: Turn) -> usize {
    r.junctions().iter().filter(|j| j.turn == t).count()
}

fn junction_turns(r: &Route) -> usize {
    count(r, Turn::Left) + count(r, Turn::Right)
}

/// The roads a route drives (junction connectors too), one entry per stretch.
fn road_runs<'m>(map: &'m Map, r: &Route) -> Vec<&'m str> {
    let mut runs: Vec<&str> = Vec::new();
    for &l in &r.lanes {
        let road = map.lanes()[l].road.as_str();
        if runs.last() != Some(&road) {
            runs.push(road);
        }
    }
    runs
}

fn non_junction_roads<'m>(map: &'m Map, r: &Route) -> BTreeSet<&'m str> {
    r.lanes
        .iter()
        .map(|&l| &map.lanes()[l])
        .filter(|l| !l.in_junction)
        .map(|l| l.road.as_str())
        .collect()
}

fn turns_of(r: &Route) -> String {
    let t: Vec<String> = r
        .junctions()
        .iter()
        .map(|j| format!("{}({:+.0})", j.turn, j.heading_change_deg))
        .collect();
    format!("[{}]", t.join(", "))
}

/// Every rule `file`'s routes break, as "file: route X: expected ..., found ...".
fn violations(file: &str, map: &Arc<Map>, routes: &RouteSet) -> Vec<String> {
    let mut out = Vec::new();
    let mut fail = |route: &str, what: String| out.push(format!("{file}: route {route}: {what}"));
    let Some(a) = routes.get("A") else {
        fail("A", "expected a route A, found none".into());
        return out;
    };

    // Route A.
    if a.category != RouteCategory::FullRoute {
        fail(
            "A",
            format!("expected category Full Route, found {}", a.category),
        );
    }
    if !(A_LEN_M.0..=A_LEN_M.1).contains(&a.length_m()) {
        fail(
            "A",
            format!(
                "expected {:.0}-{:.0} m, found {:.0} m",
                A_LEN_M.0,
                A_LEN_M.1,
                a.length_m()
            ),
        );
    }
    let runs = road_runs(map, a);
    let mut seen = BTreeSet::new();
    for road in &runs {
        if !seen.insert(*road) {
            fail(
                "A",
                format!("expected to drive each road once, found road {road} twice"),
            );
        }
    }
    let (left, right, straight) = (
        count(a, Turn::Left),
        count(a, Turn::Right),
        count(a, Turn::Straight),
    );
    if left < A_LEFT || right < A_RIGHT || straight < A_STRAIGHT {
        fail(
            "A",
            format!(
                "expected at least {A_LEFT} left, {A_RIGHT} right and {A_STRAIGHT} straight junction passes, found {left}, {right} and {straight}: {}",
                turns_of(a)
            ),
        );
    }

    // B1..B4.
    let mut quarters = 0;
    for b in ["B1", "B2", "B3", "B4"] {
        match routes.get(b) {
            None => fail(b, "expected a quarter of A, found no such route".into()),
            Some(r) if r.category != RouteCategory::TrainingSection => fail(
                b,
                format!("expected category Training Section, found {}", r.category),
            ),
            Some(r) => {
                if junction_turns(r) > 0 {
                    quarters += 1;
                } else {
                    fail(
                        b,
                        format!("expected a junction turn, found {}", turns_of(r)),
                    );
                }
            }
        }
    }
    if quarters < 4 {
        fail(
            "B1..B4",
            format!("expected a junction turn in 4 of them, found {quarters}"),
        );
    }

    // Test routes.
    let a_roads = non_junction_roads(map, a);
    let a_lanes: BTreeSet<usize> = a.lanes.iter().copied().collect();
    let tests: Vec<&Route> = routes
        .routes()
        .iter()
        .filter(|r| {
            !matches!(
                r.category,
                RouteCategory::FullRoute | RouteCategory::TrainingSection
            )
        })
        .collect();
    if tests.len() < MIN_TEST_ROUTES {
        fail(
            "(tests)",
            format!(
                "expected at least {MIN_TEST_ROUTES} test routes, found {}",
                tests.len()
            ),
        );
    }
    for r in &tests {
        let n = &r.name;
        let shared: Vec<&str> = non_junction_roads(map, r)
            .intersection(&a_roads)
            .copied()
            .collect();
        if !shared.is_empty() {
            fail(n, format!("expected no road of A, found roads {shared:?}"));
        }
        let shared: Vec<String> = r
            .lanes
            .iter()
            .filter(|l| a_lanes.contains(l) && !map.lanes()[**l].in_junction)
            .map(|&l| format!("{}:{}", map.lanes()[l].road, map.lanes()[l].lane))
            .collect();
        if !shared.is_empty() {
            fail(n, format!("expected no lane of A, found {shared:?}"));
        }
        let (jt, turns, dev) = (junction_turns(r), r.turns(), r.max_heading_deviation_deg());
        let found = turns_of(r);
        let wrong = match r.category {
            RouteCategory::Straight if jt != 0 || turns != 0 || dev >= STRAIGHT_MAX_DEG => Some(format!(
                "Straight: expected no junction turn, no turn and within {STRAIGHT_MAX_DEG} deg of the start heading, found junctions {found}, {turns} turns, {dev:.0} deg"
            )),
            RouteCategory::OneTurn if jt != 1 || turns != 1 => Some(format!(
                "One-Turn: expected exactly one junction turn and no other turn, found junctions {found}, {turns} turns"
            )),
            RouteCategory::MultiTurn if jt < 2 => Some(format!(
                "Multi-Turn: expected at least two junction turns, found {found}"
            )),
            _ => None,
        };
        if let Some(w) = wrong {
            fail(n, w);
        }
    }

    // The reference driver completes every route.
    let mut env = common::env(map);
    for r in routes.routes() {
        let rep = sim::driver::drive(&mut env, r, 0);
        if !(rep.success && rep.collisions == 0 && rep.lane_dev_m < MAX_DEV_M) {
            fail(
                &r.name,
                format!(
                    "expected the reference driver to reach the goal with no collision and lane deviation under {MAX_DEV_M} m, found {} after {} steps, {} collisions, {:.3} m",
                    rep.termination, rep.steps, rep.collisions, rep.lane_dev_m
                ),
            );
        }
    }
    out
}

fn check(file: &str) {
    assert!(FILES.contains(&file));
    // A missing town fails here (never skips): these files ship for it.
    let map = Arc::new(sim::maps::load(file).unwrap_or_else(|e| panic!("{file}: {e}")));
    let routes = RouteSet::default_for(&map).unwrap_or_else(|e| panic!("{file}: {e}"));
    let v = violations(&format!("fixtures/routes/{file}.toml"), &map, &routes);
    assert!(v.is_empty(), "{} violations:\n{}", v.len(), v.join("\n"));
}

#[test]
fn default_routes_meet_the_rules() {
    check("default");
}

#[test]
fn town07_routes_meet_the_rules() {
    check("town07");
}

#[test]
fn town01_routes_meet_the_rules() {
    check("town01");
}

#[test]
fn town02_routes_meet_the_rules() {
    check("town02");
}

#[test]
fn every_map_with_a_route_file_is_checked() {
    // A map that gains a route file must gain a test above.
    for (name, _) in sim::maps::TOWNS.iter().chain([("default", "")].iter()) {
        let map = sim::maps::load(name).unwrap_or_else(|e| panic!("{name}: {e}"));
        if RouteSet::default_for(&map).is_ok() {
            assert!(
                FILES.contains(name),
                "{name} ships routes but is not in FILES"
            );
        }
    }
}

#[test]
fn the_rules_catch_a_route_a_that_goes_straight_through() {
    // The west loop's old A: round it, straight through J3 and J2.
    let map = Arc::new(Map::default_map());
    let toml = r#"
[[route]]
name = "A"
category = "Full Route"
path = ["8:-1", "9:-1", "10:-1", "11:-1", "5:1", "4:1", "3:1", "2:1", "1:1"]

[[route]]
name = "D"
category = "Straight"
path = ["12:-1", "11:1"]
"#;
    let routes = RouteSet::from_str(toml, std::path::Path::new("x.toml"), &map).unwrap();
    let v = violations("x.toml", &map, &routes).join("\n");
    for expected in [
        "route A: expected at least 3 left, 3 right and 1 straight junction passes",
        "route B1: expected a quarter of A",
        "expected at least 8 test routes, found 1",
        "route D: Straight: expected no junction turn",
    ] {
        assert!(v.contains(expected), "missing {expected:?} in:\n{v}");
    }
}
