//! The study's report: curves over seeds, the convergence table and the evaluation tables
//! with seed spread, methods in the paper's order; the claims of SPEC §8 are in `claims`.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use crate::eval::{EvalReport, Stats, CATEGORY_ORDER};
use crate::study::convergence::{self, CurvePoint};

/// One finished (configuration, seed) run as the report sees it.
#[derive(Clone, Debug)]
pub struct RunResult {
    pub config: String,
    pub seed: u64,
    pub curve: Vec<CurvePoint>,
    pub eval: Option<EvalReport>,
    /// Training success per section over time, where the run logged it.
    pub sections: Option<super::sections::Sections>,
}

/// Mean and half-width of a 95 % t interval over seeds.
pub fn mean_ci(xs: &[f64]) -> (f64, f64) {
    let n = xs.len();
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let m = xs.iter().sum::<f64>() / n as f64;
    if n == 1 {
        return (m, 0.0);
    }
    let var = xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1) as f64;
    // Two-sided 97.5 % quantiles of Student's t for 1..=10 degrees of freedom.
    const T: [f64; 10] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228,
    ];
    let t = T.get(n - 2).copied().unwrap_or(1.96);
    (m, t * (var / n as f64).sqrt())
}

/// `mean ± half-width` to `p` decimals; a single value has no interval and prints alone.
pub(crate) fn pm(m: f64, h: f64, n: usize, p: usize) -> String {
    if n < 2 {
        format!("{m:.p$}")
    } else {
        format!("{m:.p$} ± {h:.p$}")
    }
}

/// Per configuration, the seed-mean curve with its band: (steps, mean, half-width).
pub fn mean_curves(runs: &[RunResult]) -> BTreeMap<String, Vec<(u64, f64, f64)>> {
    let mut by: BTreeMap<String, Vec<&RunResult>> = BTreeMap::new();
    for r in runs {
        by.entry(r.config.clone()).or_default().push(r);
    }
    by.into_iter()
        .map(|(c, rs)| {
            // Same preset -> same steps per update: align by update index, up to the shortest.
            let n = rs.iter().map(|r| r.curve.len()).min().unwrap_or(0);
            let pts = (0..n)
                .filter_map(|i| {
                    let xs: Vec<f64> = rs
                        .iter()
                        .map(|r| r.curve[i].mean_reward)
                        .filter(|v| v.is_finite())
                        .collect();
                    (xs.len() == rs.len()).then(|| {
                        let (m, h) = mean_ci(&xs);
                        (rs[0].curve[i].steps, m, h)
                    })
                })
                .collect();
            (c, pts)
        })
        .collect()
}

/// Configuration labels in the paper's order (SPEC's nine), unknown labels last.
pub fn paper_order<'a>(configs: impl IntoIterator<Item = &'a String>) -> Vec<String> {
    let mut v: Vec<String> = configs.into_iter().cloned().collect();
    v.sort_by_key(|c| {
        (
            runtime::actions::ActionConfig::from_label(c).map_or(u8::MAX, |a| a.id()),
            c.clone(),
        )
    });
    v.dedup();
    v
}

pub(crate) fn paper_label(c: &str) -> String {
    runtime::actions::ActionConfig::from_label(c)
        .map(|a| a.paper_label().to_string())
        .unwrap_or_else(|| c.to_string())
}

/// The convergence table (SPEC §7) on the seed-mean curves. Returns markdown and the rates.
pub fn convergence_md(
    curves: &BTreeMap<String, Vec<(u64, f64, f64)>>,
) -> (String, BTreeMap<String, (Option<u64>, f64)>) {
    let as_points: Vec<(String, Vec<CurvePoint>)> = curves
        .iter()
        .map(|(c, v)| {
            (
                c.clone(),
                v.iter()
                    .map(|(s, m, _)| CurvePoint {
                        steps: *s,
                        mean_reward: *m,
                    })
                    .collect(),
            )
        })
        .collect();
    let (rmax, tgt, rows) = convergence::table(&as_points, None);
    let mut s = String::new();
    let _ = writeln!(
        s,
        "## Convergence\n\nR_max = {rmax:.2}, R_tgt = 0.6 R_max = {tgt:.2} (seed-mean curves).\n"
    );
    let _ = writeln!(s, "| method | T_i (steps) | rate 1/T_i |");
    let _ = writeln!(s, "|---|---:|---:|");
    let mut rates = BTreeMap::new();
    let mut rows = rows;
    let order = paper_order(rows.iter().map(|r| &r.method));
    rows.sort_by_key(|r| order.iter().position(|c| *c == r.method));
    for r in rows {
        let t = r
            .steps_to_target
            .map(|t| t.to_string())
            .unwrap_or_else(|| "never".into());
        let _ = writeln!(s, "| {} | {} | {:.4e} |", paper_label(&r.method), t, r.rate);
        rates.insert(r.method.clone(), (r.steps_to_target, r.rate));
    }
    (s, rates)
}

fn category_of<'a>(e: &'a EvalReport, cat: &str) -> Option<&'a Stats> {
    e.categories.iter().find(|s| s.name == cat)
}

/// Per configuration and category: (mean, CI half-width, seeds) of a field over seeds.
pub(crate) fn spread(
    runs: &[RunResult],
    f: impl Fn(&Stats) -> f64,
) -> BTreeMap<(String, String), (f64, f64, usize)> {
    let mut acc: BTreeMap<(String, String), Vec<f64>> = BTreeMap::new();
    for r in runs {
        let Some(e) = &r.eval else { continue };
        for cat in CATEGORY_ORDER {
            if let Some(s) = category_of(e, cat) {
                acc.entry((r.config.clone(), cat.to_string()))
                    .or_default()
                    .push(f(s));
            }
        }
    }
    acc.into_iter()
        .map(|(k, v)| {
            let (m, h) = mean_ci(&v);
            (k, (m, h, v.len()))
        })
        .collect()
}

/// The evaluation tables: reward, SR and Eff per category; length and lane deviation.
pub fn eval_md(runs: &[RunResult], rates: &BTreeMap<String, (Option<u64>, f64)>) -> String {
    let configs = paper_order(runs.iter().map(|r| &r.config));
    let reward = spread(runs, |s| s.mean_reward);
    let sr = spread(runs, |s| s.success_rate_pct);
    let len = spread(runs, |s| s.mean_length);
    let dev = spread(runs, |s| s.mean_lane_dev_m);
    let cell = |m: &BTreeMap<(String, String), (f64, f64, usize)>, c: &str, cat: &str, p: usize| {
        m.get(&(c.to_string(), cat.to_string()))
            .map(|(v, h, n)| pm(*v, *h, *n, p))
            .unwrap_or_else(|| "-".into())
    };
    let mut s = String::from(
        "## Evaluation (mean ± 95 % CI over seeds)\n\nA figure without ± is a single seed's.\n\n",
    );
    for (title, a, pa, b, pb, eff) in [
        (
            "Reward, success rate (%) and efficiency",
            &reward,
            1,
            &sr,
            0,
            true,
        ),
        (
            "Episode length (steps) and lane deviation (m)",
            &len,
            1,
            &dev,
            3,
            false,
        ),
    ] {
        let _ = writeln!(s, "### {title}\n");
        let mut head = String::from("| method |");
        let mut rule = String::from("|---|");
        for cat in CATEGORY_ORDER {
            let cols = if eff { 3 } else { 2 };
            for k in 0..cols {
                let name = match (eff, k) {
                    (true, 0) => "reward",
                    (true, 1) => "SR",
                    (true, _) => "Eff",
                    (false, 0) => "length",
                    (false, _) => "lane dev",
                };
                let _ = write!(head, " {cat} {name} |");
                rule.push_str("---:|");
            }
        }
        let _ = writeln!(s, "{head}\n{rule}");
        for c in &configs {
            let _ = write!(s, "| {} |", paper_label(c));
            for cat in CATEGORY_ORDER {
                let _ = write!(s, " {} | {} |", cell(a, c, cat, pa), cell(b, c, cat, pb));
                if eff {
                    let srm = sr
                        .get(&(c.clone(), cat.to_string()))
                        .map(|v| v.0)
                        .unwrap_or(0.0);
                    let rate = rates.get(c).map(|r| r.1).unwrap_or(0.0);
                    let _ = write!(s, " {:.2} |", convergence::efficiency(srm, rate));
                }
            }
            let _ = writeln!(s);
        }
        let _ = writeln!(s);
    }
    s
}

/// Draws the seed-mean training curves with their 95 % bands, as PNG and SVG.
pub fn draw_curves(
    curves: &BTreeMap<String, Vec<(u64, f64, f64)>>,
    png: &Path,
    svg: &Path,
) -> Result<(), String> {
    use plotters::prelude::*;
    fn draw<DB: DrawingBackend>(
        root: DrawingArea<DB, plotters::coord::Shift>,
        curves: &BTreeMap<String, Vec<(u64, f64, f64)>>,
    ) -> Result<(), String>
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let pts = curves.values().flatten();
        let xmax = pts.clone().map(|p| p.0).max().unwrap_or(1).max(1) as f64;
        let lo = pts.clone().map(|p| p.1 - p.2).fold(f64::INFINITY, f64::min);
        let hi = pts.map(|p| p.1 + p.2).fold(f64::NEG_INFINITY, f64::max);
        let (lo, hi) = if lo.is_finite() && hi > lo {
            (lo, hi)
        } else {
            (0.0, 1.0)
        };
        let mut chart = ChartBuilder::on(&root)
            .caption(
                "Mean episode reward (mean and 95 % band over seeds)",
                ("sans-serif", 20),
            )
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0f64..xmax, lo..hi)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc("environment steps")
            .y_desc("mean episode reward")
            .draw()
            .map_err(|e| e.to_string())?;
        for (i, (c, v)) in curves.iter().enumerate() {
            let colour = Palette99::pick(i);
            let mut band: Vec<(f64, f64)> = v.iter().map(|p| (p.0 as f64, p.1 + p.2)).collect();
            band.extend(v.iter().rev().map(|p| (p.0 as f64, p.1 - p.2)));
            chart
                .draw_series(std::iter::once(Polygon::new(band, colour.mix(0.2))))
                .map_err(|e| e.to_string())?;
            chart
                .draw_series(LineSeries::new(
                    v.iter().map(|p| (p.0 as f64, p.1)),
                    colour.stroke_width(2),
                ))
                .map_err(|e| e.to_string())?
                .label(paper_label(c))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .position(SeriesLabelPosition::LowerRight)
            .draw()
            .map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())
    }
    // The temporary names keep their real extension: plotters picks the format from it.
    let tmp_png = png.with_extension("tmp.png");
    draw(
        BitMapBackend::new(&tmp_png, (1000, 600)).into_drawing_area(),
        curves,
    )?;
    std::fs::rename(&tmp_png, png).map_err(|e| e.to_string())?;
    let tmp_svg = svg.with_extension("tmp.svg");
    draw(
        SVGBackend::new(&tmp_svg, (1000, 600)).into_drawing_area(),
        curves,
    )?;
    std::fs::rename(&tmp_svg, svg).map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ci_of_two_seeds_uses_students_t() {
        let (m, h) = mean_ci(&[1.0, 3.0]);
        assert_eq!(m, 2.0);
        // std = sqrt(2), se = 1, t(1 df) = 12.706.
        assert!((h - 12.706).abs() < 1e-9);
        assert_eq!(mean_ci(&[5.0]), (5.0, 0.0));
    }

    #[test]
    fn curves_align_by_update_and_average_over_seeds() {
        let p = |s, r| CurvePoint {
            steps: s,
            mean_reward: r,
        };
        let runs = vec![
            RunResult {
                config: "rel-0.5".into(),
                seed: 0,
                curve: vec![p(10, 1.0), p(20, 3.0), p(30, 9.0)],
                eval: None,
                sections: None,
            },
            RunResult {
                config: "rel-0.5".into(),
                seed: 1,
                curve: vec![p(10, 3.0), p(20, 5.0)],
                eval: None,
                sections: None,
            },
        ];
        let c = mean_curves(&runs);
        let v = &c["rel-0.5"];
        assert_eq!(v.len(), 2);
        assert_eq!((v[0].0, v[0].1), (10, 2.0));
        assert_eq!((v[1].0, v[1].1), (20, 4.0));
    }

    /// Regression: the temporary files were named `*.png.tmp`, from which plotters could not
    /// tell the image format, so `reins study` failed at its very last step.
    #[test]
    fn curves_are_written_as_png_and_svg() {
        let mut c = BTreeMap::new();
        c.insert(
            "rel-0.5".to_string(),
            vec![(2048u64, 10.0, 1.0), (4096, 20.0, 2.0)],
        );
        let d = tempfile::tempdir().unwrap();
        let (png, svg) = (d.path().join("curves.png"), d.path().join("curves.svg"));
        draw_curves(&c, &png, &svg).unwrap();
        assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));
        assert!(std::fs::read_to_string(&svg).unwrap().contains("<svg"));
        let left: Vec<_> = std::fs::read_dir(d.path()).unwrap().collect();
        assert_eq!(left.len(), 2, "no temporary file is left behind");
    }
}
