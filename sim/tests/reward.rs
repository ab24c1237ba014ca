//! The paper's reward terms (SPEC §5) and each termination (SPEC §6).
mod common;

use sim::reward::{reward, RewardInput};
use sim::{Command, Env, EnvConfig, Termination, VehicleParams};

fn input() -> RewardInput {
    RewardInput {
        abs_offset_m: 0.5,
        abs_heading_err: 0.1 * std::f64::consts::PI,
        speed_kmh: 15.0,
        slow_s: 0.0,
        invasions: 2,
        d0: 100.0,
        d: 25.0,
        at_goal: false,
        collision: false,
        pay_while_stopped: true,
    }
}

#[test]
fn each_term_follows_the_paper() {
    let r = reward(&input());
    assert!((r.lane - 40.0).abs() < 1e-4, "{r:?}"); // (1.5 - 0.5) * 40
    assert!((r.heading - 10.0).abs() < 1e-4); // (0.2 - 0.1) * 100
    assert_eq!(r.speed, 10.0);
    assert_eq!(r.lane_invasion, -0.5);
    assert!((r.goal_progress - 45.0).abs() < 1e-4); // 0.75 * 60
    assert_eq!(r.goal_bonus, 0.0);
    assert_eq!(r.overridden, None);
    assert!((r.total - (40.0 + 10.0 + 10.0 - 0.5 + 45.0)).abs() < 1e-3);

    let far = reward(&RewardInput {
        abs_offset_m: 2.0,
        abs_heading_err: 1.0,
        d: 120.0,
        ..input()
    });
    assert_eq!((far.lane, far.heading, far.goal_progress), (0.0, 0.0, 0.0));
    let fast = reward(&RewardInput {
        speed_kmh: 30.0,
        ..input()
    });
    assert!((fast.speed + 10.0).abs() < 1e-4); // -2 (30 - 25)
    let slow = reward(&RewardInput {
        speed_kmh: 0.5,
        slow_s: 3.0,
        ..input()
    });
    assert!((slow.speed + 6.0).abs() < 1e-4); // -2 t
    let goal = reward(&RewardInput {
        at_goal: true,
        d: 1.0,
        ..input()
    });
    assert_eq!(goal.goal_bonus, 200.0);
}

#[test]
fn standing_still_earns_only_the_stall_penalty_unless_paid_as_the_paper_does() {
    // Near the goal, stopped for 3 s: the paper pays lane, heading and progress (about 95
    // here), so stopping short of the goal pays more than reaching it.
    let stopped = RewardInput {
        speed_kmh: 0.5,
        slow_s: 3.0,
        ..input()
    };
    let paper = reward(&stopped);
    assert!(paper.lane > 0.0 && paper.goal_progress > 0.0 && paper.total > 80.0);
    let reins = reward(&RewardInput {
        pay_while_stopped: false,
        ..stopped
    });
    assert_eq!(
        (reins.lane, reins.heading, reins.goal_progress),
        (0.0, 0.0, 0.0)
    );
    assert!((reins.total - (-6.0 - 0.5)).abs() < 1e-4, "{reins:?}");
    // Moving, the two agree.
    let moving = RewardInput {
        pay_while_stopped: false,
        ..input()
    };
    assert_eq!(reward(&moving), reward(&input()));
    assert!(!EnvConfig::default().pay_while_stopped, "reins' default");
}

#[test]
fn collision_and_long_stall_override_the_total() {
    let c = reward(&RewardInput {
        collision: true,
        ..input()
    });
    assert_eq!((c.overridden, c.total), (Some(-50.0), -50.0));
    assert!(c.lane > 0.0, "terms are still reported");
    let s = reward(&RewardInput {
        speed_kmh: 0.2,
        slow_s: 10.0,
        ..input()
    });
    assert_eq!((s.speed, s.total), (-50.0, -50.0));
}

fn run(
    cfg: EnvConfig,
    route: &str,
    mut cmd: impl FnMut(&Env, u32) -> Command,
) -> (Termination, sim::Step) {
    let map = common::default_map();
    let routes = common::routes(&map);
    let mut env = Env::new(map.clone(), VehicleParams::default(), cfg);
    env.reset(routes.get(route).unwrap(), 0);
    for k in 0..20_000 {
        let c = cmd(&env, k);
        let s = env.step(c);
        if let Some(t) = s.done {
            return (t, s);
        }
    }
    panic!("no termination");
}

fn pp(env: &Env) -> Command {
    sim::driver::PurePursuit::new(env.route().unwrap()).command(env)
}

#[test]
fn goal_reached_pays_the_bonus() {
    let (t, s) = run(EnvConfig::default(), "D", |e, _| pp(e));
    assert_eq!(t, Termination::GoalReached);
    assert!(t.is_success());
    assert_eq!(s.reward.goal_bonus, 200.0);
}

#[test]
fn driving_off_the_road_is_a_collision() {
    let (t, s) = run(EnvConfig::default(), "D", |_, _| Command {
        steer: 1.0,
        throttle: 0.3,
    });
    assert_eq!(t, Termination::Collision);
    assert!(s.info.collision && s.reward.total == -50.0);
}

#[test]
fn standing_still_stalls_after_ten_seconds() {
    let (t, s) = run(EnvConfig::default(), "D", |_, _| Command {
        steer: 0.0,
        throttle: 0.0,
    });
    assert_eq!(t, Termination::Stalled);
    assert_eq!(s.info.steps, 100);
    assert_eq!(s.reward.total, -50.0);
}

#[test]
fn offset_and_overspeed_limits_are_settings() {
    let cfg = EnvConfig {
        offset_limit_m: 0.5,
        ..EnvConfig::default()
    };
    let (t, _) = run(cfg, "D", |e, _| Command {
        steer: 0.05,
        ..pp(e)
    });
    assert_eq!(t, Termination::OffsetExceeded);
    let cfg = EnvConfig {
        overspeed_kmh: 12.0,
        ..EnvConfig::default()
    };
    let (t, s) = run(cfg, "D", |e, _| pp(e));
    assert_eq!(t, Termination::Overspeed);
    assert!(s.info.speed_kmh > 12.0);
}

#[test]
fn passed_goal_and_time_limit() {
    // Creeping forward then stopping: no new minimum for passed_goal_steps.
    let cfg = EnvConfig {
        passed_goal_steps: 30,
        ..EnvConfig::default()
    };
    let (t, _) = run(cfg, "D", |e, k| {
        if k < 40 {
            pp(e)
        } else {
            Command {
                steer: 0.0,
                throttle: 0.0,
            }
        }
    });
    assert_eq!(t, Termination::PassedGoal);
    let cfg = EnvConfig {
        time_limit_s: 5.0,
        ..EnvConfig::default()
    };
    let (t, s) = run(cfg, "A", |e, _| pp(e));
    assert_eq!((t, s.info.steps), (Termination::TimeLimit, 50));
}

#[test]
fn lane_invasions_count_each_crossing_once() {
    // Weave across the right lane's edge a few times (slowly, staying on the road).
    let map = common::default_map();
    let routes = common::routes(&map);
    let mut env = common::env(&map);
    env.reset(routes.get("D").unwrap(), 0);
    let mut last = 0;
    let mut steps_over = 0;
    for k in 0..300u32 {
        let target = if (k / 50) % 2 == 1 { 1.3 } else { 0.0 }; // metres left of the lane centre
        let p = env.project();
        let steer = (0.3 * (p.offset - target)
            + 1.5 * sim::track::wrap(env.pose().yaw - p.heading))
        .clamp(-0.3, 0.3);
        let s = env.step(Command {
            steer: steer as f32,
            throttle: 0.2,
        });
        assert!(s.done.is_none(), "{:?} at {k}", s.done);
        assert!(s.info.lane_invasions >= last && s.info.lane_invasions <= last + 1);
        if s.info.lane_invasions > last {
            assert!(s.reward.lane_invasion < 0.0);
        }
        steps_over += usize::from(s.info.lane_offset_m > 0.9);
        last = s.info.lane_invasions;
    }
    assert!(steps_over > 20, "the weave crossed the edge for a while");
    assert_eq!(last, 3, "three excursions, three invasions");
}
