//! Any command sequence, however wild, gives finite observations and reward
//! terms in their documented ranges, and never panics.
mod common;

use proptest::prelude::*;
use sim::Command;

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]
    #[test]
    fn random_commands_keep_outputs_finite_and_in_range(
        cmds in proptest::collection::vec((proptest::num::f32::ANY, proptest::num::f32::ANY), 1..200),
        route in 0usize..15,
    ) {
        let map = common::default_map();
        let routes = common::routes(&map);
        let route = &routes.routes()[route];
        let mut env = common::env(&map);
        env.reset(route, 1);
        for (steer, throttle) in cmds {
            let s = env.step(Command { steer, throttle });
            let [thr, v, st, off, head] = s.obs.scalars;
            prop_assert!((0.0..=1.0).contains(&thr) && (0.0..=1.0).contains(&v));
            prop_assert!((-1.0..=1.0).contains(&st) && (-1.0..=1.0).contains(&off) && (-1.0..=1.0).contains(&head));
            let r = s.reward;
            for t in [r.lane, r.heading, r.speed, r.lane_invasion, r.goal_progress, r.goal_bonus, r.total] {
                prop_assert!(t.is_finite());
            }
            prop_assert!(s.info.pose.x.is_finite() && s.info.speed_kmh >= 0.0);
            if s.done.is_some() {
                break;
            }
        }
    }
}
