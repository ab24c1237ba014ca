//! Dense convolutions: the choice between the pointwise kernel (`pointwise.rs`) and the
//! windowed ones here (KxK with padding: the 3x3 stem; the temporal Conv1d), which widen
//! each output pixel's receptive field into a patch and sweep it against the weight rows.
//! Output pixels go in pairs along a row where the patch fits (two patches against each
//! weight row once; the Cortex-M4: 2 rows x 2 pixels per `SMLAD` pass), the rest one at a
//! time. On x86_64 a windowed layer whose transposed weights fit on the stack takes
//! [`transposed`] instead (16 output channels in SIMD lanes), which measured faster for the
//! stem's short field and few channels. Every strategy must equal
//! [`crate::kernels::reference::conv`] bit for bit.

use super::pointwise::{is_pointwise, pointwise};
use super::rows::{load_bias, rows_into, rows_into2, Scratch};
use super::{ACC, PATCH};
#[cfg(target_arch = "x86_64")]
use crate::kernels::dot::transposed::{self as tr, Transposed};
use crate::kernels::dot::{Isa, Pairs, PAIR_OFFSET};
use crate::kernels::requant::ChannelParams;
use crate::kernels::{reference, Act, ChannelQuant, ConvShape, OutQuant};

/// The slices cover the shape (the kernels' contract, asserted once on entry).
#[inline(always)]
fn check<A, B>(s: &ConvShape, x: &[A], w: &[i8], q: &ChannelQuant<'_>, out: &[B]) {
    assert!(x.len() >= s.in_len() && w.len() >= s.dense_weights() && out.len() >= s.out_len());
    assert!(q.covers(s.cout));
}

/// Dense convolution (pointwise, 3x3, Conv1d) on the row strategies: pointwise layers
/// (`pointwise.rs`), windowed ones here. Every path runs it; SSE2 and AVX2 through
/// [`conv_x86`].
///
/// The windowed loops are written in this function's body, with the scratch its own locals,
/// as the Cortex-M4's instruction counts were measured: the same loops behind a function
/// taking the scratch by `&mut` compiled to a stem several thousand instructions slower
/// there (the register allocator keeps more of the scratch's addresses live).
#[inline(always)]
pub(super) fn conv<I: Isa, A: Act, B: Act>(
    isa: I,
    s: &ConvShape,
    x: &[A],
    w: &[i8],
    q: &ChannelQuant<'_>,
    oq: &OutQuant,
    out: &mut [B],
) {
    check(s, x, w, q, out);
    // Two statements, not a tuple: a tuple of the two was built elsewhere and copied in
    // (15 KB; on the Cortex-M4 about 13,000 instructions a call).
    let mut sc = Scratch::new();
    let mut rq = ChannelParams::new();
    if is_pointwise(s) {
        return pointwise(isa, s, x, w, q, oq, out, &mut sc, &mut rq);
    }
    let field = s.kh * s.kw * s.cin;
    // The receptive field, rounded up to whole SIMD steps with zero activations: a row of
    // weights is then read a little past its end, into the next row, which the zeros
    // cancel exactly. The last row, whose over-read would leave the blob, is copied into a
    // zero-extended buffer instead, so every dot product has the same padded length (and,
    // on the Cortex-M4, the same activation layout).
    let padded = field.div_ceil(I::LANES) * I::LANES;
    if padded > PATCH {
        return reference::conv(s, x, w, q, oq, out);
    }
    sc.p[field..padded].fill(0);
    sc.row[field..padded].fill(0);
    // Output pixels go in pairs along a row (two patches, at `p[0..]` and `p[PAIR_OFFSET..]`,
    // against each weight row once, exact length `field`) while the patch fits; the rest one
    // at a time against the padded patch.
    // Off the Cortex-M4 (whose 2x2 pass is the pairing) the pair path's exact-length rows
    // would add a scalar tail per row, so there it is taken only when the field is whole
    // SIMD steps anyway.
    let pair = padded <= PAIR_OFFSET && (I::PAIRS == Pairs::Rows2x2 || field == padded);
    for oy in 0..s.ho {
        let mut ox = 0;
        while ox < s.wo {
            if pair && ox + 1 < s.wo {
                fill_patch(s, x, oq.in_zp, oy, ox, &mut sc.p[..field]);
                isa.prepare(&mut sc.p[..field]);
                let pb = &mut sc.p[PAIR_OFFSET..][..field];
                fill_patch(s, x, oq.in_zp, oy, ox + 1, pb);
                isa.prepare(pb);
                let o = &mut out[(oy * s.wo + ox) * s.cout..][..2 * s.cout];
                let (oa, ob) = o.split_at_mut(s.cout);
                for c0 in (0..s.cout).step_by(ACC) {
                    let cb = (s.cout - c0).min(ACC);
                    let (acc_a, acc_b) = (&mut sc.acc[..cb], &mut sc.acc_b[..cb]);
                    load_bias(q, c0, acc_a);
                    load_bias(q, c0, acc_b);
                    rows_into2(isa, &sc.p, field, w, c0, acc_a, acc_b);
                    rq.apply(isa, q, c0, s.cout, acc_a, oq, &mut oa[c0..]);
                    rq.apply(isa, q, c0, s.cout, acc_b, oq, &mut ob[c0..]);
                }
                ox += 2;
                continue;
            }
            let (patch, acc, last) = (&mut sc.p[..padded], &mut sc.acc, &mut sc.row[..padded]);
            fill_patch(s, x, oq.in_zp, oy, ox, &mut patch[..field]);
            // Zeroed again each time: the Cortex-M4's `prepare` of the last partial group
            // moves an activation into the padding (field % 4 == 2), where the next pixel
            // would read it.
            patch[field..].fill(0);
            isa.prepare(patch);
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
                rows_into(isa, patch, w, field, 0, c0, a_pad);
                for (j, a) in a_exact.iter_mut().enumerate() {
                    last[..field].copy_from_slice(&w[(c0 + split + j) * field..][..field]);
                    *a = a.wrapping_add(isa.dot(patch, last));
                }
                rq.apply(isa, q, c0, s.cout, acc, oq, &mut o[c0..]);
            }
            ox += 1;
        }
    }
}

/// [`conv`] on x86_64: windowed layers whose transposed weights fit on the stack go through
/// [`transposed`]; pointwise layers measured faster with `dot4` rows.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(super) fn conv_x86<I: Transposed, A: Act, B: Act>(
    isa: I,
    s: &ConvShape,
    x: &[A],
    w: &[i8],
    q: &ChannelQuant<'_>,
    oq: &OutQuant,
    out: &mut [B],
) {
    let field = s.kh * s.kw * s.cin;
    if !is_pointwise(s) && field < PATCH && tr::entries(field, s.cout) <= tr::TW {
        check(s, x, w, q, out);
        return transposed(isa, s, x, w, q, oq, out);
    }
    conv(isa, s, x, w, q, oq, out)
}

/// x86_64 windowed convolution against the weights transposed once per call (`tr`): per
/// output pixel the receptive field is widened once, then swept by blocks of [`tr::CB`]
/// channels held in SIMD lanes.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn transposed<I: Transposed, A: Act, B: Act>(
    isa: I,
    s: &ConvShape,
    x: &[A],
    w: &[i8],
    q: &ChannelQuant<'_>,
    oq: &OutQuant,
    out: &mut [B],
) {
    let mut sc = Scratch::new();
    let mut rq = ChannelParams::new();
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
                isa.block(&sc.p[..even], &wt, coutp, cb, &mut acc);
                rq.apply(isa, q, cb, s.cout, &acc[..nb], oq, &mut o[cb..]);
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
