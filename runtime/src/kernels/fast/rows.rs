//! What the fast kernels share: the scratch on the stack, bias loading, and the sweeps of a
//! widened vector (or two) against blocks of weight rows through the path's inner products
//! (`crate::kernels::dot`), whose sums must equal the reference's wrapping scalar sums.

use super::{ACC, PATCH};
use crate::kernels::dot::{Isa, Pairs, PAIR_OFFSET};
use crate::kernels::ChannelQuant;

/// `acc[c] += Σ_j p[j] * w[(c0 + c) * stride + i0 + j]` for `c < cb`: rows of a `[cout][stride]`
/// weight matrix, columns `[i0, i0 + p.len())`.
#[inline(always)]
pub(super) fn rows_into<I: Isa>(
    isa: I,
    p: &[i16],
    w: &[i8],
    stride: usize,
    i0: usize,
    c0: usize,
    acc: &mut [i32],
) {
    let len = p.len();
    let row = |co: usize| &w[co * stride + i0..][..len];
    let cb = acc.len();
    let mut c = 0;
    while c + 4 <= cb {
        let rows = [
            row(c0 + c),
            row(c0 + c + 1),
            row(c0 + c + 2),
            row(c0 + c + 3),
        ];
        let r = isa.dot4(p, rows);
        for (a, v) in acc[c..c + 4].iter_mut().zip(r) {
            *a = a.wrapping_add(v);
        }
        c += 4;
    }
    while c < cb {
        acc[c] = acc[c].wrapping_add(isa.dot(p, row(c0 + c)));
        c += 1;
    }
}

/// [`rows_into`] for two vectors at once: `p[..n]` into `acc_a`, `p[PAIR_OFFSET..][..n]` into
/// `acc_b` (rows of a `[cout][n]` matrix from `c0`; `n <= PAIR_OFFSET`), as the path pairs
/// them ([`Pairs`]): four rows by two vectors (x86_64), two rows by two vectors (the
/// Cortex-M4), or [`rows_into`] per vector.
#[inline(always)]
pub(super) fn rows_into2<I: Isa>(
    isa: I,
    p: &[i16],
    n: usize,
    w: &[i8],
    c0: usize,
    acc_a: &mut [i32],
    acc_b: &mut [i32],
) {
    match I::PAIRS {
        Pairs::Rows4x2 => {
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
                let [ra, rb] = isa.dot4x2(pa, pb, rows);
                for j in 0..4 {
                    acc_a[c + j] = acc_a[c + j].wrapping_add(ra[j]);
                    acc_b[c + j] = acc_b[c + j].wrapping_add(rb[j]);
                }
                c += 4;
            }
            while c < cb {
                acc_a[c] = acc_a[c].wrapping_add(isa.dot(pa, row(c0 + c)));
                acc_b[c] = acc_b[c].wrapping_add(isa.dot(pb, row(c0 + c)));
                c += 1;
            }
        }
        Pairs::Separate => {
            rows_into(isa, &p[..n], w, n, 0, c0, acc_a);
            rows_into(isa, &p[PAIR_OFFSET..][..n], w, n, 0, c0, acc_b);
        }
        Pairs::Rows2x2 => {
            let cb = acc_a.len().min(acc_b.len());
            // The block's rows in pairs (chunks: no per-row bounds check in the loop).
            let rows = &w[c0 * n..(c0 + cb) * n];
            let pairs = rows.chunks_exact(2 * n.max(1));
            let last = pairs.remainder();
            let accs = acc_a.chunks_exact_mut(2).zip(acc_b.chunks_exact_mut(2));
            for (r2, (a, b)) in pairs.zip(accs) {
                let (r0, r1) = r2.split_at(n);
                let r = isa.dot2x2(p, n, r0, r1);
                a[0] = a[0].wrapping_add(r[0]);
                a[1] = a[1].wrapping_add(r[1]);
                b[0] = b[0].wrapping_add(r[2]);
                b[1] = b[1].wrapping_add(r[3]);
            }
            if cb % 2 == 1 && n > 0 {
                let c = cb - 1;
                acc_a[c] = acc_a[c].wrapping_add(isa.dot(&p[..n], last));
                acc_b[c] = acc_b[c].wrapping_add(isa.dot(&p[PAIR_OFFSET..][..n], last));
            }
        }
    }
}

/// Sets `acc[c]` to the bias of channel `c0 + c`.
#[inline(always)]
pub(super) fn load_bias(q: &ChannelQuant<'_>, c0: usize, acc: &mut [i32]) {
    let bias = &q.bias[4 * c0..4 * (c0 + acc.len())];
    for (a, b) in acc.iter_mut().zip(bias.chunks_exact(4)) {
        *a = i32::from_le_bytes([b[0], b[1], b[2], b[3]]);
    }
}

/// Scratch the matrix-vector kernels share: the widened vector and the accumulators.
/// `p` first and the struct word-aligned: the Cortex-M4's pair kernel reads `p` with `LDM`.
#[repr(C, align(4))]
pub(super) struct Scratch {
    pub(super) p: [i16; PATCH],
    pub(super) acc: [i32; ACC],
    /// The second pixel's accumulators of a pair.
    pub(super) acc_b: [i32; ACC],
    /// One weight row copied and zero-extended to the padded patch length.
    pub(super) row: [i8; PATCH],
}

/// The part of a scratch the fully connected core uses: the widened chunk (at least
/// `CHUNK` long) and the sums (at least `ACC`).
pub(super) struct Lanes<'s> {
    pub(super) p: &'s mut [i16],
    pub(super) acc: &'s mut [i32],
}

impl Scratch {
    /// The chunk and sums for [`super::fc`]'s core.
    #[inline(always)]
    pub(super) fn lanes(&mut self) -> Lanes<'_> {
        Lanes {
            p: &mut self.p,
            acc: &mut self.acc,
        }
    }

    pub(super) fn new() -> Scratch {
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
pub(super) struct Matrix<'m> {
    pub(super) w: &'m [i8],
    pub(super) q: &'m ChannelQuant<'m>,
    pub(super) n: usize,
    pub(super) cout: usize,
}
