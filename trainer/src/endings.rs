//! How evaluation episodes end, one step finer than the simulator's termination reasons.
//!
//! The paper's success rate counts only `GoalReached`; everything else is a failure. Split by
//! cause, the failures tell different stories: a policy that leaves the road cannot steer,
//! one that stalls cannot hold its speed. A stall (SPEC §6: below 1 km/h for 10 s) is split
//! once more, into **stalled at start** (the car never reached 1 km/h: the episode is exactly
//! the stall time long, because the slow-time counter restarts whenever the car is faster)
//! and **stopped on the way** (it drove, slowed, and stayed stopped). With the paper's
//! throttle set {0, 0.2} a car at rest moves only if the policy's most probable action at
//! rest is a throttle one; under deterministic evaluation a policy that prefers coasting
//! there never starts, whatever it learned about steering.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use sim::reward::{Termination, STALL_S};

use crate::eval::{EpisodeOutcome, TEST_ROUTES};

/// Why an evaluation episode ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Ending {
    /// Within the goal radius: the only success.
    Goal,
    /// Below 1 km/h for the stall time from the first step: the car never started.
    StalledAtStart,
    /// Drove, then stayed below 1 km/h for the stall time.
    StoppedOnTheWay,
    /// The footprint left the drivable surface.
    LeftRoad,
    /// |lane offset| above the limit.
    OffLane,
    /// Above the speed limit.
    Overspeed,
    /// No progress towards the goal for too long (overshot it or circled).
    PassedGoal,
    /// The episode's time limit.
    TimeLimit,
    /// A termination name this build does not know (an eval.json from another version).
    Unknown,
}

/// Every ending, in table order.
pub const ENDINGS: [Ending; 9] = [
    Ending::Goal,
    Ending::StalledAtStart,
    Ending::StoppedOnTheWay,
    Ending::LeftRoad,
    Ending::OffLane,
    Ending::Overspeed,
    Ending::PassedGoal,
    Ending::TimeLimit,
    Ending::Unknown,
];

impl Ending {
    /// Classifies an episode from its termination (the simulator's `Debug` name, as eval.json
    /// stores it), its length in steps and the control period.
    pub fn of(termination: &str, steps: u32, dt_s: f32) -> Ending {
        let t: Option<Termination> =
            serde_json::from_value(serde_json::Value::String(termination.to_string())).ok();
        match t {
            Some(Termination::GoalReached) => Ending::Goal,
            Some(Termination::Stalled) => {
                // Half a step of slack: the stall fires on the step the slow time reaches
                // STALL_S, so a car that never started ends on exactly that step.
                if f64::from(steps) * f64::from(dt_s) <= STALL_S + 0.5 * f64::from(dt_s) {
                    Ending::StalledAtStart
                } else {
                    Ending::StoppedOnTheWay
                }
            }
            Some(Termination::Collision) => Ending::LeftRoad,
            Some(Termination::OffsetExceeded) => Ending::OffLane,
            Some(Termination::Overspeed) => Ending::Overspeed,
            Some(Termination::PassedGoal) => Ending::PassedGoal,
            Some(Termination::TimeLimit) => Ending::TimeLimit,
            None => Ending::Unknown,
        }
    }

    /// The column heading.
    pub fn name(self) -> &'static str {
        match self {
            Ending::Goal => "goal",
            Ending::StalledAtStart => "stalled at start",
            Ending::StoppedOnTheWay => "stopped on the way",
            Ending::LeftRoad => "left the road",
            Ending::OffLane => "off lane",
            Ending::Overspeed => "overspeed",
            Ending::PassedGoal => "passed goal",
            Ending::TimeLimit => "time limit",
            Ending::Unknown => "unknown",
        }
    }
}

/// Counts per ending.
pub type Counts = BTreeMap<Ending, u32>;

/// Counts the endings of `episodes` (control period `dt_s`).
pub fn count<'a>(episodes: impl IntoIterator<Item = &'a EpisodeOutcome>, dt_s: f32) -> Counts {
    let mut c = Counts::new();
    for e in episodes {
        *c.entry(Ending::of(&e.termination, e.steps, dt_s))
            .or_default() += 1;
    }
    c
}

/// A Markdown table: one row per `(name, counts)`, one column per ending that occurs in any
/// row (so a table of successes only stays narrow), plus the row's episode count.
pub fn table_md(first: &str, rows: &[(String, Counts)]) -> String {
    let cols: Vec<Ending> = ENDINGS
        .into_iter()
        .filter(|e| rows.iter().any(|(_, c)| c.get(e).copied().unwrap_or(0) > 0))
        .collect();
    let mut s = format!("| {first} | episodes |");
    for e in &cols {
        let _ = write!(s, " {} |", e.name());
    }
    s.push_str("\n|---|---:|");
    for _ in &cols {
        s.push_str("---:|");
    }
    s.push('\n');
    for (name, c) in rows {
        let n: u32 = c.values().sum();
        let _ = write!(s, "| {name} | {n} |");
        for e in &cols {
            let _ = write!(s, " {} |", c.get(e).copied().unwrap_or(0));
        }
        s.push('\n');
    }
    s
}

/// The per-route endings section of eval.md.
pub fn eval_section_md(episodes: &[EpisodeOutcome], dt_s: f32) -> String {
    let rows: Vec<(String, Counts)> = TEST_ROUTES
        .iter()
        .filter(|r| episodes.iter().any(|e| e.route == **r))
        .map(|r| {
            (
                r.to_string(),
                count(episodes.iter().filter(|e| e.route == *r), dt_s),
            )
        })
        .collect();
    if rows.is_empty() {
        return String::new();
    }
    format!(
        "### Endings\n\nHow each route's episodes ended. *Stalled at start*: the car never \
         reached 1 km/h (the policy's most probable action at rest is a coasting one); \
         *stopped on the way*: it drove, then stayed below 1 km/h for 10 s.\n\n{}\n",
        table_md("route", &rows)
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stall_of_exactly_the_stall_time_is_a_stall_at_start() {
        assert_eq!(Ending::of("Stalled", 100, 0.1), Ending::StalledAtStart);
        assert_eq!(Ending::of("Stalled", 101, 0.1), Ending::StoppedOnTheWay);
        assert_eq!(Ending::of("Stalled", 1527, 0.1), Ending::StoppedOnTheWay);
    }

    #[test]
    fn every_termination_name_maps_to_its_ending() {
        for (t, e) in [
            (Termination::GoalReached, Ending::Goal),
            (Termination::Collision, Ending::LeftRoad),
            (Termination::OffsetExceeded, Ending::OffLane),
            (Termination::Overspeed, Ending::Overspeed),
            (Termination::PassedGoal, Ending::PassedGoal),
            (Termination::TimeLimit, Ending::TimeLimit),
        ] {
            // eval.json stores the Debug name.
            assert_eq!(Ending::of(&format!("{t:?}"), 500, 0.1), e, "{t:?}");
        }
        assert_eq!(Ending::of("Teleported", 5, 0.1), Ending::Unknown);
    }

    #[test]
    fn the_table_shows_only_endings_that_occur() {
        let mut a = Counts::new();
        a.insert(Ending::Goal, 3);
        a.insert(Ending::StalledAtStart, 2);
        let md = table_md("route", &[("A".into(), a)]);
        assert!(
            md.contains("| route | episodes | goal | stalled at start |"),
            "{md}"
        );
        assert!(md.contains("| A | 5 | 3 | 2 |"), "{md}");
        assert!(!md.contains("time limit"), "{md}");
    }
}
