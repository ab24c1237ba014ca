//! Throughput figures for `reins bench` and the criterion bench.

use std::sync::Arc;
use std::time::Instant;

use crate::driver::PurePursuit;
use crate::env::{Env, EnvConfig};
use crate::map::Map;
use crate::route::{Route, RouteSet};
use crate::vehicle::VehicleParams;

/// Env steps per second on one thread, BEV frame and reward included: the
/// reference driver drives `route` over and over (reset when an episode
/// ends) for `steps` steps. The driver's own cost (one projection, a few
/// flops) is included; it is small next to the frame.
pub fn steps_per_second_on(map: Arc<Map>, route: &Route, steps: u64) -> f64 {
    let mut env = Env::new(map, VehicleParams::default(), EnvConfig::default());
    let driver = PurePursuit::new(route);
    env.reset(route, 0);
    let mut checksum = 0u64;
    let t = Instant::now();
    for i in 0..steps {
        let step = env.step(driver.command(&env));
        checksum = checksum.wrapping_add(u64::from(step.obs.frame[i as usize % 4096 * 3]));
        if step.done.is_some() {
            env.reset(route, i);
        }
    }
    let secs = t.elapsed().as_secs_f64();
    std::hint::black_box(checksum);
    steps as f64 / secs
}

/// [`steps_per_second_on`] for the map's training route A (its first route
/// if it has no A), with the map's embedded routes.
pub fn sim_steps_per_second(map: Arc<Map>, steps: u64) -> Result<f64, crate::SimError> {
    let routes = RouteSet::default_for(&map)?;
    let route = routes
        .get("A")
        .or(routes.routes().first())
        .cloned()
        .ok_or_else(|| crate::SimError::Route {
            path: map.source().to_path_buf(),
            route: "A".into(),
            reason: "the map has no routes".into(),
        })?;
    Ok(steps_per_second_on(map, &route, steps))
}
