//! `reins drive`: the reference pure-pursuit driver on one route or all of a map's.
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;

use anyhow::Context;

/// Drive routes with the reference driver (pure pursuit + speed controller) and print, per
/// route, success, episode length, mean lane deviation and collisions. With `--random N`, drive
/// N seeded random lane-graph routes instead and report completion by termination reason.
/// Exits 0 when every route reached its goal, 1 otherwise.
#[derive(clap::Args)]
pub struct Args {
    /// A route name (A, B1..B4, C..L) or `all`.
    #[arg(long, default_value = "all")]
    pub route: String,
    /// The map: `default`, a feature map (`overpass`, `widening`, `roundabout`, `parking`),
    /// `town01`, `town02`, `town07` (from $REINS_SHARED/maps, default ../shared/maps) or a
    /// path to a .xodr.
    #[arg(long, default_value = "default")]
    pub map: String,
    /// A routes TOML for the map (default: the one shipped in fixtures/routes/<map>.toml).
    #[arg(long)]
    pub routes: Option<PathBuf>,
    /// Print one JSON array of {route, category, length_m, success, steps, lane_dev_m, collisions}.
    #[arg(long)]
    pub json: bool,
    /// Write every BEV frame as PNG: DIR/<route>/<step>.png.
    #[arg(long, value_name = "DIR")]
    pub frames: Option<PathBuf>,
    /// Not supported: the reference driver is not recorded (record a policy with `reins run
    /// --log`).
    #[arg(long, value_name = "FILE", hide = true)]
    pub log: Option<PathBuf>,
    /// Episode seed (only matters with start noise, which evaluation leaves off); with
    /// `--random`, the first route seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Drive this many random 100-400 m routes through the lane graph (seeds SEED..SEED+N).
    #[arg(long, value_name = "N", conflicts_with_all = ["route", "routes", "frames"])]
    pub random: Option<u64>,
    /// With `--random`: draw the failed routes on the map into this PNG.
    #[arg(long, value_name = "PNG", requires = "random")]
    pub failures: Option<PathBuf>,
}

pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    if a.log.is_some() {
        anyhow::bail!(
            "reins drive does not record MCAP logs; record a policy with `reins run POLICY --log FILE`"
        );
    }
    let map = Arc::new(sim::maps::load(&a.map)?);
    if let Some(n) = a.random {
        return super::drive_random::run(map, n, a.seed, a.json, a.failures.as_deref());
    }
    let routes = match &a.routes {
        Some(p) => sim::RouteSet::load(p, &map)?,
        None => sim::RouteSet::default_for(&map)?,
    };
    let chosen: Vec<&sim::Route> = if a.route.eq_ignore_ascii_case("all") {
        routes.routes().iter().collect()
    } else {
        let r = routes.get(&a.route).with_context(|| {
            let names: Vec<&str> = routes.routes().iter().map(|r| r.name.as_str()).collect();
            format!(
                "map {} has no route {:?} (it has: {})",
                map.name(),
                a.route,
                names.join(", ")
            )
        })?;
        vec![r]
    };
    let mut env = sim::Env::new(
        map.clone(),
        sim::VehicleParams::default(),
        sim::EnvConfig::default(),
    );
    let mut reports = Vec::new();
    for route in chosen {
        let dir = a.frames.as_ref().map(|d| d.join(&route.name));
        if let Some(d) = &dir {
            std::fs::create_dir_all(d).with_context(|| format!("cannot create {}", d.display()))?;
        }
        let mut frame_err: Option<sim::SimError> = None;
        let rep = sim::driver::drive_with(&mut env, route, a.seed, |step| {
            if let (Some(d), None) = (&dir, &frame_err) {
                let p = d.join(format!("{:05}.png", step.info.steps));
                if let Err(e) = sim::picture::write_frame_png(&step.obs.frame, &p) {
                    frame_err = Some(e);
                }
            }
        });
        if let Some(e) = frame_err {
            return Err(e.into());
        }
        reports.push((route.length_m(), rep));
    }
    if a.json {
        let rows: Vec<serde_json::Value> = reports
            .iter()
            .map(|(len, r)| {
                serde_json::json!({
                    "route": r.route,
                    "category": r.category.name(),
                    "length_m": len,
                    "success": r.success,
                    "steps": r.steps,
                    "lane_dev_m": r.lane_dev_m,
                    "collisions": r.collisions,
                })
            })
            .collect();
        println!("{}", serde_json::to_string(&rows)?);
    } else {
        println!("map {}", map.name());
        println!(
            "{:<6} {:<16} {:>8} {:>7} {:>6} {:>11} {:>10} {:>9}  end",
            "route",
            "category",
            "length_m",
            "success",
            "steps",
            "lane_dev_m",
            "collisions",
            "invasions"
        );
        for (len, r) in &reports {
            println!(
                "{:<6} {:<16} {:>8.0} {:>7} {:>6} {:>11.3} {:>10} {:>9}  {}",
                r.route,
                r.category.name(),
                len,
                if r.success { "yes" } else { "no" },
                r.steps,
                r.lane_dev_m,
                r.collisions,
                r.lane_invasions,
                r.termination
            );
        }
        let ok = reports.iter().filter(|(_, r)| r.success).count();
        println!("{ok}/{} routes reached the goal", reports.len());
    }
    Ok(if reports.iter().all(|(_, r)| r.success) {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
