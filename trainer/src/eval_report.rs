//! Writes an [`EvalReport`] as Markdown, CSV and JSON (temp file + rename for each).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::eval::{EvalReport, Stats};

#[derive(Debug, thiserror::Error)]
#[error("cannot write {path}: {source}")]
pub struct WriteError {
    pub path: PathBuf,
    #[source]
    pub source: std::io::Error,
}

/// Writes `bytes` to `path` through `path.tmp` and a rename: never half a file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    let tmp = path.with_extension(format!(
        "{}.tmp",
        path.extension().and_then(|e| e.to_str()).unwrap_or("")
    ));
    let err = |source| WriteError {
        path: path.to_path_buf(),
        source,
    };
    std::fs::write(&tmp, bytes).map_err(err)?;
    std::fs::rename(&tmp, path).map_err(err)
}

fn md_table(out: &mut String, title: &str, rows: &[Stats]) {
    let _ = writeln!(out, "### {title}\n");
    let _ = writeln!(
        out,
        "| {title} | episodes | SR (%) | mean reward | mean length (steps) | lane deviation (m) |"
    );
    let _ = writeln!(out, "|---|---:|---:|---:|---:|---:|");
    for s in rows {
        let _ = writeln!(
            out,
            "| {} | {} | {:.0} | {:.1} | {:.1} | {:.3} |",
            s.name, s.episodes, s.success_rate_pct, s.mean_reward, s.mean_length, s.mean_lane_dev_m
        );
    }
    let _ = writeln!(out);
}

/// The Markdown report.
pub fn markdown(r: &EvalReport) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# Evaluation of {} ({}) on {}\n",
        r.policy_label, r.policy_crc, r.map
    );
    md_table(&mut s, "Category", &r.categories);
    md_table(&mut s, "Route", &r.routes);
    s
}

/// One CSV row per episode.
pub fn csv(r: &EvalReport) -> String {
    let mut s =
        String::from("route,category,episode,success,termination,steps,reward,lane_dev_m\n");
    for e in &r.episodes {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{:.4},{:.5}",
            e.route,
            e.category,
            e.episode,
            e.success,
            e.termination,
            e.steps,
            e.reward,
            e.lane_dev_m
        );
    }
    s
}

/// Writes `eval.md`, `eval.csv` and `eval.json` into `dir`.
pub fn write_all(r: &EvalReport, dir: &Path) -> Result<Vec<PathBuf>, WriteError> {
    std::fs::create_dir_all(dir).map_err(|source| WriteError {
        path: dir.to_path_buf(),
        source,
    })?;
    let json = serde_json::to_string_pretty(r).expect("eval report serialises");
    let files = [
        ("eval.md", markdown(r)),
        ("eval.csv", csv(r)),
        ("eval.json", json),
    ];
    let mut written = Vec::new();
    for (name, text) in files {
        let p = dir.join(name);
        write_atomic(&p, text.as_bytes())?;
        written.push(p);
    }
    Ok(written)
}

/// Draws every route's driven trajectories on the map: green for a success, red for a
/// failure, the route's name at its start.
pub fn draw_trajectories(
    map: &sim::Map,
    routes: &sim::RouteSet,
    r: &EvalReport,
    out: &Path,
) -> Result<(), sim::SimError> {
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
        for e in &r.episodes {
            let colour = if e.success {
                RGBColor(40, 220, 60)
            } else {
                RGBColor(235, 40, 40)
            };
            let pts: Vec<(i32, i32)> = e.trajectory.iter().map(|p| img.to_px(*p)).collect();
            root.draw(&PathElement::new(pts, colour.stroke_width(2)))
                .map_err(|e| fail(&e))?;
        }
        for name in crate::eval::TEST_ROUTES {
            if let Some(route) = routes.get(name) {
                let at = img.to_px(route.path.point(0));
                let style = TextStyle::from(("sans-serif", 16).into_font()).color(&WHITE);
                root.draw(&Text::new(name.to_string(), (at.0 + 6, at.1 - 8), style))
                    .map_err(|e| fail(&e))?;
            }
        }
        root.present().map_err(|e| fail(&e))?;
    }
    sim::picture::write_png(out, w, h, &buf)
}
