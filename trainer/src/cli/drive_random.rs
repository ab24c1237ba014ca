//! `reins drive --random N`: the reference driver on N seeded random routes of a map, the
//! simulator's robustness check (every route it can draw should be drivable).
use std::collections::BTreeMap;
use std::path::Path;
use std::process::ExitCode;
use std::sync::Arc;

use sim::random_route::{RandomRouteConfig, RandomRoutes};

struct Failed {
    seed: u64,
    termination: sim::Termination,
    path: Vec<[f64; 2]>,
    driven: Vec<[f64; 2]>,
}

pub fn run(
    map: Arc<sim::Map>,
    n: u64,
    seed: u64,
    json: bool,
    failures: Option<&Path>,
) -> anyhow::Result<ExitCode> {
    let gen = RandomRoutes::new(map.clone(), RandomRouteConfig::default());
    let mut env = sim::Env::new(
        map.clone(),
        sim::VehicleParams::default(),
        sim::EnvConfig::default(),
    );
    let mut by_end: BTreeMap<&'static str, u64> = BTreeMap::new();
    let mut failed = Vec::new();
    let (mut completed, mut no_route) = (0u64, 0u64);
    for s in seed..seed.saturating_add(n) {
        let route = match gen.route(s) {
            Ok(r) => r,
            Err(e) => {
                no_route += 1;
                tracing::warn!("seed {s}: {e}");
                continue;
            }
        };
        let mut driven = Vec::new();
        let rep = sim::driver::drive_with(&mut env, &route, 0, |st| {
            driven.push([st.info.pose.x, st.info.pose.y]);
        });
        *by_end.entry(rep.termination.name()).or_default() += 1;
        if rep.success {
            completed += 1;
        } else {
            failed.push(Failed {
                seed: s,
                termination: rep.termination,
                path: route.path.points().to_vec(),
                driven,
            });
        }
    }
    let pct = 100.0 * completed as f64 / n.max(1) as f64;
    if json {
        let v = serde_json::json!({
            "map": map.name(),
            "routes": n,
            "seed": seed,
            "completed": completed,
            "completed_pct": pct,
            "no_route": no_route,
            "by_termination": by_end,
            "failed_seeds": failed.iter().map(|f| f.seed).collect::<Vec<_>>(),
        });
        println!("{}", serde_json::to_string(&v)?);
    } else {
        println!("map {}: {n} random routes from seed {seed}", map.name());
        for (k, v) in &by_end {
            println!("  {k:<16} {v}");
        }
        if no_route > 0 {
            println!("  {:<16} {no_route}", "no route drawn");
        }
        println!("{completed}/{n} completed ({pct:.1} %)");
        for f in failed.iter().take(10) {
            println!("  failed: seed {} ({})", f.seed, f.termination);
        }
    }
    if let Some(png) = failures {
        draw_failures(&map, &failed, png)?;
        if !json {
            println!("wrote {} ({} failed routes)", png.display(), failed.len());
        }
    } else if !failed.is_empty() && !json {
        println!("(--failures FILE.png draws the failed routes on the map)");
    }
    Ok(if completed == n {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// The failed routes on the map: the route in yellow, what the driver drove in red, a ring
/// where it ended.
fn draw_failures(map: &sim::Map, failed: &[Failed], out: &Path) -> Result<(), sim::SimError> {
    use plotters::prelude::*;
    let mut img = sim::picture::MapImage::new(map, 0);
    let (w, h) = (img.width, img.height);
    let mut buf = std::mem::take(&mut img.rgb);
    let fail = |e: &dyn std::fmt::Display| sim::SimError::Picture {
        path: out.to_path_buf(),
        message: e.to_string(),
    };
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        for f in failed {
            let route: Vec<(i32, i32)> = f.path.iter().map(|p| img.to_px(*p)).collect();
            root.draw(&PathElement::new(
                route,
                RGBColor(250, 200, 0).stroke_width(2),
            ))
            .map_err(|e| fail(&e))?;
            let driven: Vec<(i32, i32)> = f.driven.iter().map(|p| img.to_px(*p)).collect();
            if let Some(&end) = driven.last() {
                root.draw(&Circle::new(end, 6, RGBColor(235, 40, 40).stroke_width(2)))
                    .map_err(|e| fail(&e))?;
                let style = TextStyle::from(("sans-serif", 14).into_font()).color(&WHITE);
                root.draw(&Text::new(
                    format!("{}", f.seed),
                    (end.0 + 8, end.1 - 6),
                    style,
                ))
                .map_err(|e| fail(&e))?;
            }
            root.draw(&PathElement::new(
                driven,
                RGBColor(235, 40, 40).stroke_width(2),
            ))
            .map_err(|e| fail(&e))?;
        }
        root.present().map_err(|e| fail(&e))?;
    }
    sim::picture::write_png(out, w, h, &buf)
}
