//! Closed-loop check of a trained run's float network (no quantization) on the evaluation
//! routes, beside its exported integer policy: which episodes each completes. Tells a
//! faithful export that fails a route (the float policy fails it too) from a lossy one.
//!
//! ```text
//! cargo run --release -p trainer --example float_eval -- RUN [POLICY.rpol]
//! ```
use runtime::Policy;
use sim::{Command, Env, EnvConfig};
use trainer::calib::{FloatPolicy, Rules};
use trainer::eval::TEST_ROUTES;
use trainer::export::from_run::load_float_net;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let run = std::path::PathBuf::from(&args[1]);
    let (spec, net, _) = load_float_net(&run).unwrap();
    let config = spec.action_config().unwrap();
    let rules = Rules {
        config,
        standstill: spec.standstill_throttle,
    };
    let (map, routes) = trainer::sim_env::load_map(spec.map.as_deref()).unwrap();
    let cfg = EnvConfig {
        start_noise: false,
        ..EnvConfig::default()
    };
    let mut env = Env::new(map, sim::VehicleParams::default(), cfg);
    let policy = args.get(2).map(|p| std::fs::read(p).unwrap());
    for name in TEST_ROUTES {
        let route = routes.get(name).unwrap();
        // Float: the most probable valid action, as calibration rollouts choose, masked by
        // the rules the run trained with.
        let mut obs = env.reset(route, 0);
        let mut p = FloatPolicy::new(&net, rules);
        let mut steps = 0;
        let float = loop {
            let d = p.step(&obs.frame[..], &obs.scalars).command;
            let s = env.step(Command {
                steer: d.steer(),
                throttle: d.throttle(),
            });
            steps += 1;
            obs = s.obs;
            if let Some(t) = s.done {
                break (t.is_success(), steps, format!("{t:?}"));
            }
        };
        let int = policy.as_ref().map(|bytes| {
            let mut arena = vec![0u8; Policy::arena_bytes(bytes).unwrap()];
            let mut p = Policy::new(bytes, &mut arena).unwrap();
            let o = trainer::eval::run_episode(&mut p, &mut env, route, 0, 0);
            (o.success, o.steps, o.termination)
        });
        println!("{name}: float {float:?}  integer {int:?}");
    }
}
