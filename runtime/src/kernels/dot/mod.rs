//! The inner products every weighted kernel spends its time in: a vector of widened,
//! zero-point-corrected activations (`i16`: int8 codes minus their zero point, within ±255, or
//! int16 codes, zero point 0) against rows of int8 weights.
//!
//! One file per instruction set, each a marker type implementing `Isa`:
//!
//! - `portable.rs`: loops shaped like a SIMD multiply-add, for every target without the
//!   others (and on x86_64, where it can be forced, so that it is tested on the host);
//! - `sse2.rs`: the x86_64 baseline;
//! - `avx2.rs`: x86_64 with AVX2, in every x86_64 build whatever its target features
//!   (inlined into `#[target_feature(enable = "avx2")]` kernel entries), its marker only
//!   obtainable where the CPU has AVX2;
//! - `arm_dsp.rs`: the Cortex-M4's DSP dual 16-bit multiply-accumulate (`SMLAD`), on the
//!   targets `build.rs` marks `reins_arm_dsp` (and there only: the device's flash holds one
//!   implementation);
//! - `avx512.rs`: x86_64 with AVX-512F/BW and VNNI (`vpdpwssd`), the same way, for the long
//!   inner products and the transposed blocks; the rest of its path is AVX2's;
//! - `transposed.rs`: the x86 matrix-vector products against transposed weights (SSE2,
//!   AVX2, AVX-512) that the prepared dense convolutions use.
//!
//! Every implementation must equal the scalar `Σ p[i] * w[i]` with wrapping i32 sums, which
//! is what [`super::reference`] computes: each product is exact in i32 and the sums wrap, so
//! every summation order returns the same bits. `conformance/tests/kernels_match.rs` runs the fast
//! kernels over each path this CPU has against the reference.

#[cfg(reins_arm_dsp)]
mod arm_dsp;
#[cfg(reins_arm_dsp)]
mod arm_pair;
#[cfg(target_arch = "x86_64")]
mod avx2;
#[cfg(target_arch = "x86_64")]
mod avx512;
#[cfg(not(reins_arm_dsp))]
mod portable;
#[cfg(target_arch = "x86_64")]
mod sse2;
#[cfg(target_arch = "x86_64")]
pub(crate) mod transposed;

#[cfg(reins_arm_dsp)]
pub(crate) use arm_dsp::{dw_pairs, ArmDsp};
#[cfg(target_arch = "x86_64")]
pub(crate) use avx2::Avx2;
#[cfg(target_arch = "x86_64")]
pub(crate) use avx512::Avx512;
#[cfg(not(reins_arm_dsp))]
pub(crate) use portable::Portable;
#[cfg(target_arch = "x86_64")]
pub(crate) use sse2::Sse2;

use super::{Act, OutQuant};

/// Writes `x[i] - zp` as i16 (exact: int8 minus an int8 zero point is within ±255).
#[inline(always)]
pub fn widen(x: &[i8], zp: i32, out: &mut [i16]) {
    let zp = zp as i16;
    for (o, &v) in out.iter_mut().zip(x) {
        *o = (v as i16).wrapping_sub(zp);
    }
}

/// Channels a depthwise step ([`dw_mac`]) handles at once.
#[cfg(reins_arm_dsp)]
pub const DW_GROUP: usize = arm_dsp::DW_GROUP;
/// Channels a depthwise step ([`dw_mac`]) handles at once.
#[cfg(not(reins_arm_dsp))]
pub const DW_GROUP: usize = 16;

/// One depthwise tap for [`DW_GROUP`] channels: `r[j] += (x[j] - zp) * w[j]`, wrapping
/// (`x`, `w` at least `DW_GROUP` long). The Cortex-M4 uses its DSP halfword multiplies;
/// elsewhere a fixed-width loop the compiler vectorises (with AVX2 inside the AVX2 kernels,
/// whose `#[target_feature]` it is inlined into).
#[inline(always)]
pub fn dw_mac(r: &mut [i32; DW_GROUP], x: &[i8], w: &[i8], zp: i32) {
    #[cfg(reins_arm_dsp)]
    arm_dsp::dw_mac(r, x, w, zp);
    #[cfg(not(reins_arm_dsp))]
    {
        let (x, w) = (&x[..DW_GROUP], &w[..DW_GROUP]);
        for j in 0..DW_GROUP {
            r[j] = r[j].wrapping_add((x[j] as i32 - zp) * w[j] as i32);
        }
    }
}

/// [`dw_mac`] for int16 activations: `r[j] += (x[j] - zp) * w[j]`, wrapping. The Cortex-M4
/// takes its halfword multiplies when `zp` is 0 (every validated int16 tensor); anything
/// else, and every other target, runs the loop (which the compiler vectorises).
#[inline(always)]
pub fn dw_mac16(r: &mut [i32; DW_GROUP], x: &[i16], w: &[i8], zp: i32) {
    #[cfg(reins_arm_dsp)]
    if zp == 0 {
        arm_dsp::dw_mac16(r, x, w);
        return;
    }
    let (x, w) = (&x[..DW_GROUP], &w[..DW_GROUP]);
    for j in 0..DW_GROUP {
        r[j] = r[j].wrapping_add((x[j] as i32).wrapping_sub(zp).wrapping_mul(w[j] as i32));
    }
}

/// Offset of the second vector in a pair buffer (see `Isa::dot2x2`).
pub const PAIR_OFFSET: usize = 1024;

/// How a dense kernel sweeps two vectors (two output pixels) against a block of rows.
// A build constructs the variants of the paths it compiles (x86_64: all of them).
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
#[derive(Clone, Copy, PartialEq, Eq)]
pub(crate) enum Pairs {
    /// Each vector on its own ([`Isa::dot4`] rows per vector).
    Separate,
    /// Four rows by two vectors per pass ([`Isa::dot4x2`]: x86_64).
    Rows4x2,
    /// Two rows by two vectors per pass ([`Isa::dot2x2`]: the Cortex-M4).
    Rows2x2,
}

/// The inner products of one instruction set. Implemented by zero-sized marker types; a
/// marker whose instructions the CPU may lack is only obtainable where it has them, so every
/// method is safe to call on a value. The kernels in [`super::fast`] are generic over it and
/// pass the value down; each method is `#[inline(always)]`, so a kernel monomorphised for a
/// marker is one function with that instruction set's loops inside.
pub(crate) trait Isa: Copy {
    /// Activations [`Isa::dot4`] consumes per SIMD step; a vector whose length is a multiple
    /// of it takes no scalar tail.
    const LANES: usize;
    /// Depthwise loop order: groups of [`DW_GROUP`] channels with the taps innermost (the
    /// Cortex-M4's DSP step, AVX2), or the channels of the whole block innermost (SSE2 and
    /// portable, where that measured faster).
    const DW_TAPS_INNER: bool;
    /// How dense kernels pair output pixels.
    const PAIRS: Pairs;
    /// Requantize with `requant::requant_dsp` whenever a block allows it (one 64-bit
    /// multiply-add: the Cortex-M4's `SMLAL`).
    const DSP_REQUANT: bool = false;
    /// The fused kernels: pointwise pixel pairs through [`Isa::widen_pair`] and
    /// [`Isa::dot2x2_pair`], depthwise groups of [`DW_GROUP`] channels, each requantized as
    /// soon as it is summed (no accumulator arrays: the Cortex-M4, where the arrays' loads and
    /// stores cost as much as the multiply-accumulates of a narrow layer).
    const FUSED: bool = false;

    /// Puts a widened vector into the layout [`Isa::dot`] and [`Isa::dot4`] read (a no-op
    /// except on the Cortex-M4, which pairs activations differently). Call it once per
    /// vector, after widening and before the dot products.
    #[inline(always)]
    fn prepare(self, p: &mut [i16]) {
        let _ = p;
    }

    /// `Σ p[i] * w[i]` for `i < p.len()`, wrapping. `w` must be at least as long as `p`.
    #[inline(always)]
    fn dot(self, p: &[i16], w: &[i8]) -> i32 {
        let w = &w[..p.len()];
        let mut acc = 0i32;
        for (&a, &b) in p.iter().zip(w) {
            acc = acc.wrapping_add(a as i32 * b as i32);
        }
        acc
    }

    /// Four dot products sharing `p`: `[dot(p, w[0]), .., dot(p, w[3])]`.
    fn dot4(self, p: &[i16], w: [&[i8]; 4]) -> [i32; 4];

    /// [`Isa::dot4`] of two vectors against the same four rows: `[dot4(a, w), dot4(b, w)]`
    /// (`b` at least as long as `a`). The x86 paths share each weight load and sign
    /// extension between the two.
    #[inline(always)]
    fn dot4x2(self, a: &[i16], b: &[i16], w: [&[i8]; 4]) -> [[i32; 4]; 2] {
        [self.dot4(a, w), self.dot4(&b[..a.len()], w)]
    }

    /// Two vectors against two rows: with `a = &p[..n]` and `b = &p[PAIR_OFFSET..][..n]`
    /// (both laid out by [`Isa::prepare`]), `[dot(a, w0), dot(a, w1), dot(b, w0), dot(b, w1)]`.
    /// `n` must be at most `PAIR_OFFSET`. The Cortex-M4 loads each weight word once for both
    /// vectors (each activation word once for both rows).
    #[inline(always)]
    fn dot2x2(self, p: &[i16], n: usize, w0: &[i8], w1: &[i8]) -> [i32; 4] {
        let n = n.min(PAIR_OFFSET);
        let (a, b) = (&p[..n], &p[PAIR_OFFSET..][..n]);
        [
            self.dot(a, w0),
            self.dot(a, w1),
            self.dot(b, w0),
            self.dot(b, w1),
        ]
    }

    /// Widens two vectors of equal length `n` (two output pixels' inputs), `x - zp`, into
    /// the interleaved layout [`Isa::dot2x2_pair`] reads (`buf` at least `2 n` long and, for
    /// the Cortex-M4's word loads, 4-byte aligned): per whole group `g` of four, the eight
    /// values `a[4g], a[4g+2], a[4g+1], a[4g+3], b[4g], b[4g+2], b[4g+1], b[4g+3]` at
    /// `buf[8g..]`; then the `n % 4` last ones as pairs `a[i], b[i]` at `buf[2i..]`.
    #[inline(always)]
    fn widen_pair<A: Act>(self, a: &[A], b: &[A], zp: i32, buf: &mut [i16]) {
        let n = a.len();
        let (b, buf) = (&b[..n], &mut buf[..2 * n]);
        let body = n - n % 4;
        for g in 0..body / 4 {
            for (j, k) in [0, 2, 1, 3].into_iter().enumerate() {
                buf[8 * g + j] = a[4 * g + k].widen1(zp);
                buf[8 * g + 4 + j] = b[4 * g + k].widen1(zp);
            }
        }
        for i in body..n {
            buf[2 * i] = a[i].widen1(zp);
            buf[2 * i + 1] = b[i].widen1(zp);
        }
    }

    /// Copies the first `4 words` bytes of `src` to `dst` (both at least that long): a
    /// patch's few-byte rows, where the Cortex-M4's `memcpy` call (which the compiler makes
    /// of any copy loop) costs more than the copy.
    #[inline(always)]
    fn copy_words(self, dst: &mut [i8], src: &[i8], words: usize) {
        dst[..4 * words].copy_from_slice(&src[..4 * words]);
    }

    /// Two rows against the two vectors [`Isa::widen_pair`] laid out in `buf` (`n` each):
    /// `[bias[0] + dot(a, w0), bias[1] + dot(a, w1), bias[0] + dot(b, w0), bias[1] + dot(b, w1)]`,
    /// wrapping. `w0`, `w1` at least `n` long.
    #[inline(always)]
    fn dot2x2_pair(self, buf: &[i16], n: usize, w0: &[i8], w1: &[i8], bias: [i32; 2]) -> [i32; 4] {
        let (buf, w0, w1) = (&buf[..2 * n], &w0[..n], &w1[..n]);
        let body = n - n % 4;
        let mut r = [bias[0], bias[1], bias[0], bias[1]];
        let mut mac = |k: usize, a: i16, b: i16| {
            r[0] = r[0].wrapping_add(a as i32 * w0[k] as i32);
            r[1] = r[1].wrapping_add(a as i32 * w1[k] as i32);
            r[2] = r[2].wrapping_add(b as i32 * w0[k] as i32);
            r[3] = r[3].wrapping_add(b as i32 * w1[k] as i32);
        };
        for g in 0..body / 4 {
            for (j, k) in [0, 2, 1, 3].into_iter().enumerate() {
                mac(4 * g + k, buf[8 * g + j], buf[8 * g + 4 + j]);
            }
        }
        for i in body..n {
            mac(i, buf[2 * i], buf[2 * i + 1]);
        }
        r
    }

    /// [`Isa::dot2x2_pair`] for the leading whole pairs of rows of a block, written into
    /// the sums: with `rows` the block's rows (`n` bytes each, row `c` at `rows[c n..]`) and
    /// `bias` their biases (i32 LE), for each pair `c, c + 1` done, `acc_a[c], acc_a[c + 1],
    /// acc_b[c], acc_b[c + 1]` get `dot2x2_pair(buf, n, row c, row c + 1, [bias c, bias
    /// c + 1])`. Returns how many rows were done (even; none here: the caller goes on pair by
    /// pair from there).
    #[inline(always)]
    fn dot2x2_pair_rows(
        self,
        buf: &[i16],
        n: usize,
        rows: &[i8],
        bias: &[u8],
        acc_a: &mut [i32],
        acc_b: &mut [i32],
    ) -> usize {
        let _ = (buf, n, rows, bias, acc_a, acc_b);
        0
    }

    /// A depthwise block's whole groups of [`DW_GROUP`] channels over one window, from
    /// their biases, where the path has it: with `win` `[xi, wi, ny, nx, xrow, wrow, c]`
    /// (the first group's first tap in `x` and `w`, `ny` kernel rows of `nx` taps, the steps
    /// between input rows, kernel rows and taps) and `bias` the block's biases (i32 LE),
    /// `acc[k] = bias(k) + Σ (x[t + k] - zp) * w[u + k]` over the taps (`t = xi + ty xrow +
    /// tx c`, `u = wi + ty wrow + tx c`) for `k < acc.len() / DW_GROUP * DW_GROUP`, as
    /// [`dw_mac`] per tap. Returns whether it did (never here: the caller goes group by
    /// group).
    #[inline(always)]
    fn dw_block<A: Act>(
        self,
        x: &[A],
        w: &[i8],
        bias: &[u8],
        win: &[usize; 7],
        zp: i32,
        acc: &mut [i32],
    ) -> bool {
        let _ = (x, w, bias, win, zp, acc);
        false
    }

    /// `requant::requant_lean` on leading whole groups of channels with SIMD (none here);
    /// returns how many were done. The arguments are the decoded per-channel arrays of
    /// `requant::ChannelParams`, each at least `acc.len()` long or the work stops short.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn requant_lean_groups<B: Act>(
        self,
        acc: &[i32],
        m: &[i32],
        left: &[i32],
        right: &[i32],
        rmul: &[i32],
        mask: &[i32],
        oq: &OutQuant,
        out: &mut [B],
    ) -> usize {
        let _ = (acc, m, left, right, rmul, mask, oq, out);
        0
    }

    /// Decodes channels `c0..c0 + len` of `q` for [`Isa::requant_wide`], or false (the
    /// block then takes the lean or general formulas): AVX-512 alone has the wide formula
    /// (`requant::avx512::right16`).
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    fn decode_wide(
        self,
        q: &crate::kernels::ChannelQuant<'_>,
        c0: usize,
        len: usize,
        w: &mut crate::kernels::requant::avx512::Wide,
    ) -> bool {
        let _ = (q, c0, len, w);
        false
    }

    /// Requantizes `acc` (channels `k..` of the block [`Isa::decode_wide`] decoded into `w`)
    /// into `out`. Reached only for a block that `decode_wide` accepted, which an
    /// instruction set without the wide formula never does.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    fn requant_wide<B: Act>(
        self,
        acc: &[i32],
        w: &crate::kernels::requant::avx512::Wide,
        k: usize,
        oq: &OutQuant,
        out: &mut [B],
    ) {
        let _ = (acc, w, k, oq, out);
        unreachable!("a block is wide only where decode_wide accepted it")
    }
}
