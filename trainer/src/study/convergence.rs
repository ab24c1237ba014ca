//! Convergence and efficiency exactly as SPEC §7 defines them.
//!
//! `R_max` is the highest mean episode reward any method reaches within the step budget;
//! `R_tgt = 0.6 R_max`; `T_i` is the first step at which method i's mean episode reward is at
//! least `R_tgt` (never: rate 0); rate `1 / T_i`; efficiency `(SR_i / 100) * (1 / T_i) * 1e7`.

/// One point of a training curve: environment steps and mean episode reward there.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CurvePoint {
    pub steps: u64,
    pub mean_reward: f64,
}

/// The convergence row of one method.
#[derive(Clone, Debug, PartialEq)]
pub struct Convergence {
    pub method: String,
    /// First step reaching the target, `None` if never.
    pub steps_to_target: Option<u64>,
    /// `1 / T_i`, 0 when never reached.
    pub rate: f64,
}

/// The fraction of `R_max` that defines the target (SPEC §7).
pub const TARGET_FRACTION: f64 = 0.6;

/// Highest mean episode reward over all curves, within `budget` steps (if given).
pub fn r_max(curves: &[(String, Vec<CurvePoint>)], budget: Option<u64>) -> Option<f64> {
    curves
        .iter()
        .flat_map(|(_, c)| c.iter())
        .filter(|p| budget.is_none_or(|b| p.steps <= b))
        .map(|p| p.mean_reward)
        .filter(|r| r.is_finite())
        .fold(None, |m: Option<f64>, r| Some(m.map_or(r, |m| m.max(r))))
}

/// First step at which `curve` reaches `target`.
pub fn steps_to_target(curve: &[CurvePoint], target: f64, budget: Option<u64>) -> Option<u64> {
    curve
        .iter()
        .filter(|p| budget.is_none_or(|b| p.steps <= b))
        .find(|p| p.mean_reward >= target)
        .map(|p| p.steps)
}

/// `1 / T`, or 0 for never (and for T = 0, which no curve of real steps has).
pub fn rate(t: Option<u64>) -> f64 {
    match t {
        Some(t) if t > 0 => 1.0 / t as f64,
        _ => 0.0,
    }
}

/// The paper's efficiency figure: `(SR / 100) * rate * 1e7`.
pub fn efficiency(success_rate_pct: f64, rate: f64) -> f64 {
    success_rate_pct / 100.0 * rate * 1e7
}

/// The convergence table for every method; returns `(R_max, R_tgt, rows)`.
pub fn table(
    curves: &[(String, Vec<CurvePoint>)],
    budget: Option<u64>,
) -> (f64, f64, Vec<Convergence>) {
    let rmax = r_max(curves, budget).unwrap_or(0.0);
    let target = TARGET_FRACTION * rmax;
    let rows = curves
        .iter()
        .map(|(m, c)| {
            let t = steps_to_target(c, target, budget);
            Convergence {
                method: m.clone(),
                steps_to_target: t,
                rate: rate(t),
            }
        })
        .collect();
    (rmax, target, rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn efficiency_matches_the_papers_fix_21012_row() {
        // SPEC §7: Fix-21012, SR 50 %, T = 1,409,024 -> rate 7.0971e-7, Eff 3.55.
        let r = rate(Some(1_409_024));
        assert!((r - 7.0971e-7).abs() < 1e-11, "{r}");
        let e = efficiency(50.0, r);
        assert_eq!(format!("{e:.2}"), "3.55");
    }

    #[test]
    fn headline_ratio_rel_vs_full() {
        // SPEC §8: Rel-0.5 reaches the target after 1,024,000 steps, F-0.5 after 1,884,160.
        let ratio = rate(Some(1_024_000)) / rate(Some(1_884_160));
        assert!((ratio - 1.84).abs() < 0.01, "{ratio}");
    }

    #[test]
    fn never_reaching_the_target_gives_rate_zero() {
        assert_eq!(rate(None), 0.0);
        assert_eq!(efficiency(100.0, rate(None)), 0.0);
    }

    #[test]
    fn table_uses_sixty_percent_of_the_best_curve_within_budget() {
        let p = |s, r| CurvePoint {
            steps: s,
            mean_reward: r,
        };
        let curves = vec![
            (
                "a".to_string(),
                vec![p(100, 10.0), p(200, 70.0), p(300, 100.0)],
            ),
            (
                "b".to_string(),
                vec![p(100, 20.0), p(200, 40.0), p(300, 59.0), p(400, 500.0)],
            ),
        ];
        let (rmax, tgt, rows) = table(&curves, Some(300));
        assert_eq!(rmax, 100.0);
        assert_eq!(tgt, 60.0);
        assert_eq!(rows[0].steps_to_target, Some(200));
        assert_eq!(
            rows[1].steps_to_target, None,
            "b reaches 500 only past the budget"
        );
        assert_eq!(rows[1].rate, 0.0);
    }
}
