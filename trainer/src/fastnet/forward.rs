//! The head's forward pass on one chunk (SPEC §3's layers, in the order of [`Head::forward`]
//! in `nn/head.rs`, which is the reference this must match): Conv1D layers as dense layers over
//! copied windows, average pool, five scalar MLPs, scalar fusion, fusion, policy and value MLPs.
//!
//! [`Head::forward`]: crate::nn::Head::forward

use super::gemm::{matmul, View};
use super::layout::{Dense, HeadLayout};
use super::workspace::Workspace;

/// `y = x @ w + b`, then ReLU if `relu`; `x` and `y` may be column blocks of wider rows.
pub(super) fn dense_fwd(
    p: &[f32],
    d: Dense,
    x: &[f32],
    xv: View,
    y: &mut [f32],
    yv: View,
    relu: bool,
) {
    matmul(y, yv, x, xv, &p[d.w..], View::rm(d.inp, d.out), false);
    let bias = &p[d.b..d.b + d.out];
    for r in 0..yv.rows {
        let row = &mut y[r * yv.rs..r * yv.rs + d.out];
        for (v, b) in row.iter_mut().zip(bias) {
            *v += b;
            if relu && *v < 0.0 {
                *v = 0.0;
            }
        }
    }
}

/// Runs the forward pass of the `ws.b` samples loaded into `ws`; leaves every activation
/// in `ws` (the backward pass reads them) and the outputs in `ws.logits` and `ws.value`.
pub fn forward(p: &[f32], l: &HeadLayout, ws: &mut Workspace) {
    let b = ws.b;
    for (i, t) in l.temporal.iter().enumerate() {
        // Window j of sample s is its time steps j..j+k: contiguous in `[T, C]`.
        let win = t.k * t.c_in;
        let (xin, col) = (&ws.x[i], &mut ws.col[i]);
        for s in 0..b {
            for j in 0..t.t_out {
                let src = s * t.t_in * t.c_in + j * t.c_in;
                let dst = (s * t.t_out + j) * win;
                col[dst..dst + win].copy_from_slice(&xin[src..src + win]);
            }
        }
        let rows = b * t.t_out;
        let out = &mut ws.x[i + 1];
        dense_fwd(
            p,
            t.dense,
            &ws.col[i],
            View::rm(rows, win),
            out,
            View::rm(rows, t.dense.out),
            true,
        );
    }
    // Average pool over time into the first columns of `cat`.
    let (c, tf) = (l.pooled(), l.t_final());
    let cw = l.fusion.inp;
    let last = ws.x.last().expect("x[0] always exists");
    let inv = 1.0 / tf as f32;
    for s in 0..b {
        let row = &mut ws.cat[s * cw..s * cw + c];
        row.fill(0.0);
        for j in 0..tf {
            let src = &last[(s * tf + j) * c..(s * tf + j + 1) * c];
            row.iter_mut().zip(src).for_each(|(r, v)| *r += v);
        }
        row.iter_mut().for_each(|r| *r *= inv);
    }
    // Scalar k's MLP: 1 -> hidden (ReLU) -> out (ReLU).
    let (sh, so) = (l.s_hidden, l.s_out);
    for s in 0..b {
        for k in 0..5 {
            let x = ws.s[s * 5 + k];
            let h = &mut ws.h[(s * 5 + k) * sh..(s * 5 + k + 1) * sh];
            for (i, hv) in h.iter_mut().enumerate() {
                *hv = (x * p[l.w1 + k * sh + i] + p[l.b1 + k * sh + i]).max(0.0);
            }
        }
    }
    for k in 0..5 {
        let d = l.scalar_out(k);
        dense_fwd(
            p,
            d,
            &ws.h[k * sh..],
            View::rows_apart(b, sh, 5 * sh),
            &mut ws.o[k * so..],
            View::rows_apart(b, so, 5 * so),
            true,
        );
    }
    // Scalar fusion writes the last columns of `cat`; fusion reads all of it.
    dense_fwd(
        p,
        l.scalar_fusion,
        &ws.o,
        View::rm(b, 5 * so),
        &mut ws.cat[c..],
        View::rows_apart(b, l.scalar_fusion.out, cw),
        true,
    );
    dense_fwd(
        p,
        l.fusion,
        &ws.cat,
        View::rm(b, cw),
        &mut ws.feat,
        View::rm(b, l.fusion.out),
        true,
    );
    mlp_fwd(p, &l.pi, &ws.feat, &mut ws.pi, b);
    let x = ws.pi.last().unwrap_or(&ws.feat);
    dense_fwd(
        p,
        l.pi_out,
        x,
        View::rm(b, l.pi_out.inp),
        &mut ws.logits,
        View::rm(b, l.n_actions),
        false,
    );
    mlp_fwd(p, &l.vf, &ws.feat, &mut ws.vf, b);
    let x = ws.vf.last().unwrap_or(&ws.feat);
    dense_fwd(
        p,
        l.vf_out,
        x,
        View::rm(b, l.vf_out.inp),
        &mut ws.value,
        View::rm(b, 1),
        false,
    );
}

fn mlp_fwd(p: &[f32], layers: &[Dense], input: &[f32], acts: &mut [Vec<f32>], b: usize) {
    for (i, d) in layers.iter().enumerate() {
        let (done, rest) = acts.split_at_mut(i);
        let x: &[f32] = if i == 0 { input } else { &done[i - 1] };
        dense_fwd(
            p,
            *d,
            x,
            View::rm(b, d.inp),
            &mut rest[0],
            View::rm(b, d.out),
            true,
        );
    }
}
