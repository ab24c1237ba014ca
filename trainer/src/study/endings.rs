//! The study's endings table: how every run's evaluation episodes ended (`crate::endings`),
//! so a reader can tell a method that cannot steer from one whose greedy policy will not
//! start from rest.

use std::fmt::Write as _;

use crate::endings::{count, table_md, Ending};
use crate::study::report::{paper_label, paper_order, RunResult};

/// The section: one row per run (methods in the paper's order, then seeds) and a summary of
/// how many failures are stalls. Empty when no run has per-episode results.
pub fn endings_md(runs: &[RunResult], dt_s: f32) -> String {
    let mut rows = Vec::new();
    for c in paper_order(runs.iter().map(|r| &r.config)) {
        let mut of_c: Vec<&RunResult> = runs.iter().filter(|r| r.config == c).collect();
        of_c.sort_by_key(|r| r.seed);
        for r in of_c {
            let Some(e) = r.eval.as_ref().filter(|e| !e.episodes.is_empty()) else {
                continue;
            };
            rows.push((
                format!("{} s{}", paper_label(&c), r.seed),
                count(&e.episodes, dt_s),
            ));
        }
    }
    if rows.is_empty() {
        return String::new();
    }
    let total = |e: Ending| -> u32 {
        rows.iter()
            .map(|(_, c)| c.get(&e).copied().unwrap_or(0))
            .sum()
    };
    let episodes: u32 = rows.iter().map(|(_, c)| c.values().sum::<u32>()).sum();
    let failed = episodes - total(Ending::Goal);
    let (start, way) = (
        total(Ending::StalledAtStart),
        total(Ending::StoppedOnTheWay),
    );
    let mut s = String::from("## How the evaluation episodes ended\n\n");
    let _ = writeln!(
        s,
        "Per run, over its 11 routes x 5 episodes. Of {failed} failed episodes (of {episodes}), \
         {} are stalls: {start} stalled at start (the car never reached 1 km/h) and {way} \
         stopped on the way. A stall is a speed failure, not a steering one: under \
         deterministic evaluation a policy whose most probable action at rest is a coasting \
         one (throttle 0) never moves again, whatever it learned about the road.\n",
        start + way
    );
    s.push_str(&table_md("run", &rows));
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::{EpisodeOutcome, EvalReport};

    fn episode(route: &str, termination: &str, steps: u32) -> EpisodeOutcome {
        EpisodeOutcome {
            route: route.into(),
            category: "Straight".into(),
            episode: 0,
            success: termination == "GoalReached",
            termination: termination.into(),
            steps,
            reward: 0.0,
            lane_dev_m: 0.0,
            junctions: Vec::new(),
            trajectory: Vec::new(),
            evidence: Vec::new(),
        }
    }

    fn run(config: &str, seed: u64, episodes: Vec<EpisodeOutcome>) -> RunResult {
        RunResult {
            config: config.into(),
            seed,
            curve: Vec::new(),
            eval: Some(EvalReport {
                policy_label: config.into(),
                policy_crc: "0x0".into(),
                map: "town07".into(),
                routes: Vec::new(),
                categories: Vec::new(),
                junctions: Vec::new(),
                episodes,
            }),
            sections: None,
        }
    }

    #[test]
    fn stalls_are_counted_apart_from_other_failures_per_run() {
        let runs = vec![
            run(
                "rel-0.5",
                1,
                vec![
                    episode("A", "GoalReached", 900),
                    episode("D", "Stalled", 100),
                ],
            ),
            run(
                "f-0.5",
                0,
                vec![episode("A", "Stalled", 1527), episode("D", "Collision", 40)],
            ),
        ];
        let md = endings_md(&runs, 0.1);
        assert!(
            md.contains("Of 3 failed episodes (of 4), 2 are stalls: 1 stalled at start"),
            "{md}"
        );
        // Paper order puts F-0.5 before Rel-0.5.
        let f = md.find("| F-0.5 s0 |").expect("F-0.5 row");
        let r = md.find("| Rel-0.5 s1 |").expect("Rel-0.5 row");
        assert!(f < r, "{md}");
        assert!(md.contains("| Rel-0.5 s1 | 2 | 1 | 1 | 0 | 0 |"), "{md}");
    }

    #[test]
    fn runs_without_episodes_give_no_section() {
        assert_eq!(endings_md(&[run("rel-0.5", 0, Vec::new())], 0.1), "");
    }
}
