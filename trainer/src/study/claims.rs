//! The report's answer to the paper: each headline claim of SPEC §8 with the paper's figure,
//! ours with a 95 % interval over seeds, and whether it holds; and the convergence step of
//! every seed, so a reader sees whether an ordering of means holds seed for seed.
//!
//! What "holds" means is written beside each claim in the report. T_i is measured on each
//! seed's own curve against one R_tgt (0.6 x R_max of the seed-mean curves, SPEC §7), so the
//! per-seed figures are comparable with each other and with the seed-mean table.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use super::convergence::{self, CurvePoint};
use super::report::{mean_ci, paper_label, pm, spread, RunResult};

/// Per configuration, each seed's T_i (None: never reached R_tgt), seeds ascending.
pub type SeedTargets = BTreeMap<String, Vec<(u64, Option<u64>)>>;

/// R_tgt of the seed-mean curves and every seed's T_i against it.
pub fn seed_targets(
    runs: &[RunResult],
    curves: &BTreeMap<String, Vec<(u64, f64, f64)>>,
) -> (f64, SeedTargets) {
    let as_points: Vec<(String, Vec<CurvePoint>)> = curves
        .iter()
        .map(|(c, v)| {
            let pts = v
                .iter()
                .map(|(s, m, _)| CurvePoint {
                    steps: *s,
                    mean_reward: *m,
                })
                .collect();
            (c.clone(), pts)
        })
        .collect();
    let target = convergence::TARGET_FRACTION * convergence::r_max(&as_points, None).unwrap_or(0.0);
    let mut by = SeedTargets::new();
    for r in runs {
        let t = convergence::steps_to_target(&r.curve, target, None);
        by.entry(r.config.clone()).or_default().push((r.seed, t));
    }
    for v in by.values_mut() {
        v.sort();
    }
    (target, by)
}

/// `N steps`, or `never`.
fn with_unit(t: Option<u64>) -> String {
    t.map_or_else(|| "never".into(), |n| format!("{n} steps"))
}

fn fmt_steps(t: Option<u64>) -> String {
    t.map_or_else(|| "never".into(), |v| v.to_string())
}

/// "mean ± half-width (k of n seeds)" of the seeds that reached R_tgt.
fn t_cell(ts: &[(u64, Option<u64>)]) -> String {
    let reached: Vec<f64> = ts.iter().filter_map(|(_, t)| t.map(|v| v as f64)).collect();
    if reached.is_empty() {
        return format!("never (0 of {} seeds)", ts.len());
    }
    let (m, h) = mean_ci(&reached);
    format!(
        "{} ({} of {} seeds)",
        pm(m, h, reached.len(), 0),
        reached.len(),
        ts.len()
    )
}

/// How many seeds (paired by seed number) reach R_tgt with `a` before `b`, of those paired.
fn seed_wins(by: &SeedTargets, a: &str, b: &str) -> (usize, usize) {
    let (Some(a), Some(b)) = (by.get(a), by.get(b)) else {
        return (0, 0);
    };
    let pairs: Vec<(Option<u64>, Option<u64>)> = a
        .iter()
        .filter_map(|(seed, x)| b.iter().find(|(s2, _)| s2 == seed).map(|(_, y)| (*x, *y)))
        .collect();
    let wins = pairs.iter().filter(|(x, y)| earlier(*x, *y)).count();
    (wins, pairs.len())
}

/// `x` reaches the target strictly before `y` (reaching beats never).
fn earlier(x: Option<u64>, y: Option<u64>) -> bool {
    match (x, y) {
        (Some(x), Some(y)) => x < y,
        (Some(_), None) => true,
        _ => false,
    }
}

fn verdict(holds: bool) -> &'static str {
    if holds {
        "**holds**"
    } else {
        "**does not hold**"
    }
}

/// A success-rate interval wider than this (points either side) decides nothing: two seeds
/// of 0 % and 100 % give ± 635.
const DECISIVE_HALF_PCT: f64 = 50.0;

/// Whether the paper's success rate `paper` agrees with ours (mean `m`, half-width `h` over
/// `n` seeds): inside our interval or within 20 points of our mean, unless the interval is
/// too wide to say.
fn rate_verdict(m: f64, h: f64, n: usize, paper: f64) -> &'static str {
    if n >= 2 && h > DECISIVE_HALF_PCT {
        "undecided (interval too wide)"
    } else {
        verdict((m - paper).abs() <= h.max(20.0))
    }
}

/// The per-seed convergence table.
pub fn seed_spread_md(target: f64, by: &SeedTargets, order: &[String]) -> String {
    let mut s = format!(
        "## Convergence per seed\n\nT_i of each seed's own curve against the seed-mean R_tgt = \
         {target:.2}.\n\n| method | T_i per seed (seed: steps) | mean ± 95 % CI |\n|---|---|---:|\n"
    );
    for c in order {
        let Some(ts) = by.get(c) else { continue };
        let cells: Vec<String> = ts
            .iter()
            .map(|(seed, t)| format!("{seed}: {}", fmt_steps(*t)))
            .collect();
        let _ = writeln!(
            s,
            "| {} | {} | {} |",
            paper_label(c),
            cells.join(", "),
            t_cell(ts)
        );
    }
    let (w, n) = seed_wins(by, "rel-0.5", "f-0.5");
    if n > 0 {
        let _ = writeln!(
            s,
            "\nRel-0.5 reaches R_tgt before F-0.5 in {w} of {n} seeds."
        );
    }
    s
}

/// The headline claims of SPEC §8 that the study's configurations can test.
pub fn claims_md(
    runs: &[RunResult],
    rates: &BTreeMap<String, (Option<u64>, f64)>,
    by: &SeedTargets,
) -> String {
    let mut s = String::from(
        "## Against the paper's headline results (SPEC §8)\n\n\
         T_i from the seed-mean curves (the convergence table); intervals are 95 % Student-t \
         over seeds (none for a single seed). An ordering holds when it holds on the seed-mean \
         curves; a success rate holds when the paper's figure is inside our interval or within \
         20 points of our mean, and is undecided while the interval is wider than ± 50 points.\n\n\
         | claim | paper | ours | holds |\n|---|---|---|---|\n",
    );
    let t = |c: &str| rates.get(c).and_then(|r| r.0);
    let has = |c: &str| rates.contains_key(c);
    let mut rows = 0;
    if has("rel-0.5") && has("f-0.5") {
        let (w, n) = seed_wins(by, "rel-0.5", "f-0.5");
        let _ = writeln!(
            s,
            "| Rel-0.5 reaches R_tgt before F-0.5 | 1,024,000 vs 1,884,160 steps | {} vs {} \
             (per seed: {} vs {}; earlier in {w} of {n} seeds) | {} |",
            with_unit(t("rel-0.5")),
            with_unit(t("f-0.5")),
            by.get("rel-0.5").map_or("-".into(), |v| t_cell(v)),
            by.get("f-0.5").map_or("-".into(), |v| t_cell(v)),
            verdict(earlier(t("rel-0.5"), t("f-0.5")))
        );
        rows += 1;
    }
    let order = ["rel-0.5", "fix-21012", "rel-1.0", "f-0.5", "dyn-0.5"];
    let present: Vec<&str> = order.iter().copied().filter(|c| has(c)).collect();
    if present.len() >= 3 {
        let ts: Vec<u64> = present.iter().map(|c| t(c).unwrap_or(u64::MAX)).collect();
        let ours: Vec<String> = present
            .iter()
            .map(|c| format!("{} {}", paper_label(c), fmt_steps(t(c))))
            .collect();
        let _ = writeln!(
            s,
            "| Convergence order (of {}) | Rel-0.5 < Fix-21012 < Rel-1.0 < F-0.5 < Dyn-0.5 | {} | {} |",
            present.len(),
            ours.join(", "),
            verdict(ts.windows(2).all(|w| w[0] <= w[1]))
        );
        rows += 1;
    }
    for (narrow, wide) in [
        ("f-0.5", "f-1.0"),
        ("rel-0.5", "rel-1.0"),
        ("dyn-0.5", "dyn-1.0"),
        ("fix-21012", "fix-101"),
        ("fix-21012", "fix-202"),
    ] {
        if has(narrow) && has(wide) {
            let _ = writeln!(
                s,
                "| {} learns worse than {} | later or never | {} vs {} | {} |",
                paper_label(wide),
                paper_label(narrow),
                with_unit(t(wide)),
                with_unit(t(narrow)),
                verdict(earlier(t(narrow), t(wide)))
            );
            rows += 1;
        }
    }
    let full_a = spread(runs, |st| st.success_rate_pct);
    for (c, paper) in [
        ("fix-21012", 100.0),
        ("f-0.5", 100.0),
        ("dyn-0.5", 100.0),
        ("rel-0.5", 80.0),
        ("rel-1.0", 40.0),
    ] {
        if let Some((m, h, n)) = full_a.get(&(c.to_string(), "Full Route".to_string())) {
            let _ = writeln!(
                s,
                "| Full route A success of {} | {paper:.0} % | {} % ({n} seed{}) | {} |",
                paper_label(c),
                pm(*m, *h, *n, 0),
                if *n == 1 { "" } else { "s" },
                rate_verdict(*m, *h, *n, paper)
            );
            rows += 1;
        }
    }
    if rows == 0 {
        s.push_str("| (the configurations in this study test none of the claims) | | | |\n");
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(config: &str, seed: u64, rewards: &[f64]) -> RunResult {
        RunResult {
            config: config.into(),
            seed,
            curve: rewards
                .iter()
                .enumerate()
                .map(|(i, r)| CurvePoint {
                    steps: (i as u64 + 1) * 1000,
                    mean_reward: *r,
                })
                .collect(),
            eval: None,
            sections: None,
        }
    }

    fn rates_of(by: &[(&str, Option<u64>)]) -> BTreeMap<String, (Option<u64>, f64)> {
        by.iter()
            .map(|(c, t)| (c.to_string(), (*t, convergence::rate(*t))))
            .collect()
    }

    #[test]
    fn per_seed_targets_use_one_threshold_and_count_seed_wins() {
        // R_max of the seed means is 10, R_tgt 6: rel reaches it at 2,000 and 1,000 steps,
        // f at 3,000 and never.
        let runs = vec![
            run("rel-0.5", 0, &[0.0, 7.0, 10.0]),
            run("rel-0.5", 1, &[6.5, 7.0, 10.0]),
            run("f-0.5", 0, &[0.0, 1.0, 8.0]),
            run("f-0.5", 1, &[0.0, 1.0, 2.0]),
        ];
        let curves = super::super::report::mean_curves(&runs);
        let (target, by) = seed_targets(&runs, &curves);
        assert!((target - 6.0).abs() < 1e-9, "{target}");
        assert_eq!(by["rel-0.5"], vec![(0, Some(2000)), (1, Some(1000))]);
        assert_eq!(by["f-0.5"], vec![(0, Some(3000)), (1, None)]);
        assert_eq!(seed_wins(&by, "rel-0.5", "f-0.5"), (2, 2));
        assert_eq!(seed_wins(&by, "f-0.5", "rel-0.5"), (0, 2));
        let md = seed_spread_md(target, &by, &["rel-0.5".into(), "f-0.5".into()]);
        assert!(md.contains("in 2 of 2 seeds"), "{md}");
        assert!(md.contains("3000 (1 of 2 seeds)"), "{md}");
        assert!(md.contains("1500 ± "), "{md}");
    }

    #[test]
    fn an_ordering_claim_says_whether_it_holds() {
        let by = SeedTargets::new();
        let md = claims_md(
            &[],
            &rates_of(&[("rel-0.5", Some(1000)), ("f-0.5", Some(2000))]),
            &by,
        );
        assert!(
            md.contains("| Rel-0.5 reaches R_tgt before F-0.5 |"),
            "{md}"
        );
        assert!(md.contains("**holds**"), "{md}");
        let md = claims_md(
            &[],
            &rates_of(&[("rel-0.5", None), ("f-0.5", Some(2000))]),
            &by,
        );
        assert!(md.contains("**does not hold**"), "{md}");
        let md = claims_md(&[], &rates_of(&[("fix-101", Some(1))]), &by);
        assert!(md.contains("test none of the claims"), "{md}");
    }

    #[test]
    fn a_success_rate_verdict_needs_a_narrow_enough_interval() {
        assert_eq!(rate_verdict(90.0, 0.0, 1, 100.0), "**holds**");
        assert_eq!(rate_verdict(60.0, 0.0, 1, 100.0), "**does not hold**");
        assert_eq!(rate_verdict(60.0, 45.0, 3, 100.0), "**holds**");
        assert_eq!(rate_verdict(20.0, 10.0, 3, 100.0), "**does not hold**");
        assert_eq!(
            rate_verdict(50.0, 635.0, 2, 80.0),
            "undecided (interval too wide)"
        );
    }

    #[test]
    fn a_wide_range_learning_faster_is_reported_as_not_holding() {
        let md = claims_md(
            &[],
            &rates_of(&[("rel-0.5", Some(3000)), ("rel-1.0", Some(1000))]),
            &SeedTargets::new(),
        );
        assert!(
            md.contains("| Rel-1.0 learns worse than Rel-0.5 | later or never | 1000 steps vs 3000 steps | **does not hold** |"),
            "{md}"
        );
    }
}
