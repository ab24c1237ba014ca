//! `reins map`: a picture of a map with every route coloured by category and labelled.
use std::path::PathBuf;
use std::process::ExitCode;

/// Draw the map's roads (the simulator's semantic raster: road grey, markings white,
/// sidewalks blue-grey) with every route on it, coloured by category (Full Route red,
/// Training Section yellow, Straight blue, One-Turn orange, Multi-Turn purple), a dot at each
/// start, a ring at each goal and the route's name by its start. Writes a PNG.
#[derive(clap::Args)]
pub struct Args {
    /// The map: `default`, a feature map (`overpass`, `widening`, `roundabout`, `parking`),
    /// `town01`, `town02`, `town07` (from $REINS_SHARED/maps, default ../shared/maps) or a
    /// path to a .xodr.
    #[arg(long, default_value = "default")]
    pub map: String,
    /// A routes TOML for the map (default: the one shipped in fixtures/routes/<map>.toml).
    #[arg(long)]
    pub routes: Option<PathBuf>,
    /// The PNG to write.
    #[arg(long, default_value = "map.png")]
    pub out: PathBuf,
}

pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    let map = sim::maps::load(&a.map)?;
    let routes = match &a.routes {
        Some(p) => sim::RouteSet::load(p, &map)?,
        None => match sim::RouteSet::default_for(&map) {
            Err(sim::SimError::NoRoutes { .. }) => {
                eprintln!(
                    "note: no routes ship for map {}; drawing the roads only",
                    map.name()
                );
                sim::RouteSet::empty()
            }
            other => other?,
        },
    };
    sim::picture::draw_map(&map, &routes, &a.out)?;
    println!(
        "wrote {} ({} routes on {})",
        a.out.display(),
        routes.routes().len(),
        map.name()
    );
    Ok(ExitCode::SUCCESS)
}
