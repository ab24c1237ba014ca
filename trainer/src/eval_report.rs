//! Writes an [`EvalReport`] as Markdown, CSV and JSON (temp file + rename for each).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::eval::{EvalReport, JunctionStats, Stats};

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
    s.push_str(&crate::endings::eval_section_md(
        &r.episodes,
        sim::EnvConfig::default().dt,
    ));
    junction_tables(&mut s, &r.junctions);
    s
}

fn pct(n: u32, d: u32) -> String {
    if d == 0 {
        "-".into()
    } else {
        format!("{:.0}", 100.0 * f64::from(n) / f64::from(d))
    }
}

/// The junction outcomes: by turn kind over every junction reached, then per junction.
fn junction_tables(out: &mut String, rows: &[JunctionStats]) {
    if rows.is_empty() {
        return;
    }
    let _ = writeln!(
        out,
        "### Junctions by turn
"
    );
    let _ = writeln!(
        out,
        "Of the episodes that reached a junction, the share that took the route's exit \
         (`reins eval` classifies each pass: route exit, other exit, left the road, stopped).\n"
    );
    let _ = writeln!(
        out,
        "| turn | passes reached | route exit (%) | other exit | left road | stopped |"
    );
    let _ = writeln!(out, "|---|---:|---:|---:|---:|---:|");
    for turn in ["left", "right", "straight"] {
        let of: Vec<&JunctionStats> = rows.iter().filter(|r| r.turn == turn).collect();
        let reached: u32 = of.iter().map(|r| r.episodes - r.not_reached).sum();
        let exit: u32 = of.iter().map(|r| r.route_exit).sum();
        let _ = writeln!(
            out,
            "| {turn} | {reached} | {} | {} | {} | {} |",
            pct(exit, reached),
            of.iter().map(|r| r.other_exit).sum::<u32>(),
            of.iter().map(|r| r.left_road).sum::<u32>(),
            of.iter().map(|r| r.stopped).sum::<u32>()
        );
    }
    let _ = writeln!(out, "\n### Junctions by route\n");
    let _ = writeln!(
        out,
        "| route | junction | turn | heading change (deg) | route exit | other exit | left road | stopped | not reached |"
    );
    let _ = writeln!(out, "|---|---:|---|---:|---:|---:|---:|---:|---:|");
    for r in rows {
        let _ = writeln!(
            out,
            "| {} | {} | {} | {:+.0} | {} | {} | {} | {} | {} |",
            r.route,
            r.index,
            r.turn,
            r.heading_change_deg,
            r.route_exit,
            r.other_exit,
            r.left_road,
            r.stopped,
            r.not_reached
        );
    }
    let _ = writeln!(out);
}

/// One picture per failed junction of every episode, into `dir`:
/// `<route>-ep<episode>-j<junction>-<outcome>.png`.
pub fn draw_failed_junctions(
    map: &sim::Map,
    routes: &sim::RouteSet,
    r: &EvalReport,
    dir: &Path,
) -> Result<Vec<PathBuf>, sim::SimError> {
    let mut written = Vec::new();
    for e in &r.episodes {
        let Some(route) = routes.get(&e.route) else {
            continue;
        };
        for ev in &e.evidence {
            if written.is_empty() {
                std::fs::create_dir_all(dir).map_err(|source| sim::SimError::Io {
                    path: dir.to_path_buf(),
                    source,
                })?;
            }
            let j = &e.junctions[ev.index];
            let p = dir.join(format!(
                "{}-ep{}-j{}-{}.png",
                e.route,
                e.episode,
                ev.index,
                j.outcome.name()
            ));
            let [a, b] = ev.junction;
            let centre = [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0];
            let frames: Vec<&[u8; crate::envs::FRAME_LEN]> =
                ev.frames.iter().map(|f| &**f).collect();
            let caption = format!(
                "route {} episode {} junction {} ({} {:+.0} deg): {}{}; frames on entering (oldest first)",
                e.route,
                e.episode,
                ev.index,
                j.turn,
                j.heading_change_deg,
                j.outcome.name(),
                j.other_lane
                    .as_ref()
                    .map(|l| format!(" into {l}"))
                    .unwrap_or_default()
            );
            let pic = sim::picture_junction::JunctionPicture {
                centre,
                route: route.path.points(),
                trajectory: &e.trajectory,
                entry: ev.entry,
                frames: &frames,
                caption: &caption,
            };
            sim::picture_junction::write_junction_picture(map, &pic, &p)?;
            written.push(p);
        }
    }
    Ok(written)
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
/// failure with a ring where it ended, the route's name at its start.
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
            // A failure's end is ringed: a car that never moved has no line to see.
            if let (false, Some(&end)) = (e.success, pts.last()) {
                root.draw(&Circle::new(end, 7, colour.stroke_width(2)))
                    .map_err(|e| fail(&e))?;
            }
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
