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
//! from), [`Hessians::collect`] (one pass of the float network over calibration episodes),
//! [`round_layer`].

use std::collections::BTreeMap;

use nalgebra::DMatrix;

use super::float_net::{Conv, Dense, FloatNet};
use super::quant::quantize_weights;
use super::CalibEpisode;

/// Weights already on the int8 grid, by layer key: bytes (i8) and per-channel scales.
pub type Rounded = BTreeMap<String, (Vec<u8>, Vec<f32>)>;

/// Relative damping added to the Hessian diagonal (GPTQ's 1 %): keeps the factorisation
/// stable where inputs are nearly collinear or never active.
const DAMP: f64 = 0.01;

/// How a layer reads its input.
#[derive(Clone, Copy, Debug)]
enum Geometry {
    /// Fully connected over the whole input vector.
    Dense,
    /// A convolution as `float_net::Conv::forward` runs it (1-D when the input is `[T, C]`).
    Conv {
        k: usize,
        stride: usize,
        pad: usize,
        depthwise: bool,
        one_d: bool,
    },
}

/// A weighted layer: its key (the name the exporter's graph gives it), the probe name of its
/// float input, and its float weights (`[cout][K]`, depthwise `[k][k][C]`).
#[derive(Clone, Debug)]
pub struct Layer {
    pub key: String,
    pub input: String,
    geometry: Geometry,
    cin: usize,
    cout: usize,
    weights: Vec<f32>,
}

impl Layer {
    fn conv(key: String, input: String, c: &Conv, one_d: bool) -> Layer {
        Layer {
            key,
            input,
            geometry: Geometry::Conv {
                k: c.k,
                stride: c.stride,
                pad: c.pad,
                depthwise: c.depthwise,
                one_d,
            },
            cin: c.cin,
            cout: c.cout,
            weights: c.w.clone(),
        }
    }
    fn dense(key: &str, input: &str, d: &Dense) -> Layer {
        Layer {
            key: key.into(),
            input: input.into(),
            geometry: Geometry::Dense,
            cin: d.inp,
            cout: d.out,
            weights: d.w.clone(),
        }
    }
    fn depthwise(&self) -> bool {
        matches!(
            self.geometry,
            Geometry::Conv {
                depthwise: true,
                ..
            }
        )
    }
    /// Inputs per output channel (the Hessian's size).
    fn fan_in(&self) -> usize {
        match self.geometry {
            Geometry::Dense => self.cin,
            Geometry::Conv {
                k,
                depthwise,
                one_d,
                ..
            } => {
                let taps = if one_d { k } else { k * k };
                if depthwise {
                    taps
                } else {
                    taps * self.cin
                }
            }
        }
    }
}

/// A weighted layer of the float network, borrowed mutably by [`for_each_layer`].
pub enum LayerMut<'a> {
    /// A convolution; `true` when it runs over time (`[T, C]`, the temporal head).
    Conv(&'a mut Conv, bool),
    Dense(&'a mut Dense),
}

impl LayerMut<'_> {
    /// The float weights, their output channels and whether the layout is channel-minor
    /// (depthwise `[k][k][C]`).
    pub fn weights(&mut self) -> (&mut Vec<f32>, usize, bool) {
        match self {
            LayerMut::Conv(c, _) => (&mut c.w, c.cout, c.depthwise),
            LayerMut::Dense(d) => (&mut d.w, d.out, false),
        }
    }
}

/// Calls `f(key, input, layer)` for every weighted layer of `net` that GPTQ rounds, in graph
/// order: `key` as `graph::lower` names the layer, `input` the probe name of its float
/// input. The block-diagonal per-scalar MLPs are left out (nearest rounding): their blocks
/// have one or a few inputs each (nothing to compensate with), and error moved across blocks
/// would break the block structure the float network has.
pub fn for_each_layer(net: &mut FloatNet, mut f: impl FnMut(&str, &str, LayerMut<'_>)) {
    f("stem", "frame", LayerMut::Conv(&mut net.stem, false));
    let mut x = "stem".to_string();
    for (i, blk) in net.blocks.iter_mut().enumerate() {
        // A hard-swish stage's conv is keyed `{name}.pre`; its activated output is `{name}`.
        let pre = if blk.hswish { ".pre" } else { "" };
        if let Some(e) = blk.expand.as_mut() {
            f(&format!("b{i}.expand{pre}"), &x, LayerMut::Conv(e, false));
            x = format!("b{i}.expand");
        }
        f(
            &format!("b{i}.dw{pre}"),
            &x,
            LayerMut::Conv(&mut blk.dw, false),
        );
        let project = format!("b{i}.project");
        f(
            &project,
            &format!("b{i}.dw"),
            LayerMut::Conv(&mut blk.project, false),
        );
        x = if blk.residual {
            format!("b{i}.add")
        } else {
            project
        };
    }
    f("latent", &x, LayerMut::Dense(&mut net.latent));
    let mut t = "history".to_string();
    for (i, c) in net.temporal.iter_mut().enumerate() {
        let key = format!("t{i}");
        f(&key, &t, LayerMut::Conv(c, true));
        t = key;
    }
    f(
        "scalar_fusion",
        "scalar_out",
        LayerMut::Dense(&mut net.scalar_fusion),
    );
    f("features", "concat", LayerMut::Dense(&mut net.fusion));
    let mut p = "features".to_string();
    for (i, l) in net.pi.iter_mut().enumerate() {
        let key = format!("pi{i}");
        f(&key, &p, LayerMut::Dense(l));
        p = key;
    }
    f("logits", &p, LayerMut::Dense(&mut net.pi_out));
    let mut q = "features".to_string();
    for (i, l) in net.vf.iter_mut().enumerate() {
        let key = format!("vf{i}");
        f(&key, &q, LayerMut::Dense(l));
        q = key;
    }
    f("value", &q, LayerMut::Dense(&mut net.vf_out));
}

/// Every weighted layer of `net` that GPTQ rounds ([`for_each_layer`]), in graph order.
pub fn layers(net: &FloatNet) -> Vec<Layer> {
    let mut v = Vec::new();
    for_each_layer(&mut net.clone(), |key, input, l| {
        v.push(match l {
            LayerMut::Conv(c, one_d) => Layer::conv(key.into(), input.into(), c, one_d),
            LayerMut::Dense(d) => Layer::dense(key, input, d),
        })
    });
    v
}

/// Per layer (per channel for a depthwise one), over every receptive field seen in
/// calibration: `H = Σ x̂ x̂ᵀ` of the input as the rounded network computes it, and
/// `D = Σ (x - x̂) x̂ᵀ`, how far that input is from the float network's (row-major `K x K`;
/// empty without a rounded network, meaning zero).
pub struct Stats {
    h: Vec<Vec<Vec<f64>>>,
    d: Vec<Vec<Vec<f64>>>,
}

impl Stats {
    /// Runs `float` (and `rounded`, the same network with rounded weights, in lockstep when
    /// given) over `episodes` with the runtime's frame stack and accumulates every layer's
    /// input statistics.
    pub fn collect(
        float: &FloatNet,
        rounded: Option<&FloatNet>,
        episodes: &[CalibEpisode],
        layers: &[Layer],
    ) -> Stats {
        let zeros = || -> Vec<Vec<Vec<f64>>> {
            layers
                .iter()
                .map(|l| {
                    let k = l.fan_in();
                    vec![vec![0f64; k * k]; if l.depthwise() { l.cout } else { 1 }]
                })
                .collect()
        };
        // D is only needed beside a rounded network (it is zero otherwise).
        let mut h = zeros();
        let mut d = if rounded.is_some() {
            zeros()
        } else {
            vec![Vec::new(); layers.len()]
        };
        let mut by_input: BTreeMap<&str, Vec<usize>> = BTreeMap::new();
        for (i, l) in layers.iter().enumerate() {
            by_input.entry(l.input.as_str()).or_default().push(i);
        }
        let stack = float.arch.stack as usize;
        let (mut pf, mut pq) = (Vec::new(), Vec::new());
        for ep in episodes {
            let (mut hf, mut hq) = (Vec::new(), Vec::new());
            for (frame, scalars) in &ep.steps {
                // The float network's layer inputs of this step, by probe name.
                let mut seen: BTreeMap<String, Vec<f32>> = BTreeMap::new();
                {
                    let mut keep = |name: &str, v: &mut [f32]| {
                        if by_input.contains_key(name) {
                            seen.insert(name.to_string(), v.to_vec());
                        }
                    };
                    let z = float.encode_probed(&frame[..], &mut keep);
                    crate::calib::push_latent(&mut hf, z, stack);
                    float.head_probed(&hf, scalars, &mut keep);
                }
                let Some(q) = rounded else {
                    for (name, v) in &seen {
                        for &i in &by_input[name.as_str()] {
                            accumulate(&layers[i], v, v, &mut h[i], &mut d[i], &mut pf, &mut pq);
                        }
                    }
                    continue;
                };
                let mut add = |name: &str, v: &mut [f32]| {
                    let (Some(ids), Some(x)) = (by_input.get(name), seen.get(name)) else {
                        return;
                    };
                    for &i in ids {
                        accumulate(&layers[i], x, v, &mut h[i], &mut d[i], &mut pf, &mut pq);
                    }
                };
                let z = q.encode_probed(&frame[..], &mut add);
                crate::calib::push_latent(&mut hq, z, stack);
                q.head_probed(&hq, scalars, &mut add);
            }
        }
        Stats { h, d }
    }
}

/// `m += a bᵀ` (`k x k`); zeros in `a` (most ReLU outputs) cost nothing.
fn add_outer(m: &mut [f64], a: &[f64], b: &[f64]) {
    let k = a.len();
    for (i, &x) in a.iter().enumerate() {
        if x == 0.0 {
            continue;
        }
        let row = &mut m[i * k..(i + 1) * k];
        for (r, y) in row.iter_mut().zip(b) {
            *r += x * y;
        }
    }
}

/// Accumulates one input of `layer`, as the float network (`xf`) and the rounded one (`xq`)
/// computed it, into its statistics.
#[allow(clippy::too_many_arguments)]
fn accumulate(
    layer: &Layer,
    xf: &[f32],
    xq: &[f32],
    h: &mut [Vec<f64>],
    d: &mut [Vec<f64>],
    pf: &mut Vec<f64>,
    pq: &mut Vec<f64>,
) {
    let same = std::ptr::eq(xf, xq);
    let mut add = |m: usize, pf: &[f64], pq: &[f64]| {
        add_outer(&mut h[m], pq, pq);
        if !same {
            let diff: Vec<f64> = pf.iter().zip(pq).map(|(a, b)| a - b).collect();
            add_outer(&mut d[m], &diff, pq);
        }
    };
    let Geometry::Conv {
        k,
        stride,
        pad,
        depthwise,
        one_d,
    } = layer.geometry
    else {
        pf.clear();
        pf.extend(xf.iter().map(|x| *x as f64));
        pq.clear();
        pq.extend(xq.iter().map(|x| *x as f64));
        add(0, pf, pq);
        return;
    };
    let c = layer.cin;
    // The input map's dims: `[T, C]` for the temporal convs, square `[H, H, C]` otherwise.
    let (ih, iw) = if one_d {
        (xf.len() / c, 1)
    } else {
        let side = ((xf.len() / c) as f64).sqrt().round() as usize;
        (side, side)
    };
    assert_eq!(
        ih * iw * c,
        xf.len(),
        "{}: input of unexpected size",
        layer.key
    );
    let (kw, pw) = if one_d { (1, 0) } else { (k, pad) };
    let ho = (ih + 2 * pad - k) / stride + 1;
    let wo = (iw + 2 * pw - kw) / stride + 1;
    let fill = |v: &[f32], out: &mut Vec<f64>, y0: isize, x0: isize, ch: Option<usize>| {
        out.clear();
        let at = |iy: isize, ix: isize, ci: usize| -> f64 {
            if iy < 0 || ix < 0 || iy >= ih as isize || ix >= iw as isize {
                0.0
            } else {
                v[(iy as usize * iw + ix as usize) * c + ci] as f64
            }
        };
        for ky in 0..k as isize {
            for kx in 0..kw as isize {
                match ch {
                    Some(ci) => out.push(at(y0 + ky, x0 + kx, ci)),
                    None => out.extend((0..c).map(|ci| at(y0 + ky, x0 + kx, ci))),
                }
            }
        }
    };
    for oy in 0..ho {
        for ox in 0..wo {
            let y0 = (oy * stride) as isize - pad as isize;
            let x0 = (ox * stride) as isize - pw as isize;
            if depthwise {
                for ch in 0..layer.cout {
                    fill(xf, pf, y0, x0, Some(ch));
                    fill(xq, pq, y0, x0, Some(ch));
                    add(ch, pf, pq);
                }
            } else {
                fill(xf, pf, y0, x0, None);
                fill(xq, pq, y0, x0, None);
                add(0, pf, pq);
            }
        }
    }
}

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
        if let Some((b, s)) = r.get(key) {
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
pub const CORRECTED: &[&str] = &["latent", "features", "logits"];

/// GPTQ-rounded weights of every layer of `net`. The first pass rounds every layer against
/// the float network's inputs. Then each layer of `correct`, in order, is rounded again after
/// moving its weights to absorb the drift of its input in the network rounded so far (so the
/// upstream rounding errors are compensated there instead of adding up). Only a few layers
/// are corrected, one pass each: correcting every layer against the same rounded network
/// would compensate each upstream error once per downstream layer.
pub fn round_all(net: &FloatNet, episodes: &[CalibEpisode], correct: &[&str]) -> Rounded {
    let layers = layers(net);
    let stats = Stats::collect(net, None, episodes, &layers);
    let mut rounded: Rounded = layers
        .iter()
        .enumerate()
        .map(|(i, l)| (l.key.clone(), round_layer(l, &stats, i)))
        .collect();
    for key in correct {
        let Some(i) = layers.iter().position(|l| l.key == *key) else {
            continue;
        };
        let q = dequantized(net, &rounded);
        let one = std::slice::from_ref(&layers[i]);
        let stats = Stats::collect(net, Some(&q), episodes, one);
        rounded.insert(layers[i].key.clone(), round_layer(&layers[i], &stats, 0));
    }
    rounded
}

#[cfg(test)]
mod tests {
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
