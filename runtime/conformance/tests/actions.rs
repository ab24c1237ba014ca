//! Property tests of the action-space rules (SPEC §1) in `runtime::actions`.
use proptest::prelude::*;
use runtime::actions::{ActionConfig, MaskKind, SteerState, REL_DELTAS, THROTTLES};

fn any_config() -> impl Strategy<Value = ActionConfig> {
    (0u8..9).prop_map(|i| ActionConfig::from_id(i).unwrap())
}

/// A reachable steering state for `c`: any value of its range (Rel/Dyn) or of its grid.
fn states(c: ActionConfig) -> Vec<SteerState> {
    let (lo, hi) = c.steer_range();
    (lo..=hi).map(|t| SteerState { steer_tenths: t }).collect()
}

#[test]
fn counts_match_spec_table() {
    let expect = [22, 42, 6, 6, 10, 22, 42, 10, 10];
    for (c, n) in ActionConfig::ALL.iter().zip(expect) {
        assert_eq!(c.action_count(), n, "{}", c.label());
        assert_eq!(ActionConfig::from_label(c.label()), Some(*c));
        assert_eq!(ActionConfig::from_label(c.paper_label()), Some(*c));
        assert_eq!(ActionConfig::from_id(c.id()), Some(*c));
    }
    assert_eq!(ActionConfig::from_label("rel-0.7"), None);
}

#[test]
fn fixed_grids_are_the_papers() {
    let vals = |c: ActionConfig| {
        (0..c.steer_count())
            .map(|i| c.steer_value(i))
            .collect::<Vec<_>>()
    };
    assert_eq!(vals(ActionConfig::Fix101), [-1, 0, 1]);
    assert_eq!(vals(ActionConfig::Fix202), [-2, 0, 2]);
    assert_eq!(vals(ActionConfig::Fix21012), [-2, -1, 0, 1, 2]);
    assert_eq!(vals(ActionConfig::Rel05), REL_DELTAS);
    assert_eq!(vals(ActionConfig::F05), (-5..=5).collect::<Vec<i8>>());
    assert_eq!(vals(ActionConfig::Dyn10), (-10..=10).collect::<Vec<i8>>());
}

#[test]
fn dynamic_valid_set_equals_spec_formula() {
    for c in [ActionConfig::Dyn05, ActionConfig::Dyn10] {
        let s_n = c.steer_count();
        for st in 0..s_n {
            let state = SteerState {
                steer_tenths: c.steer_value(st),
            };
            let m = c.mask(state);
            let expected: Vec<usize> = if st == 0 {
                vec![0, 1, 2]
            } else if st == s_n - 1 {
                vec![s_n - 3, s_n - 2, s_n - 1]
            } else {
                (0..s_n).filter(|i| i.abs_diff(st) <= 2).collect()
            };
            let got: Vec<usize> = (0..s_n).filter(|i| m.valid[i * THROTTLES]).collect();
            assert_eq!(got, expected, "{} s_t={st}", c.label());
            for i in 0..s_n {
                assert_eq!(m.valid[i * THROTTLES], m.valid[i * THROTTLES + 1]);
            }
        }
    }
}

#[test]
fn relative_masks_exactly_the_deltas_leaving_the_range() {
    for c in [ActionConfig::Rel05, ActionConfig::Rel10] {
        let (lo, hi) = c.steer_range();
        for s in states(c) {
            let m = c.mask(s);
            for (di, d) in REL_DELTAS.iter().enumerate() {
                let next = s.steer_tenths + d;
                assert_eq!(
                    m.valid[di * THROTTLES],
                    lo <= next && next <= hi,
                    "{} s={s:?} d={d}",
                    c.label()
                );
            }
        }
        // At the bound both deltas toward it are masked, one step inside only the +-0.2.
        assert_eq!(
            c.mask(SteerState { steer_tenths: hi }).count(),
            3 * THROTTLES
        );
        assert_eq!(
            c.mask(SteerState {
                steer_tenths: hi - 1
            })
            .count(),
            4 * THROTTLES
        );
    }
}

#[test]
fn episode_start_dynamic_is_centred_on_zero() {
    let m = ActionConfig::Dyn05.mask(ActionConfig::Dyn05.initial_state());
    let valid_steer: Vec<i8> = (0..11)
        .filter(|i| m.valid[i * 2])
        .map(|i| ActionConfig::Dyn05.steer_value(i))
        .collect();
    assert_eq!(valid_steer, [-2, -1, 0, 1, 2]);
}

proptest! {
    #[test]
    fn mask_never_all_false_and_valid_actions_stay_in_range(c in any_config(), steps in proptest::collection::vec(0usize..64, 1..60)) {
        let (lo, hi) = c.steer_range();
        let mut s = c.initial_state();
        for pick in steps {
            let m = c.mask(s);
            prop_assert!(m.count() > 0);
            prop_assert_eq!(m.len as usize, c.action_count());
            // Choose the pick-th valid action (wrapping): only valid actions are taken.
            let valid: Vec<usize> = (0..c.action_count()).filter(|a| m.valid[*a]).collect();
            let a = valid[pick % valid.len()];
            let (d, next) = c.apply(s, a);
            prop_assert!(lo <= d.steer_tenths && d.steer_tenths <= hi);
            prop_assert!(d.throttle_milli == 0 || d.throttle_milli == 200);
            if c.mask_kind() == MaskKind::Dynamic {
                // A valid dynamic move changes steering by at most 0.2.
                prop_assert!((d.steer_tenths - s.steer_tenths).abs() <= 2);
            }
            s = next;
        }
    }
}

proptest! {
    /// The standstill rule keeps every steering choice of the paper's mask and only drops
    /// coasting, and only below 1 km/h; without the rule the speed changes nothing.
    #[test]
    fn the_standstill_rule_masks_coasting_at_rest_only(c in any_config(), steps in proptest::collection::vec(0usize..64, 0..30), speed in 0.0f32..1.0) {
        let mut s = c.initial_state();
        for pick in steps {
            let valid: Vec<usize> = (0..c.action_count()).filter(|a| c.mask(s).valid[*a]).collect();
            s = c.apply(s, valid[pick % valid.len()]).1;
        }
        let paper = c.mask(s);
        prop_assert_eq!(c.mask_in(s, false, speed), paper);
        let ruled = c.mask_in(s, true, speed);
        prop_assert!(ruled.count() > 0);
        for a in 0..c.action_count() {
            let coast = a % 2 == 0;
            let want = paper.valid[a] && !(coast && speed < runtime::actions::STANDSTILL_SPEED);
            prop_assert_eq!(ruled.valid[a], want, "action {} at speed {}", a, speed);
        }
    }
}

#[test]
fn the_standstill_threshold_is_one_kmh_and_nan_is_not_at_rest() {
    use runtime::actions::at_standstill;
    assert!(at_standstill(0.0));
    assert!(at_standstill(0.99 / 50.0));
    assert!(!at_standstill(1.0 / 50.0));
    assert!(!at_standstill(f32::NAN));
}

#[test]
fn argmax_valid_takes_the_first_largest_valid_logit() {
    use runtime::actions::argmax_valid;
    // The largest logit is masked; of the tied valid ones the lowest index wins.
    assert_eq!(
        argmax_valid(&[5, 9, 5, 7, 7], &[true, false, true, true, true]),
        3
    );
    assert_eq!(argmax_valid(&[1.0f32, 2.0, 2.0], &[true, true, true]), 1);
    assert_eq!(argmax_valid(&[-3i32, -1], &[true, false]), 0);
    // The float and int32 paths agree on the same ordering.
    let f = [0.25f32, -1.0, 0.75, 0.75];
    let q = [25i32, -100, 75, 75];
    let m = [true, true, true, false];
    assert_eq!(argmax_valid(&f, &m), argmax_valid(&q, &m));
}
