//! The shipped policies (fixtures/policies/) drive: through the integer runtime, each must
//! complete a route with a junction turn, deterministically, on a fresh clone with no training.
//! A failure means a change of the simulator, the runtime or the observation broke a trained
//! policy (the eval tables in results/driving/ show how it drove when it was shipped): find
//! the regression, or retrain with `bash scripts/train-driving.sh town07|generalist` and say
//! why in the commit.

use std::path::Path;
use std::sync::Arc;

use runtime::Policy;
use sim::{Env, EnvConfig, RouteSet, VehicleParams};

/// (policy file, map, route, the junction turn it must take there).
const CASES: [(&str, &str, &str); 2] = [
    ("town07-rel-0.5.rpol", "town07", "K"),
    ("generalist-rel-0.5.rpol", "town01", "I"),
];

#[test]
fn each_shipped_policy_completes_a_route_with_a_junction_turn() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures/policies");
    for (file, map_name, route_name) in CASES {
        let path = dir.join(file);
        let bytes = std::fs::read(&path)
            .unwrap_or_else(|e| panic!("{}: {e} (the shipped policy is missing)", path.display()));
        let map = Arc::new(sim::maps::load(map_name).expect("map from ../shared/maps"));
        let routes = RouteSet::default_for(&map).unwrap();
        let route = routes.get(route_name).unwrap();
        assert!(
            route
                .junctions()
                .iter()
                .any(|j| j.turn != sim::junction::Turn::Straight),
            "{map_name} route {route_name} turns at a junction"
        );
        let mut arena = vec![0u8; Policy::arena_bytes(&bytes).unwrap()];
        let mut policy = Policy::new(&bytes, &mut arena).unwrap();
        let cfg = EnvConfig {
            start_noise: false,
            ..EnvConfig::default()
        };
        let mut env = Env::new(map.clone(), VehicleParams::default(), cfg);
        let o = trainer::eval::run_episode(&mut policy, &mut env, route, 0, 0);
        assert!(
            o.success,
            "{file} on {map_name} route {route_name}: {} after {} steps; junctions {:?}",
            o.termination,
            o.steps,
            o.junctions.iter().map(|j| j.outcome).collect::<Vec<_>>()
        );
        assert!(
            o.lane_dev_m < 0.3,
            "{file}: lane deviation {:.3} m",
            o.lane_dev_m
        );
    }
}
