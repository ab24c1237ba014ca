//! The per-update training log: one CSV row per update, and curve pictures (plotters).

use serde::{Deserialize, Serialize};
use std::path::Path;

/// serde_json writes NaN (e.g. the mean reward before the first episode ends) as `null`;
/// read it back as NaN, or a checkpoint taken that early could not be resumed.
fn f64_or_nan<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct UpdateRow {
    pub update: u64,
    pub steps: u64,
    /// Over the last 100 finished episodes (NaN before the first).
    #[serde(deserialize_with = "f64_or_nan")]
    pub mean_reward: f64,
    #[serde(deserialize_with = "f64_or_nan")]
    pub mean_len: f64,
    #[serde(deserialize_with = "f64_or_nan")]
    pub success_rate: f64,
    pub episodes: u64,
    #[serde(deserialize_with = "f64_or_nan")]
    pub policy_loss: f64,
    #[serde(deserialize_with = "f64_or_nan")]
    pub value_loss: f64,
    #[serde(deserialize_with = "f64_or_nan")]
    pub entropy: f64,
    #[serde(deserialize_with = "f64_or_nan")]
    pub approx_kl: f64,
    #[serde(deserialize_with = "f64_or_nan")]
    pub clip_fraction: f64,
    #[serde(deserialize_with = "f64_or_nan")]
    pub explained_variance: f64,
    #[serde(deserialize_with = "f64_or_nan")]
    pub lr: f64,
    /// Timing: the only columns that differ between two runs of the same seed.
    #[serde(deserialize_with = "f64_or_nan")]
    pub env_steps_per_s: f64,
    #[serde(deserialize_with = "f64_or_nan")]
    pub rollout_s: f64,
    #[serde(deserialize_with = "f64_or_nan")]
    pub update_s: f64,
    /// Success rate per training route (B1..B4 in paper mode) over the same last 100
    /// episodes; None where none of them was on that route. Written to sections.csv, not
    /// train.csv, whose columns stay as they are.
    #[serde(default)]
    pub section_success: Vec<Option<f64>>,
}

pub const CSV_HEADER: &str = "update,steps,mean_reward,mean_len,success_rate,episodes,policy_loss,value_loss,entropy,approx_kl,clip_fraction,explained_variance,lr,env_steps_per_s,rollout_s,update_s";

impl UpdateRow {
    pub fn csv(&self) -> String {
        format!(
            "{},{},{:.4},{:.2},{:.4},{},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.3e},{:.1},{:.3},{:.3}",
            self.update,
            self.steps,
            self.mean_reward,
            self.mean_len,
            self.success_rate,
            self.episodes,
            self.policy_loss,
            self.value_loss,
            self.entropy,
            self.approx_kl,
            self.clip_fraction,
            self.explained_variance,
            self.lr,
            self.env_steps_per_s,
            self.rollout_s,
            self.update_s
        )
    }
}

/// Writes the whole CSV (temp file, then rename).
pub fn write_csv(path: &Path, rows: &[UpdateRow]) -> std::io::Result<()> {
    let mut s = String::from(CSV_HEADER);
    s.push('\n');
    for r in rows {
        s.push_str(&r.csv());
        s.push('\n');
    }
    crate::checkpoint::write_atomic(path, s.as_bytes())
}

/// Writes sections.csv: update, steps and one success-rate column per training route
/// (empty where the last 100 episodes had none on it). Temp file, then rename.
pub fn write_sections_csv(
    path: &Path,
    names: &[String],
    rows: &[UpdateRow],
) -> std::io::Result<()> {
    let mut s = format!("update,steps,{}\n", names.join(","));
    for r in rows {
        s.push_str(&format!("{},{}", r.update, r.steps));
        for k in 0..names.len() {
            match r.section_success.get(k).copied().flatten() {
                Some(v) => s.push_str(&format!(",{v:.4}")),
                None => s.push(','),
            }
        }
        s.push('\n');
    }
    crate::checkpoint::write_atomic(path, s.as_bytes())
}

/// A line chart of `(x, y)` series (NaNs skipped), written as PNG.
pub fn plot_lines(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[(&str, Vec<(f64, f64)>)],
) -> Result<(), String> {
    use plotters::prelude::*;
    let pts: Vec<(f64, f64)> = series
        .iter()
        .flat_map(|s| s.1.iter().copied())
        .filter(|p| p.0.is_finite() && p.1.is_finite())
        .collect();
    if pts.is_empty() {
        return Err(format!("{title}: nothing to plot"));
    }
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for (x, y) in &pts {
        x0 = x0.min(*x);
        x1 = x1.max(*x);
        y0 = y0.min(*y);
        y1 = y1.max(*y);
    }
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    if y1 <= y0 {
        y1 = y0 + 1.0;
    }
    let pad = (y1 - y0) * 0.05;
    let tmp = path.with_extension("tmp.png");
    {
        let root = BitMapBackend::new(&tmp, (900, 540)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(x0..x1, (y0 - pad)..(y1 + pad))
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .draw()
            .map_err(|e| e.to_string())?;
        for (i, (name, s)) in series.iter().enumerate() {
            let color = Palette99::pick(i).to_rgba();
            let data: Vec<(f64, f64)> = s
                .iter()
                .copied()
                .filter(|p| p.0.is_finite() && p.1.is_finite())
                .collect();
            chart
                .draw_series(LineSeries::new(data, color.stroke_width(2)))
                .map_err(|e| e.to_string())?
                .label(*name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())?;
    }
    std::fs::rename(&tmp, path).map_err(|e| format!("{}: {e}", path.display()))
}

/// The reward curve of a run (mean episode reward over the last 100 episodes vs steps).
pub fn plot_reward(path: &Path, label: &str, rows: &[UpdateRow]) -> Result<(), String> {
    let s: Vec<(f64, f64)> = rows
        .iter()
        .map(|r| (r.steps as f64, r.mean_reward))
        .collect();
    plot_lines(
        path,
        &format!("{label}: mean episode reward (last 100)"),
        "env steps",
        "reward",
        &[(label, s)],
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Regression: a checkpoint written before any episode had finished held
    /// `"mean_reward": null` and `reins train --resume` refused it.
    #[test]
    fn a_row_with_nan_round_trips_through_json() {
        let row = UpdateRow {
            update: 1,
            steps: 128,
            mean_reward: f64::NAN,
            mean_len: f64::NAN,
            success_rate: f64::NAN,
            episodes: 0,
            policy_loss: 0.5,
            value_loss: 1.0,
            entropy: 2.0,
            approx_kl: 0.0,
            clip_fraction: 0.0,
            explained_variance: -0.25,
            lr: 3e-4,
            env_steps_per_s: 100.0,
            rollout_s: 1.0,
            update_s: 0.5,
            section_success: vec![Some(0.5), None],
        };
        let json = serde_json::to_string(&row).unwrap();
        assert!(json.contains("\"mean_reward\":null"), "{json}");
        let back: UpdateRow = serde_json::from_str(&json).unwrap();
        assert!(back.mean_reward.is_nan() && back.mean_len.is_nan() && back.success_rate.is_nan());
        assert_eq!(back.csv(), row.csv());
        assert_eq!(back.section_success, row.section_success);
    }

    /// A checkpoint from before per-section success was logged still loads.
    #[test]
    fn a_row_without_section_success_loads_with_none() {
        let row = r#"{"update":1,"steps":2,"mean_reward":1.0,"mean_len":1.0,"success_rate":0.0,
            "episodes":1,"policy_loss":0.0,"value_loss":0.0,"entropy":0.0,"approx_kl":0.0,
            "clip_fraction":0.0,"explained_variance":0.0,"lr":0.0,"env_steps_per_s":0.0,
            "rollout_s":0.0,"update_s":0.0}"#;
        let back: UpdateRow = serde_json::from_str(row).unwrap();
        assert!(back.section_success.is_empty());
    }

    #[test]
    fn sections_csv_leaves_a_route_without_episodes_empty() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("sections.csv");
        let mut row: UpdateRow = serde_json::from_str(
            r#"{"update":3,"steps":6144,"mean_reward":1.0,"mean_len":1.0,"success_rate":0.0,
            "episodes":1,"policy_loss":0.0,"value_loss":0.0,"entropy":0.0,"approx_kl":0.0,
            "clip_fraction":0.0,"explained_variance":0.0,"lr":0.0,"env_steps_per_s":0.0,
            "rollout_s":0.0,"update_s":0.0}"#,
        )
        .unwrap();
        row.section_success = vec![Some(0.25), None];
        write_sections_csv(&p, &["B1".into(), "B2".into()], &[row]).unwrap();
        assert_eq!(
            std::fs::read_to_string(&p).unwrap(),
            "update,steps,B1,B2\n3,6144,0.2500,\n"
        );
    }
}
