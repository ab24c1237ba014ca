//! Drives every route of a map with the reference driver and prints a table.
//! `cargo run -p sim --release --example drive_all -- [default|town07|path.xodr] [routes.toml]`
use std::sync::Arc;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let name = std::env::args().nth(1).unwrap_or_else(|| "default".into());
    let map = Arc::new(sim::maps::load(&name)?);
    let routes = match std::env::args().nth(2) {
        Some(p) => sim::RouteSet::load(std::path::Path::new(&p), &map)?,
        None => sim::RouteSet::default_for(&map)?,
    };
    let mut env = sim::Env::new(
        map.clone(),
        sim::VehicleParams::default(),
        sim::EnvConfig::default(),
    );
    println!(
        "{:<4} {:<16} {:>7} {:>5} {:>6} {:>8} {:>5} {:>4} {:>16}",
        "route", "category", "len_m", "turns", "steps", "lane_dev", "coll", "inv", "end"
    );
    for r in routes.routes() {
        let rep = sim::driver::drive(&mut env, r, 0);
        println!(
            "{:<4} {:<16} {:>7.1} {:>5} {:>6} {:>8.3} {:>5} {:>4} {:>16}",
            r.name,
            r.category.to_string(),
            r.length_m(),
            r.turns(),
            rep.steps,
            rep.lane_dev_m,
            rep.collisions,
            rep.lane_invasions,
            rep.termination.to_string()
        );
    }
    Ok(())
}
