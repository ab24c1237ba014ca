//! Fully connected layers (activation or int32 output), and the matrix-vector core the
//! pointwise kernel's unpaired pixels share: the input widened in chunks of `CHUNK`, swept
//! against blocks of `ACC` weight rows. Must equal [`crate::kernels::reference::fc`] and
//! [`crate::kernels::reference::fc_i32`] bit for bit.

use super::rows::{load_bias, rows_into, Lanes, Matrix};
use super::{ACC, CHUNK};
use crate::kernels::dot::Isa;
use crate::kernels::requant::ChannelParams;
use crate::kernels::{Act, ChannelQuant, OutQuant};
use crate::quant::mbqm;

/// A fully connected layer's own scratch: one chunk of the widened input and one block of
/// sums, 2 KiB, where the convolutions' [`super::rows::Scratch`] is 8 KiB (zeroing which
/// cost the Cortex-M4 about 2,400 instructions more per layer, eleven layers a step).
struct FcScratch {
    p: [i16; CHUNK],
    acc: [i32; ACC],
}

impl FcScratch {
    #[inline(always)]
    fn new() -> FcScratch {
        FcScratch {
            p: [0; CHUNK],
            acc: [0; ACC],
        }
    }

    #[inline(always)]
    fn lanes(&mut self) -> Lanes<'_> {
        Lanes {
            p: &mut self.p,
            acc: &mut self.acc,
        }
    }
}

/// Fully connected core: calls `emit(c0, acc)` with `acc[c] = bias[c0 + c] + Σ_i
/// w[c0 + c][i] * (x[i] - zp)` for consecutive blocks of output channels.
#[inline(always)]
pub(super) fn fc_core<I: Isa, A: Act>(
    isa: I,
    sc: Lanes<'_>,
    x: &[A],
    zp: i32,
    m: Matrix<'_>,
    mut emit: impl FnMut(usize, &[i32]),
) {
    let Matrix { w, q, n, cout } = m;
    let Lanes { p: buf, acc: sums } = sc;
    for c0 in (0..cout).step_by(ACC) {
        let acc = &mut sums[..(cout - c0).min(ACC)];
        load_bias(q, c0, acc);
        for i0 in (0..n).step_by(CHUNK) {
            let p = &mut buf[..(n - i0).min(CHUNK)];
            A::widen(&x[i0..i0 + p.len()], zp, p);
            isa.prepare(p);
            rows_into(isa, p, w, n, i0, c0, acc);
        }
        emit(c0, acc);
    }
}

/// Fully connected, activation output. Same contract and bits as
/// [`crate::kernels::reference::fc`].
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn fc<I: Isa, A: Act, B: Act>(
    isa: I,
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
    let (mut rq, mut sc) = (ChannelParams::new(), FcScratch::new());
    fc_core(isa, sc.lanes(), x, oq.in_zp, m, |c0, acc| {
        rq.apply(isa, q, c0, cout, acc, oq, &mut out[c0..]);
    });
}

/// Fully connected, int32 output. Same contract and bits as
/// [`crate::kernels::reference::fc_i32`].
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn fc_i32<I: Isa, A: Act>(
    isa: I,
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
    let mut sc = FcScratch::new();
    fc_core(isa, sc.lanes(), x, in_zp, m, |c0, acc| {
        for (c, &a) in acc.iter().enumerate() {
            let (_, m, s) = q.get(c0 + c);
            out[4 * (c0 + c)..4 * (c0 + c) + 4].copy_from_slice(&mbqm(a, m, s).to_le_bytes());
        }
    });
}
