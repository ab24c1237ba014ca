//! Pointwise (1x1, stride any, no padding) convolution: each output pixel is a
//! matrix-vector product over its input pixel. Pixels go in pairs (widened once, at `p[0..]`
//! and `p[PAIR_OFFSET..]`) while they fit, so that each weight row is read once per two
//! pixels; an odd last one goes alone through the fully connected core. Must equal
//! [`crate::kernels::reference::conv`] bit for bit.

use super::fc::fc_core;
use super::rows::{load_bias, rows_into2, Matrix, Scratch};
use super::{ACC, PATCH};
use crate::kernels::dot::{Isa, PAIR_OFFSET};
use crate::kernels::requant::ChannelParams;
use crate::kernels::{Act, ChannelQuant, ConvShape, OutQuant};

/// Whether `s` is a pointwise layer.
#[inline(always)]
pub(super) fn is_pointwise(s: &ConvShape) -> bool {
    s.kh == 1 && s.kw == 1 && s.pad_h == 0 && s.pad_w == 0
}

/// The pointwise convolution `s` (one [`is_pointwise`], whose slices `conv` checked).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn pointwise<I: Isa, A: Act, B: Act>(
    isa: I,
    s: &ConvShape,
    x: &[A],
    w: &[i8],
    q: &ChannelQuant<'_>,
    oq: &OutQuant,
    out: &mut [B],
    sc: &mut Scratch,
    rq: &mut ChannelParams,
) {
    let px = s.ho * s.wo;
    let at = |i: usize| ((i / s.wo) * s.stride * s.w + (i % s.wo) * s.stride) * s.cin;
    let mut done = 0;
    if I::FUSED && 2 * s.cin <= PATCH {
        while done + 2 <= px {
            let (xa, xb) = (at(done), at(done + 1));
            let (a, b) = (&x[xa..xa + s.cin], &x[xb..xb + s.cin]);
            isa.widen_pair(a, b, oq.in_zp, &mut sc.p[..2 * s.cin]);
            let (oa, ob) = out[done * s.cout..][..2 * s.cout].split_at_mut(s.cout);
            let m = Matrix {
                w,
                q,
                n: s.cin,
                cout: s.cout,
            };
            fused_pair(isa, sc, m, oq, rq, oa, ob);
            done += 2;
        }
    }
    if !I::FUSED && s.cin <= PAIR_OFFSET {
        while done + 2 <= px {
            let (xa, xb) = (at(done), at(done + 1));
            A::widen(&x[xa..xa + s.cin], oq.in_zp, &mut sc.p[..s.cin]);
            isa.prepare(&mut sc.p[..s.cin]);
            let pb = &mut sc.p[PAIR_OFFSET..][..s.cin];
            A::widen(&x[xb..xb + s.cin], oq.in_zp, pb);
            isa.prepare(pb);
            let (oa, ob) = out[done * s.cout..][..2 * s.cout].split_at_mut(s.cout);
            for c0 in (0..s.cout).step_by(ACC) {
                let cb = (s.cout - c0).min(ACC);
                let (acc_a, acc_b) = (&mut sc.acc[..cb], &mut sc.acc_b[..cb]);
                load_bias(q, c0, acc_a);
                load_bias(q, c0, acc_b);
                rows_into2(isa, &sc.p, s.cin, w, c0, acc_a, acc_b);
                rq.apply(isa, q, c0, s.cout, acc_a, oq, &mut oa[c0..]);
                rq.apply(isa, q, c0, s.cout, acc_b, oq, &mut ob[c0..]);
            }
            done += 2;
        }
    }
    for i in done..px {
        let xi = at(i);
        let o = &mut out[i * s.cout..][..s.cout];
        let m = Matrix {
            w,
            q,
            n: s.cin,
            cout: s.cout,
        };
        fc_core(
            isa,
            sc.lanes(),
            &x[xi..xi + s.cin],
            oq.in_zp,
            m,
            |c0, acc| {
                rq.apply(isa, q, c0, s.cout, acc, oq, &mut o[c0..]);
            },
        );
    }
}

/// Two output pixels of a pointwise layer on the fused path (`Isa::FUSED`): their inputs,
/// widened into `sc.p` by `Isa::widen_pair`, against the weight rows two at a time, the sums
/// starting from the biases (no accumulator loads), then requantized block by block
/// (`oa`, `ob`: the pixels' outputs, `m.cout` each). The windowed convolutions' pairs
/// (`conv.rs`) take it too, with their patches as the inputs.
#[inline(always)]
pub(super) fn fused_pair<I: Isa, B: Act>(
    isa: I,
    sc: &mut Scratch,
    m: Matrix<'_>,
    oq: &OutQuant,
    rq: &mut ChannelParams,
    oa: &mut [B],
    ob: &mut [B],
) {
    let Matrix { w, q, n, cout } = m;
    let p = &sc.p[..2 * n];
    for c0 in (0..cout).step_by(ACC) {
        let cb = (cout - c0).min(ACC);
        let rows = &w[c0 * n..(c0 + cb) * n];
        let bias = &q.bias[4 * c0..4 * (c0 + cb)];
        let (acc_a, acc_b) = (&mut sc.acc[..cb], &mut sc.acc_b[..cb]);
        let mut c = isa.dot2x2_pair_rows(p, n, rows, bias, acc_a, acc_b);
        while c + 2 <= cb {
            let (w0, w1) = rows[c * n..(c + 2) * n].split_at(n);
            let r = isa.dot2x2_pair(p, n, w0, w1, [le(bias, c), le(bias, c + 1)]);
            (acc_a[c], acc_a[c + 1], acc_b[c], acc_b[c + 1]) = (r[0], r[1], r[2], r[3]);
            c += 2;
        }
        if c < cb {
            // An odd last row, paired with itself (its second sums unused).
            let w0 = &rows[c * n..(c + 1) * n];
            let r = isa.dot2x2_pair(p, n, w0, w0, [le(bias, c); 2]);
            (acc_a[c], acc_b[c]) = (r[0], r[2]);
        }
        rq.apply(isa, q, c0, cout, acc_a, oq, &mut oa[c0..]);
        rq.apply(isa, q, c0, cout, acc_b, oq, &mut ob[c0..]);
    }
}

/// The i32 LE at `b[4 i..]`.
#[inline(always)]
fn le(b: &[u8], i: usize) -> i32 {
    model_format::le_i32(b, i)
}
