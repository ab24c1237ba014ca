//! Forward and backward of the autoencoder's linear layers on one chunk of frames, maps HWC
//! per frame and weights in burn's layout: the stem (3x3 stride 2 through copied windows and
//! a matrix product), 1x1 convolutions and dense layers (matrix products), the 3x3 depthwise
//! convolution (a loop along channels). The transposed convolution is in `convt.rs`. The
//! reference is burn's `Conv2d` and `Linear` (SPEC §3's encoder), through the tests.
//!
//! Backward functions overwrite their parameter gradients (each parameter belongs to one
//! layer, so a chunk's gradient is written once per pass).

use crate::fastnet::gemm::{matmul, View};

/// Output side of a 3x3 convolution with padding 1 and stride `s`.
pub fn out_side(h: usize, s: usize) -> usize {
    (h - 1) / s + 1
}

/// `dst [outer, b, a]` = `src [outer, a, b]` with its last two axes swapped: burn's weights
/// into the orders the loops here read along (and their gradients back).
pub fn swap_last2(src: &[f32], [outer, a, b]: [usize; 3], dst: &mut [f32]) {
    for o in 0..outer {
        let (s, d) = (
            &src[o * a * b..(o + 1) * a * b],
            &mut dst[o * a * b..(o + 1) * a * b],
        );
        for i in 0..a {
            for j in 0..b {
                d[j * a + i] = s[i * b + j];
            }
        }
    }
}

/// The stem's input windows: `frames` (u8 HWC, side `h`, `c` channels) scaled by 1/255 as
/// `frames_to_tensor` does, into `cols` `[n * ho * ho, 9 * c]`, columns in (ky, kx, channel)
/// order (burn's weight swapped by [`swap_last2`] to match), zero in the padding.
pub fn stem_cols(frames: &[&[u8]], h: usize, c: usize, cols: &mut [f32]) {
    let ho = out_side(h, 2);
    let k = c * 9;
    for (f, frame) in frames.iter().enumerate() {
        let rows = &mut cols[f * ho * ho * k..(f + 1) * ho * ho * k];
        for oy in 0..ho {
            for ox in 0..ho {
                let row = &mut rows[(oy * ho + ox) * k..(oy * ho + ox + 1) * k];
                for ky in 0..3 {
                    let iy = (2 * oy + ky).wrapping_sub(1);
                    let dst = &mut row[ky * 3 * c..(ky + 1) * 3 * c];
                    if iy >= h {
                        dst.fill(0.0);
                        continue;
                    }
                    let line = &frame[iy * h * c..(iy + 1) * h * c];
                    if ox > 0 && 2 * ox + 1 < h {
                        let src = &line[(2 * ox - 1) * c..(2 * ox + 2) * c];
                        for (d, s) in dst.iter_mut().zip(src) {
                            *d = f32::from(*s) / 255.0;
                        }
                        continue;
                    }
                    for kx in 0..3 {
                        let ix = (2 * ox + kx).wrapping_sub(1);
                        for ch in 0..c {
                            dst[kx * c + ch] = if ix < h {
                                f32::from(line[ix * c + ch]) / 255.0
                            } else {
                                0.0
                            };
                        }
                    }
                }
            }
        }
    }
}

/// `z [rows, cout] = x [rows, cin] @ w^T` for a weight stored `[cout, cin]` (a 1x1
/// convolution, or the stem on its windows).
pub fn conv_rows_fwd(x: &[f32], w: &[f32], z: &mut [f32], rows: usize, cin: usize, cout: usize) {
    matmul(
        z,
        View::rm(rows, cout),
        x,
        View::rm(rows, cin),
        w,
        View::rm(cout, cin).t(),
        false,
    );
}

/// Backward of [`conv_rows_fwd`]: `dw = dz^T @ x`, and `dx = dz @ w` when asked.
#[allow(clippy::too_many_arguments)]
pub fn conv_rows_bwd(
    x: &[f32],
    w: &[f32],
    dz: &[f32],
    dw: &mut [f32],
    dx: Option<&mut [f32]>,
    rows: usize,
    cin: usize,
    cout: usize,
) {
    let zv = View::rm(rows, cout);
    matmul(
        dw,
        View::rm(cout, cin),
        dz,
        zv.t(),
        x,
        View::rm(rows, cin),
        false,
    );
    if let Some(dx) = dx {
        matmul(
            dx,
            View::rm(rows, cin),
            dz,
            zv,
            w,
            View::rm(cout, cin),
            false,
        );
    }
}

/// `z [n, out] = x [n, inp] @ w + b` (burn's `Linear`, `w` `[inp, out]`).
pub fn dense_fwd(x: &[f32], w: &[f32], b: &[f32], z: &mut [f32], n: usize, inp: usize) {
    let out = b.len();
    matmul(
        z,
        View::rm(n, out),
        x,
        View::rm(n, inp),
        w,
        View::rm(inp, out),
        false,
    );
    for row in z[..n * out].chunks_exact_mut(out) {
        row.iter_mut().zip(b).for_each(|(v, b)| *v += b);
    }
}

/// Backward of [`dense_fwd`]: `dw = x^T @ dz`, `db = sum dz`, `dx = dz @ w^T`.
#[allow(clippy::too_many_arguments)]
pub fn dense_bwd(
    x: &[f32],
    w: &[f32],
    dz: &[f32],
    dw: &mut [f32],
    db: &mut [f32],
    dx: &mut [f32],
    n: usize,
    inp: usize,
) {
    let out = db.len();
    let zv = View::rm(n, out);
    matmul(
        dw,
        View::rm(inp, out),
        x,
        View::rm(n, inp).t(),
        dz,
        zv,
        false,
    );
    column_sums(&dz[..n * out], db);
    matmul(
        dx,
        View::rm(n, inp),
        dz,
        zv,
        w,
        View::rm(inp, out).t(),
        false,
    );
}

/// `out[c] = sum over rows of m[r, c]` (`m` row-major with `out.len()` columns).
pub fn column_sums(m: &[f32], out: &mut [f32]) {
    out.fill(0.0);
    for row in m.chunks_exact(out.len()) {
        out.iter_mut().zip(row).for_each(|(a, v)| *a += v);
    }
}

/// Depthwise 3x3 convolution, padding 1, stride `s`: `x` `[n, h, h, c]` -> `z` `[n, ho, ho,
/// c]`, `wt` burn's `[c, 1, 3, 3]` swapped to `[9, c]` (so the loops run along channels,
/// contiguous in HWC maps).
pub fn dw_fwd(x: &[f32], wt: &[f32], z: &mut [f32], n: usize, h: usize, c: usize, s: usize) {
    let ho = out_side(h, s);
    for f in 0..n {
        let xf = &x[f * h * h * c..(f + 1) * h * h * c];
        let zf = &mut z[f * ho * ho * c..(f + 1) * ho * ho * c];
        for oy in 0..ho {
            for ox in 0..ho {
                let out = &mut zf[(oy * ho + ox) * c..(oy * ho + ox + 1) * c];
                out.fill(0.0);
                for ky in 0..3 {
                    let iy = (s * oy + ky).wrapping_sub(1);
                    if iy >= h {
                        continue;
                    }
                    for kx in 0..3 {
                        let ix = (s * ox + kx).wrapping_sub(1);
                        if ix >= h {
                            continue;
                        }
                        let xi = &xf[(iy * h + ix) * c..(iy * h + ix + 1) * c];
                        let wk = &wt[(ky * 3 + kx) * c..(ky * 3 + kx + 1) * c];
                        for ((o, a), b) in out.iter_mut().zip(xi).zip(wk) {
                            *o += a * b;
                        }
                    }
                }
            }
        }
    }
}

/// Backward of [`dw_fwd`]: `dx` and the weight gradient `dwt` `[9, c]` (both overwritten).
#[allow(clippy::too_many_arguments)]
pub fn dw_bwd(
    x: &[f32],
    wt: &[f32],
    dz: &[f32],
    dx: &mut [f32],
    dwt: &mut [f32],
    n: usize,
    h: usize,
    c: usize,
    s: usize,
) {
    let ho = out_side(h, s);
    dx[..n * h * h * c].fill(0.0);
    dwt[..9 * c].fill(0.0);
    for f in 0..n {
        let xf = &x[f * h * h * c..(f + 1) * h * h * c];
        let dxf = &mut dx[f * h * h * c..(f + 1) * h * h * c];
        let dzf = &dz[f * ho * ho * c..(f + 1) * ho * ho * c];
        for oy in 0..ho {
            for ox in 0..ho {
                let g = &dzf[(oy * ho + ox) * c..(oy * ho + ox + 1) * c];
                for ky in 0..3 {
                    let iy = (s * oy + ky).wrapping_sub(1);
                    if iy >= h {
                        continue;
                    }
                    for kx in 0..3 {
                        let ix = (s * ox + kx).wrapping_sub(1);
                        if ix >= h {
                            continue;
                        }
                        let at = (iy * h + ix) * c;
                        let t = (ky * 3 + kx) * c;
                        let (xi, di) = (&xf[at..at + c], &mut dxf[at..at + c]);
                        let (wk, dk) = (&wt[t..t + c], &mut dwt[t..t + c]);
                        for (((g, w), (x, dk)), di) in
                            g.iter().zip(wk).zip(xi.iter().zip(dk)).zip(di)
                        {
                            *di += g * w;
                            *dk += g * x;
                        }
                    }
                }
            }
        }
    }
}
