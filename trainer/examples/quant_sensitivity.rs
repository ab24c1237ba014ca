//! How sensitive is a trained policy's choice to int8 rounding, and where? A fake-quantization
//! study on held-out rollouts of the float network: every activation (or one at a time)
//! rounded to LEVELS+1 levels over its calibrated range, weights left in float; counts the
//! steps whose most probable valid action changes, and the float top-2 margin distribution.
//!
//! ```text
//! cargo run --release -p trainer --example quant_sensitivity -- RUN [minmax|mse] [per-tensor]
//! LEVELS=4095 cargo run ...   # simulate 12-bit activations (default 255: int8)
//! ```
use trainer::calib::{argmax_valid, push_latent};
use trainer::export::calibrate_with;
use trainer::export::from_run::{collect, load_float_net, top2_gap, CALIB_SEED, HOLDOUT_SEED};
use trainer::export::ranges::RangeMethod;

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
    let stack = net.arch.stack as usize;
    let flips = |only: Option<&str>| {
        let mut fq = |name: &str, v: &mut [f32]| {
            if name == "logits" || name == "value" || name == "scalars" {
                return;
            }
            if only.is_some_and(|o| o != name) {
                return;
            }
            let (lo, hi) = ranges[name];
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
            let mut state = config.initial_state();
            let (mut hf, mut hq) = (Vec::new(), Vec::new());
            for (frame, sc) in &ep.steps {
                push_latent(&mut hf, net.encode(&frame[..]), stack);
                push_latent(&mut hq, net.encode_probed(&frame[..], &mut fq), stack);
                let (lf, _) = net.head(&hf, sc);
                let (lq, _) = net.head_probed(&hq, sc, &mut fq);
                let mask = config.mask(state);
                let fa = argmax_valid(&lf, mask.as_slice());
                n += (fa != argmax_valid(&lq, mask.as_slice())) as usize;
                state = config.apply(state, fa).1;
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
        let mut state = config.initial_state();
        let mut hf = Vec::new();
        for (frame, sc) in &ep.steps {
            push_latent(&mut hf, net.encode(&frame[..]), stack);
            let (lf, _) = net.head(&hf, sc);
            let mask = config.mask(state);
            let fa = argmax_valid(&lf, mask.as_slice());
            margins.push(top2_gap(&lf, mask.as_slice()));
            state = config.apply(state, fa).1;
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
    for (name, (lo, hi)) in &ranges {
        println!(
            "{name:16} range [{lo:9.3}, {hi:9.3}]  flips {}",
            flips(Some(name))
        );
    }
}
