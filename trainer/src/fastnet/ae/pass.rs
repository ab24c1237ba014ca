//! One chunk's share of each stage of the autoencoder's training step, unit by unit (see
//! `layout::Unit`): the linear operation with its batch-norm partial sums, the normalisation
//! and activation, the route-weighted loss, and their transposes. Stages that need batch
//! statistics are split where the sums of every chunk must be in (`net.rs` runs the stages
//! and the reductions between them). The reference is burn's `Autoencoder` forward and
//! autodiff (`autoencoder.rs`).

use super::act::{by_act, Activation};
use super::bn::{self, BnState};
use super::conv;
use super::convt::ConvT;
use super::layout::{AeLayout, Op, Unit};
use super::workspace::ChunkWs;

/// The parameters as the passes read them.
pub struct Weights<'a> {
    /// The flat parameter vector (layout order, burn's shapes).
    pub p: &'a [f32],
    /// The 3x3 weights with their last two axes swapped (`Unit::swapped_weight`), unit `u`'s
    /// from `sw_at[u]`.
    pub sw: &'a [f32],
    pub sw_at: &'a [usize],
}

impl Weights<'_> {
    fn swapped(&self, u: usize, len: usize) -> &[f32] {
        &self.sw[self.sw_at[u]..self.sw_at[u] + len]
    }
}

/// `(lo..lo + n, hi..hi + m)` of `v` as two mutable slices (`lo + n <= hi`).
fn two_mut(v: &mut [f32], lo: usize, n: usize, hi: usize, m: usize) -> (&mut [f32], &mut [f32]) {
    let (a, b) = v.split_at_mut(hi);
    (&mut a[lo..lo + n], &mut b[..m])
}

fn convt(unit: &Unit, n: usize) -> ConvT {
    ConvT {
        n,
        h: unit.hw_in,
        cin: unit.c_in,
        cout: unit.c_out,
    }
}

/// Unit `u`'s linear output `z[u]` from its input (the frames for the stem), and, when a
/// batch norm follows, its partial sums about `k` (the running mean).
pub fn op_forward(
    w: &Weights,
    l: &AeLayout,
    u: usize,
    k: Option<&[f32]>,
    cw: &mut ChunkWs,
    frames: &[&[u8]],
) {
    let unit = l.units[u];
    let (n, ci, co) = (cw.n, unit.c_in, unit.c_out);
    let ChunkWs {
        a,
        z,
        cols,
        tcols,
        part,
        acc,
        ..
    } = cw;
    let z = &mut z[u][..n * unit.out_len()];
    let x = &a[u][..if u == 0 { 0 } else { n * unit.in_len() }];
    let rows = n * unit.hw_out * unit.hw_out;
    match unit.op {
        Op::Stem { .. } => {
            let kc = ci * 9;
            let cols = &mut cols[..rows * kc];
            conv::stem_cols(frames, unit.hw_in, ci, cols);
            conv::conv_rows_fwd(cols, w.swapped(u, co * kc), z, rows, kc, co);
        }
        Op::Pointwise { w: at } => {
            conv::conv_rows_fwd(x, &w.p[at..at + co * ci], z, rows, ci, co);
        }
        Op::Depthwise { stride, .. } => {
            conv::dw_fwd(x, w.swapped(u, 9 * co), z, n, unit.hw_in, co, stride);
        }
        Op::Dense { w: at, b } => {
            let out = unit.out_len();
            conv::dense_fwd(x, &w.p[at..at + ci * out], &w.p[b..b + out], z, n, ci);
        }
        Op::ConvT { b, .. } => {
            let wt = w.swapped(u, ci * co * 9);
            convt(&unit, n).forward(x, wt, &w.p[b..b + co], tcols, z);
        }
    }
    if let Some(k) = k {
        bn::partial_stats(z, k, unit.hw_out * unit.hw_out, part, acc);
    }
}

/// Unit `u`'s output `a[u + 1]`: batch norm (with the minibatch's statistics), activation,
/// the residual add; a dense output in NCHW order is unflattened to HWC on the way.
pub fn activate(l: &AeLayout, u: usize, st: Option<&BnState>, cw: &mut ChunkWs) {
    let unit = l.units[u];
    let len = cw.n * unit.out_len();
    let (lo, hi) = cw.a.split_at_mut(u + 1);
    let out = &mut hi[0][..len];
    let res = unit.residual.map(|k| &lo[k][..len]);
    by_act!(
        unit.act,
        activate_with(&unit, st, &cw.z[u][..len], out, res)
    );
}

fn activate_with<A: Activation>(
    unit: &Unit,
    st: Option<&BnState>,
    z: &[f32],
    out: &mut [f32],
    res: Option<&[f32]>,
) {
    if let Some(st) = st {
        return bn::normalise::<A>(z, out, st, res);
    }
    if unit.unflatten {
        let (len, c, px) = (unit.out_len(), unit.c_out, unit.hw_out * unit.hw_out);
        for (zf, of) in z.chunks_exact(len).zip(out.chunks_exact_mut(len)) {
            for ch in 0..c {
                for q in 0..px {
                    of[q * c + ch] = A::fwd(zf[ch * px + q]);
                }
            }
        }
    } else {
        out.iter_mut().zip(z).for_each(|(o, v)| *o = A::fwd(*v));
    }
    if let Some(r) = res {
        out.iter_mut().zip(r).for_each(|(o, v)| *o += v);
    }
}

/// The route-weighted loss of the reconstruction (the last activation) against the frames:
/// `cw.loss` = the sum over frames of each frame's weighted mean square, `g` of the
/// reconstruction = its gradient times `scale` (1 / the minibatch's frames).
pub fn loss(l: &AeLayout, cw: &mut ChunkWs, frames: &[&[u8]], route_weight: f32, scale: f32) {
    let last = l.units.len();
    let (len, c) = (l.frame_len(), l.c);
    let k = 2.0 * scale / len as f32;
    let mut total = 0f64;
    for (f, frame) in frames.iter().enumerate() {
        let r = &cw.a[last][f * len..(f + 1) * len];
        let g = &mut cw.g[last][f * len..(f + 1) * len];
        let mut sum = 0f64;
        for ((px, rp), gp) in frame
            .chunks_exact(c)
            .zip(r.chunks_exact(c))
            .zip(g.chunks_exact_mut(c))
        {
            let w = crate::autoencoder::pixel_weight(px, route_weight);
            let mut s = 0f32;
            for ch in 0..c {
                let d = rp[ch] - f32::from(px[ch]) / 255.0;
                s += d * d * w;
                gp[ch] = k * w * d;
            }
            sum += f64::from(s);
        }
        total += sum / len as f64;
    }
    cw.loss = total;
}

/// The gradient with respect to unit `u`'s pre-activation (into `cw.dz`) from that of its
/// output, and its batch norm's partial sums.
pub fn act_backward(l: &AeLayout, u: usize, st: Option<&BnState>, cw: &mut ChunkWs) {
    let unit = l.units[u];
    by_act!(unit.act, act_backward_with(&unit, u, st, cw));
}

fn act_backward_with<A: Activation>(unit: &Unit, u: usize, st: Option<&BnState>, cw: &mut ChunkWs) {
    let len = cw.n * unit.out_len();
    let dy = &mut cw.dz[..len];
    let z = &cw.z[u][..len];
    let g = &cw.g[u + 1][..len];
    let out = &cw.a[u + 1][..len];
    if let Some(st) = st {
        let rows = unit.hw_out * unit.hw_out;
        return bn::act_backward::<A>(z, out, g, dy, st, rows, &mut cw.part, &mut cw.acc);
    }
    if unit.unflatten {
        let (len, c, px) = (unit.out_len(), unit.c_out, unit.hw_out * unit.hw_out);
        for ((zf, of), (gf, df)) in z
            .chunks_exact(len)
            .zip(out.chunks_exact(len))
            .zip(g.chunks_exact(len).zip(dy.chunks_exact_mut(len)))
        {
            for ch in 0..c {
                for q in 0..px {
                    let (i, o) = (ch * px + q, q * c + ch);
                    df[i] = A::bwd(zf[i], of[o], gf[o]);
                }
            }
        }
    } else {
        for (((d, z), o), g) in dy.iter_mut().zip(z).zip(out).zip(g) {
            *d = A::bwd(*z, *o, *g);
        }
    }
}

/// Unit `u`'s parameter gradients (into `cw.grad`) and its input's gradient `g[u]` (none for
/// the stem, whose input is the frame), from `cw.dz` after [`act_backward`] and the
/// minibatch's batch-norm sums; adds the residual's gradient where `a[u]` is a block input.
pub fn op_backward(w: &Weights, l: &AeLayout, u: usize, st: Option<&BnState>, cw: &mut ChunkWs) {
    let unit = l.units[u];
    let (n, ci, co) = (cw.n, unit.c_in, unit.c_out);
    let ChunkWs {
        a,
        z,
        g,
        dz,
        cols,
        tcols,
        dsw,
        grad,
        ..
    } = cw;
    let dz = &mut dz[..n * unit.out_len()];
    if let Some(st) = st {
        bn::input_grad(&z[u][..n * unit.out_len()], dz, st);
    }
    let x = &a[u][..if u == 0 { 0 } else { n * unit.in_len() }];
    let (g_lo, g_hi) = g.split_at_mut(u + 1);
    let dx = &mut g_lo[u][..if u == 0 { 0 } else { n * unit.in_len() }];
    let rows = n * unit.hw_out * unit.hw_out;
    match unit.op {
        Op::Stem { .. } => {
            let kc = ci * 9;
            let (cols, dsw) = (&cols[..rows * kc], &mut dsw[..co * kc]);
            conv::conv_rows_bwd(cols, w.swapped(u, co * kc), dz, dsw, None, rows, kc, co);
        }
        Op::Pointwise { w: at } => {
            let dw = &mut grad[at..at + co * ci];
            conv::conv_rows_bwd(x, &w.p[at..at + co * ci], dz, dw, Some(dx), rows, ci, co);
        }
        Op::Depthwise { stride, .. } => {
            let dsw = &mut dsw[..9 * co];
            conv::dw_bwd(
                x,
                w.swapped(u, 9 * co),
                dz,
                dx,
                dsw,
                n,
                unit.hw_in,
                co,
                stride,
            );
        }
        Op::Dense { w: at, b } => {
            let out = unit.out_len();
            let (dw, db) = two_mut(grad, at, ci * out, b, out);
            conv::dense_bwd(x, &w.p[at..at + ci * out], dz, dw, db, dx, n, ci);
        }
        Op::ConvT { b, .. } => {
            let wt = w.swapped(u, ci * co * 9);
            let db = &mut grad[b..b + co];
            let dsw = &mut dsw[..ci * co * 9];
            convt(&unit, n).backward(x, wt, dz, tcols, dsw, db, Some(dx));
        }
    }
    // The swapped weights' gradients back into burn's order.
    if let Some((at, [outer, a, t])) = unit.swapped_weight() {
        conv::swap_last2(&dsw[..outer * a * t], [outer, t, a], &mut grad[at..]);
    }
    if let Some(j) = l.residual_into[u] {
        let from = &g_hi[j - u - 1][..dx.len()];
        dx.iter_mut().zip(from).for_each(|(d, v)| *d += v);
    }
}
