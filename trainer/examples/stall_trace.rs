//! Why a deterministic episode stops: drives one test route with a policy file through the
//! runtime (as `reins eval` does) and prints, every `EVERY` steps and for the last 30, the
//! speed, the chosen action, and the policy's softmax split into the joint argmax and the
//! marginal probability of throttle 0.2 over the valid actions. A car that stalls while the
//! marginal says "throttle" is the joint argmax's artefact; one that stalls while the marginal
//! says "coast" is what the policy learned.
//!
//! ```text
//! cargo run --release -p trainer --example stall_trace -- POLICY.rpol MAP ROUTE [EVERY]
//! ```
use runtime::Policy;
use sim::{Command, Env, EnvConfig};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 4 {
        eprintln!("usage: stall_trace POLICY.rpol MAP ROUTE [EVERY]");
        std::process::exit(2);
    }
    let bytes = std::fs::read(&args[1]).expect("policy file readable");
    let (map, routes) = trainer::sim_env::load_map(Some(&args[2])).expect("map loads");
    let route = routes
        .get(&args[3])
        .expect("route in the map's routes file");
    let every: u32 = args
        .get(4)
        .map_or(50, |s| s.parse().expect("EVERY is a number"));
    let mut arena = vec![0u8; Policy::arena_bytes(&bytes).unwrap()];
    let mut policy = Policy::new(&bytes, &mut arena).unwrap();
    let cfg = EnvConfig {
        start_noise: false,
        ..EnvConfig::default()
    };
    let mut env = Env::new(map, sim::VehicleParams::default(), cfg);
    policy.reset();
    let mut obs = env.reset(route, 0);
    let mut rows = Vec::new();
    let (mut thr_steps, mut steps) = (0u32, 0u32);
    let end = loop {
        let d = policy.step(&obs.frame, &obs.scalars);
        // The logits tensor's scale turns the int32 logits into the float network's.
        let io = policy.file().header.io.logits;
        let scale = policy.file().tensors()[io as usize].scale;
        let logits = d.logits();
        let valid: Vec<usize> = (0..logits.len()).filter(|&a| d.mask.valid[a]).collect();
        let mx = valid.iter().map(|&a| logits[a]).max().unwrap();
        let w: Vec<f64> = valid
            .iter()
            .map(|&a| (f64::from(logits[a] - mx) * f64::from(scale)).exp())
            .collect();
        let z: f64 = w.iter().sum();
        let p_thr: f64 = valid
            .iter()
            .zip(&w)
            .filter(|(&a, _)| a % 2 == 1)
            .map(|(_, w)| w / z)
            .sum();
        let p_best = w.iter().cloned().fold(0.0, f64::max) / z;
        let s = env.step(Command {
            steer: d.steer,
            throttle: d.throttle,
        });
        steps += 1;
        if d.throttle > 0.0 {
            thr_steps += 1;
        }
        rows.push(format!(
            "{:>5} v={:>5.2} km/h steer={:+.1} thr={:.1} p(best)={:.3} p(thr 0.2 marginal)={:.3}",
            steps, s.info.speed_kmh, d.steer, d.throttle, p_best, p_thr
        ));
        if steps % every == 0 {
            println!("{}", rows.last().unwrap());
        }
        obs = s.obs;
        if let Some(t) = s.done {
            break t;
        }
    };
    println!("-- last 30 steps");
    for r in rows.iter().rev().take(30).rev() {
        println!("{r}");
    }
    println!(
        "ended {end} after {steps} steps; throttle 0.2 chosen on {thr_steps} ({:.1} %)",
        100.0 * f64::from(thr_steps) / f64::from(steps)
    );
}
