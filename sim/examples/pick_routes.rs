//! Proposes a routes TOML for a map from its lane graph: a training route A
//! of 700-800 m, then ten test routes sharing no road with A, each checked
//! with the reference driver. This is how fixtures/routes/town07.toml was
//! chosen (the file then got its comments by hand).
//! `cargo run -p sim --release --example pick_routes -- town07 > /tmp/town07.toml`
//! With `PICK_STATS=1` it also drives every candidate and prints how each
//! ended; with `PICK_STRAIGHTS=1` it lists the straight candidates.
use std::collections::BTreeSet;
use std::path::Path;
use std::sync::Arc;

use rand::{Rng, SeedableRng};
use sim::map::Map;

type Key = (String, i32);

fn chain(map: &Map, start: usize) -> Vec<usize> {
    let ls = map.lanes();
    let mut c = vec![start];
    while let Some(&n) = ls[*c.last().unwrap()]
        .successors
        .iter()
        .find(|&&s| ls[s].road == ls[start].road && !c.contains(&s))
    {
        c.push(n);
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
    let Some(e) = entry(map, key) else {
        return vec![];
    };
    let last = *chain(map, e).last().unwrap();
    let mut out = BTreeSet::new();
    let mut stack = vec![(last, 0)];
    while let Some((at, depth)) = stack.pop() {
        for &s in &ls[at].successors {
            if !ls[s].is_drivable() {
                continue;
            }
            if !ls[s].in_junction {
                if ls[s].road != key.0 {
                    out.insert((ls[s].road.clone(), ls[s].lane));
                }
            } else if depth < 3 {
                stack.push((s, depth + 1));
            }
        }
    }
    out.into_iter().collect()
}

fn toml_of(name: &str, cat: &str, keys: &[Key]) -> String {
    let path: Vec<String> = keys
        .iter()
        .map(|k| format!("\"{}:{}\"", k.0, k.1))
        .collect();
    format!(
        "[[route]]\nname = \"{name}\"\ncategory = \"{cat}\"\npath = [{}]\n",
        path.join(", ")
    )
}

struct Cand {
    keys: Vec<Key>,
    len: f64,
    turns: usize,
    dev_deg: f64,
}

fn main() {
    let name = std::env::args().nth(1).unwrap_or_else(|| "town07".into());
    let map = Arc::new(sim::maps::load(&name).unwrap());
    let ls = map.lanes();
    let keys: BTreeSet<Key> = ls
        .iter()
        .filter(|l| l.is_drivable() && !l.in_junction)
        .map(|l| (l.road.clone(), l.lane))
        .collect();
    let keys: Vec<Key> = keys.into_iter().collect();
    eprintln!("{} non-junction drivable road-lanes", keys.len());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let mut cands: Vec<Cand> = Vec::new();
    let mut seen = BTreeSet::new();
    for _ in 0..20000 {
        let mut walk = vec![keys[rng.gen_range(0..keys.len())].clone()];
        for _ in 0..14 {
            let nx: Vec<Key> = next_keys(&map, walk.last().unwrap())
                .into_iter()
                .filter(|k| !walk.iter().any(|w| w.0 == k.0))
                .collect();
            if nx.is_empty() {
                break;
            }
            walk.push(nx[rng.gen_range(0..nx.len())].clone());
            let t = toml_of("X", "Straight", &walk);
            if !seen.insert(t.clone()) {
                continue;
            }
            if let Ok(rs) = sim::RouteSet::from_str(&t, Path::new("cand"), &map) {
                let r = &rs.routes()[0];
                if r.length_m() <= 850.0 {
                    cands.push(Cand {
                        keys: walk.clone(),
                        len: r.length_m(),
                        turns: r.turns(),
                        dev_deg: r.max_heading_deviation_deg(),
                    });
                }
            }
        }
        // Single-road candidates too (straights).
        let t = toml_of("X", "Straight", &walk[..1]);
        if seen.insert(t.clone()) {
            if let Ok(rs) = sim::RouteSet::from_str(&t, Path::new("cand"), &map) {
                let r = &rs.routes()[0];
                cands.push(Cand {
                    keys: walk[..1].to_vec(),
                    len: r.length_m(),
                    turns: r.turns(),
                    dev_deg: r.max_heading_deviation_deg(),
                });
            }
        }
    }
    eprintln!("{} candidates", cands.len());
    if std::env::var_os("PICK_STATS").is_some() {
        let mut env = sim::Env::new(
            map.clone(),
            sim::VehicleParams::default(),
            sim::EnvConfig::default(),
        );
        let mut stats = std::collections::BTreeMap::new();
        for c in &cands {
            let rs = sim::RouteSet::from_str(
                &toml_of("X", "Straight", &c.keys),
                Path::new("cand"),
                &map,
            )
            .unwrap();
            let rep = sim::driver::drive(&mut env, &rs.routes()[0], 0);
            let k = format!(
                "{} dev<0.3:{} inv0:{}",
                rep.termination,
                rep.lane_dev_m < 0.3,
                rep.lane_invasions == 0
            );
            *stats.entry(k.clone()).or_insert(0) += 1;
            if !rep.success && stats[&k] <= 3 {
                eprintln!(
                    "{k}: {:?} dev {:.3} at {:?}",
                    c.keys, rep.lane_dev_m, rep.steps
                );
            }
        }
        eprintln!("{stats:#?}");
    }
    let mut env = sim::Env::new(
        map.clone(),
        sim::VehicleParams::default(),
        sim::EnvConfig::default(),
    );
    // Some(invasions) when the reference driver succeeds with lane deviation under 0.2 m.
    let mut drives = |keys: &[Key]| -> Option<u32> {
        let rs = sim::RouteSet::from_str(&toml_of("X", "Straight", keys), Path::new("cand"), &map)
            .ok()?;
        let rep = sim::driver::drive(&mut env, &rs.routes()[0], 0);
        (rep.success && rep.lane_dev_m < 0.2).then_some(rep.lane_invasions)
    };
    // A: 700-800 m, the most turns up to 6.
    cands.sort_by(|a, b| {
        b.turns
            .min(6)
            .cmp(&a.turns.min(6))
            .then(a.len.partial_cmp(&b.len).unwrap())
    });
    let a = cands
        .iter()
        .filter(|c| (700.0..=800.0).contains(&c.len) && c.turns <= 6)
        .find(|c| drives(&c.keys) == Some(0))
        .expect("a route A");
    let used: BTreeSet<String> = a.keys.iter().map(|k| k.0.clone()).collect();
    let mut tests_used: BTreeSet<Key> = BTreeSet::new();
    if std::env::var_os("PICK_STRAIGHTS").is_some() {
        for c in cands
            .iter()
            .filter(|c| c.turns == 0 && c.len > 50.0 && c.keys.iter().all(|k| !used.contains(&k.0)))
        {
            eprintln!("straight {:.0} {:?}", c.len, c.keys);
        }
    }
    let mut out = String::new();
    out += &format!("# A: {:.0} m, {} turns\n", a.len, a.turns);
    out += &toml_of("A", "Full Route", &a.keys);
    for i in 1..=4 {
        out += &format!("\n[[route]]\nname = \"B{i}\"\ncategory = \"Training Section\"\nsection_of = \"A\"\npart = {i}\nparts = 4\n");
    }
    let plan: [(&str, &str, usize, usize, f64, f64); 10] = [
        ("D", "Straight", 0, 0, 60.0, 300.0),
        ("E", "Straight", 0, 0, 60.0, 300.0),
        ("G", "Straight", 0, 0, 60.0, 300.0),
        ("H", "Straight", 0, 0, 60.0, 300.0),
        ("I", "One-Turn", 1, 1, 80.0, 300.0),
        ("J", "One-Turn", 1, 1, 80.0, 300.0),
        ("K", "One-Turn", 1, 1, 80.0, 300.0),
        ("L", "One-Turn", 1, 1, 80.0, 300.0),
        ("C", "Multi-Turn", 2, 4, 200.0, 500.0),
        ("F", "Multi-Turn", 2, 4, 200.0, 500.0),
    ];
    for (name, cat, tmin, tmax, lmin, lmax) in plan {
        let overlap = |c: &Cand| c.keys.iter().filter(|k| tests_used.contains(*k)).count();
        let mut pool: Vec<&Cand> = cands
            .iter()
            .filter(|c| c.turns >= tmin && c.turns <= tmax && c.len >= lmin && c.len <= lmax)
            // A straight route keeps within 30 degrees of its start heading.
            .filter(|c| tmax > 0 || c.dev_deg < 30.0)
            .filter(|c| c.keys.iter().all(|k| !used.contains(&k.0)))
            .collect();
        // Fewest lanes shared with earlier test routes, then the longest.
        pool.sort_by(|a, b| {
            overlap(a)
                .cmp(&overlap(b))
                .then(b.len.partial_cmp(&a.len).unwrap())
        });
        let Some(c) = pool.into_iter().find(|c| drives(&c.keys) == Some(0)) else {
            eprintln!("no candidate for {name}");
            continue;
        };
        tests_used.extend(c.keys.iter().cloned());
        out += &format!(
            "\n# {name}: {:.0} m, {} turns, heading within {:.0} deg of the start\n",
            c.len, c.turns, c.dev_deg
        );
        out += &toml_of(name, cat, &c.keys);
    }
    print!("{out}");
}
