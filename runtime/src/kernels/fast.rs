//! Optimised kernels, bit-identical to [`super::reference`].
//!
//! Everything weighted becomes matrix-vector work on a widened activation vector: the
//! activations a group of outputs shares are converted once to `x - zp` in i16 (the padding
//! as 0, which is exactly "padding contributes nothing"), then swept against contiguous
//! weight rows four at a time by [`super::dot::dot4`]. No im2col buffer: the vector is one
//! output pixel's receptive field (at most [`PATCH`] values, on the stack) or a chunk of a
//! fully connected layer's input.
//!
//! Dense convolutions take output pixels in pairs where the vectors fit (`PAIR_OFFSET`), so
//! each weight row is loaded once per two pixels (Cortex-M4: 2 rows x 2 pixels per `SMLAD`
//! pass; x86_64: 4 rows x 2 pixels for pointwise layers). On x86_64 windowed convolutions
//! (the 3x3 stem) instead transpose the weights once per call ([`super::dot::tr`]) so that
//! 16 output channels sit in SIMD lanes.
//!
//! Depthwise convolution accumulates across channels instead (the weights `[ky][kx][c]` are
//! contiguous in `c`): groups of `DW_GROUP` channels with the taps innermost (Cortex-M4 DSP
//! halfword multiplies, AVX2), or the whole channel block innermost (SSE2).
//!
//! int8 ADD tabulates each input's rescaling (256 entries per input) once per call; int16 ADD
//! (65,536 codes) runs the reference formula.

#[cfg(target_arch = "x86_64")]
use super::dot::tr;
use super::dot::{dot, dot4, prepare, DW_GROUP, LANES, PAIR_OFFSET};
use super::requant::{requant_dsp, ChannelParams, BLOCK};
use super::{reference, Act, AddParams, ChannelQuant, ConvShape, OutQuant};
use crate::quant::{mbqm, requant_i8};

/// Output channels accumulated together (an i32 array on the stack).
const ACC: usize = BLOCK;
/// Activations widened at a time for a fully connected layer.
const CHUNK: usize = 512;
/// Largest receptive field (`kh * kw * cin`) the convolution keeps on the stack; larger ones
/// fall back to the reference kernel (same bits, slower). 2048 covers 3x3 up to 227 input
/// channels and the temporal Conv1d (k = 2) up to 1024.
pub const PATCH: usize = 2048;
/// Channels a depthwise step accumulates together.
const DW: usize = 64;
/// Depthwise loop order: groups of [`DW_GROUP`] channels with the taps innermost (the
/// Cortex-M4's DSP step, AVX2), or the channels of the whole block innermost (SSE2, where
/// that measured faster).
const DW_TAPS_INNER: bool = cfg!(any(reins_arm_dsp, target_feature = "avx2"));

/// `acc[c] += Σ_j p[j] * w[(c0 + c) * stride + i0 + j]` for `c < cb`: rows of a `[cout][stride]`
/// weight matrix, columns `[i0, i0 + p.len())`.
#[inline(always)]
fn rows_into(p: &[i16], w: &[i8], stride: usize, i0: usize, c0: usize, acc: &mut [i32]) {
    let len = p.len();
    let row = |co: usize| &w[co * stride + i0..][..len];
    let cb = acc.len();
    let mut c = 0;
    while c + 4 <= cb {
        let r = dot4(
            p,
            [
                row(c0 + c),
                row(c0 + c + 1),
                row(c0 + c + 2),
                row(c0 + c + 3),
            ],
        );
        for (a, v) in acc[c..c + 4].iter_mut().zip(r) {
            *a = a.wrapping_add(v);
        }
        c += 4;
    }
    while c < cb {
        acc[c] = acc[c].wrapping_add(dot(p, row(c0 + c)));
        c += 1;
    }
}

/// [`rows_into`] for two vectors at once: `p[..n]` into `acc_a`, `p[PAIR_OFFSET..][..n]` into
/// `acc_b` (rows of a `[cout][n]` matrix from `c0`; `n <= PAIR_OFFSET`). On the Cortex-M4 two
/// rows by two vectors per pass ([`super::dot::dot2x2`]); on x86_64 four rows by two vectors
/// ([`super::dot::dot4x2`]); elsewhere [`rows_into`] per vector.
#[inline(always)]
fn rows_into2(p: &[i16], n: usize, w: &[i8], c0: usize, acc_a: &mut [i32], acc_b: &mut [i32]) {
    #[cfg(target_arch = "x86_64")]
    {
        let (pa, pb) = (&p[..n], &p[PAIR_OFFSET..][..n]);
        let row = |co: usize| &w[co * n..][..n];
        let cb = acc_a.len().min(acc_b.len());
        let mut c = 0;
        while c + 4 <= cb {
            let rows = [
                row(c0 + c),
                row(c0 + c + 1),
                row(c0 + c + 2),
                row(c0 + c + 3),
            ];
            let [ra, rb] = super::dot::dot4x2(pa, pb, rows);
            for j in 0..4 {
                acc_a[c + j] = acc_a[c + j].wrapping_add(ra[j]);
                acc_b[c + j] = acc_b[c + j].wrapping_add(rb[j]);
            }
            c += 4;
        }
        while c < cb {
            acc_a[c] = acc_a[c].wrapping_add(dot(pa, row(c0 + c)));
            acc_b[c] = acc_b[c].wrapping_add(dot(pb, row(c0 + c)));
            c += 1;
        }
    }
    #[cfg(not(any(target_arch = "x86_64", reins_arm_dsp)))]
    {
        rows_into(&p[..n], w, n, 0, c0, acc_a);
        rows_into(&p[PAIR_OFFSET..][..n], w, n, 0, c0, acc_b);
    }
    #[cfg(reins_arm_dsp)]
    {
        let cb = acc_a.len().min(acc_b.len());
        // The block's rows in pairs (chunks: no per-row bounds check in the loop).
        let rows = &w[c0 * n..(c0 + cb) * n];
        let pairs = rows.chunks_exact(2 * n.max(1));
        let last = pairs.remainder();
        let accs = acc_a.chunks_exact_mut(2).zip(acc_b.chunks_exact_mut(2));
        for (r2, (a, b)) in pairs.zip(accs) {
            let (r0, r1) = r2.split_at(n);
            let r = super::dot::dot2x2(p, n, r0, r1);
            a[0] = a[0].wrapping_add(r[0]);
            a[1] = a[1].wrapping_add(r[1]);
            b[0] = b[0].wrapping_add(r[2]);
            b[1] = b[1].wrapping_add(r[3]);
        }
        if cb % 2 == 1 && n > 0 {
            let c = cb - 1;
            acc_a[c] = acc_a[c].wrapping_add(dot(&p[..n], last));
            acc_b[c] = acc_b[c].wrapping_add(dot(&p[PAIR_OFFSET..][..n], last));
        }
    }
}

/// Sets `acc[c]` to the bias of channel `c0 + c`.
#[inline(always)]
fn load_bias(q: &ChannelQuant<'_>, c0: usize, acc: &mut [i32]) {
    let bias = &q.bias[4 * c0..4 * (c0 + acc.len())];
    for (a, b) in acc.iter_mut().zip(bias.chunks_exact(4)) {
        *a = i32::from_le_bytes([b[0], b[1], b[2], b[3]]);
    }
}

/// Scratch the matrix-vector kernels share: the widened vector and the accumulators.
struct Scratch {
    p: [i16; PATCH],
    acc: [i32; ACC],
    /// The second pixel's accumulators of a pointwise pair.
    acc_b: [i32; ACC],
    /// One weight row copied and zero-extended to the padded patch length.
    row: [i8; PATCH],
}

impl Scratch {
    fn new() -> Scratch {
        Scratch {
            p: [0; PATCH],
            acc: [0; ACC],
            acc_b: [0; ACC],
            row: [0; PATCH],
        }
    }
}

/// A `[cout][n]` weight matrix and its per-row quantization.
#[derive(Clone, Copy)]
struct Matrix<'m> {
    w: &'m [i8],
    q: &'m ChannelQuant<'m>,
    n: usize,
    cout: usize,
}

/// Fully connected core: calls `emit(c0, acc)` with `acc[c] = bias[c0 + c] + Σ_i
/// w[c0 + c][i] * (x[i] - zp)` for consecutive blocks of output channels.
#[inline(always)]
fn fc_core<A: Act>(
    sc: &mut Scratch,
    x: &[A],
    zp: i32,
    m: Matrix<'_>,
    mut emit: impl FnMut(usize, &[i32]),
) {
    let Matrix { w, q, n, cout } = m;
    for c0 in (0..cout).step_by(ACC) {
        let acc = &mut sc.acc[..(cout - c0).min(ACC)];
        load_bias(q, c0, acc);
        for i0 in (0..n).step_by(CHUNK) {
            let p = &mut sc.p[..(n - i0).min(CHUNK)];
            A::widen(&x[i0..i0 + p.len()], zp, p);
            prepare(p);
            rows_into(p, w, n, i0, c0, acc);
        }
        emit(c0, acc);
    }
}

/// Fully connected, activation output. Same contract and bits as [`reference::fc`].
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
    let m = Matrix { w, q, n, cout };
    let mut rq = ChannelParams::new();
    fc_core(&mut Scratch::new(), x, oq.in_zp, m, |c0, acc| {
        rq.apply(q, c0, cout, acc, oq, &mut out[c0..]);
    });
}

/// Fully connected, int32 output. Same contract and bits as [`reference::fc_i32`].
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
    let m = Matrix { w, q, n, cout };
    fc_core(&mut Scratch::new(), x, in_zp, m, |c0, acc| {
        for (c, &a) in acc.iter().enumerate() {
            let (_, m, s) = q.get(c0 + c);
            out[4 * (c0 + c)..4 * (c0 + c) + 4].copy_from_slice(&mbqm(a, m, s).to_le_bytes());
        }
    });
}

/// Dense convolution (pointwise, 3x3, Conv1d). Same contract and bits as [`reference::conv`].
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
    let field = s.kh * s.kw * s.cin;
    let mut sc = Scratch::new();
    let mut rq = ChannelParams::new();
    let pointwise = s.kh == 1 && s.kw == 1 && s.pad_h == 0 && s.pad_w == 0;
    // x86_64 windowed convolutions (the 3x3 stem: a short field, few channels) measured
    // faster with the transposed weights; pointwise layers faster with `dot4` rows.
    #[cfg(target_arch = "x86_64")]
    if !pointwise && field < PATCH && tr::entries(field, s.cout) <= tr::TW {
        return conv_transposed(s, x, w, q, oq, out, &mut sc, &mut rq);
    }
    if pointwise {
        // Pointwise: each output pixel is a matrix-vector product over its input pixel. Pixels
        // go in pairs (widened once, at `p[0..]` and `p[PAIR_OFFSET..]`) while they fit, so
        // that each weight row is read once per two pixels; an odd last one goes alone.
        let px = s.ho * s.wo;
        let at = |i: usize| ((i / s.wo) * s.stride * s.w + (i % s.wo) * s.stride) * s.cin;
        let mut done = 0;
        if s.cin <= PAIR_OFFSET {
            while done + 2 <= px {
                let (xa, xb) = (at(done), at(done + 1));
                A::widen(&x[xa..xa + s.cin], oq.in_zp, &mut sc.p[..s.cin]);
                prepare(&mut sc.p[..s.cin]);
                let pb = &mut sc.p[PAIR_OFFSET..][..s.cin];
                A::widen(&x[xb..xb + s.cin], oq.in_zp, pb);
                prepare(pb);
                let (oa, ob) = out[done * s.cout..][..2 * s.cout].split_at_mut(s.cout);
                for c0 in (0..s.cout).step_by(ACC) {
                    let cb = (s.cout - c0).min(ACC);
                    let (acc_a, acc_b) = (&mut sc.acc[..cb], &mut sc.acc_b[..cb]);
                    load_bias(q, c0, acc_a);
                    load_bias(q, c0, acc_b);
                    rows_into2(&sc.p, s.cin, w, c0, acc_a, acc_b);
                    rq.apply(q, c0, s.cout, acc_a, oq, &mut oa[c0..]);
                    rq.apply(q, c0, s.cout, acc_b, oq, &mut ob[c0..]);
                }
                done += 2;
            }
        }
        for i in done..px {
            {
                let xi = at(i);
                let o = &mut out[i * s.cout..][..s.cout];
                let m = Matrix {
                    w,
                    q,
                    n: s.cin,
                    cout: s.cout,
                };
                fc_core(&mut sc, &x[xi..xi + s.cin], oq.in_zp, m, |c0, acc| {
                    rq.apply(q, c0, s.cout, acc, oq, &mut o[c0..]);
                });
            }
        }
        return;
    }
    // The receptive field, rounded up to whole SIMD steps with zero activations: a row of
    // weights is then read a little past its end, into the next row, which the zeros
    // cancel exactly. The last row, whose over-read would leave the blob, is copied into a
    // zero-extended buffer instead, so every dot product has the same padded length (and,
    // on the Cortex-M4, the same activation layout).
    let padded = field.div_ceil(LANES) * LANES;
    if padded > PATCH {
        return reference::conv(s, x, w, q, oq, out);
    }
    sc.p[field..padded].fill(0);
    sc.row[field..padded].fill(0);
    // Output pixels go in pairs along a row (two patches, at `p[0..]` and `p[PAIR_OFFSET..]`,
    // against each weight row once, exact length `field`) while the patch fits; the rest one
    // at a time against the padded patch.
    // Off the Cortex-M4 the pair path's exact-length rows would add a scalar tail per row,
    // so there it is taken only when the field is whole SIMD steps anyway.
    let pair = padded <= PAIR_OFFSET && (cfg!(reins_arm_dsp) || field == padded);
    for oy in 0..s.ho {
        let mut ox = 0;
        while ox < s.wo {
            if pair && ox + 1 < s.wo {
                fill_patch(s, x, oq.in_zp, oy, ox, &mut sc.p[..field]);
                prepare(&mut sc.p[..field]);
                let pb = &mut sc.p[PAIR_OFFSET..][..field];
                fill_patch(s, x, oq.in_zp, oy, ox + 1, pb);
                prepare(pb);
                let o = &mut out[(oy * s.wo + ox) * s.cout..][..2 * s.cout];
                let (oa, ob) = o.split_at_mut(s.cout);
                for c0 in (0..s.cout).step_by(ACC) {
                    let cb = (s.cout - c0).min(ACC);
                    let (acc_a, acc_b) = (&mut sc.acc[..cb], &mut sc.acc_b[..cb]);
                    load_bias(q, c0, acc_a);
                    load_bias(q, c0, acc_b);
                    rows_into2(&sc.p, field, w, c0, acc_a, acc_b);
                    rq.apply(q, c0, s.cout, acc_a, oq, &mut oa[c0..]);
                    rq.apply(q, c0, s.cout, acc_b, oq, &mut ob[c0..]);
                }
                ox += 2;
                continue;
            }
            let (patch, acc, last) = (&mut sc.p[..padded], &mut sc.acc, &mut sc.row[..padded]);
            fill_patch(s, x, oq.in_zp, oy, ox, &mut patch[..field]);
            prepare(patch);
            let o = &mut out[(oy * s.wo + ox) * s.cout..][..s.cout];
            for c0 in (0..s.cout).step_by(ACC) {
                let acc = &mut acc[..(s.cout - c0).min(ACC)];
                load_bias(q, c0, acc);
                // Rows whose padded read stays inside `w` use it; the rest the exact length.
                let fits = match w.len().checked_sub(padded) {
                    Some(spare) => (spare / field.max(1) + 1).min(s.cout),
                    None => 0,
                };
                let split = fits.clamp(c0, c0 + acc.len()) - c0;
                let (a_pad, a_exact) = acc.split_at_mut(split);
                rows_into(patch, w, field, 0, c0, a_pad);
                for (j, a) in a_exact.iter_mut().enumerate() {
                    last[..field].copy_from_slice(&w[(c0 + split + j) * field..][..field]);
                    *a = a.wrapping_add(dot(patch, last));
                }
                rq.apply(q, c0, s.cout, acc, oq, &mut o[c0..]);
            }
            ox += 1;
        }
    }
}

/// x86_64 windowed convolution against the weights transposed once per call ([`tr`]): per
/// output pixel the receptive field is widened once, then swept by blocks of [`tr::CB`]
/// channels held in SIMD lanes.
#[cfg(target_arch = "x86_64")]
#[allow(clippy::too_many_arguments)]
fn conv_transposed<A: Act, B: Act>(
    s: &ConvShape,
    x: &[A],
    w: &[i8],
    q: &ChannelQuant<'_>,
    oq: &OutQuant,
    out: &mut [B],
    sc: &mut Scratch,
    rq: &mut ChannelParams,
) {
    let field = s.kh * s.kw * s.cin;
    let mut wt = [0i16; tr::TW];
    tr::transpose(w, field, s.cout, &mut wt);
    let coutp = tr::padded_cout(s.cout);
    let even = field.div_ceil(2) * 2;
    sc.p[field..even].fill(0);
    for oy in 0..s.ho {
        for ox in 0..s.wo {
            fill_patch(s, x, oq.in_zp, oy, ox, &mut sc.p[..field]);
            let o = &mut out[(oy * s.wo + ox) * s.cout..][..s.cout];
            for cb in (0..s.cout).step_by(tr::CB) {
                let nb = (s.cout - cb).min(tr::CB);
                let mut acc = [0i32; tr::CB];
                load_bias(q, cb, &mut acc[..nb]);
                tr::block(&sc.p[..even], &wt, coutp, cb, &mut acc);
                rq.apply(q, cb, s.cout, &acc[..nb], oq, &mut o[cb..]);
            }
        }
    }
}

/// Writes the receptive field of output pixel `(oy, ox)` into `patch` (`kh * kw * cin`
/// long) in weight order `[ky][kx][ci]`, widened as `x - zp`, padding as 0. Rows fully
/// inside the input are one contiguous run of `kw * cin` activations.
#[inline(always)]
fn fill_patch<A: Act>(s: &ConvShape, x: &[A], zp: i32, oy: usize, ox: usize, patch: &mut [i16]) {
    let row_span = s.kw * s.cin;
    let (y0, y1) = s.taps_y(oy);
    let (x0, x1) = s.taps_x(ox);
    for ky in 0..s.kh {
        let dst = &mut patch[ky * row_span..][..row_span];
        if !(y0..y1).contains(&ky) {
            dst.fill(0);
            continue;
        }
        // In range: taps_y/taps_x keep iy, ix inside the input.
        let iy = oy * s.stride + ky - s.pad_h;
        if x0 == 0 && x1 == s.kw {
            let ix = ox * s.stride - s.pad_w;
            A::widen(&x[(iy * s.w + ix) * s.cin..][..row_span], zp, dst);
            continue;
        }
        for kx in 0..s.kw {
            let d = &mut dst[kx * s.cin..][..s.cin];
            if (x0..x1).contains(&kx) {
                let ix = ox * s.stride + kx - s.pad_w;
                A::widen(&x[(iy * s.w + ix) * s.cin..][..s.cin], zp, d);
            } else {
                d.fill(0);
            }
        }
    }
}

/// Depthwise convolution. Same contract and bits as [`reference::depthwise`].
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
    let c = s.cout;
    let mut rq = ChannelParams::new();
    let mut acc = [0i32; DW];
    for oy in 0..s.ho {
        let (y0, y1) = s.taps_y(oy);
        for ox in 0..s.wo {
            let (x0, x1) = s.taps_x(ox);
            let o = &mut out[(oy * s.wo + ox) * c..][..c];
            for c0 in (0..c).step_by(DW) {
                let cb = (c - c0).min(DW);
                let acc = &mut acc[..cb];
                load_bias(q, c0, acc);
                if !DW_TAPS_INNER {
                    // SSE2: the channels innermost, across the whole block.
                    for ky in y0..y1 {
                        let iy = oy * s.stride + ky - s.pad_h;
                        for kx in x0..x1 {
                            let ix = ox * s.stride + kx - s.pad_w;
                            let xs = &x[(iy * s.w + ix) * c + c0..][..cb];
                            let ws = &w[(ky * s.kw + kx) * c + c0..][..cb];
                            for ((a, &xv), &wv) in acc.iter_mut().zip(xs).zip(ws) {
                                let d = xv.widen1(oq.in_zp) as i32;
                                *a = a.wrapping_add(d * wv as i32);
                            }
                        }
                    }
                    rq.apply(q, c0, c, acc, oq, &mut o[c0..]);
                    continue;
                }
                // Groups of DW_GROUP channels with the taps innermost, so each group's
                // accumulators stay in registers across the window; a short last group
                // (channels not a multiple of DW_GROUP) one channel at a time.
                for (g, a) in acc.chunks_mut(DW_GROUP).enumerate() {
                    let cg = c0 + g * DW_GROUP;
                    if let Ok(a) = <&mut [i32; DW_GROUP]>::try_from(&mut *a) {
                        let mut r = *a;
                        for ky in y0..y1 {
                            let iy = oy * s.stride + ky - s.pad_h;
                            for kx in x0..x1 {
                                let ix = ox * s.stride + kx - s.pad_w;
                                let (xi, wi) =
                                    ((iy * s.w + ix) * c + cg, (ky * s.kw + kx) * c + cg);
                                // SAFETY: in range without a check per tap: taps_y/taps_x keep
                                // iy < h and ix < w, ky < kh and kx < kw, and this group's
                                // channels cg..cg + DW_GROUP are < c; so xi + DW_GROUP <= h * w
                                // * c = in_len <= x.len() and wi + DW_GROUP <= kh * kw * c =
                                // depthwise_weights <= w.len(), both asserted on entry.
                                let (xs, ws) = unsafe {
                                    (
                                        x.get_unchecked(xi..xi + DW_GROUP),
                                        w.get_unchecked(wi..wi + DW_GROUP),
                                    )
                                };
                                A::dw_mac(&mut r, xs, ws, oq.in_zp);
                            }
                        }
                        *a = r;
                        continue;
                    }
                    for ky in y0..y1 {
                        let iy = oy * s.stride + ky - s.pad_h;
                        for kx in x0..x1 {
                            let ix = ox * s.stride + kx - s.pad_w;
                            let xs = &x[(iy * s.w + ix) * c + cg..][..a.len()];
                            let ws = &w[(ky * s.kw + kx) * c + cg..][..a.len()];
                            for ((a, &xv), &wv) in a.iter_mut().zip(xs).zip(ws) {
                                *a = a.wrapping_add(xv.widen1(oq.in_zp) as i32 * wv as i32);
                            }
                        }
                    }
                }
                rq.apply(q, c0, c, acc, oq, &mut o[c0..]);
            }
        }
    }
}

/// TFLite's ADD. Same contract and bits as [`reference::add`]. For int8 each input's
/// rescaled value depends only on its code, so the two rescalings are tabulated once per call
/// (2 x 256 entries, computed with the reference formula) and each element costs two
/// lookups, a wrapping add and the output requantization. int16 (65,536 codes: no table)
/// runs the reference formula.
pub fn add<A: Act>(p: &AddParams, a: &[A], b: &[A], out: &mut [A]) {
    if let (Some(a8), Some(b8)) = (A::as_i8(a), A::as_i8(b)) {
        if let Some(o8) = A::as_i8_mut(out) {
            return add_i8(p, a8, b8, o8);
        }
    }
    reference::add(p, a, b, out)
}

fn add_i8(p: &AddParams, a: &[i8], b: &[i8], out: &mut [i8]) {
    assert!(a.len() >= out.len() && b.len() >= out.len());
    let ls = p.left_shift.min(30);
    let table = |zp: i32, m: i32, sh: i32| {
        let mut t = [0i32; 256];
        for (v, e) in (-128i32..128).zip(t.iter_mut()) {
            *e = mbqm(v.wrapping_sub(zp).wrapping_shl(ls), m, sh);
        }
        t
    };
    let ta = table(p.a_zp, p.a_multiplier, p.a_shift);
    let tb = table(p.b_zp, p.b_multiplier, p.b_shift);
    let at = |t: &[i32; 256], v: i8| t[(v as i16 + 128) as usize];
    let oq = OutQuant {
        in_zp: 0,
        out_zp: p.out_zp,
        min: p.min,
        max: p.max,
    };
    if p.out_multiplier >= 0 && p.out_shift <= -2 {
        // requant_dsp's domain (every validated file's ADD): see `requant.rs`.
        let right = (-p.out_shift).min(31) as u32;
        let (khi, sh) = (1i32 << (right - 2), right - 1);
        for ((o, &av), &bv) in out.iter_mut().zip(a).zip(b) {
            let sum = at(&ta, av).wrapping_add(at(&tb, bv));
            *o = requant_dsp(sum, p.out_multiplier, khi, sh, &oq) as i8;
        }
    } else {
        for ((o, &av), &bv) in out.iter_mut().zip(a).zip(b) {
            let sum = at(&ta, av).wrapping_add(at(&tb, bv));
            *o = requant_i8(sum, p.out_multiplier, p.out_shift, p.out_zp, p.min, p.max);
        }
    }
}
