//! `reins eval POLICY`: the paper's evaluation tables for one policy file.
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;

use anyhow::Context;

/// Run the 11 test routes (A, C..L) x N deterministic episodes through the runtime (most
/// probable valid action, no start noise) and write per-route and per-category success rate,
/// mean reward, mean length and mean lane deviation as eval.md, eval.csv and eval.json, plus
/// trajectories.png (each route's driven paths on the map; green success, red failure). Per
/// junction a route passes, what the policy did there (route exit, other exit, left the road,
/// stopped), and for every failed one a picture in junctions/: the trajectory on the map
/// beside the four frames the policy saw on entering.
#[derive(clap::Args)]
pub struct Args {
    /// The policy file (.rpol).
    pub policy: PathBuf,
    /// The map: `default`, a feature map (`overpass`, `widening`, `roundabout`, `parking`),
    /// `town01`, `town02`, `town07` (from $REINS_SHARED/maps, default ../shared/maps) or a
    /// path to a .xodr.
    #[arg(long, default_value = "default")]
    pub map: String,
    /// A routes TOML for the map (default: fixtures/routes/<map>.toml).
    #[arg(long)]
    pub routes: Option<PathBuf>,
    /// Episodes per route.
    #[arg(long, default_value_t = 5)]
    pub episodes: u32,
    /// Output folder.
    #[arg(long, default_value = "eval")]
    pub out: PathBuf,
}

pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    let bytes = std::fs::read(&a.policy)
        .with_context(|| format!("cannot read policy file {}", a.policy.display()))?;
    let map = Arc::new(sim::maps::load(&a.map)?);
    let routes = match &a.routes {
        Some(p) => sim::RouteSet::load(p, &map)?,
        None => sim::RouteSet::default_for(&map)?,
    };
    let present = trainer::eval::TEST_ROUTES
        .iter()
        .filter(|n| routes.get(n).is_some())
        .count();
    let total = present as u64 * a.episodes as u64;
    let bar = indicatif::ProgressBar::new(total).with_style(
        indicatif::ProgressStyle::with_template(
            "{bar:30} {pos}/{len} episodes {msg} [{elapsed} < {eta}]",
        )
        .expect("static template"),
    );
    let report = trainer::eval::evaluate(
        &bytes,
        map.clone(),
        &routes,
        sim::VehicleParams::default(),
        a.episodes,
        |o| {
            bar.set_message(format!("{} ep {}: {}", o.route, o.episode, o.termination));
            bar.inc(1);
        },
    )
    .with_context(|| format!("evaluating {}", a.policy.display()))?;
    bar.finish_and_clear();
    let mut files = trainer::eval_report::write_all(&report, &a.out)?;
    let png = a.out.join("trajectories.png");
    trainer::eval_report::draw_trajectories(&map, &routes, &report, &png)?;
    files.push(png);
    let pics = trainer::eval_report::draw_failed_junctions(
        &map,
        &routes,
        &report,
        &a.out.join("junctions"),
    )?;
    if !pics.is_empty() {
        println!(
            "wrote {} pictures of failed junctions into {}",
            pics.len(),
            a.out.join("junctions").display()
        );
    }
    print!("{}", trainer::eval_report::markdown(&report));
    for f in files {
        println!("wrote {}", f.display());
    }
    Ok(ExitCode::SUCCESS)
}
