//! How much of a trained policy's float-vs-integer disagreement comes from int8 weights? Runs
//! the float network with every weight (or one layer's) rounded to per-channel int8 and
//! activations left in float, over held-out rollouts, and counts the steps whose most
//! probable valid action changes: nearest rounding, the exporter's GPTQ without and with its
//! drift corrections (`export::gptq::CORRECTED`), and per layer (nearest) with `per-layer`.
//!
//! ```text
//! cargo run --release -p trainer --example weight_sensitivity -- RUN [per-layer]
//! ```
use trainer::calib::{argmax_valid, push_latent};
use trainer::export::float_net::{Conv, Dense, FloatNet};
use trainer::export::from_run::{collect, load_float_net, CALIB_SEED, HOLDOUT_SEED};
use trainer::export::gptq::{dequantized, round_all};
use trainer::export::quant::quantize_weights;

fn fq(w: &mut [f32], channels: usize, interleaved: bool) {
    let (q, s) = quantize_weights(w, channels, interleaved);
    let per = w.len() / channels;
    for (i, (x, b)) in w.iter_mut().zip(&q).enumerate() {
        let c = if interleaved { i % channels } else { i / per };
        *x = *b as i8 as f32 * s[c];
    }
}

fn conv(c: &mut Conv) {
    fq(&mut c.w, c.cout, c.depthwise);
}

fn dense(d: &mut Dense) {
    fq(&mut d.w, d.out, false);
}

/// A layer's name and a function that rounds it in a network.
type Rounder = (String, Box<dyn Fn(&mut FloatNet)>);

/// Every weighted layer, by name, as a function that rounds it.
fn layers(net: &mut FloatNet) -> Vec<Rounder> {
    let mut v: Vec<Rounder> = vec![(
        "stem".into(),
        Box::new(|n: &mut FloatNet| conv(&mut n.stem)),
    )];
    for i in 0..net.blocks.len() {
        v.push((
            format!("b{i}.expand"),
            Box::new(move |n: &mut FloatNet| {
                if let Some(e) = n.blocks[i].expand.as_mut() {
                    conv(e)
                }
            }),
        ));
        v.push((
            format!("b{i}.dw"),
            Box::new(move |n: &mut FloatNet| conv(&mut n.blocks[i].dw)),
        ));
        v.push((
            format!("b{i}.project"),
            Box::new(move |n: &mut FloatNet| conv(&mut n.blocks[i].project)),
        ));
    }
    v.push((
        "latent".into(),
        Box::new(|n: &mut FloatNet| dense(&mut n.latent)),
    ));
    for i in 0..net.temporal.len() {
        v.push((
            format!("t{i}"),
            Box::new(move |n: &mut FloatNet| conv(&mut n.temporal[i])),
        ));
    }
    v.push((
        "scalars".into(),
        Box::new(|n: &mut FloatNet| {
            n.scalar_hidden.iter_mut().for_each(dense);
            n.scalar_out.iter_mut().for_each(dense);
            dense(&mut n.scalar_fusion);
        }),
    ));
    v.push((
        "fusion".into(),
        Box::new(|n: &mut FloatNet| dense(&mut n.fusion)),
    ));
    for i in 0..net.pi.len() {
        v.push((
            format!("pi{i}"),
            Box::new(move |n: &mut FloatNet| dense(&mut n.pi[i])),
        ));
    }
    v.push((
        "pi_out".into(),
        Box::new(|n: &mut FloatNet| dense(&mut n.pi_out)),
    ));
    v
}

fn main() {
    let run = std::path::PathBuf::from(std::env::args().nth(1).expect("RUN"));
    let (spec, net, _) = load_float_net(&run).unwrap();
    let config = spec.action_config().unwrap();
    let factory = trainer::envs_select::factory(&spec.env, spec.map.as_deref()).unwrap();
    let mut env = factory(0);
    let held = collect(&mut *env, &net, config, 3000, HOLDOUT_SEED, 400);
    let stack = net.arch.stack as usize;
    let flips = |q: &FloatNet| {
        let (mut n, mut total) = (0, 0);
        for ep in &held {
            let mut state = config.initial_state();
            let (mut hf, mut hq) = (Vec::new(), Vec::new());
            for (frame, sc) in &ep.steps {
                push_latent(&mut hf, net.encode(&frame[..]), stack);
                push_latent(&mut hq, q.encode(&frame[..]), stack);
                let (lf, _) = net.head(&hf, sc);
                let (lq, _) = q.head(&hq, sc);
                let mask = config.mask(state);
                let fa = argmax_valid(&lf, mask.as_slice());
                n += (fa != argmax_valid(&lq, mask.as_slice())) as usize;
                total += 1;
                state = config.apply(state, fa).1;
            }
        }
        100.0 * n as f64 / total as f64
    };
    let mut scratch = net.clone();
    let all = layers(&mut scratch);
    let mut q = net.clone();
    for (_, f) in &all {
        f(&mut q);
    }
    println!(
        "all weights int8 (nearest), activations float: {:.2}% flips",
        flips(&q)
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
    for (name, f) in &all {
        let mut q = net.clone();
        f(&mut q);
        println!("{name:14} {:.2}% flips", flips(&q));
    }
}
