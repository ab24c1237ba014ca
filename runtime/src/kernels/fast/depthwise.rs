//! Depthwise convolution (channel multiplier 1). It accumulates across channels instead of
//! along rows (the weights `[ky][kx][c]` are contiguous in `c`): groups of `DW_GROUP`
//! channels with the taps innermost (the Cortex-M4's DSP halfword multiplies, AVX2), or the
//! whole channel block innermost (SSE2, portable), as the path's `Isa::DW_TAPS_INNER` says.
//! On the Cortex-M4 a layer of at most 9 taps and 256 channels, a multiple of four (every
//! one of the paper's), goes by tap pairs instead (`dot/arm_dw_pairs.rs`), the rest through
//! the per-tap blocks of `dot/arm_dw.rs`. Must equal
//! [`crate::kernels::reference::depthwise`] bit for bit.

use super::rows::load_bias;
use super::DW;
use crate::kernels::dot::{Isa, DW_GROUP};
use crate::kernels::requant::ChannelParams;
use crate::kernels::{Act, ChannelQuant, ConvShape, OutQuant};

/// Depthwise convolution. Same contract and bits as
/// [`crate::kernels::reference::depthwise`].
#[inline(always)]
pub(super) fn depthwise<I: Isa, A: Act, B: Act>(
    isa: I,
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
    if I::FUSED {
        return fused(isa, s, x, w, q, oq, out, &mut rq);
    }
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
                if !I::DW_TAPS_INNER {
                    // The channels innermost, across the whole block.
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
                    rq.apply(isa, q, c0, c, acc, oq, &mut o[c0..]);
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
                rq.apply(isa, q, c0, c, acc, oq, &mut o[c0..]);
            }
        }
    }
}

/// The fused depthwise (`Isa::FUSED`: the Cortex-M4): per output pixel, groups of
/// [`DW_GROUP`] channels summed from their biases over the window's taps inside the input,
/// by offsets stepping one pixel (`c` elements) along a kernel row and one input row
/// between them, then requantized a block at a time. Channels past the last whole group go
/// one at a time.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn fused<I: Isa, A: Act, B: Act>(
    isa: I,
    s: &ConvShape,
    x: &[A],
    w: &[i8],
    q: &ChannelQuant<'_>,
    oq: &OutQuant,
    out: &mut [B],
    rq: &mut ChannelParams,
) {
    // Tap pairs where the shape allows (every depthwise layer of the paper's network).
    #[cfg(reins_arm_dsp)]
    if crate::kernels::dot::dw_pairs(s, x, w, q, oq, out, rq) {
        return;
    }
    let c = s.cout;
    let mut acc = [0i32; DW];
    for oy in 0..s.ho {
        let (y0, y1) = s.taps_y(oy);
        for ox in 0..s.wo {
            let (x0, x1) = s.taps_x(ox);
            let o = &mut out[(oy * s.wo + ox) * c..][..c];
            // The window's first tap inside the input (when there is one: y0 < y1, x0 < x1).
            let (iy, ix) = (
                (oy * s.stride + y0).saturating_sub(s.pad_h),
                (ox * s.stride + x0).saturating_sub(s.pad_w),
            );
            let win = Window {
                xi: (iy * s.w + ix) * c,
                wi: (y0 * s.kw + x0) * c,
                ny: y1 - y0,
                nx: x1 - x0,
                xrow: s.w * c,
                wrow: s.kw * c,
                c,
            };
            for c0 in (0..c).step_by(DW) {
                let acc = &mut acc[..(c - c0).min(DW)];
                // The path's block for the whole groups where it has one (the Cortex-M4).
                let at = [
                    win.xi + c0,
                    win.wi + c0,
                    win.ny,
                    win.nx,
                    win.xrow,
                    win.wrow,
                    win.c,
                ];
                let bias = &q.bias[4 * c0..];
                let mut g = 0;
                if isa.dw_block(x, w, bias, &at, oq.in_zp, acc) {
                    g = acc.len() / DW_GROUP * DW_GROUP;
                }
                while g + DW_GROUP <= acc.len() {
                    let r = group(&win, x, w, q, c0 + g, oq.in_zp);
                    acc[g..g + DW_GROUP].copy_from_slice(&r);
                    g += DW_GROUP;
                }
                for (j, a) in acc.iter_mut().enumerate().skip(g) {
                    *a = single(&win, x, w, q, c0 + j, oq.in_zp);
                }
                rq.apply(isa, q, c0, c, acc, oq, &mut o[c0..]);
            }
        }
    }
}

/// One output pixel's window: the offsets of its first tap inside the input in `x` and in
/// the weights, the taps inside (`ny` rows of `nx`), and the steps between input rows,
/// kernel rows and pixels (`c`).
struct Window {
    xi: usize,
    wi: usize,
    ny: usize,
    nx: usize,
    xrow: usize,
    wrow: usize,
    c: usize,
}

/// The sums of channels `k..k + DW_GROUP` over the window's taps, from their biases.
#[inline(always)]
fn group<A: Act>(
    win: &Window,
    x: &[A],
    w: &[i8],
    q: &ChannelQuant<'_>,
    k: usize,
    zp: i32,
) -> [i32; DW_GROUP] {
    let mut r = [0i32; DW_GROUP];
    for (j, v) in r.iter_mut().enumerate() {
        *v = model_format::le_i32(q.bias, k + j);
    }
    let (mut xr, mut wr) = (win.xi + k, win.wi + k);
    for _ in 0..win.ny {
        let (mut xi, mut wi) = (xr, wr);
        for _ in 0..win.nx {
            // SAFETY: taps_y/taps_x keep every tap inside the input and the kernel (input row
            // and column < h, w; kernel row and column < kh, kw) and k + DW_GROUP <= c, so
            // xi + DW_GROUP <= h * w * c = in_len <= x.len() and wi + DW_GROUP <= kh * kw * c
            // <= w.len(), both asserted on entry.
            let (xs, ws) = unsafe {
                (
                    x.get_unchecked(xi..xi + DW_GROUP),
                    w.get_unchecked(wi..wi + DW_GROUP),
                )
            };
            A::dw_mac(&mut r, xs, ws, zp);
            xi += win.c;
            wi += win.c;
        }
        xr += win.xrow;
        wr += win.wrow;
    }
    r
}

/// The sum of channel `k` over the window's taps, from its bias.
#[inline(always)]
fn single<A: Act>(win: &Window, x: &[A], w: &[i8], q: &ChannelQuant<'_>, k: usize, zp: i32) -> i32 {
    let mut r = model_format::le_i32(q.bias, k);
    for ty in 0..win.ny {
        for tx in 0..win.nx {
            let (xi, wi) = (
                win.xi + ty * win.xrow + tx * win.c + k,
                win.wi + ty * win.wrow + tx * win.c + k,
            );
            r = r.wrapping_add(x[xi].widen1(zp) as i32 * w[wi] as i32);
        }
    }
    r
}
