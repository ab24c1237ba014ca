//! Proposes a routes TOML for a map from its lane graph: a training route A
//! with junction turns both ways, then ten test routes that keep off A's
//! roads, each checked with the reference driver. This is how the files in
//! fixtures/routes/ were chosen (they then got their header comments by hand).
//!
//! `cargo run -p sim --release --example pick_routes -- town07 > /tmp/town07.toml`
//!
//! Route A is a walk over the lane graph that never drives a road twice,
//! 700-1400 m long, with at least 3 left and 3 right junction turns and one
//! straight junction crossing, a junction turn in each of its four quarters
//! (B1..B4), and the reference driver completes A and every quarter. Of the
//! fitting walks it takes the one that leaves room for the most test routes
//! (spread over at least TEST_ROADS roads), then the one with the most
//! street-corner turns and curves, about 1 km long. When no
//! walk fits, it says why and exits 1; `--closest` then writes the walk that
//! falls least short of the junction rules instead (for maps too small for
//! them), still saying on stderr what it misses. `--share-roads` lets test
//! routes drive A's roads the other way (they still keep off A's lanes), for
//! a map whose A leaves too few roads.
use std::collections::{BTreeMap, BTreeSet, HashMap, HashSet};
use std::path::Path;
use std::process::ExitCode;
use std::sync::Arc;

use rand::{Rng, SeedableRng};
use sim::junction::Turn;
use sim::map::Map;
use sim::{Env, Route, RouteSet};

type Key = (String, i32);

/// Route A's rules.
const A_LEN: (f64, f64) = (700.0, 1400.0);
const A_MIN_LEFT: usize = 3;
const A_MIN_RIGHT: usize = 3;
const A_MIN_STRAIGHT: usize = 1;
/// Roads the test routes should spread over, so that they are not all
/// variations of one corner of the map.
const TEST_ROADS: usize = 10;
/// Lane deviation the reference driver must stay under on every route (m).
const MAX_DEV_M: f64 = 0.3;

/// The non-junction (road, lane) keys of a map and the junction hops between them.
struct Graph {
    keys: Vec<Key>,
    /// Length of each key's lanes on its road (m).
    len: Vec<f64>,
    edges: Vec<Vec<Edge>>,
}

struct Edge {
    to: usize,
    /// The junction passes between the two keys (none for a plain road link).
    turns: Vec<Turn>,
    /// Length of the connector lanes (m).
    len: f64,
}

/// The lanes of one road from `start` on, as the route resolver chains them.
fn chain(map: &Map, start: usize) -> Vec<usize> {
    let ls = map.lanes();
    let mut c = vec![start];
    let mut at = start;
    while let Some(&n) = ls[at]
        .successors
        .iter()
        .find(|&&s| ls[s].road == ls[start].road && !c.contains(&s))
    {
        c.push(n);
        at = n;
    }
    c
}

fn entry(map: &Map, key: &Key) -> Option<usize> {
    let ls = map.lanes();
    let c: Vec<usize> = map.find_lanes(&key.0, key.1).collect();
    c.iter()
        .copied()
        .find(|&x| !c.iter().any(|&o| ls[o].successors.contains(&x)))
        .or(c.first().copied())
}

/// Non-junction keys reachable from the end of `key` through junction lanes.
fn next_keys(map: &Map, key: &Key) -> Vec<Key> {
    let ls = map.lanes();
    let Some(last) = entry(map, key).and_then(|e| chain(map, e).last().copied()) else {
        return vec![];
    };
    let mut out = BTreeSet::new();
    // (lane, connector roads so far, lanes so far): the resolver's bounds.
    let mut stack = vec![(last, 0, 0)];
    while let Some((at, roads, n)) = stack.pop() {
        for &s in &ls[at].successors {
            if !ls[s].is_drivable() {
                continue;
            }
            if !ls[s].in_junction {
                if ls[s].road != key.0 {
                    out.insert((ls[s].road.clone(), ls[s].lane));
                }
                continue;
            }
            let roads = roads + usize::from(n == 0 || ls[s].road != ls[at].road);
            if roads <= 3 && n < 40 {
                stack.push((s, roads, n + 1));
            }
        }
    }
    out.into_iter().collect()
}

fn path_toml(keys: &[&Key]) -> String {
    let path: Vec<String> = keys
        .iter()
        .map(|k| format!("\"{}:{}\"", k.0, k.1))
        .collect();
    format!("path = [{}]\n", path.join(", "))
}

fn toml_of(name: &str, cat: &str, keys: &[&Key]) -> String {
    format!(
        "[[route]]\nname = \"{name}\"\ncategory = \"{cat}\"\n{}",
        path_toml(keys)
    )
}

fn sections_toml() -> String {
    (1..=4)
        .map(|i| {
            format!("\n[[route]]\nname = \"B{i}\"\ncategory = \"Training Section\"\nsection_of = \"A\"\npart = {i}\nparts = 4\n")
        })
        .collect()
}

/// The non-junction roads a route drives, in order, one entry per stretch.
fn road_runs(map: &Map, r: &Route) -> Vec<String> {
    let mut runs: Vec<String> = Vec::new();
    let mut prev: Option<&str> = None;
    for &l in &r.lanes {
        let lane = &map.lanes()[l];
        if prev != Some(lane.road.as_str()) && !lane.in_junction {
            runs.push(lane.road.clone());
        }
        prev = Some(lane.road.as_str());
    }
    runs
}

fn junction_turns(r: &Route) -> usize {
    r.junctions()
        .iter()
        .filter(|j| j.turn != Turn::Straight)
        .count()
}

fn count(r: &Route, t: Turn) -> usize {
    r.junctions().iter().filter(|j| j.turn == t).count()
}

fn resolve(map: &Map, toml: &str) -> Option<RouteSet> {
    RouteSet::from_str(toml, Path::new("candidate"), map).ok()
}

/// The first route of `toml`, resolved.
fn resolve_one(map: &Map, toml: &str) -> Option<Route> {
    resolve(map, toml)?.routes().first().cloned()
}

impl Graph {
    fn build(map: &Map) -> Graph {
        let keys: BTreeSet<Key> = map
            .lanes()
            .iter()
            .filter(|l| l.is_drivable() && !l.in_junction)
            .map(|l| (l.road.clone(), l.lane))
            .collect();
        let keys: Vec<Key> = keys.into_iter().collect();
        let index: HashMap<&Key, usize> = keys.iter().enumerate().map(|(i, k)| (k, i)).collect();
        let len = keys
            .iter()
            .map(|k| {
                entry(map, k).map_or(0.0, |e| {
                    chain(map, e).iter().map(|&l| map.lanes()[l].length()).sum()
                })
            })
            .collect::<Vec<f64>>();
        let mut edges = Vec::with_capacity(keys.len());
        for (i, k) in keys.iter().enumerate() {
            let mut out = Vec::new();
            for nk in next_keys(map, k) {
                let Some(&to) = index.get(&nk) else { continue };
                let t = format!(
                    "{}start_m = 0.0\nend_m = 0.0\n",
                    toml_of("X", "Straight", &[k, &nk])
                );
                // A hop too short to resolve as a route of its own is left out.
                let Some(r) = resolve_one(map, &t) else {
                    continue;
                };
                // The resolver may take a shortcut over a third road; such a
                // hop would hide that road from the no-revisit rule.
                if road_runs(map, &r) != [k.0.clone(), nk.0.clone()] {
                    continue;
                }
                out.push(Edge {
                    to,
                    turns: r.junctions().iter().map(|j| j.turn).collect(),
                    len: (r.length_m() - len[i] - len[to]).max(0.0),
                });
            }
            edges.push(out);
        }
        Graph { keys, len, edges }
    }

    fn road(&self, k: usize) -> &str {
        &self.keys[k].0
    }

    /// A random walk from `start` that never returns to a road, until it is
    /// `max_len` long or stuck.
    fn walk(&self, rng: &mut impl Rng, start: usize, max_len: f64) -> Vec<(usize, usize)> {
        // (key, index of the edge that led there; usize::MAX for the start)
        let mut w = vec![(start, usize::MAX)];
        let mut roads: HashSet<&str> = HashSet::from([self.road(start)]);
        let mut len = self.len[start];
        while len < max_len {
            let at = w.last().map_or(start, |&(k, _)| k);
            let choices: Vec<usize> = (0..self.edges[at].len())
                .filter(|&e| !roads.contains(self.road(self.edges[at][e].to)))
                .collect();
            if choices.is_empty() {
                break;
            }
            let e = choices[rng.gen_range(0..choices.len())];
            let to = self.edges[at][e].to;
            len += self.edges[at][e].len + self.len[to];
            roads.insert(self.road(to));
            w.push((to, e));
        }
        w
    }
}

/// How a candidate A measures against the rules.
#[derive(Clone)]
struct AScore {
    keys: Vec<usize>,
    len: f64,
    left: usize,
    right: usize,
    straight: usize,
    /// Quarters (B1..B4) with a junction turn.
    quarters: usize,
    /// Non-junction curves (road stretches turning more than 45 degrees).
    curves: usize,
    /// Left and right junction turns of 75-105 degrees: a street corner,
    /// not a slanted merge or a leg of a small roundabout.
    square: (usize, usize),
    /// Why it fails the rules; empty when it meets them.
    misses: Vec<String>,
}

impl AScore {
    /// How far short of the junction rules (0 when they are met).
    fn shortfall(&self) -> usize {
        A_MIN_LEFT.saturating_sub(self.left)
            + A_MIN_RIGHT.saturating_sub(self.right)
            + A_MIN_STRAIGHT.saturating_sub(self.straight)
            + (4 - self.quarters)
    }

    /// Preference among fitting candidates: street-corner turns both ways,
    /// a few curves, about 1 km long.
    fn preference(&self) -> f64 {
        (self.left.min(5) + self.right.min(5)) as f64
            + 2.0 * (self.square.0.min(3) + self.square.1.min(3)) as f64
            + self.straight.min(3) as f64
            + self.curves.min(4) as f64 * 0.5
            - (self.len - 1000.0).abs() / 100.0
    }
}

/// Resolves A (and its quarters) and checks every rule, driving them.
fn score_a(map: &Map, env: &mut Env, g: &Graph, keys: &[usize], drive: bool) -> Option<AScore> {
    let ks: Vec<&Key> = keys.iter().map(|&k| &g.keys[k]).collect();
    let rs = resolve(map, &(toml_of("A", "Full Route", &ks) + &sections_toml()))?;
    let a = rs.get("A")?;
    let mut misses = Vec::new();
    let runs = road_runs(map, a);
    let distinct: BTreeSet<&String> = runs.iter().collect();
    if distinct.len() != runs.len() {
        misses.push("drives a road twice".to_string());
    }
    if !(A_LEN.0..=A_LEN.1).contains(&a.length_m()) {
        misses.push(format!("is {:.0} m long", a.length_m()));
    }
    let (left, right, straight) = (
        count(a, Turn::Left),
        count(a, Turn::Right),
        count(a, Turn::Straight),
    );
    if left < A_MIN_LEFT || right < A_MIN_RIGHT || straight < A_MIN_STRAIGHT {
        misses.push(format!(
            "has {left} left, {right} right and {straight} straight junction passes"
        ));
    }
    let square = |t: Turn| {
        a.junctions()
            .iter()
            .filter(|j| j.turn == t && (75.0..=105.0).contains(&j.heading_change_deg.abs()))
            .count()
    };
    let quarters = ["B1", "B2", "B3", "B4"]
        .iter()
        .filter(|b| rs.get(b).is_some_and(|r| junction_turns(r) > 0))
        .count();
    if quarters < 4 {
        misses.push(format!("has a junction turn in only {quarters} of B1..B4"));
    }
    if drive && misses.is_empty() {
        for r in rs.routes() {
            let rep = sim::driver::drive(env, r, 0);
            if !(rep.success && rep.collisions == 0 && rep.lane_dev_m < MAX_DEV_M) {
                misses.push(format!(
                    "{}: the reference driver ends {} with lane deviation {:.3} m",
                    r.name, rep.termination, rep.lane_dev_m
                ));
            }
        }
    }
    Some(AScore {
        keys: keys.to_vec(),
        len: a.length_m(),
        left,
        right,
        straight,
        quarters,
        curves: a.turns().saturating_sub(left + right),
        square: (square(Turn::Left), square(Turn::Right)),
        misses,
    })
}

/// A test route candidate.
struct Cand {
    keys: Vec<usize>,
    roads: BTreeSet<String>,
    len: f64,
    turns: usize,
    jturns: usize,
    dev_deg: f64,
}

/// Candidate test routes: every prefix of random walks, up to 500 m.
fn test_pool(map: &Map, g: &Graph, rng: &mut impl Rng) -> Vec<Cand> {
    let mut seen: HashSet<Vec<usize>> = HashSet::new();
    let mut pool = Vec::new();
    for _ in 0..20000 {
        let start = rng.gen_range(0..g.keys.len());
        let w = g.walk(rng, start, 520.0);
        let w: Vec<usize> = w.iter().map(|&(k, _)| k).collect();
        for n in 1..=w.len() {
            if !seen.insert(w[..n].to_vec()) {
                continue;
            }
            let ks: Vec<&Key> = w[..n].iter().map(|&k| &g.keys[k]).collect();
            let Some(r) = resolve_one(map, &toml_of("X", "Straight", &ks)) else {
                continue;
            };
            if r.length_m() > 500.0 {
                break;
            }
            pool.push(Cand {
                keys: w[..n].to_vec(),
                roads: road_runs(map, &r).into_iter().collect(),
                len: r.length_m(),
                turns: r.turns(),
                jturns: junction_turns(&r),
                dev_deg: r.max_heading_deviation_deg(),
            });
        }
    }
    pool
}

/// Test routes picked, with the plan entry each fills.
type Tests<'p> = Vec<(&'static Plan, &'p Cand)>;

struct Plan {
    name: &'static str,
    cat: &'static str,
    fits: fn(&Cand) -> bool,
}

const PLAN: [Plan; 10] = {
    // Straight: no junction turn, no curve, within 30 degrees of the start heading.
    fn straight(c: &Cand) -> bool {
        c.jturns == 0 && c.turns == 0 && c.dev_deg < 30.0 && (60.0..=300.0).contains(&c.len)
    }
    // One-Turn: one junction turn and no other sharp turn.
    fn one(c: &Cand) -> bool {
        c.jturns == 1 && c.turns == 1 && (60.0..=300.0).contains(&c.len)
    }
    fn multi(c: &Cand) -> bool {
        (2..=4).contains(&c.jturns) && (120.0..=500.0).contains(&c.len)
    }
    [
        Plan {
            name: "D",
            cat: "Straight",
            fits: straight,
        },
        Plan {
            name: "E",
            cat: "Straight",
            fits: straight,
        },
        Plan {
            name: "G",
            cat: "Straight",
            fits: straight,
        },
        Plan {
            name: "H",
            cat: "Straight",
            fits: straight,
        },
        Plan {
            name: "I",
            cat: "One-Turn",
            fits: one,
        },
        Plan {
            name: "J",
            cat: "One-Turn",
            fits: one,
        },
        Plan {
            name: "K",
            cat: "One-Turn",
            fits: one,
        },
        Plan {
            name: "L",
            cat: "One-Turn",
            fits: one,
        },
        Plan {
            name: "C",
            cat: "Multi-Turn",
            fits: multi,
        },
        Plan {
            name: "F",
            cat: "Multi-Turn",
            fits: multi,
        },
    ]
};

/// What of route A the test routes keep off.
enum Avoid {
    /// Its roads, either direction.
    Roads(BTreeSet<String>),
    /// Only its road-lanes (for a map too small to keep off its roads).
    Lanes(BTreeSet<usize>),
}

impl Avoid {
    fn of(map: &Map, g: &Graph, keys: &[usize], share_roads: bool) -> Avoid {
        if share_roads {
            return Avoid::Lanes(keys.iter().copied().collect());
        }
        let ks: Vec<&Key> = keys.iter().map(|&k| &g.keys[k]).collect();
        Avoid::Roads(
            resolve_one(map, &toml_of("A", "Full Route", &ks))
                .map(|r| road_runs(map, &r).into_iter().collect())
                .unwrap_or_default(),
        )
    }

    fn clear(&self, c: &Cand) -> bool {
        match self {
            Avoid::Roads(r) => c.roads.is_disjoint(r),
            Avoid::Lanes(k) => c.keys.iter().all(|x| !k.contains(x)),
        }
    }
}

/// Picks the test routes for route A (whose roads they avoid); `drives`
/// tells (and remembers) whether the reference driver completes a candidate.
fn pick_tests<'p>(
    pool: &'p [Cand],
    avoid: &Avoid,
    drives: &mut impl FnMut(usize) -> bool,
) -> Tests<'p> {
    let mut used: BTreeSet<&str> = BTreeSet::new();
    let mut out = Vec::new();
    for plan in &PLAN {
        let overlap = |c: &Cand| c.roads.iter().filter(|r| used.contains(r.as_str())).count();
        let mut idx: Vec<usize> = (0..pool.len())
            .filter(|&i| (plan.fits)(&pool[i]) && avoid.clear(&pool[i]))
            .filter(|&i| !out.iter().any(|(_, c): &(_, &Cand)| c.keys == pool[i].keys))
            .collect();
        // Fewest roads shared with earlier test routes, then the longest.
        idx.sort_by(|&a, &b| {
            overlap(&pool[a])
                .cmp(&overlap(&pool[b]))
                .then(pool[b].len.total_cmp(&pool[a].len))
        });
        if let Some(i) = idx.into_iter().find(|&i| drives(i)) {
            used.extend(pool[i].roads.iter().map(String::as_str));
            out.push((plan, &pool[i]));
        }
    }
    out
}

fn turn_list(r: &Route) -> String {
    let t: Vec<&str> = r.junctions().iter().map(|j| j.turn.name()).collect();
    if t.is_empty() {
        "no junction".into()
    } else {
        format!("junctions {}", t.join(", "))
    }
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let closest = args.iter().any(|a| a == "--closest");
    let share_roads = args.iter().any(|a| a == "--share-roads");
    let name = args
        .iter()
        .find(|a| !a.starts_with("--"))
        .cloned()
        .unwrap_or_else(|| "town07".into());
    let map = match sim::maps::load(&name) {
        Ok(m) => Arc::new(m),
        Err(e) => {
            eprintln!("{e}");
            return ExitCode::from(2);
        }
    };
    let g = Graph::build(&map);
    let n_edges: usize = g.edges.iter().map(Vec::len).sum();
    eprintln!(
        "{}: {} non-junction drivable road-lanes, {n_edges} hops",
        name,
        g.keys.len()
    );
    if g.keys.is_empty() {
        eprintln!("no fitting route A on map {name} (it has no drivable road)");
        return ExitCode::FAILURE;
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let mut env = Env::new(
        map.clone(),
        sim::VehicleParams::default(),
        sim::EnvConfig::default(),
    );

    // Stretches of random walks with the right length and enough junction
    // passes each way (by the hops' passes; checked exactly below).
    let mut seen: HashSet<Vec<usize>> = HashSet::new();
    let mut cheap: Vec<(usize, Vec<usize>)> = Vec::new();
    let mut best_counts = (0, 0, 0);
    // Walk until the walks stop turning up new candidates (small maps are
    // then covered nearly completely) or there are plenty.
    let (mut walks, mut dry) = (0, 0);
    while walks < 300_000 && dry < 20_000 && cheap.len() < 100_000 {
        walks += 1;
        dry += 1;
        let start = rng.gen_range(0..g.keys.len());
        let w = g.walk(&mut rng, start, A_LEN.1 + 50.0);
        for i in 0..w.len() {
            let (mut len, mut l, mut r, mut s) = (g.len[w[i].0] - 10.0, 0, 0, 0);
            for j in i + 1..w.len() {
                let (prev, e) = (w[j - 1].0, w[j].1);
                let edge = &g.edges[prev][e];
                len += edge.len + g.len[w[j].0];
                for t in &edge.turns {
                    match t {
                        Turn::Left => l += 1,
                        Turn::Right => r += 1,
                        Turn::Straight => s += 1,
                    }
                }
                if len > A_LEN.1 + 20.0 {
                    break;
                }
                if len < A_LEN.0 - 20.0 {
                    continue;
                }
                best_counts = best_counts.max((l.min(r), l.max(r), s));
                let short = A_MIN_LEFT.saturating_sub(l)
                    + A_MIN_RIGHT.saturating_sub(r)
                    + A_MIN_STRAIGHT.saturating_sub(s);
                if short > 0 && !closest {
                    continue;
                }
                let keys: Vec<usize> = w[i..=j].iter().map(|&(k, _)| k).collect();
                if seen.insert(keys.clone()) {
                    cheap.push((short, keys));
                    dry = 0;
                }
            }
        }
    }
    eprintln!(
        "{} stretches of {walks} walks with the right length and junction passes",
        cheap.len()
    );
    // A fair sample of the candidates, not the first walks' neighbours.
    use rand::seq::SliceRandom;
    cheap.shuffle(&mut rng);
    cheap.sort_by_key(|(short, _)| *short);
    let min_short = cheap.first().map_or(usize::MAX, |c| c.0);
    // Exact check of the most promising, driving those that fit.
    let mut fitting: Vec<AScore> = Vec::new();
    let mut nearest: Option<AScore> = None;
    let mut reasons: BTreeMap<String, usize> = BTreeMap::new();
    for (_, keys) in cheap.iter().filter(|c| c.0 == min_short).take(4000) {
        let Some(s) = score_a(&map, &mut env, &g, keys, false) else {
            continue;
        };
        if !s.misses.is_empty() {
            for m in &s.misses {
                let m = m.split(" with ").next().unwrap_or(m);
                *reasons.entry(m.to_string()).or_insert(0) += 1;
            }
            if s.misses.iter().all(|m| m.contains("junction")) {
                let better = nearest.as_ref().is_none_or(|n| {
                    (s.shortfall(), -s.preference()) < (n.shortfall(), -n.preference())
                });
                if better {
                    nearest = Some(s);
                }
            }
            continue;
        }
        fitting.push(s);
    }
    fitting.sort_by(|a, b| b.preference().total_cmp(&a.preference()));
    eprintln!("{} fit the junction rules before driving", fitting.len());

    let pool = test_pool(&map, &g, &mut rng);
    eprintln!("{} test route candidates", pool.len());
    let mut driven: HashMap<usize, bool> = HashMap::new();
    let mut drives = |i: usize| -> bool {
        *driven.entry(i).or_insert_with(|| {
            let ks: Vec<&Key> = pool[i].keys.iter().map(|&k| &g.keys[k]).collect();
            resolve_one(&map, &toml_of("X", "Straight", &ks)).is_some_and(|r| {
                let rep = sim::driver::drive(&mut env, &r, 0);
                rep.success && rep.collisions == 0 && rep.lane_dev_m < MAX_DEV_M
            })
        })
    };
    let mut env_a = Env::new(
        map.clone(),
        sim::VehicleParams::default(),
        sim::EnvConfig::default(),
    );
    // The fitting A (driven) that leaves room for the most test routes, over
    // TEST_ROADS roads or more where it can, then the one preferred.
    let mut chosen: Option<(AScore, Tests, (usize, usize, f64))> = None;
    let mut driver_fails = 0;
    for s in fitting.iter().take(200) {
        let Some(d) = score_a(&map, &mut env_a, &g, &s.keys, true) else {
            continue;
        };
        if !d.misses.is_empty() {
            driver_fails += 1;
            continue;
        }
        let avoid = Avoid::of(&map, &g, &s.keys, share_roads);
        let tests = pick_tests(&pool, &avoid, &mut drives);
        let roads: BTreeSet<&String> = tests.iter().flat_map(|(_, c)| &c.roads).collect();
        let merit = (tests.len(), roads.len().min(TEST_ROADS), d.preference());
        if chosen.as_ref().is_none_or(|(_, _, m)| {
            (merit.0, merit.1) > (m.0, m.1) || ((merit.0, merit.1) == (m.0, m.1) && merit.2 > m.2)
        }) {
            chosen = Some((d, tests, merit));
        }
    }
    let chosen = chosen.map(|(a, t, _)| (a, t));
    let (a, tests) = match chosen {
        Some(c) => c,
        None => {
            let bound = sim::junction::max_junction_passes(&map);
            let why = if bound < A_MIN_LEFT + A_MIN_RIGHT + A_MIN_STRAIGHT {
                format!(
                    "its junctions allow a route that never drives a road twice at most {bound} junction passes, and A needs {A_MIN_LEFT} left, {A_MIN_RIGHT} right and {A_MIN_STRAIGHT} straight"
                )
            } else if cheap.is_empty() || min_short > 0 {
                format!(
                    "no walk of {:.0}-{:.0} m that never drives a road twice passes {A_MIN_LEFT} left, {A_MIN_RIGHT} right and {A_MIN_STRAIGHT} straight junctions; the most found: {} one way, {} the other, {} straight",
                    A_LEN.0, A_LEN.1, best_counts.0, best_counts.1, best_counts.2
                )
            } else if fitting.is_empty() {
                let r: Vec<String> = reasons.iter().map(|(m, n)| format!("{n} {m}")).collect();
                format!(
                    "{} walks have the junction passes but none meets every rule: {}",
                    cheap.len(),
                    r.join("; ")
                )
            } else {
                format!(
                    "{} walks fit the junction rules but the reference driver fails A or a section of each ({driver_fails} tried)",
                    fitting.len()
                )
            };
            eprintln!("no fitting route A on map {name} ({why})");
            let Some(n) = nearest.filter(|_| closest) else {
                return ExitCode::FAILURE;
            };
            let d = score_a(&map, &mut env_a, &g, &n.keys, true).unwrap_or(n);
            eprintln!("closest: {}", d.misses.join("; "));
            let avoid = Avoid::of(&map, &g, &d.keys, share_roads);
            let tests = pick_tests(&pool, &avoid, &mut drives);
            (d, tests)
        }
    };

    let ks: Vec<&Key> = a.keys.iter().map(|&k| &g.keys[k]).collect();
    let mut pieces = vec![toml_of("A", "Full Route", &ks)];
    pieces.extend(
        sections_toml()
            .split("\n\n")
            .filter(|p| !p.trim().is_empty())
            .map(|p| format!("{}\n", p.trim())),
    );
    for (plan, c) in &tests {
        let ks: Vec<&Key> = c.keys.iter().map(|&k| &g.keys[k]).collect();
        pieces.push(toml_of(plan.name, plan.cat, &ks));
    }
    let body = pieces.join("\n");
    // Comments from the resolved routes.
    let Some(rs) = resolve(&map, &body) else {
        eprintln!("the proposed file does not resolve on {name}");
        return ExitCode::FAILURE;
    };
    let mut out = String::new();
    for (r, piece) in rs.routes().iter().zip(&pieces) {
        let line = match r.name.as_str() {
            "A" => format!(
                "# A: {:.0} m, {} turns; {} left, {} right and {} straight junction passes:\n#    {}\n",
                r.length_m(),
                r.turns(),
                a.left,
                a.right,
                a.straight,
                turn_list(r)
            ),
            b if b.starts_with('B') => {
                format!("# {b}: {:.0} m; {}\n", r.length_m(), turn_list(r))
            }
            n => format!(
                "# {n}: {:.0} m, {} turns; {}; heading within {:.0} deg of the start\n",
                r.length_m(),
                r.turns(),
                turn_list(r),
                r.max_heading_deviation_deg()
            ),
        };
        out += "\n";
        out += &line;
        out += piece;
    }
    for missing in PLAN
        .iter()
        .filter(|p| !tests.iter().any(|(t, _)| t.name == p.name))
    {
        eprintln!("no candidate for {}", missing.name);
    }
    print!("{}", out.trim_start());
    ExitCode::SUCCESS
}
