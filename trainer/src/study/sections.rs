//! Training success per section over time: from each run's sections.csv (success rate per
//! training route over the last 100 episodes, one row per update), the seed-mean success of
//! every section at each quarter of the budget. It answers whether a configuration learns
//! all of route A evenly or masters some sections and never others.

use std::fmt::Write as _;
use std::path::Path;

use super::report::{mean_ci, paper_label, paper_order, pm, RunResult};

/// One run's sections.csv.
#[derive(Clone, Debug, PartialEq)]
pub struct Sections {
    pub names: Vec<String>,
    /// (steps, success rate per section; None where no recent episode was on it).
    pub rows: Vec<(u64, Vec<Option<f64>>)>,
}

#[derive(Debug, thiserror::Error)]
pub enum SectionsError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path} line {line}: expected {expected}, found {found:?}")]
    Malformed {
        path: String,
        line: usize,
        expected: &'static str,
        found: String,
    },
}

/// Reads a sections.csv written by the trainer.
pub fn read_sections(path: &Path) -> Result<Sections, SectionsError> {
    let p = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| SectionsError::Io {
        path: p.clone(),
        source,
    })?;
    let bad = |line: usize, expected, found: &str| SectionsError::Malformed {
        path: p.clone(),
        line,
        expected,
        found: found.to_string(),
    };
    let mut lines = text.lines();
    let head = lines.next().unwrap_or("");
    let cols: Vec<&str> = head.split(',').collect();
    if cols.len() < 3 || cols[0] != "update" || cols[1] != "steps" {
        return Err(bad(1, "a header update,steps,<section>,...", head));
    }
    let names: Vec<String> = cols[2..].iter().map(|s| s.to_string()).collect();
    let mut rows = Vec::new();
    for (i, l) in lines.enumerate().filter(|(_, l)| !l.is_empty()) {
        let f: Vec<&str> = l.split(',').collect();
        if f.len() != cols.len() {
            return Err(bad(i + 2, "one field per header column", l));
        }
        let steps = f[1]
            .parse()
            .map_err(|_| bad(i + 2, "an integer step count", f[1]))?;
        let vals = f[2..]
            .iter()
            .map(|v| {
                if v.is_empty() {
                    Ok(None)
                } else {
                    v.parse()
                        .map(Some)
                        .map_err(|_| bad(i + 2, "a success rate", v))
                }
            })
            .collect::<Result<_, _>>()?;
        rows.push((steps, vals));
    }
    Ok(Sections { names, rows })
}

/// The last row at or before `steps`.
fn at(s: &Sections, steps: u64) -> Option<&Vec<Option<f64>>> {
    s.rows
        .iter()
        .rev()
        .find(|(t, _)| *t <= steps)
        .map(|(_, v)| v)
}

/// The table: per configuration and quarter of the budget, seed-mean success (%) of each
/// section with its 95 % interval. Empty when no run logged sections.
pub fn sections_md(runs: &[RunResult]) -> String {
    let logged: Vec<&RunResult> = runs.iter().filter(|r| r.sections.is_some()).collect();
    let Some(first) = logged.first().and_then(|r| r.sections.as_ref()) else {
        return "## Training success per section\n\nNo run here logged it (runs trained before \
                the trainer wrote sections.csv).\n"
            .into();
    };
    let names = &first.names;
    let budget = logged
        .iter()
        .filter_map(|r| r.sections.as_ref()?.rows.last().map(|(t, _)| *t))
        .min()
        .unwrap_or(0);
    let mut s = format!(
        "## Training success per section\n\nSuccess rate (%) of the last 100 training episodes \
         on each section, mean ± 95 % CI over seeds, at each quarter of {budget} steps.\n\n\
         | method | steps | {} |\n|---|---:|{}\n",
        names.join(" | "),
        "---:|".repeat(names.len())
    );
    let unlogged = runs.len() - logged.len();
    for c in paper_order(logged.iter().map(|r| &r.config)) {
        let of_c: Vec<&Sections> = logged
            .iter()
            .filter(|r| r.config == c)
            .filter_map(|r| r.sections.as_ref())
            .filter(|x| &x.names == names)
            .collect();
        for q in 1..=4u64 {
            let t = budget * q / 4;
            let cells: Vec<String> = (0..names.len())
                .map(|k| {
                    let xs: Vec<f64> = of_c
                        .iter()
                        .filter_map(|x| at(x, t)?.get(k).copied().flatten())
                        .map(|v| v * 100.0)
                        .collect();
                    if xs.is_empty() {
                        "-".into()
                    } else {
                        let (m, h) = mean_ci(&xs);
                        pm(m, h, xs.len(), 0)
                    }
                })
                .collect();
            let _ = writeln!(s, "| {} | {t} | {} |", paper_label(&c), cells.join(" | "));
        }
    }
    if unlogged > 0 {
        let _ = writeln!(
            s,
            "\n{unlogged} run(s) were trained before sections were logged and are not in this table."
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sections_csv_round_trips_and_bad_lines_name_the_file() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("sections.csv");
        std::fs::write(
            &p,
            "update,steps,B1,B2\n1,2048,0.5000,\n2,4096,1.0000,0.2500\n",
        )
        .unwrap();
        let s = read_sections(&p).unwrap();
        assert_eq!(s.names, vec!["B1", "B2"]);
        assert_eq!(s.rows[0], (2048, vec![Some(0.5), None]));
        assert_eq!(at(&s, 3000).unwrap(), &vec![Some(0.5), None]);
        std::fs::write(&p, "update,steps,B1\n1,x,0.5\n").unwrap();
        let e = read_sections(&p).unwrap_err().to_string();
        assert!(
            e.contains("sections.csv line 2") && e.contains("\"x\""),
            "{e}"
        );
    }

    #[test]
    fn the_table_averages_seeds_at_each_quarter() {
        let sec = |v: f64| Sections {
            names: vec!["B1".into()],
            rows: (1..=4)
                .map(|q| (q * 100, vec![Some(v * q as f64 / 4.0)]))
                .collect(),
        };
        let run = |seed, v| RunResult {
            config: "rel-0.5".into(),
            seed,
            curve: Vec::new(),
            eval: None,
            sections: Some(sec(v)),
        };
        let md = sections_md(&[run(0, 1.0), run(1, 0.6)]);
        // At 400 steps the seeds are at 100 % and 60 %: mean 80.
        assert!(md.contains("| Rel-0.5 | 400 | 80 ± "), "{md}");
        assert!(md.contains("| Rel-0.5 | 100 | 20 ± "), "{md}");
        let mut old = run(2, 1.0);
        old.sections = None;
        assert!(sections_md(&[old]).contains("No run here logged it"));
    }
}
