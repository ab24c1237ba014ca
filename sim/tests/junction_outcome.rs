//! The junction outcome classifier on hand-made trajectories over real map
//! geometry (each outcome), on wrong exits at many junctions, and on the
//! reference driver (always the route's exit).
mod common;

use std::path::Path;
use std::sync::Arc;

use sim::junction_outcome::{classify, track_of_poses, JunctionOutcome, TrackPoint};
use sim::random_route::{RandomRouteConfig, RandomRoutes};
use sim::{Map, Pose, Route, RouteSet, Termination};

use JunctionOutcome::{LeftRoad, NotReached, OtherExit, RouteExit, Stopped};

/// A route through `keys`, resolved as a routes file would.
fn route(map: &Map, keys: &[&str]) -> Route {
    let path: Vec<String> = keys.iter().map(|k| format!("\"{k}\"")).collect();
    let toml = format!(
        "[[route]]\nname = \"T\"\ncategory = \"Multi-Turn\"\npath = [{}]\n",
        path.join(", ")
    );
    let set = RouteSet::from_str(&toml, Path::new("test"), map).expect("route resolves");
    set.routes()[0].clone()
}

/// Default map: right at the middle road's end, a corner, straight across J3.
fn default_c(map: &Map) -> Route {
    route(map, &["12:-1", "11:1", "10:1", "9:1", "8:1"])
}

/// Poses every 0.5 m along the route from `a` to `b` (m), `lateral` metres
/// to the left of the centreline growing linearly to `drift` at `b`.
fn along(r: &Route, a: f64, b: f64, drift: f64) -> Vec<Pose> {
    let n = ((b - a) / 0.5).ceil().max(1.0) as usize;
    (0..=n)
        .map(|i| {
            let s = a + (b - a) * i as f64 / n as f64;
            let (p, h) = (r.path.point_at(s), r.path.heading_at(s));
            let lat = drift * i as f64 / n as f64;
            Pose {
                x: p[0] - sim::math::sin(h) * lat,
                y: p[1] + sim::math::cos(h) * lat,
                yaw: h,
            }
        })
        .collect()
}

fn outcomes(
    map: &Map,
    r: &Route,
    poses: &[Pose],
    end: Option<Termination>,
) -> Vec<JunctionOutcome> {
    classify(map, r, &track_of_poses(r, poses), end)
        .iter()
        .map(|v| v.outcome)
        .collect()
}

#[test]
fn following_the_route_is_the_route_exit_everywhere() {
    for (map, r) in [
        (common::default_map(), None),
        (
            common::town07(),
            Some([
                "17:1", "16:1", "14:-1", "27:-1", "28:-1", "29:-1", "43:1", "47:1",
            ]),
        ),
    ] {
        let r = r.map_or_else(|| default_c(&map), |k| route(&map, &k));
        assert!(r.junctions().len() >= 2, "{}", map.name());
        let track = track_of_poses(&r, &along(&r, 0.0, r.length_m(), 0.0));
        // Without the goal's say-so: the geometry alone decides.
        let vs = classify(&map, &r, &track, None);
        assert_eq!(vs.len(), r.junctions().len());
        for v in &vs {
            assert_eq!(v.outcome, RouteExit, "{}: {v:?}", map.name());
            let e = &track[v.entry_step.unwrap()];
            assert!(e.s >= v.pass.s_in && e.s < v.pass.s_in + 0.6, "{v:?} {e:?}");
            assert!(track[v.decided_step.unwrap()].s >= v.pass.s_out);
        }
    }
}

#[test]
fn stopping_in_a_junction_is_stopped_and_the_rest_not_reached() {
    let map = common::default_map();
    let r = default_c(&map);
    let j = r.junctions()[0];
    let mut poses = along(&r, 0.0, (j.s_in + j.s_out) / 2.0, 0.0);
    let last = *poses.last().unwrap();
    poses.extend(std::iter::repeat_n(last, 100));
    for end in [
        Some(Termination::Stalled),
        Some(Termination::TimeLimit),
        None,
    ] {
        assert_eq!(
            outcomes(&map, &r, &poses, end),
            [Stopped, NotReached],
            "{end:?}"
        );
    }
}

#[test]
fn crashing_or_straying_in_a_junction_is_left_road() {
    let map = common::default_map();
    let r = default_c(&map);
    let j = r.junctions()[0];
    let mid = (j.s_in + j.s_out) / 2.0;
    let crash = along(&r, 0.0, mid, 0.0);
    assert_eq!(
        outcomes(&map, &r, &crash, Some(Termination::Collision)),
        [LeftRoad, NotReached]
    );
    // Drifting 3 m to the outside of the right turn onto no lane.
    let mut stray = along(&r, 0.0, j.s_in, 0.0);
    stray.extend(along(&r, j.s_in, mid, 3.1).into_iter().skip(1));
    let vs = classify(
        &map,
        &r,
        &track_of_poses(&r, &stray),
        Some(Termination::OffsetExceeded),
    );
    assert_eq!(vs[0].outcome, LeftRoad, "{vs:?}");
    assert_eq!(vs[0].decided_step, Some(stray.len() - 1));
}

#[test]
fn ending_before_a_junction_is_not_reached() {
    let map = common::default_map();
    let r = default_c(&map);
    let j = r.junctions()[0];
    let poses = along(&r, 0.0, j.s_in - 20.0, 0.0);
    let vs = classify(
        &map,
        &r,
        &track_of_poses(&r, &poses),
        Some(Termination::Collision),
    );
    assert!(vs.iter().all(|v| v.outcome == NotReached), "{vs:?}");
    // The nearest approach to the first junction is the last step.
    assert_eq!(vs[0].entry_step, Some(poses.len() - 1));
    assert!(vs.iter().all(|v| v.decided_step.is_none()));
    let empty = classify(&map, &r, &[], None);
    assert!(empty
        .iter()
        .all(|v| v.outcome == NotReached && v.entry_step.is_none()));
}

/// Every other way out of junction pass `k` (onto a road the route does not
/// drive), as the centreline a car follows when it misses the turn.
fn wrong_ways(map: &Map, r: &Route, k: usize) -> Vec<Vec<[f64; 2]>> {
    let ls = map.lanes();
    let starts: Vec<usize> = (1..r.lanes.len())
        .filter(|&i| ls[r.lanes[i]].in_junction && !ls[r.lanes[i - 1]].in_junction)
        .collect();
    let Some(&i) = starts.get(k) else {
        return Vec::new();
    };
    let approach = r.lanes[i - 1];
    let route_roads: Vec<&str> = r.lanes.iter().map(|&l| ls[l].road.as_str()).collect();
    let mut ways = Vec::new();
    let mut stack: Vec<Vec<usize>> = vec![vec![approach]];
    while let Some(p) = stack.pop() {
        let at = *p.last().unwrap();
        for &s in &ls[at].successors {
            // Skip links between lanes that do not meet (an importer slip).
            let (e, b) = (*ls[at].points.last().unwrap(), ls[s].points[0]);
            let gap = ((e[0] - b[0]).powi(2) + (e[1] - b[1]).powi(2)).sqrt();
            if !ls[s].is_drivable() || p.contains(&s) || gap > 0.5 {
                continue;
            }
            if !ls[s].in_junction {
                if route_roads.contains(&ls[s].road.as_str()) {
                    continue;
                }
                let mut pts = Vec::new();
                for &l in p.iter().skip(1).chain([&s]) {
                    pts.extend_from_slice(&ls[l].points);
                }
                ways.push(pts);
            } else if p.len() < 17 {
                let mut q = p.clone();
                q.push(s);
                stack.push(q);
            }
        }
    }
    ways
}

/// Poses every 0.5 m along a polyline, heading along it.
fn poses_on(pts: &[[f64; 2]], up_to_m: f64) -> Vec<Pose> {
    let mut out = Vec::new();
    let mut walked = 0.0;
    for w in pts.windows(2) {
        let (dx, dy) = (w[1][0] - w[0][0], w[1][1] - w[0][1]);
        let len = (dx * dx + dy * dy).sqrt();
        if len < 1e-6 {
            continue;
        }
        let n = (len / 0.5).ceil() as usize;
        for i in 0..n {
            let t = i as f64 / n as f64;
            out.push(Pose {
                x: w[0][0] + dx * t,
                y: w[0][1] + dy * t,
                yaw: sim::math::atan2(dy, dx),
            });
        }
        walked += len;
        if walked > up_to_m {
            break;
        }
    }
    out
}

#[test]
fn missing_the_turn_is_another_exit_before_the_offset_limit() {
    // Every junction of random routes on each map, taken the wrong way.
    let maps = [
        common::default_map(),
        common::town07(),
        Arc::new(Map::load(&common::shared_map_path("Town01.xodr")).unwrap()),
        Arc::new(Map::load(&common::shared_map_path("Town02.xodr")).unwrap()),
    ];
    for map in &maps {
        let rr = RandomRoutes::new(map.clone(), RandomRouteConfig::default());
        let mut tried = 0;
        for seed in 0..30 {
            let r = rr.route(seed).unwrap();
            for (k, j) in r.junctions().iter().enumerate() {
                for wrong in wrong_ways(map, &r, k) {
                    let mut poses = along(&r, 0.0, j.s_in, 0.0);
                    poses.extend(poses_on(&wrong, 40.0));
                    let track = track_of_poses(&r, &poses);
                    let vs = classify(map, &r, &track, Some(Termination::Collision));
                    let v = &vs[k];
                    assert_eq!(
                        v.outcome,
                        OtherExit,
                        "{} {} pass {k}: {v:?}",
                        map.name(),
                        r.name
                    );
                    let at = &track[v.decided_step.unwrap()];
                    // Decided before the env's 3 m offset limit would end the episode.
                    assert!(
                        at.offset.abs() <= 3.0,
                        "{} {}: {v:?} {at:?}",
                        map.name(),
                        r.name
                    );
                    let lane = v.other_lane.as_deref().unwrap();
                    let (road, _) = lane.split_once(':').unwrap();
                    assert!(
                        r.lanes.iter().all(|&l| map.lanes()[l].road != road),
                        "{lane} is on the route"
                    );
                    assert!(vs[k + 1..].iter().all(|v| v.outcome == NotReached));
                    tried += 1;
                }
            }
        }
        eprintln!("{}: {tried} wrong exits classified", map.name());
        assert!(
            tried >= 20,
            "{}: only {tried} wrong exits tried",
            map.name()
        );
    }
}

#[test]
fn coming_back_from_another_lane_is_still_the_route_exit() {
    let map = common::default_map();
    let r = default_c(&map);
    let j = r.junctions()[0];
    let ways = wrong_ways(&map, &r, 0);
    assert!(!ways.is_empty());
    let mut poses = along(&r, 0.0, j.s_in, 0.0);
    poses.extend(poses_on(&ways[0], 40.0));
    let vs = classify(&map, &r, &track_of_poses(&r, &poses), None);
    assert_eq!(vs[0].outcome, OtherExit);
    // Cut the wrong way a few steps after it was judged, then rejoin the route.
    poses.truncate(vs[0].decided_step.unwrap() + 3);
    let back = track_of_poses(&r, &poses).last().unwrap().s;
    poses.extend(along(&r, back, r.length_m(), 0.0));
    let vs = classify(&map, &r, &track_of_poses(&r, &poses), None);
    assert_eq!(vs[0].outcome, RouteExit, "{vs:?}");
    assert_eq!(vs[1].outcome, RouteExit, "{vs:?}");
}

#[test]
fn the_reference_driver_takes_the_route_exit_at_every_junction() {
    let map = common::town07();
    let r = route(
        &map,
        &[
            "17:1", "16:1", "14:-1", "27:-1", "28:-1", "29:-1", "43:1", "47:1",
        ],
    );
    let turns: Vec<_> = r.junctions().iter().map(|j| j.turn).collect();
    assert!(
        turns.contains(&sim::junction::Turn::Left) && turns.contains(&sim::junction::Turn::Right)
    );
    let mut env = common::env(&map);
    assert!(TrackPoint::of(&env).is_none(), "no episode yet");
    let driver = sim::driver::PurePursuit::new(&r);
    env.reset(&r, 0);
    let mut track = vec![TrackPoint::of(&env).unwrap()];
    let mut poses = vec![env.pose()];
    let end = loop {
        let step = env.step(driver.command(&env));
        track.push(TrackPoint::of(&env).unwrap());
        poses.push(step.info.pose);
        if let Some(t) = step.done {
            break t;
        }
    };
    assert_eq!(end, Termination::GoalReached);
    // Logged poses projected afterwards give the env's own projections.
    assert_eq!(track_of_poses(&r, &poses), track);
    let vs = classify(&map, &r, &track, Some(end));
    assert_eq!(vs.len(), turns.len());
    for v in &vs {
        assert_eq!(v.outcome, RouteExit, "{v:?}");
        let e = &track[v.entry_step.unwrap()];
        assert!(e.s >= v.pass.s_in && e.s < v.pass.s_in + 2.0, "{v:?}");
    }
}

#[test]
fn outcomes_serialise_as_their_snake_case_names() {
    for o in [RouteExit, OtherExit, LeftRoad, Stopped, NotReached] {
        assert_eq!(serde_json::to_value(o).unwrap(), o.name());
        assert_eq!(o.to_string(), o.name());
    }
    assert_eq!(OtherExit.name(), "other_exit");
    let map = common::default_map();
    let r = default_c(&map);
    let v = &classify(&map, &r, &[], None)[0];
    let json = serde_json::to_value(v).unwrap();
    assert_eq!(json["outcome"], "not_reached");
    assert_eq!(json["pass"]["turn"], "right");
}
