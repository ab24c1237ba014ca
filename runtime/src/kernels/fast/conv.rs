//! Dense convolutions: the choice between the pointwise kernel (`pointwise.rs`) and the
//! windowed ones here (KxK with padding: the 3x3 stem; the temporal Conv1d), which widen
//! each output pixel's receptive field into a patch and sweep it against the weight rows.
//! Output pixels go in pairs along a row where the patch fits (two patches against each
//! weight row once; the Cortex-M4: 2 rows x 2 pixels per `SMLAD` pass), the rest one at a
//! time. On x86_64 a windowed layer whose transposed weights fit on the stack takes
//! `packed.rs` instead (16 output channels in SIMD lanes), which measured faster for the
//! stem's short field and few channels. Every strategy must equal
//! [`crate::kernels::reference::conv`] bit for bit.

use super::pointwise::{fused_pair, is_pointwise, pointwise};
use super::rows::{load_bias, rows_into, rows_into2, Matrix, Scratch};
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
    // The fused path (`Isa::FUSED`: the Cortex-M4) takes pairs through the pointwise
    // kernel's `fused_pair`, with the two patches widened, zero-extended to whole groups of
    // four and interleaved as `Isa::widen_pair` lays them out: its row sweep needs rows of
    // whole groups, so a field that is not (the stem's 27) gets its weights copied with a
    // zero column per row (the zero activations would cancel anything, the copy keeps the
    // rows' stride).
    let np = field.div_ceil(4) * 4;
    let mut wpad = [0i8; FUSED_WEIGHTS];
    let fused = I::FUSED && np <= FUSED_FIELD && (np == field || s.cout * np <= FUSED_WEIGHTS);
    if fused {
        let (_, rest) = sc.p.split_at_mut(2 * FUSED_FIELD);
        rest.fill(0);
        if np != field {
            for (d, r) in wpad
                .chunks_exact_mut(np)
                .zip(w.chunks_exact(field))
                .take(s.cout)
            {
                d[..field].copy_from_slice(r);
            }
        }
    }
    let wm = if !fused || np == field {
        w
    } else {
        &wpad[..s.cout * np]
    };
    // Pairs of consecutive pixels in raster order (across rows too: a Conv1d's output is
    // one column), the odd last one left to the loops below.
    let mut done = 0;
    // A window as wide as the input without padding columns (a Conv1d's `k x 1` over its
    // one column) makes each pixel's field one run of the input: pairs whose windows are
    // inside it vertically widen straight from it, with no patch, which lets fields longer
    // than the patches' room (the temporal Conv1d's 1,024) take the pair kernel.
    let direct =
        I::FUSED && s.kw == s.w && s.pad_w == 0 && field.is_multiple_of(4) && 2 * field <= PATCH;
    let inside = |i: usize| s.taps_y(i / s.wo) == (0, s.kh);
    // Int8 inputs (the stem's frame) are gathered as raw bytes, the padding as the zero
    // point's byte, and widened once by `widen_pair`'s word loop: widening each kernel row
    // into an int16 patch first and repacking that cost the Cortex-M4's stem about 1,100
    // instructions a pixel pair, the byte gather about 100.
    let x8 = A::as_i8(x).filter(|_| fused && np + 4 <= FUSED_FIELD);
    // Pixel `done` in raster order, kept as counters (a division per pixel measured in the
    // stem's cost).
    let (mut oy, mut ox) = (0, 0);
    while done + 2 <= s.ho * s.wo {
        let (i, j) = (done, done + 1);
        let (oyb, oxb) = if ox + 1 < s.wo {
            (oy, ox + 1)
        } else {
            (oy + 1, 0)
        };
        if direct && inside(i) && inside(j) {
            // `np == field` here (whole groups), and `wm` is `w`.
            let at = |i: usize| ((i / s.wo) * s.stride - s.pad_h) * s.w * s.cin;
            let (a, b) = (&x[at(i)..][..field], &x[at(j)..][..field]);
            isa.widen_pair(a, b, oq.in_zp, &mut sc.p[..2 * field]);
        } else if !fused {
            break;
        } else if let Some(x8) = x8 {
            let (ta, tb) = sc.row.split_at_mut(FUSED_FIELD);
            let zb = oq.in_zp as i8;
            for (t, (py, pxl)) in [(&mut *ta, (oy, ox)), (&mut *tb, (oyb, oxb))] {
                if !fill_inside_i8(isa, s, x8, zb, py, pxl, t) {
                    fill_patch_i8(s, x8, zb, py, pxl, &mut t[..np]);
                }
            }
            isa.widen_pair(&ta[..np], &tb[..np], oq.in_zp, &mut sc.p[..2 * np]);
        } else {
            let (buf, rest) = sc.p.split_at_mut(2 * FUSED_FIELD);
            let (ta, tb) = rest.split_at_mut(FUSED_FIELD);
            fill_patch(s, x, oq.in_zp, oy, ox, &mut ta[..field]);
            fill_patch(s, x, oq.in_zp, oyb, oxb, &mut tb[..field]);
            isa.widen_pair(&ta[..np], &tb[..np], 0, &mut buf[..2 * np]);
        }
        (oy, ox) = if oxb + 1 < s.wo {
            (oyb, oxb + 1)
        } else {
            (oyb + 1, 0)
        };
        let o = &mut out[i * s.cout..][..2 * s.cout];
        let (oa, ob) = o.split_at_mut(s.cout);
        let m = Matrix {
            w: wm,
            q,
            n: np,
            cout: s.cout,
        };
        fused_pair(isa, &mut sc, m, oq, &mut rq, oa, ob);
        done += 2;
    }
    if x8.is_some() {
        // The byte patches left zero points in `row`, whose padding the single pixels'
        // zero-extended weight row below relies on being 0.
        sc.row[field..padded].fill(0);
    }
    let (oy0, ox0) = match s.wo {
        0 => (s.ho, 0),
        wo => (done / wo, done % wo),
    };
    for oy in oy0..s.ho {
        let mut ox = if oy == oy0 { ox0 } else { 0 };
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

/// The longest field (whole groups of four) the fused pairs take: their interleaved patches
/// and the two patches they are built from share the scratch's `p` (`4 * FUSED_FIELD` i16).
const FUSED_FIELD: usize = PATCH / 4;
/// The most weight bytes copied (on the stack) to give a field that is not whole groups of
/// four its zero column.
const FUSED_WEIGHTS: usize = 1024;

/// [`conv`] on x86_64: windowed layers whose transposed weights fit on the stack go through
/// [`super::packed`] (transposed per call here; a policy's are prepared once, in the arena);
/// pointwise layers on the file's rows measured faster with `dot4` rows than transposing per
/// call.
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
    let n = super::packed::entries(s);
    if !is_pointwise(s) && n > 0 && n <= tr::TW {
        check(s, x, w, q, out);
        let mut wt = [0i16; tr::TW];
        super::packed::prepare(s, w, &mut wt);
        return super::packed::conv(isa, s, x, &wt[..n], q, oq, out);
    }
    conv(isa, s, x, w, q, oq, out)
}

/// [`fill_patch`] for int8 activations, unwidened: the field of output pixel `(oy, ox)` as
/// the input's bytes, each place outside the input (and `patch[field..]`, the rounding to
/// whole groups) the zero point's byte `zp`, which widens to the 0 that `fill_patch` writes.
/// A call: only border pixels take it.
#[inline(never)]
fn fill_patch_i8(s: &ConvShape, x: &[i8], zp: i8, oy: usize, ox: usize, patch: &mut [i8]) {
    let row_span = s.kw * s.cin;
    let (y0, y1) = s.taps_y(oy);
    let (x0, x1) = s.taps_x(ox);
    let (rows, tail) = patch.split_at_mut(s.kh * row_span);
    tail.fill(zp);
    for (ky, dst) in rows.chunks_exact_mut(row_span).enumerate() {
        if !(y0..y1).contains(&ky) {
            dst.fill(zp);
            continue;
        }
        // In range: taps_y/taps_x keep iy, ix inside the input.
        let iy = oy * s.stride + ky - s.pad_h;
        if x0 > 0 || x1 < s.kw {
            dst.fill(zp);
        }
        if x1 > x0 {
            let ix = ox * s.stride + x0 - s.pad_w;
            let run = (x1 - x0) * s.cin;
            dst[x0 * s.cin..][..run].copy_from_slice(&x[(iy * s.w + ix) * s.cin..][..run]);
        }
    }
}

/// [`fill_patch_i8`] for a pixel whose window lies inside the input (most of them): its
/// `kh` rows copied by whole words ([`Isa::copy_words`]), each row's overrun overwritten by
/// the next row and the last one's by the zero points put at `[field, field + 4)`, which
/// `patch` must hold. Returns false, having written nothing, for a window not inside the
/// input or one whose last word would read past `x`.
#[inline(always)]
fn fill_inside_i8<I: Isa>(
    isa: I,
    s: &ConvShape,
    x: &[i8],
    zp: i8,
    oy: usize,
    ox: usize,
    patch: &mut [i8],
) -> bool {
    if s.taps_y(oy) != (0, s.kh) || s.taps_x(ox) != (0, s.kw) {
        return false;
    }
    let (span, in_row) = (s.kw * s.cin, s.w * s.cin);
    let (field, words) = (s.kh * span, span.div_ceil(4));
    let at = ((oy * s.stride - s.pad_h) * s.w + ox * s.stride - s.pad_w) * s.cin;
    let Some(src) = x.get(at..at + (s.kh - 1) * in_row + 4 * words) else {
        return false;
    };
    for ky in 0..s.kh {
        isa.copy_words(&mut patch[ky * span..], &src[ky * in_row..], words);
    }
    patch[field..field + 4].copy_from_slice(&[zp; 4]);
    true
}

/// Writes the receptive field of output pixel `(oy, ox)` into `patch` (`kh * kw * cin`
/// long) in weight order `[ky][kx][ci]`, widened as `x - zp`, padding as 0. Rows fully
/// inside the input are one contiguous run of `kw * cin` activations.
#[inline(always)]
pub(super) fn fill_patch<A: Act>(
    s: &ConvShape,
    x: &[A],
    zp: i32,
    oy: usize,
    ox: usize,
    patch: &mut [i16],
) {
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
