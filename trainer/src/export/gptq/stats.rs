//! GPTQ's statistics: per layer, `H = Σ x̂ x̂ᵀ` over every receptive field its input showed in
//! calibration, and the drift `D` against the float network's input ([`Stats::collect`]).

use std::collections::BTreeMap;

use super::layers::{Geometry, Layer};
use crate::export::float_net::FloatNet;
use crate::export::float_policy::push_latent;
use crate::export::topology::Site;
use crate::export::CalibEpisode;

/// Per layer (per channel for a depthwise one), over every receptive field seen in
/// calibration: `H = Σ x̂ x̂ᵀ` of the input as the rounded network computes it, and
/// `D = Σ (x - x̂) x̂ᵀ`, how far that input is from the float network's (row-major `K x K`;
/// empty without a rounded network, meaning zero).
pub struct Stats {
    pub(super) h: Vec<Vec<Vec<f64>>>,
    pub(super) d: Vec<Vec<Vec<f64>>>,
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
        let mut by_input: BTreeMap<Site, Vec<usize>> = BTreeMap::new();
        for (i, l) in layers.iter().enumerate() {
            by_input.entry(l.input).or_default().push(i);
        }
        let stack = float.arch.stack as usize;
        let (mut pf, mut pq) = (Vec::new(), Vec::new());
        for ep in episodes {
            let (mut hf, mut hq) = (Vec::new(), Vec::new());
            for (frame, scalars) in &ep.steps {
                // The float network's layer inputs of this step, by probe name.
                let mut seen: BTreeMap<Site, Vec<f32>> = BTreeMap::new();
                {
                    let mut keep = |site: Site, v: &mut [f32]| {
                        if by_input.contains_key(&site) {
                            seen.insert(site, v.to_vec());
                        }
                    };
                    let z = float.encode_probed(&frame[..], &mut keep);
                    push_latent(&mut hf, z, stack);
                    float.head_probed(&hf, scalars, &mut keep);
                }
                let Some(q) = rounded else {
                    for (site, v) in &seen {
                        for &i in &by_input[site] {
                            accumulate(&layers[i], v, v, &mut h[i], &mut d[i], &mut pf, &mut pq);
                        }
                    }
                    continue;
                };
                let mut add = |site: Site, v: &mut [f32]| {
                    let (Some(ids), Some(x)) = (by_input.get(&site), seen.get(&site)) else {
                        return;
                    };
                    for &i in ids {
                        accumulate(&layers[i], x, v, &mut h[i], &mut d[i], &mut pf, &mut pq);
                    }
                };
                let z = q.encode_probed(&frame[..], &mut add);
                push_latent(&mut hq, z, stack);
                q.head_probed(&hq, scalars, &mut add);
            }
        }
        Stats { h, d }
    }
}

/// `m += a bᵀ` (`k x k`); zeros in `a` (most ReLU outputs) cost nothing.
pub(super) fn add_outer(m: &mut [f64], a: &[f64], b: &[f64]) {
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
