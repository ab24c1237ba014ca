//! `reins curves`: training curves of several runs overlaid in one picture.
use anyhow::{bail, Context};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Overlay a column of several runs' train.csv against environment steps, as a PNG: to
/// compare seeds, backends or settings. Each RUN is a run folder or a train.csv.
#[derive(clap::Args)]
pub struct Args {
    /// Run folders (holding train.csv) or train.csv files.
    #[arg(required = true)]
    pub runs: Vec<PathBuf>,
    /// One label per run [default: each run's folder name].
    #[arg(long)]
    pub label: Vec<String>,
    /// The train.csv column to plot (mean_reward, success_rate, mean_len, entropy, ...).
    #[arg(long, default_value = "mean_reward")]
    pub column: String,
    /// Picture title [default: the column].
    #[arg(long)]
    pub title: Option<String>,
    #[arg(long)]
    pub out: PathBuf,
}

fn csv_of(p: &Path) -> PathBuf {
    if p.is_dir() {
        p.join("train.csv")
    } else {
        p.to_path_buf()
    }
}

/// `(steps, column)` of every row of a train.csv.
fn read_column(path: &Path, column: &str) -> anyhow::Result<Vec<(f64, f64)>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |n: &str| {
        head.iter().position(|h| *h == n).with_context(|| {
            format!(
                "{}: no column {n:?}; it has {}",
                path.display(),
                head.join(", ")
            )
        })
    };
    let (cs, cv) = (col("steps")?, col(column)?);
    lines
        .filter(|l| !l.is_empty())
        .enumerate()
        .map(|(i, l)| {
            let f: Vec<&str> = l.split(',').collect();
            let get = |c: usize| -> anyhow::Result<f64> {
                let s = f.get(c).with_context(|| {
                    format!("{} row {}: {} fields", path.display(), i + 2, f.len())
                })?;
                s.parse::<f64>().with_context(|| {
                    format!("{} row {}: {s:?} is not a number", path.display(), i + 2)
                })
            };
            Ok((get(cs)?, get(cv)?))
        })
        .collect()
}

pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    if !a.label.is_empty() && a.label.len() != a.runs.len() {
        bail!(
            "{} --label for {} runs: give one per run or none",
            a.label.len(),
            a.runs.len()
        );
    }
    let mut series = Vec::new();
    for (i, r) in a.runs.iter().enumerate() {
        let label = a.label.get(i).cloned().unwrap_or_else(|| {
            let dir = if r.is_dir() {
                r.as_path()
            } else {
                r.parent().unwrap_or(r)
            };
            dir.file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_else(|| r.display().to_string())
        });
        series.push((label, read_column(&csv_of(r), &a.column)?));
    }
    let refs: Vec<(&str, Vec<(f64, f64)>)> = series
        .iter()
        .map(|(l, s)| (l.as_str(), s.clone()))
        .collect();
    let title = a.title.clone().unwrap_or_else(|| a.column.clone());
    trainer::train_log::plot_lines(&a.out, &title, "environment steps", &a.column, &refs)
        .map_err(anyhow::Error::msg)?;
    println!("wrote {}", a.out.display());
    Ok(ExitCode::SUCCESS)
}
