//! `cargo run -p sim --example draw -- town07 out.png [routes.toml]`
use std::path::Path;
fn main() -> Result<(), Box<dyn std::error::Error>> {
    let a: Vec<String> = std::env::args().collect();
    let map = sim::maps::load(&a[1])?;
    let routes = match a.get(3) {
        Some(p) => sim::RouteSet::load(Path::new(p), &map)?,
        None => sim::RouteSet::default_for(&map)?,
    };
    sim::picture::draw_map(&map, &routes, Path::new(&a[2]))?;
    Ok(())
}
