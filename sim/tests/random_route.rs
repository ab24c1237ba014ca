//! Random routes: seeded, in range, through every kind of junction move, and
//! drivable by the reference driver on every map.
mod common;

use std::collections::BTreeMap;
use std::sync::Arc;

use sim::junction::Turn;
use sim::junction_outcome::{classify, JunctionOutcome, TrackPoint};
use sim::random_route::{moves_of, RandomRouteConfig, RandomRoutes, AFTER_JUNCTION_M};
use sim::{Map, Route, RouteCategory, SimError};

fn town(file: &str) -> Arc<Map> {
    Arc::new(Map::load(&common::shared_map_path(file)).expect("town loads"))
}

fn routes_of(map: &Arc<Map>) -> RandomRoutes {
    RandomRoutes::new(map.clone(), RandomRouteConfig::default())
}

/// Every property a random route promises, on one route.
fn check_route(map: &Map, r: &Route, seed: u64, cfg: &RandomRouteConfig) {
    let ls = map.lanes();
    assert_eq!(r.name, format!("rand-{seed}"));
    assert!(
        r.length_m() >= cfg.min_m && r.length_m() <= cfg.max_m,
        "{}: {} m",
        r.name,
        r.length_m()
    );
    assert!(r.lanes.iter().all(|&l| ls[l].is_drivable()), "{}", r.name);
    for w in r.lanes.windows(2) {
        assert!(ls[w[0]].successors.contains(&w[1]), "{}: {w:?}", r.name);
    }
    // Each road is one contiguous run of lanes: never driven twice.
    let mut runs: Vec<&str> = Vec::new();
    for &l in &r.lanes {
        if runs.last() != Some(&ls[l].road.as_str()) {
            runs.push(&ls[l].road);
        }
    }
    let mut sorted = runs.clone();
    sorted.sort_unstable();
    sorted.dedup();
    assert_eq!(sorted.len(), runs.len(), "{}: roads {runs:?}", r.name);
    // Starts and ends on a road, clear of junctions.
    assert!(!ls[r.lanes[0]].in_junction && !ls[*r.lanes.last().unwrap()].in_junction);
    let js = r.junctions();
    if let Some(first) = js.first() {
        assert!(first.s_in > 0.0, "{}: starts in a junction", r.name);
    }
    if let Some(last) = js.last() {
        assert!(
            last.s_out <= r.length_m() - AFTER_JUNCTION_M + 0.5,
            "{}: goal {} m after the last junction",
            r.name,
            r.length_m() - last.s_out
        );
    }
    let turns = js.iter().filter(|j| j.turn != Turn::Straight).count();
    let want = match turns {
        0 => RouteCategory::Straight,
        1 => RouteCategory::OneTurn,
        _ => RouteCategory::MultiTurn,
    };
    assert_eq!(r.category, want, "{}", r.name);
}

#[test]
fn the_same_seed_gives_the_same_route() {
    let map = common::town07();
    let (a, b) = (routes_of(&map), routes_of(&map));
    let mut distinct = std::collections::BTreeSet::new();
    for seed in 0..20 {
        let (x, y) = (a.route(seed).unwrap(), b.route(seed).unwrap());
        assert_eq!(x.lanes, y.lanes);
        assert_eq!(x.start, y.start);
        assert_eq!(x.goal, y.goal);
        assert_eq!(x.length_m(), y.length_m());
        distinct.insert(x.lanes.clone());
    }
    assert!(distinct.len() >= 15, "{} distinct of 20", distinct.len());
}

#[test]
fn routes_keep_their_promises_on_town07_and_the_default_map() {
    for map in [common::town07(), common::default_map()] {
        let rr = routes_of(&map);
        let mut turns: BTreeMap<Turn, usize> = BTreeMap::new();
        for seed in 0..200 {
            let r = rr.route(seed).unwrap();
            check_route(&map, &r, seed, rr.config());
            for j in r.junctions() {
                *turns.entry(j.turn).or_default() += 1;
            }
        }
        // Uniform exits: every move is common, not just present.
        let total: usize = turns.values().sum();
        for t in [Turn::Left, Turn::Right, Turn::Straight] {
            let n = turns.get(&t).copied().unwrap_or(0);
            assert!(
                n * 6 >= total,
                "{}: {n} {t} of {total} junction passes: {turns:?}",
                map.name()
            );
        }
    }
}

#[test]
fn junction_moves_match_the_junction_passes_of_every_route_of_town07() {
    let map = common::town07();
    let set = sim::RouteSet::default_for(&map).unwrap();
    let ls = map.lanes();
    let mut all = 0;
    // A section keeps the lanes of all of A (its path is the slice), so only whole routes.
    for r in set
        .routes()
        .iter()
        .filter(|r| r.category != RouteCategory::TrainingSection)
    {
        let ms = moves_of(&map, &r.lanes);
        assert_eq!(ms.len(), r.junctions().len(), "route {}", r.name);
        for &(a, b) in &ms {
            assert!(
                !ls[a].in_junction && !ls[b].in_junction,
                "{}: {a}->{b}",
                r.name
            );
            assert_ne!(ls[a].road, ls[b].road, "{}: {a}->{b}", r.name);
        }
        all += ms.len();
    }
    assert!(all >= 30, "{all} junction moves over Town07's routes");
}

#[test]
fn other_lengths_are_honoured() {
    let map = common::town07();
    let cfg = RandomRouteConfig {
        min_m: 40.0,
        max_m: 60.0,
        ..RandomRouteConfig::default()
    };
    let rr = RandomRoutes::new(map.clone(), cfg);
    for seed in 0..50 {
        check_route(&map, &rr.route(seed).unwrap(), seed, &cfg);
    }
}

#[test]
fn an_impossible_length_is_a_typed_error() {
    let map = common::default_map();
    let long = RandomRouteConfig {
        min_m: 5000.0,
        max_m: 6000.0,
        tries: 32,
        ..RandomRouteConfig::default()
    };
    match RandomRoutes::new(map.clone(), long).route(1) {
        Err(SimError::NoRandomRoute {
            map,
            expected,
            found,
        }) => {
            assert_eq!(map, "default");
            assert!(expected.contains("5000-6000 m"), "{expected}");
            assert!(found.contains("32 tries"), "{found}");
        }
        other => panic!("expected NoRandomRoute, got {other:?}"),
    }
    let backwards = RandomRouteConfig {
        min_m: 300.0,
        max_m: 100.0,
        ..RandomRouteConfig::default()
    };
    let err = RandomRoutes::new(map, backwards).route(1).unwrap_err();
    assert!(
        matches!(&err, SimError::NoRandomRoute { found, .. } if found.contains("min_m 300")),
        "{err}"
    );
}

/// Drives 200 random routes with the reference driver; the successes' every
/// junction must classify as the route's exit.
fn completion(map: &Arc<Map>) -> (usize, Vec<String>) {
    let rr = routes_of(map);
    let mut env = common::env(map);
    let (mut ok, mut failures) = (0, Vec::new());
    for seed in 0..200 {
        let r = rr.route(seed).unwrap();
        check_route(map, &r, seed, rr.config());
        let driver = sim::driver::PurePursuit::new(&r);
        env.reset(&r, seed);
        let mut track = vec![TrackPoint::of(&env).unwrap()];
        let end = loop {
            let step = env.step(driver.command(&env));
            track.push(TrackPoint::of(&env).unwrap());
            if let Some(t) = step.done {
                break t;
            }
        };
        let verdicts = classify(map, &r, &track, Some(end));
        if end.is_success() {
            ok += 1;
            for v in &verdicts {
                assert_eq!(v.outcome, JunctionOutcome::RouteExit, "{}: {v:?}", r.name);
            }
        } else {
            failures.push(format!("{} {end}: {:?}", r.name, verdicts));
        }
    }
    (ok, failures)
}

#[test]
fn the_reference_driver_completes_random_routes_on_every_map() {
    let maps = [
        common::default_map(),
        common::town07(),
        town("Town01.xodr"),
        town("Town02.xodr"),
    ];
    let mut short = Vec::new();
    for map in &maps {
        let (ok, failures) = completion(map);
        eprintln!("{}: reference driver completes {ok}/200", map.name());
        if ok * 100 < 97 * 200 {
            short.push(format!("{}: {ok}/200\n{}", map.name(), failures.join("\n")));
        }
    }
    assert!(short.is_empty(), "{}", short.join("\n"));
}
