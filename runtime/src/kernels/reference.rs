//! Plain scalar reference kernels: the definition of every op's output bits.
//!
//! Written for clarity, one output element at a time, straight from the formulas in
//! `model_format`'s op docs; the optimised kernels in [`super::fast`] are tested against them.
//! Generic over the activation types ([`Act`]: int8 or int16); the arithmetic is the same
//! wrapping i32 arithmetic for both, only the output clamp's bounds differ.

use super::{Act, AddParams, ChannelQuant, ConvShape, OutQuant, Rescale};
use crate::quant::{mbqm, requant};

/// Dense convolution (also pointwise 1x1 and, with `w = 1`, Conv1d):
/// `acc = bias[co] + Σ w[co][ky][kx][ci] * (x[iy][ix][ci] - in_zp)` over the taps inside the
/// input (padding contributes 0), `iy = oy * stride + ky - pad_h`, likewise `ix`.
pub fn conv<A: Act, B: Act>(
    s: &ConvShape,
    x: &[A],
    w: &[i8],
    q: &ChannelQuant<'_>,
    oq: &OutQuant,
    out: &mut [B],
) {
    assert!(x.len() >= s.in_len() && w.len() >= s.dense_weights() && out.len() >= s.out_len());
    assert!(q.covers(s.cout));
    for oy in 0..s.ho {
        for ox in 0..s.wo {
            for co in 0..s.cout {
                let (bias, m, sh) = q.get(co);
                let mut acc = bias;
                for ky in 0..s.kh {
                    for kx in 0..s.kw {
                        let iy = (oy * s.stride + ky) as isize - s.pad_h as isize;
                        let ix = (ox * s.stride + kx) as isize - s.pad_w as isize;
                        if iy < 0 || ix < 0 || iy >= s.h as isize || ix >= s.w as isize {
                            continue;
                        }
                        for ci in 0..s.cin {
                            let xv = x[(iy as usize * s.w + ix as usize) * s.cin + ci].get();
                            let wv = w[((co * s.kh + ky) * s.kw + kx) * s.cin + ci] as i32;
                            acc = acc.wrapping_add(wv.wrapping_mul(xv.wrapping_sub(oq.in_zp)));
                        }
                    }
                }
                out[(oy * s.wo + ox) * s.cout + co] =
                    B::put(requant(acc, m, sh, oq.out_zp, oq.min, oq.max));
            }
        }
    }
}

/// Depthwise convolution, channel multiplier 1: weights `[ky][kx][c]`, otherwise as [`conv`]
/// with `cin = cout`.
pub fn depthwise<A: Act, B: Act>(
    s: &ConvShape,
    x: &[A],
    w: &[i8],
    q: &ChannelQuant<'_>,
    oq: &OutQuant,
    out: &mut [B],
) {
    assert!(s.cin == s.cout);
    assert!(x.len() >= s.in_len() && w.len() >= s.depthwise_weights() && out.len() >= s.out_len());
    assert!(q.covers(s.cout));
    for oy in 0..s.ho {
        for ox in 0..s.wo {
            for c in 0..s.cout {
                let (bias, m, sh) = q.get(c);
                let mut acc = bias;
                for ky in 0..s.kh {
                    for kx in 0..s.kw {
                        let iy = (oy * s.stride + ky) as isize - s.pad_h as isize;
                        let ix = (ox * s.stride + kx) as isize - s.pad_w as isize;
                        if iy < 0 || ix < 0 || iy >= s.h as isize || ix >= s.w as isize {
                            continue;
                        }
                        let xv = x[(iy as usize * s.w + ix as usize) * s.cin + c].get();
                        let wv = w[(ky * s.kw + kx) * s.cout + c] as i32;
                        acc = acc.wrapping_add(wv.wrapping_mul(xv.wrapping_sub(oq.in_zp)));
                    }
                }
                out[(oy * s.wo + ox) * s.cout + c] =
                    B::put(requant(acc, m, sh, oq.out_zp, oq.min, oq.max));
            }
        }
    }
}

/// The accumulator of output `co` of a fully connected layer over `n` inputs.
fn fc_acc<A: Act>(n: usize, co: usize, x: &[A], w: &[i8], bias: i32, in_zp: i32) -> i32 {
    let mut acc = bias;
    for i in 0..n {
        let (wv, xv) = (w[co * n + i] as i32, x[i].get());
        acc = acc.wrapping_add(wv.wrapping_mul(xv.wrapping_sub(in_zp)));
    }
    acc
}

/// Fully connected with an activation output: weights `[cout][n]` over the flattened input.
pub fn fc<A: Act, B: Act>(
    n: usize,
    cout: usize,
    x: &[A],
    w: &[i8],
    q: &ChannelQuant<'_>,
    oq: &OutQuant,
    out: &mut [B],
) {
    assert!(x.len() >= n && w.len() >= n * cout && out.len() >= cout && q.covers(cout));
    for (co, o) in out.iter_mut().enumerate().take(cout) {
        let (bias, m, sh) = q.get(co);
        let acc = fc_acc(n, co, x, w, bias, oq.in_zp);
        *o = B::put(requant(acc, m, sh, oq.out_zp, oq.min, oq.max));
    }
}

/// Fully connected with int32 output (logits, value): `MBQM(acc)` with zero point 0 and no
/// clamp, written as little-endian bytes (the arena gives no alignment guarantee).
pub fn fc_i32<A: Act>(
    n: usize,
    cout: usize,
    x: &[A],
    w: &[i8],
    q: &ChannelQuant<'_>,
    in_zp: i32,
    out: &mut [u8],
) {
    assert!(x.len() >= n && w.len() >= n * cout && out.len() >= 4 * cout && q.covers(cout));
    for (co, o) in out.chunks_exact_mut(4).enumerate().take(cout) {
        let (bias, m, sh) = q.get(co);
        let acc = fc_acc(n, co, x, w, bias, in_zp);
        o.copy_from_slice(&mbqm(acc, m, sh).to_le_bytes());
    }
}

/// TFLite's ADD (int8 and int16): `a' = MBQM((a - a_zp) << left_shift, a_mult, a_shift)`,
/// likewise `b'`, `out = clamp(out_zp + MBQM(a' + b', out_mult, out_shift))`; `a' + b'` wraps.
pub fn add<A: Act>(p: &AddParams, a: &[A], b: &[A], out: &mut [A]) {
    assert!(a.len() >= out.len() && b.len() >= out.len());
    let ls = p.left_shift.min(30);
    for ((o, &av), &bv) in out.iter_mut().zip(a).zip(b) {
        // |a - zp| <= 255 with a left shift <= 20 (int8), |a| <= 2^15 with one <= 15 (int16),
        // as validated, so the shift cannot overflow; wrapping_shl keeps a hand-made file
        // with a larger shift panic-free all the same.
        let a1 = mbqm(
            av.get().wrapping_sub(p.a_zp).wrapping_shl(ls),
            p.a_multiplier,
            p.a_shift,
        );
        let b1 = mbqm(
            bv.get().wrapping_sub(p.b_zp).wrapping_shl(ls),
            p.b_multiplier,
            p.b_shift,
        );
        *o = A::put(requant(
            a1.wrapping_add(b1),
            p.out_multiplier,
            p.out_shift,
            p.out_zp,
            p.min,
            p.max,
        ));
    }
}

/// One input of a concatenation along the last axis: `rows` rows of `cin` channels go to
/// columns `[col, col + cin)` of an output with `cout` channels per row, each value as
/// `clamp(out_zp + MBQM(x - in_zp, m, s))` to the output type's codes.
#[allow(clippy::too_many_arguments)]
pub fn concat_part<A: Act, B: Act>(
    r: &Rescale,
    rows: usize,
    cin: usize,
    cout: usize,
    col: usize,
    x: &[A],
    out: &mut [B],
) {
    assert!(x.len() >= rows * cin && col + cin <= cout && out.len() >= rows * cout);
    for row in 0..rows {
        for c in 0..cin {
            let v = x[row * cin + c].get().wrapping_sub(r.in_zp);
            out[row * cout + col + c] =
                B::put(requant(v, r.multiplier, r.shift, r.out_zp, B::MIN, B::MAX));
        }
    }
}

/// Average over every axis but the last (`rows` rows of `c` channels):
/// `out[c] = clamp(out_zp + MBQM(Σ (x - in_zp), m, s))` to the output type's codes; the
/// multiplier carries the `1 / rows`.
pub fn avg_pool<A: Act, B: Act>(r: &Rescale, rows: usize, c: usize, x: &[A], out: &mut [B]) {
    assert!(x.len() >= rows * c && out.len() >= c);
    for (ch, o) in out.iter_mut().enumerate().take(c) {
        let mut sum = 0i32;
        for row in 0..rows {
            sum = sum.wrapping_add(x[row * c + ch].get().wrapping_sub(r.in_zp));
        }
        *o = B::put(requant(
            sum,
            r.multiplier,
            r.shift,
            r.out_zp,
            B::MIN,
            B::MAX,
        ));
    }
}

/// Elementwise int8 lookup: `out = table[x + 128]`.
// Inlinable on x86_64, where the fast kernels' AVX2 entry compiles this same code with
// AVX2; elsewhere a call, as the device's tuning assumes.
#[cfg_attr(target_arch = "x86_64", inline)]
pub fn lut(table: &[u8; 256], x: &[i8], out: &mut [i8]) {
    for (o, &v) in out.iter_mut().zip(x) {
        *o = table[(v as i16 + 128) as usize] as i8;
    }
}

/// Elementwise int16 lookup with linear interpolation between 513 samples (i16 LE, see
/// `model_format::Op::Lut`): `u = x + 32768`, `k = u >> 7`, `f = u & 127`,
/// `out = clamp(t[k] + (((t[k + 1] - t[k]) * f + 64) >> 7))`.
// Inlinable on x86_64, where the fast kernels' AVX2 entry compiles this same code with
// AVX2; elsewhere a call, as the device's tuning assumes.
#[cfg_attr(target_arch = "x86_64", inline)]
pub fn lut16(table: &[u8], x: &[i16], out: &mut [i16]) {
    assert!(table.len() >= model_format::LUT16_BYTES);
    let t = |k: usize| model_format::le_i16(table, k) as i32;
    for (o, &v) in out.iter_mut().zip(x) {
        let u = (v as i32 + 32768) as usize;
        let (k, f) = (u >> 7, (u & 127) as i32);
        let (lo, hi) = (t(k), t(k + 1));
        let y = lo + (((hi - lo) * f + 64) >> 7);
        *o = y.clamp(-32768, 32767) as i16;
    }
}
