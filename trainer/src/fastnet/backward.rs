//! The head's backward pass on one chunk: from `ws.dlogits` and `ws.dvalue` (the loss's
//! gradients, already divided by the minibatch size) to `ws.grad`, the parameter gradient in
//! layout order. Each layer is the transpose of its step in `forward.rs`; the reference it is
//! tested against is burn's autodiff of `nn::Head::forward`.

use super::gemm::{matmul, View};
use super::layout::{Dense, HeadLayout};
use super::workspace::Workspace;

/// Backward of `y = act(x @ w + b)`: masks `dy` by ReLU's derivative (when `y` is given),
/// writes `dw` and `db` into `g`, and `dx` when asked.
#[allow(clippy::too_many_arguments)]
fn dense_bwd(
    p: &[f32],
    g: &mut [f32],
    d: Dense,
    x: &[f32],
    xv: View,
    y: Option<&[f32]>,
    dy: &mut [f32],
    dyv: View,
    dx: Option<(&mut [f32], View)>,
) {
    if let Some(y) = y {
        for r in 0..dyv.rows {
            let (ys, ds) = (&y[r * dyv.rs..], &mut dy[r * dyv.rs..r * dyv.rs + d.out]);
            for (dv, yv) in ds.iter_mut().zip(ys) {
                if *yv <= 0.0 {
                    *dv = 0.0;
                }
            }
        }
    }
    matmul(
        &mut g[d.w..],
        View::rm(d.inp, d.out),
        x,
        xv.t(),
        dy,
        dyv,
        false,
    );
    let db = &mut g[d.b..d.b + d.out];
    db.fill(0.0);
    for r in 0..dyv.rows {
        db.iter_mut()
            .zip(&dy[r * dyv.rs..r * dyv.rs + d.out])
            .for_each(|(a, v)| *a += v);
    }
    if let Some((dx, dxv)) = dx {
        matmul(
            dx,
            dxv,
            dy,
            dyv,
            &p[d.w..],
            View::rm(d.inp, d.out).t(),
            false,
        );
    }
}

/// Backward of an MLP whose first input is `input`; leaves the gradient of `input` in
/// `d_input`.
#[allow(clippy::too_many_arguments)]
fn mlp_bwd(
    p: &[f32],
    g: &mut [f32],
    layers: &[Dense],
    input: &[f32],
    acts: &[Vec<f32>],
    dacts: &mut [Vec<f32>],
    d_input: &mut [f32],
    b: usize,
) {
    for i in (0..layers.len()).rev() {
        let d = layers[i];
        let x: &[f32] = if i == 0 { input } else { &acts[i - 1] };
        let (lo, hi) = dacts.split_at_mut(i);
        let dx: &mut [f32] = if i == 0 { d_input } else { &mut lo[i - 1] };
        dense_bwd(
            p,
            g,
            d,
            x,
            View::rm(b, d.inp),
            Some(&acts[i]),
            &mut hi[0],
            View::rm(b, d.out),
            Some((dx, View::rm(b, d.inp))),
        );
    }
}

#[allow(clippy::too_many_arguments)]
fn out_bwd(
    p: &[f32],
    g: &mut [f32],
    d: Dense,
    feat: &[f32],
    acts: &[Vec<f32>],
    dacts: &mut [Vec<f32>],
    dout: &mut [f32],
    b: usize,
    layers: &[Dense],
    dfeat: &mut [f32],
) {
    // The output layer (no activation), then the hidden layers down to the features.
    let x: &[f32] = acts.last().map_or(feat, |v| v);
    let dx: &mut [f32] = match dacts.last_mut() {
        Some(v) => v.as_mut_slice(),
        None => &mut *dfeat,
    };
    dense_bwd(
        p,
        g,
        d,
        x,
        View::rm(b, d.inp),
        None,
        dout,
        View::rm(b, d.out),
        Some((dx, View::rm(b, d.inp))),
    );
    if !layers.is_empty() {
        mlp_bwd(p, g, layers, feat, acts, dacts, dfeat, b);
    }
}

pub fn backward(p: &[f32], l: &HeadLayout, ws: &mut Workspace) {
    let b = ws.b;
    let g = &mut ws.grad;
    out_bwd(
        p,
        g,
        l.pi_out,
        &ws.feat,
        &ws.pi,
        &mut ws.dpi,
        &mut ws.dlogits,
        b,
        &l.pi,
        &mut ws.dfeat,
    );
    out_bwd(
        p,
        g,
        l.vf_out,
        &ws.feat,
        &ws.vf,
        &mut ws.dvf,
        &mut ws.dvalue,
        b,
        &l.vf,
        &mut ws.dfeat_vf,
    );
    let nf = l.fusion.out;
    ws.dfeat[..b * nf]
        .iter_mut()
        .zip(&ws.dfeat_vf[..b * nf])
        .for_each(|(a, v)| *a += v);
    let cw = l.fusion.inp;
    dense_bwd(
        p,
        g,
        l.fusion,
        &ws.cat,
        View::rm(b, cw),
        Some(&ws.feat),
        &mut ws.dfeat,
        View::rm(b, nf),
        Some((&mut ws.dcat, View::rm(b, cw))),
    );
    // Scalar fusion's output is `cat`'s last columns.
    let (c, so, sh) = (l.pooled(), l.s_out, l.s_hidden);
    let sf = l.scalar_fusion;
    dense_bwd(
        p,
        g,
        sf,
        &ws.o,
        View::rm(b, 5 * so),
        Some(&ws.cat[c..]),
        &mut ws.dcat[c..],
        View::rows_apart(b, sf.out, cw),
        Some((&mut ws.d_o, View::rm(b, 5 * so))),
    );
    for k in 0..5 {
        let d = l.scalar_out(k);
        dense_bwd(
            p,
            g,
            d,
            &ws.h[k * sh..],
            View::rows_apart(b, sh, 5 * sh),
            Some(&ws.o[k * so..]),
            &mut ws.d_o[k * so..],
            View::rows_apart(b, so, 5 * so),
            Some((&mut ws.dh[k * sh..], View::rows_apart(b, sh, 5 * sh))),
        );
    }
    // The first scalar layer: h = relu(s * w1 + b1), one input number per scalar.
    g[l.w1..l.w1 + 5 * sh].fill(0.0);
    g[l.b1..l.b1 + 5 * sh].fill(0.0);
    for s in 0..b {
        for k in 0..5 {
            let x = ws.s[s * 5 + k];
            for i in 0..sh {
                let at = (s * 5 + k) * sh + i;
                if ws.h[at] > 0.0 {
                    g[l.w1 + k * sh + i] += ws.dh[at] * x;
                    g[l.b1 + k * sh + i] += ws.dh[at];
                }
            }
        }
    }
    // Pool: each time step gets the pooled gradient over the step count.
    let tf = l.t_final();
    let inv = 1.0 / tf as f32;
    let n = l.temporal.len();
    let dlast = &mut ws.dx[n];
    for s in 0..b {
        for j in 0..tf {
            let row = &mut dlast[(s * tf + j) * c..(s * tf + j + 1) * c];
            row.iter_mut()
                .zip(&ws.dcat[s * cw..s * cw + c])
                .for_each(|(r, v)| *r = v * inv);
        }
    }
    for i in (0..n).rev() {
        let t = l.temporal[i];
        let (rows, win) = (b * t.t_out, t.k * t.c_in);
        let (lo, hi) = ws.dx.split_at_mut(i + 1);
        // The input latents need no gradient: the encoder is frozen.
        let dcol = (i > 0).then_some((&mut ws.dcol[i][..], View::rm(rows, win)));
        dense_bwd(
            p,
            g,
            t.dense,
            &ws.col[i],
            View::rm(rows, win),
            Some(&ws.x[i + 1]),
            &mut hi[0],
            View::rm(rows, t.dense.out),
            dcol,
        );
        if i > 0 {
            // Overlapping windows add their gradients back onto the time steps.
            let dxi = &mut lo[i];
            dxi[..b * t.t_in * t.c_in].fill(0.0);
            for s in 0..b {
                for j in 0..t.t_out {
                    let src = &ws.dcol[i][(s * t.t_out + j) * win..(s * t.t_out + j + 1) * win];
                    let dst = s * t.t_in * t.c_in + j * t.c_in;
                    dxi[dst..dst + win]
                        .iter_mut()
                        .zip(src)
                        .for_each(|(a, v)| *a += v);
                }
            }
        }
    }
}
