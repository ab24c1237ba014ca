//! How often random routes (`reins train --routes random`) drive each
//! junction move of a map, and in particular the moves of its Full Route A,
//! alone and with their neighbours on A: `cargo run -p sim --release
//! --example coverage -- town07 [routes]`. A move is the pair of road lanes a
//! junction pass joins (the lane before and the lane after). It answers
//! whether a junction a generalist fails at is one its training rarely shows.
use std::collections::BTreeMap;
use std::sync::Arc;

use sim::random_route::{moves_of, Move, RandomRouteConfig, RandomRoutes};

fn main() {
    let mut args = std::env::args().skip(1);
    let name = args.next().unwrap_or_else(|| "town07".into());
    let n: u64 = args.next().and_then(|s| s.parse().ok()).unwrap_or(2000);
    let map = Arc::new(sim::maps::load(&name).unwrap_or_else(|e| {
        eprintln!("{e}");
        std::process::exit(2)
    }));
    let g = RandomRoutes::new(map.clone(), RandomRouteConfig::default());
    let a_moves: Vec<Move> = sim::RouteSet::default_for(&map)
        .ok()
        .and_then(|set| set.get("A").map(|a| moves_of(&map, &a.lanes)))
        .unwrap_or_default();
    let mut count: BTreeMap<Move, u64> = BTreeMap::new();
    // Routes that drive A's moves i-1, i and i+1 one after another.
    let mut runs3: BTreeMap<usize, u64> = BTreeMap::new();
    let mut passes = 0u64;
    for seed in 0..n {
        let Ok(r) = g.route(seed) else { continue };
        let ms = moves_of(&map, &r.lanes);
        for w in a_moves.windows(3).enumerate() {
            if ms.windows(3).any(|x| x == w.1) {
                *runs3.entry(w.0 + 1).or_default() += 1;
            }
        }
        for m in ms {
            *count.entry(m).or_default() += 1;
            passes += 1;
        }
    }
    let mut cs: Vec<u64> = count.values().copied().collect();
    cs.sort_unstable();
    println!(
        "{name}: {n} random routes, {passes} junction passes over {} distinct moves; \
         routes per move min {} median {} max {}",
        count.len(),
        cs.first().unwrap_or(&0),
        cs.get(cs.len() / 2).unwrap_or(&0),
        cs.last().unwrap_or(&0)
    );
    if let Ok(set) = sim::RouteSet::default_for(&map) {
        if let Some(a) = set.get("A") {
            let js = a.junctions();
            for (i, m) in moves_of(&map, &a.lanes).iter().enumerate() {
                let turn = js.get(i).map(|j| j.turn.to_string()).unwrap_or_default();
                println!(
                    "A junction {i:>2} {turn:<8} driven by {:>5} routes; with its neighbours on A by {:>5}",
                    count.get(m).unwrap_or(&0),
                    runs3.get(&i).map_or("-".to_string(), |c| c.to_string())
                );
            }
        }
    }
}
