//! How much of a trained policy's float-vs-integer disagreement comes from int8 weights? Runs
//! the float network with every weight (or one layer's) rounded to per-channel int8 and
//! activations left in float, over held-out rollouts, and counts the steps whose most
//! probable valid action changes: nearest rounding, the exporter's GPTQ without and with its
//! drift corrections (`export::gptq::CORRECTED`), and per layer (nearest; the per-scalar
//! MLPs stay float there) with `per-layer`.
//!
//! ```text
//! cargo run --release -p trainer --example weight_sensitivity -- RUN [per-layer]
//! ```
use trainer::calib::FloatPolicy;
use trainer::export::float_net::FloatNet;
use trainer::export::from_run::{collect, load_float_net, CALIB_SEED, HOLDOUT_SEED};
use trainer::export::gptq::{dequantize_into, dequantized, for_each_layer, round_all, Rounded};
use trainer::export::quant::quantize_weights;
use trainer::export::topology::Site;

/// `net` with the layers `only` names (all when `None`) rounded to nearest int8.
fn nearest(net: &FloatNet, only: Option<Site>) -> FloatNet {
    let mut g = net.clone();
    for_each_layer(&mut g, |key, _, mut l| {
        if only.is_none_or(|o| o == key) {
            let (w, c, interleaved) = l.weights();
            let (b, s) = quantize_weights(w, c, interleaved);
            dequantize_into(w, &b, &s, c, interleaved);
        }
    });
    g
}

fn main() {
    let run = std::path::PathBuf::from(std::env::args().nth(1).expect("RUN"));
    let (spec, net, _) = load_float_net(&run).unwrap();
    let config = spec.action_config().unwrap();
    let factory = trainer::envs_select::factory(&spec.env, spec.map.as_deref()).unwrap();
    let mut env = factory(0);
    let held = collect(&mut *env, &net, config, 3000, HOLDOUT_SEED, 400);
    let flips = |q: &FloatNet| {
        let (mut n, mut total) = (0, 0);
        for ep in &held {
            // The rounded network decides from the float one's steering state.
            let (mut pf, mut pq) = (FloatPolicy::new(&net, config), FloatPolicy::new(q, config));
            for (frame, sc) in &ep.steps {
                pq.set_steer_state(pf.steer_state());
                let fa = pf.step(&frame[..], sc).action;
                n += (fa != pq.step(&frame[..], sc).action) as usize;
                total += 1;
            }
        }
        100.0 * n as f64 / total as f64
    };
    // Every layer to nearest (the per-scalar MLPs too, as the exporter writes them).
    println!(
        "all weights int8 (nearest), activations float: {:.2}% flips",
        flips(&dequantized(&nearest(&net, None), &Rounded::new()))
    );
    // GPTQ-rounded weights (the exporter's), dequantized.
    let calib = collect(&mut *env, &net, config, 1200, CALIB_SEED, 400);
    for correct in [&[][..], trainer::export::gptq::CORRECTED] {
        let g = dequantized(&net, &round_all(&net, &calib, correct));
        println!(
            "all weights int8 (GPTQ, corrected {correct:?}), activations float: {:.2}% flips",
            flips(&g)
        );
    }
    if std::env::args().nth(2).is_none() {
        return;
    }
    let mut keys = Vec::new();
    for_each_layer(&mut net.clone(), |key, _, _| keys.push(key));
    for key in keys {
        println!(
            "{:14} {:.2}% flips",
            key.to_string(),
            flips(&nearest(&net, Some(key)))
        );
    }
}
