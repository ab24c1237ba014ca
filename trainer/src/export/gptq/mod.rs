//! Error-compensating int8 weight rounding (GPTQ: Frantar et al. 2023, "Optimal Brain
//! Quantization" done column by column with a shared inverse Hessian).
//!
//! Rounding every weight to its nearest int8 step is the best rounding weight by weight, not
//! layer by layer: the errors of one output channel add up over its inputs, and on a trained
//! policy they flipped the most probable action on ~3 % of steps (activations in float;
//! `trainer/examples/weight_sensitivity.rs`). GPTQ rounds the weights of a channel one input
//! at a time and moves the rounding error onto the inputs not yet rounded, in proportion to
//! how those inputs co-vary on calibration data (`H = Σ x xᵀ`), which minimises the channel's
//! output error `‖(W - Ŵ) X‖` far better than nearest rounding.
//!
//! The grid is the usual one: per-channel symmetric int8 with scale `max|w| / 127` of the
//! weights being rounded (for the few drift-corrected layers, of the corrected weights),
//! exactly what the runtime and the file expect; GPTQ only changes which of the 255 codes
//! each weight takes.
//! Everything is sequential f64 code (nalgebra's Cholesky included), so the file does not
//! depend on SIMD or threads.
//!
//! Principal items: [`Layer`] (a weighted layer's float weights and where its input comes
//! from, `layers.rs`), [`Stats::collect`] (one pass of the float network over calibration
//! episodes, `stats.rs`), [`round_layer`] and [`round_all`] (here).

mod layers;
mod stats;

use std::collections::BTreeMap;

use nalgebra::DMatrix;

pub use layers::{for_each_layer, layers, Layer, LayerMut};
pub use stats::Stats;

use super::float_net::FloatNet;
use super::quant::quantize_weights;
use super::topology::Site;
use super::CalibEpisode;

/// Weights already on the int8 grid, by the site the layer writes: bytes (i8) and
/// per-channel scales.
pub type Rounded = BTreeMap<Site, (Vec<u8>, Vec<f32>)>;

/// Relative damping added to the Hessian diagonal (GPTQ's 1 %): keeps the factorisation
/// stable where inputs are nearly collinear or never active.
const DAMP: f64 = 0.01;

/// The damped `H` of one matrix, as nalgebra's; `None` when the layer saw no input.
fn damped(h: &[f64], k: usize) -> Option<DMatrix<f64>> {
    let mut m = DMatrix::<f64>::from_row_slice(k, k, h);
    let mean_diag = (0..k).map(|i| m[(i, i)]).sum::<f64>() / k as f64;
    if !(mean_diag > 0.0 && mean_diag.is_finite()) {
        return None;
    }
    for i in 0..k {
        // An input that never fired carries no information: any weight there is free.
        if m[(i, i)] == 0.0 {
            m[(i, i)] = 1.0;
        }
        m[(i, i)] += DAMP * mean_diag;
    }
    Some(m)
}

/// One output row's float weights moved to absorb its input's rounding drift: the least
/// squares `w' = w + w D H⁻¹`, which maps the rounded network's input onto the float
/// network's output (`D = 0`, `w' = w` on the first pass).
fn corrected(w: &[f64], d: &[f64], hinv: &DMatrix<f64>, k: usize) -> Vec<f64> {
    if d.iter().all(|v| *v == 0.0) {
        return w.to_vec();
    }
    // (w D)_j = Σ_i w_i D_ij
    let mut wd = vec![0f64; k];
    for (i, &wi) in w.iter().enumerate() {
        if wi == 0.0 {
            continue;
        }
        for (o, dij) in wd.iter_mut().zip(&d[i * k..(i + 1) * k]) {
            *o += wi * dij;
        }
    }
    let mut out = w.to_vec();
    for (j, o) in out.iter_mut().enumerate() {
        *o += (0..k).map(|t| wd[t] * hinv[(t, j)]).sum::<f64>();
    }
    out
}

/// Rounds `rows` (each `k` float weights of one output channel, in input order `order`)
/// against one matrix's statistics; returns the int8 codes and the per-row scales.
fn round_rows(rows: &[Vec<f64>], h: &[f64], d: &[f64], k: usize) -> Option<Vec<(Vec<i8>, f32)>> {
    let hm = damped(h, k)?;
    let rows: Vec<Vec<f64>> = if d.iter().all(|v| *v == 0.0) {
        rows.to_vec()
    } else {
        let hinv = hm.clone().cholesky()?.inverse();
        rows.iter().map(|w| corrected(w, d, &hinv, k)).collect()
    };
    // Inputs in order of decreasing activity (GPTQ's "act order"): the weights that matter
    // most are rounded first, while the most inputs remain to absorb their error.
    let mut order: Vec<usize> = (0..k).collect();
    order.sort_by(|a, b| hm[(*b, *b)].total_cmp(&hm[(*a, *a)]).then(a.cmp(b)));
    let pm = DMatrix::from_fn(k, k, |i, j| hm[(order[i], order[j])]);
    let u = pm.cholesky()?.inverse().cholesky()?.l().transpose();
    Some(
        rows.iter()
            .map(|w| {
                let m = w.iter().fold(0f64, |m, v| m.max(v.abs()));
                let scale = if m > 0.0 { (m / 127.0) as f32 } else { 1.0 };
                let wp: Vec<f64> = order.iter().map(|&i| w[i]).collect();
                let qp = round_row(&wp, scale as f64, &u, k);
                let mut q = vec![0i8; k];
                for (&i, v) in order.iter().zip(qp) {
                    q[i] = v;
                }
                (q, scale)
            })
            .collect(),
    )
}

/// Rounds `layer`'s weights to the per-channel int8 grid with GPTQ against its statistics;
/// returns the weight bytes and scales in the layout `quantize_weights` uses. A matrix that
/// cannot be factorised keeps nearest rounding.
pub fn round_layer(layer: &Layer, stats: &Stats, index: usize) -> (Vec<u8>, Vec<f32>) {
    let (mut bytes, mut scales) = quantize_weights(&layer.weights, layer.cout, layer.depthwise());
    let k = layer.fan_in();
    let (hs, ds) = (&stats.h[index], &stats.d[index]);
    // No drift statistics (the first pass): an empty D, which means zero.
    let d_of = |m: usize| ds.get(m).map_or(&[][..], |v| v.as_slice());
    let w64 = |i: usize| layer.weights[i] as f64;
    if layer.depthwise() {
        // One channel per matrix: weights `[tap][C]`.
        let c = layer.cout;
        for ch in 0..c {
            let row: Vec<f64> = (0..k).map(|t| w64(t * c + ch)).collect();
            if let Some(r) = round_rows(&[row], &hs[ch], d_of(ch), k) {
                let (q, s) = &r[0];
                for (t, v) in q.iter().enumerate() {
                    bytes[t * c + ch] = *v as u8;
                }
                scales[ch] = *s;
            }
        }
    } else {
        let rows: Vec<Vec<f64>> = (0..layer.cout)
            .map(|co| (0..k).map(|i| w64(co * k + i)).collect())
            .collect();
        if let Some(r) = round_rows(&rows, &hs[0], d_of(0), k) {
            for (co, (q, s)) in r.into_iter().enumerate() {
                for (b, v) in bytes[co * k..(co + 1) * k].iter_mut().zip(q) {
                    *b = v as u8;
                }
                scales[co] = s;
            }
        }
    }
    (bytes, scales)
}

/// GPTQ on one output channel: round input `j`, spread its error `(w_j - ŵ_j) / U_jj` over
/// the inputs after it along row `j` of `U` (`H⁻¹ = Uᵀ U`).
fn round_row(w: &[f64], scale: f64, u: &DMatrix<f64>, k: usize) -> Vec<i8> {
    let mut w = w.to_vec();
    let mut out = vec![0i8; k];
    for j in 0..k {
        let q = (w[j] / scale).round().clamp(-127.0, 127.0);
        out[j] = q as i8;
        let e = (w[j] - q * scale) / u[(j, j)];
        for t in j + 1..k {
            w[t] -= e * u[(j, t)];
        }
    }
    out
}

/// `net` with the rounded weights of `r` dequantized in place of its float ones (and the
/// per-scalar MLPs rounded to nearest, as the exporter writes them): what the integer
/// network computes, up to activation rounding.
pub fn dequantized(net: &FloatNet, r: &Rounded) -> FloatNet {
    let mut g = net.clone();
    for_each_layer(&mut g, |key, _, mut l| {
        if let Some((b, s)) = r.get(&key) {
            let (w, channels, interleaved) = l.weights();
            dequantize_into(w, b, s, channels, interleaved);
        }
    });
    for d in g.scalar_hidden.iter_mut().chain(g.scalar_out.iter_mut()) {
        let (b, s) = quantize_weights(&d.w, d.out, false);
        dequantize_into(&mut d.w, &b, &s, d.out, false);
    }
    g
}

/// Overwrites float weights with int8 codes `b` times their channel's scale `s`.
pub fn dequantize_into(w: &mut [f32], b: &[u8], s: &[f32], channels: usize, interleaved: bool) {
    let per = w.len() / channels.max(1);
    for (i, (x, q)) in w.iter_mut().zip(b).enumerate() {
        let c = if interleaved { i % channels } else { i / per };
        *x = *q as i8 as f32 * s[c];
    }
}

/// The layers whose weights absorb upstream drift: the end of the encoder, the fused
/// features and the logits (one per stage). Measured on a trained small rel-0.5 policy
/// (3,000 held-out steps, activations in float): nearest rounding flips 4.5 % of the most
/// probable actions, GPTQ 1.55 %, GPTQ with these corrections 0.38 % (the logits alone 0.73 %;
/// correcting more layers, up to nine, gave 0.35-0.6 %, within noise).
pub const CORRECTED: &[Site] = &[Site::Latent, Site::Features, Site::Logits];

/// GPTQ-rounded weights of every layer of `net`. The first pass rounds every layer against
/// the float network's inputs. Then each layer of `correct`, in order, is rounded again after
/// moving its weights to absorb the drift of its input in the network rounded so far (so the
/// upstream rounding errors are compensated there instead of adding up). Only a few layers
/// are corrected, one pass each: correcting every layer against the same rounded network
/// would compensate each upstream error once per downstream layer.
pub fn round_all(net: &FloatNet, episodes: &[CalibEpisode], correct: &[Site]) -> Rounded {
    let layers = layers(net);
    let stats = Stats::collect(net, None, episodes, &layers);
    let mut rounded: Rounded = layers
        .iter()
        .enumerate()
        .map(|(i, l)| (l.key, round_layer(l, &stats, i)))
        .collect();
    for key in correct {
        let Some(i) = layers.iter().position(|l| l.key == *key) else {
            continue;
        };
        let q = dequantized(net, &rounded);
        let one = std::slice::from_ref(&layers[i]);
        let stats = Stats::collect(net, Some(&q), episodes, one);
        rounded.insert(layers[i].key, round_layer(&layers[i], &stats, 0));
    }
    rounded
}

#[cfg(test)]
mod tests {
    use super::stats::add_outer;
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Seeded uniform draws in `[-0.5, 0.5)`.
    fn uniform(seed: u64) -> impl FnMut() -> f64 {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        move || rng.gen_range(-0.5..0.5)
    }

    /// On correlated inputs GPTQ's output error is below nearest rounding's, on the same grid.
    #[test]
    fn gptq_beats_nearest_rounding_on_correlated_inputs() {
        let k = 16;
        // Inputs: a shared factor plus a little noise, so they co-vary strongly.
        let mut next = uniform(1);
        let xs: Vec<Vec<f64>> = (0..400)
            .map(|_| {
                let f = next();
                (0..k).map(|_| f + 0.1 * next()).collect()
            })
            .collect();
        let mut h = vec![0f64; k * k];
        for x in &xs {
            add_outer(&mut h, x, x);
        }
        // Twenty output channels on the same inputs: GPTQ's total output error against
        // nearest rounding's, each channel on its own max-abs grid.
        let rows: Vec<Vec<f64>> = (0..20)
            .map(|_| (0..k).map(|_| next() * 0.3).collect())
            .collect();
        let r = round_rows(&rows, &h, &vec![0.0; k * k], k).unwrap();
        let err = |w: &[f64], q: &[i8], scale: f64| -> f64 {
            xs.iter()
                .map(|x| {
                    let d: f64 = (0..k).map(|i| (w[i] - q[i] as f64 * scale) * x[i]).sum();
                    d * d
                })
                .sum()
        };
        let (mut eg, mut en) = (0.0, 0.0);
        for (w, (g, scale)) in rows.iter().zip(&r) {
            let s = w.iter().fold(0f64, |m, v| m.max(v.abs())) / 127.0;
            assert!(
                (*scale as f64 - s).abs() < 1e-9,
                "the grid is max-abs / 127"
            );
            let n: Vec<i8> = w.iter().map(|v| (v / s).round() as i8).collect();
            eg += err(w, g, *scale as f64);
            en += err(w, &n, s);
            assert!(g.iter().all(|q| (-127..=127).contains(q)));
        }
        assert!(eg < 0.5 * en, "gptq {eg} vs nearest {en}");
    }

    /// The drift correction maps the rounded network's input back onto the float output: if
    /// the input arrives scaled by 0.9, the corrected weights are the float ones / 0.9.
    #[test]
    fn drift_correction_undoes_a_scaled_input() {
        let k = 6;
        let mut next = uniform(7);
        let (mut h, mut d) = (vec![0f64; k * k], vec![0f64; k * k]);
        for _ in 0..500 {
            let xf: Vec<f64> = (0..k).map(|_| next()).collect();
            let xq: Vec<f64> = xf.iter().map(|v| 0.9 * v).collect();
            let diff: Vec<f64> = xf.iter().zip(&xq).map(|(a, b)| a - b).collect();
            add_outer(&mut h, &xq, &xq);
            add_outer(&mut d, &diff, &xq);
        }
        let hinv = damped(&h, k).unwrap().cholesky().unwrap().inverse();
        let w: Vec<f64> = (0..k).map(|i| i as f64 - 2.5).collect();
        let c = corrected(&w, &d, &hinv, k);
        for (a, b) in c.iter().zip(&w) {
            // Within the 1 % damping of w / 0.9.
            assert!(
                (a - b / 0.9).abs() <= 0.02 * (b / 0.9).abs() + 1e-12,
                "{a} vs {}",
                b / 0.9
            );
        }
        // No drift, no change.
        assert_eq!(corrected(&w, &vec![0.0; k * k], &hinv, k), w);
    }
}
