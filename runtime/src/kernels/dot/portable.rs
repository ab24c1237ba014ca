//! Portable inner products: plain Rust loops shaped like a SIMD multiply-add (`pmaddwd`,
//! `smlal`), for every target without a hand-written path (`thumbv6m`, `thumbv7m`, aarch64,
//! ...). On x86_64 it is compiled too and can be forced, so that the host's tests check the
//! code those targets run against [`crate::kernels::reference`].

use super::{Isa, Pairs};

/// Steps of [`Portable::dot4`].
const L: usize = 16;
/// i32 lanes per row: pairs of products summed per lane.
const H: usize = L / 2;

/// The portable instruction set: any CPU runs it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) struct Portable;

impl Isa for Portable {
    const LANES: usize = L;
    const DW_TAPS_INNER: bool = false;
    const PAIRS: Pairs = Pairs::Separate;

    /// Pairs of products summed per lane, eight i32 lanes per row.
    #[inline(always)]
    fn dot4(self, p: &[i16], w: [&[i8]; 4]) -> [i32; 4] {
        let n = p.len();
        let rows = [&w[0][..n], &w[1][..n], &w[2][..n], &w[3][..n]];
        let mut lanes = [[0i32; H]; 4];
        let body = n - n % L;
        for i in (0..body).step_by(L) {
            let pc = &p[i..i + L];
            for (acc, row) in lanes.iter_mut().zip(rows) {
                let wc = &row[i..i + L];
                for j in 0..H {
                    let pair = pc[2 * j] as i32 * wc[2 * j] as i32
                        + pc[2 * j + 1] as i32 * wc[2 * j + 1] as i32;
                    acc[j] = acc[j].wrapping_add(pair);
                }
            }
        }
        let mut out = [0i32; 4];
        for r in 0..4 {
            let mut s = lanes[r].iter().fold(0i32, |a, &b| a.wrapping_add(b));
            for i in body..n {
                s = s.wrapping_add(p[i] as i32 * rows[r][i] as i32);
            }
            out[r] = s;
        }
        out
    }
}
