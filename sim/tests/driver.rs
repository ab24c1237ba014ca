//! The bar: the reference driver completes every route of the default
//! map and of Town07 with no collision and a mean lane deviation under 0.3 m.
mod common;

use std::sync::Arc;

use sim::Map;

fn drive_all(map: &Arc<Map>) {
    let routes = common::routes(map);
    let mut env = common::env(map);
    let mut failures = Vec::new();
    for r in routes.routes() {
        let rep = sim::driver::drive(&mut env, r, 0);
        if !(rep.success && rep.collisions == 0 && rep.lane_dev_m < 0.3) {
            failures.push(format!("{rep:?}"));
        }
        // An episode ends at the goal, not by running out the clock.
        assert!(u64::from(rep.steps) < 6000, "{rep:?}");
    }
    assert!(
        failures.is_empty(),
        "{} on {}:\n{}",
        failures.len(),
        map.name(),
        failures.join("\n")
    );
}

#[test]
fn reference_driver_completes_every_default_route() {
    drive_all(&common::default_map());
}

#[test]
fn reference_driver_completes_every_town07_route() {
    drive_all(&common::town07());
}

#[test]
fn cursor_projection_matches_the_global_projection_along_a_drive() {
    // The optimised (cursor) lane query against the reference (whole-route scan).
    let map = common::town07();
    let routes = common::routes(&map);
    let route = routes.get("A").unwrap();
    let mut n = 0;
    sim::driver::drive_with(&mut common::env(&map), route, 0, |step| {
        let p = [step.info.pose.x, step.info.pose.y];
        let global = route.path.project_global(p);
        assert!(
            (f64::from(step.info.lane_offset_m).abs() - global.offset.abs()).abs() < 1e-4,
            "step {}: cursor {} vs global {}",
            step.info.steps,
            step.info.lane_offset_m,
            global.offset
        );
        n += 1;
    });
    assert!(n > 1000);
}

#[test]
fn drive_report_serialises_with_the_cli_keys() {
    let map = common::default_map();
    let routes = common::routes(&map);
    let rep = sim::driver::drive(&mut common::env(&map), routes.get("D").unwrap(), 0);
    let v = serde_json::to_value(&rep).unwrap();
    for k in [
        "route",
        "category",
        "success",
        "steps",
        "lane_dev_m",
        "collisions",
    ] {
        assert!(v.get(k).is_some(), "missing {k} in {v}");
    }
    assert_eq!(v["route"], "D");
}

#[test]
fn training_starts_with_noise_are_drivable() {
    // Start noise (±0.5 m, ±0.1 rad) must not start a car off the road: the
    // reference driver recovers and finishes every training section.
    for map in [common::default_map(), common::town07()] {
        let routes = common::routes(&map);
        let cfg = sim::EnvConfig {
            start_noise: true,
            ..sim::EnvConfig::default()
        };
        let mut env = sim::Env::new(map.clone(), sim::VehicleParams::default(), cfg);
        for name in ["B1", "B2", "B3", "B4"] {
            for seed in 0..3 {
                let rep = sim::driver::drive(&mut env, routes.get(name).unwrap(), seed);
                assert!(
                    rep.success && rep.collisions == 0,
                    "{} {name} seed {seed}: {rep:?}",
                    map.name()
                );
            }
        }
    }
}
