//! How sensitive is a trained policy's choice to int8 rounding, and where? A fake-quantization
//! study on held-out rollouts of the float network: every activation (or one at a time)
//! rounded to LEVELS+1 levels over its calibrated range, weights left in float; counts the
//! steps whose most probable valid action changes, and the float top-2 margin distribution.
//!
//! ```text
//! cargo run --release -p trainer --example quant_sensitivity -- RUN [minmax|mse] [per-tensor]
//! LEVELS=4095 cargo run ...   # simulate 12-bit activations (default 255: int8)
//! ```
use trainer::calib::FloatPolicy;
use trainer::export::calibrate_with;
use trainer::export::from_run::{collect, load_float_net, top2_gap, CALIB_SEED, HOLDOUT_SEED};
use trainer::export::ranges::RangeMethod;
use trainer::export::topology::Site;

fn main() {
    let run = std::path::PathBuf::from(std::env::args().nth(1).unwrap());
    let (spec, net, _) = load_float_net(&run).unwrap();
    let config = spec.action_config().unwrap();
    let factory = trainer::envs_select::factory(&spec.env, spec.map.as_deref()).unwrap();
    let mut env = factory(0);
    let calib = collect(&mut *env, &net, config, 1200, CALIB_SEED, 400);
    let held = collect(&mut *env, &net, config, 1000, HOLDOUT_SEED, 200);
    let method = if std::env::args().nth(2).as_deref() == Some("minmax") {
        RangeMethod::MinMax
    } else {
        RangeMethod::Mse
    };
    let ranges = calibrate_with(&net, &calib, method);
    let flips = |only: Option<Site>| {
        let mut fq = |site: Site, v: &mut [f32]| {
            if matches!(site, Site::Logits | Site::Value | Site::Scalars) {
                return;
            }
            if only.is_some_and(|o| o != site) {
                return;
            }
            let (lo, hi) = ranges[&site];
            let levels: f32 = std::env::var("LEVELS")
                .ok()
                .and_then(|l| l.parse().ok())
                .unwrap_or(255.0);
            let (lo, hi) = (lo.min(0.0), hi.max(0.0));
            let step = (hi - lo) / levels;
            for x in v.iter_mut() {
                *x = ((x.clamp(lo, hi) - lo) / step).round() * step + lo;
            }
        };
        let mut n = 0;
        for ep in &held {
            // The fake-quantized policy follows the float one's steering state.
            let (mut pf, mut pq) = (
                FloatPolicy::new(&net, config),
                FloatPolicy::new(&net, config),
            );
            for (frame, sc) in &ep.steps {
                pq.set_steer_state(pf.steer_state());
                let fa = pf.step(&frame[..], sc).action;
                n += (fa != pq.step_probed(&frame[..], sc, &mut fq).action) as usize;
            }
        }
        n
    };
    let total: usize = held.iter().map(|e| e.steps.len()).sum();
    println!(
        "held-out steps {total}; all tensors fake-quantized: {} flips",
        flips(None)
    );
    let mut margins = Vec::new();
    for ep in &held {
        let mut p = FloatPolicy::new(&net, config);
        for (frame, sc) in &ep.steps {
            let d = p.step(&frame[..], sc);
            margins.push(top2_gap(&d.logits, d.mask.as_slice()));
        }
    }
    for d in [0.01f32, 0.02, 0.05, 0.1, 0.2] {
        println!(
            "share of steps with float top-2 margin < {d}: {:.1}%",
            100.0 * margins.iter().filter(|m| **m < d).count() as f64 / margins.len() as f64
        );
    }
    if std::env::args().nth(3).is_none() {
        return;
    }
    for (site, (lo, hi)) in &ranges {
        println!(
            "{:16} range [{lo:9.3}, {hi:9.3}]  flips {}",
            site.to_string(),
            flips(Some(*site))
        );
    }
}
