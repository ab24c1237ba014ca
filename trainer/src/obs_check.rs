//! A policy runs only on observations built the way it was trained on: the policy file's
//! `observation.features` (route band, signed scalars) must be what this simulator draws.

use model_format::obs_features;

/// What `sim` builds today: the route as a lane-wide band, signed offset and heading.
pub const SIM_FEATURES: u8 = obs_features::OBSERVATION;

/// A policy trained on other observations than the simulator's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error(
    "the policy was trained on observations with {} and this simulator builds {}; \
     retrain it (or export it again from a run of this version)",
    describe(*found),
    describe(*expected)
)]
pub struct ObservationMismatch {
    /// The simulator's features.
    pub expected: u8,
    /// The policy file's.
    pub found: u8,
}

/// The features in words.
pub fn describe(features: u8) -> String {
    let route = if features & obs_features::ROUTE_BAND != 0 {
        "a lane-wide route band"
    } else {
        "a one-pixel route line"
    };
    let scalars = if features & obs_features::SIGNED_SCALARS != 0 {
        "signed offset and heading"
    } else {
        "unsigned offset and heading"
    };
    format!("{route} and {scalars}")
}

/// Ok when a policy with `features` can run on the simulator's observations.
/// The standstill bit is an action rule, not part of the observation: it is ignored here.
pub fn check(features: u8) -> Result<(), ObservationMismatch> {
    let features = features & obs_features::OBSERVATION;
    if features == SIM_FEATURES {
        Ok(())
    } else {
        Err(ObservationMismatch {
            expected: SIM_FEATURES,
            found: features,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_policy_of_the_paper_observation_is_refused_with_what_differs() {
        assert!(check(SIM_FEATURES).is_ok());
        let e = check(0).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("one-pixel route line") && msg.contains("lane-wide route band"),
            "{msg}"
        );
        assert!(msg.contains("unsigned offset"), "{msg}");
    }
}
