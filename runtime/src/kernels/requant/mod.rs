//! Requantization of a block of accumulators with per-channel parameters decoded once.
//!
//! `quant::requant` decodes the multiplier bytes, clamps the shift into a left and a right
//! part and guards the one overflowing `SRDHM` input on every call: about 40 instructions
//! on a Cortex-M4, more than the 24 multiply-accumulates of a small pointwise output. The
//! optimised kernels requantize the same channels for every pixel, so [`ChannelParams`]
//! decodes them once per kernel call into arrays (on the stack) and [`requant_lean`] does
//! the rest: the same formula, bit for bit, with the shifts and rounding mask ready and the
//! `i32::MIN * i32::MIN` guard dropped, which is exact because every multiplier it is used
//! with is non-negative (validated files always are; a block with a negative one takes
//! the general `quant::requant`).
//!
//! Groups of channels at once where the kernel path has SIMD for it: `sse2.rs` (4 lanes),
//! `avx2.rs` (8) and `avx512.rs` (16), reached through `dot::Isa::requant_lean_groups`; the Cortex-M4 path takes
//! [`requant_dsp`] instead. Each must equal `quant::requant`
//! (`conformance/tests/kernels_match.rs` and `conformance/tests/quant.rs` check it).

use super::dot::Isa;
use super::{Act, ChannelQuant, OutQuant};
use crate::quant::requant;
use core::mem::MaybeUninit;

#[cfg(reins_arm_dsp)]
mod arm_dsp;
#[cfg(target_arch = "x86_64")]
pub(crate) mod avx2;
#[cfg(target_arch = "x86_64")]
pub(crate) mod avx512;
#[cfg(target_arch = "x86_64")]
pub(crate) mod sse2;

/// Channels decoded at a time.
pub const BLOCK: usize = 256;

/// The clamped code `quant::requant(acc, m, s, ...)` gives (any output type), for `m >= 0`,
/// with `left = clamp(s, 0, 30)`, `right = clamp(-s, 0, 31)` and `mask = 2^right - 1`
/// precomputed.
#[inline(always)]
pub fn requant_lean(acc: i32, m: i32, left: u32, right: u32, mask: i32, oq: &OutQuant) -> i32 {
    let x = acc.saturating_mul(1 << left);
    // m >= 0, so x * m is never i32::MIN * i32::MIN: SRDHM needs no saturation here.
    let y = ((x as i64 * m as i64 + (1 << 30)) >> 31) as i32;
    let threshold = (mask >> 1) + (y < 0) as i32;
    let r = (y >> right) + ((y & mask) > threshold) as i32;
    r.saturating_add(oq.out_zp).clamp(oq.min, oq.max)
}

/// `quant::mbqm(acc, m, -e)` for one multiplier `m >= 0` and right shift `e` in `0..=31`
/// (no left shift), decoded once, each value then one 64-bit multiply-add and shifts:
/// - `e >= 1`: [`requant_dsp`]'s derivation, `floor((acc m + 2^30 + 2^(30+e) - [acc < 0]
///   2^31) / 2^(31+e))` (the sign of `acc` may stand for the sign of SRDHM's result from
///   `e = 1`), the nudge built as a `hi:lo` pair: `lo = 2^30 | ((acc ^ flip) & 2^31)`, `hi =
///   khi + ((acc >> 31) & hmask)`; for `e >= 2` that is `requant_dsp`'s (`flip = 0`, `khi =
///   2^(e-2)`, `hmask = -1`), for `e = 1` the whole nudge sits in the low word (`flip = -1`,
///   `khi = 0`, `hmask = 0`); the result is the high word shifted by `e - 1`;
/// - `e = 0`: SRDHM alone, `floor((acc m + 2^30) / 2^31)`.
///
/// The sums stay within ±2^63 (`|acc m| < 2^62`, the nudge below 2^62). The int16 ADD's
/// input rescalings (right shifts 0 and 1) take it; `conformance/tests/quant.rs` checks it against
/// `quant::mbqm`.
#[derive(Clone, Copy, Debug)]
pub struct MbqmRight {
    m: i32,
    e: u32,
    khi: i32,
    hmask: i32,
    flip: u32,
}

impl MbqmRight {
    /// The rescaling by multiplier `m` and shift `s`, or `None` outside the domain (a
    /// negative multiplier, a left shift).
    pub fn new(m: i32, s: i32) -> Option<MbqmRight> {
        if m < 0 || s > 0 {
            return None;
        }
        let e = (-s).min(31) as u32;
        let (khi, hmask, flip) = match e {
            0 | 1 => (0, 0, u32::MAX),
            _ => (1i32 << (e - 2), -1, 0),
        };
        Some(MbqmRight {
            m,
            e,
            khi,
            hmask,
            flip,
        })
    }

    /// `quant::mbqm(acc, m, s)`.
    #[inline(always)]
    pub fn apply(&self, acc: i32) -> i32 {
        let p = acc as i64 * self.m as i64;
        if self.e == 0 {
            return ((p + (1 << 30)) >> 31) as i32;
        }
        let lo = (((acc as u32) ^ self.flip) & 0x8000_0000) | 0x4000_0000;
        let hi = self.khi.wrapping_add((acc >> 31) & self.hmask);
        let t = (((hi as i64) << 32) | lo as i64).wrapping_add(p);
        ((t >> 32) as i32) >> (self.e - 1)
    }
}

/// The clamped code `quant::requant(acc, m, -e, ...)` gives (any output type), for `m >= 0`
/// and a right shift `e` in `2..=31` (no left shift), with `khi = 2^(e - 2)` and `sh = e - 1` precomputed: one 64-bit multiply-add
/// (`SMLAL` on a Cortex-M4) and one shift instead of the high multiply and the rounding
/// divide. Why it is the same bits (p = acc * m, exact in i64):
/// - `SRDHM` is `y = floor((p + 2^30) / 2^31)` (no saturation case: `m >= 0`), and gemmlowp's
///   rounding divide is `floor((y + 2^(e-1) - [y < 0]) / 2^e)`. Nested floors of divisions
///   by positive integers compose, `floor((floor(A / B) + c) / D) = floor((A + cB) / BD)`,
///   so the result is `floor((p + 2^30 + 2^(30+e) - [y < 0] 2^31) / 2^(31+e))`.
/// - `[y < 0]` may be replaced by `[acc < 0]`: they differ only for `acc < 0` with
///   `0 <= p + 2^30 < 2^30`, where the numerator is in `[2^(30+e) - 2^31, 2^(31+e))`, in
///   `[0, 2^(31+e))` for `e >= 1`, so both give 0.
/// - The nudge `2^30 + 2^(30+e) - [acc < 0] 2^31` as a 64-bit `hi:lo` is
///   `lo = 2^30 | (acc & 2^31)`, `hi = 2^(e-2) + (acc >> 31)` (for `e >= 2` the low word
///   `2^30 - 2^31` borrows exactly the 1 that `acc >> 31` subtracts); the sum stays within
///   ±2^63, and `>> (31 + e)` is the high word shifted by `e - 1`, which fits in i32.
///
/// `conformance/tests/quant.rs` checks it against `requant_i8` over the edges and a random sweep.
#[inline(always)]
pub fn requant_dsp(acc: i32, m: i32, khi: i32, sh: u32, oq: &OutQuant) -> i32 {
    mbqm_dsp(acc, m, khi, sh)
        .saturating_add(oq.out_zp)
        .clamp(oq.min, oq.max)
}

/// `quant::mbqm(acc, m, -e)` (before any zero point and clamp) by [`requant_dsp`]'s
/// formula, under its conditions (`m >= 0`, `e` in `2..=31`, `khi = 2^(e - 2)`,
/// `sh = e - 1`): the value its derivation shows the high word shifted by `sh` to be.
#[inline(always)]
pub fn mbqm_dsp(acc: i32, m: i32, khi: i32, sh: u32) -> i32 {
    let lo = ((acc as u32) & 0x8000_0000) | 0x4000_0000;
    let hi = khi.wrapping_add(acc >> 31);
    let nudge = ((hi as i64) << 32) | lo as i64;
    let t = nudge.wrapping_add(acc as i64 * m as i64);
    ((t >> 32) as i32) >> (sh & 31)
}

/// `(khi, sh)` of [`requant_dsp`] and [`mbqm_dsp`] for multiplier `m` and shift `s`, or
/// `None` outside their domain (a negative multiplier, a right shift below 2).
#[inline(always)]
pub fn dsp_params(m: i32, s: i32) -> Option<(i32, u32)> {
    if m < 0 || s > -2 {
        return None;
    }
    let right = (-s).min(31) as u32;
    Some((1i32 << (right - 2), right - 1))
}

/// Whether [`ChannelParams`] folds the output zero point into the DSP constants (the
/// Cortex-M4, whose `arm_dsp::run` then adds none).
const FOLD_ZP: bool = cfg!(reins_arm_dsp);

/// Decoded multipliers and shifts of channels `[base, base + len)`.
///
/// The arrays start uninitialised: zeroing their 8 KiB on every kernel call cost the
/// Cortex-M4 about 4,000 instructions a call, and only `[0, len)` is ever read, which
/// `ensure` has just written (`written` hands out exactly that range). The scalars are
/// declared first: laid out between the arrays, their zero stores were merged with the
/// uninitialised bytes beside them into a 3 KiB `memset` every call. x86_64 pins that order
/// (`repr(C)`); on the Cortex-M4 the compiler's own layout of it measured fewer instructions
/// a step (7.30 M for the paper's int16 file, against 7.35 M with `repr(C)`).
#[cfg_attr(target_arch = "x86_64", repr(C))]
pub struct ChannelParams {
    base: usize,
    len: usize,
    /// The output zero point the block was decoded for.
    zp: i32,
    /// Every multiplier of the block is non-negative (the lean path is exact).
    lean: bool,
    /// Every channel of the block has `m >= 0`, no left shift and `right >= 2`
    /// ([`requant_dsp`] is exact).
    dsp: bool,
    /// `m`, `left`, `right`, `mask` and `rmul` are written for the block (the general and
    /// lean formulas' arrays).
    general: bool,
    /// The block is decoded into `w` alone (AVX-512, `Isa::decode_wide`): every channel has
    /// a non-negative multiplier and no left shift.
    #[cfg(target_arch = "x86_64")]
    wide: bool,
    m: [MaybeUninit<i32>; BLOCK],
    left: [MaybeUninit<i32>; BLOCK],
    right: [MaybeUninit<i32>; BLOCK],
    mask: [MaybeUninit<i32>; BLOCK],
    /// `2^(32 - right)` as a u32 bit pattern (0 for `right = 0`): the SSE2 path's variable
    /// right shift is a multiply-high by it.
    rmul: [MaybeUninit<i32>; BLOCK],
    /// `(m, 2^(right - 2), right - 1)` per channel, for [`requant_dsp`] (meaningful when
    /// `dsp`), side by side: the Cortex-M4 loads a channel's three with one `LDM`. There
    /// (`reins_arm_dsp`) the middle one also holds the output's zero point, `zp 2^(right -
    /// 1)` added: `(hi + zp 2^sh) >> sh = (hi >> sh) + zp` exactly, so the zero point costs
    /// no instruction an output (a block where the sum could overflow is not `dsp`).
    dsp_k: [MaybeUninit<[i32; 3]>; BLOCK],
    #[cfg(target_arch = "x86_64")]
    w: avx512::Wide,
}

/// Entries `[k, k + n)` of `a`, whose `[0, len)` are initialised; panics past `len`.
#[inline(always)]
fn written<T>(a: &[MaybeUninit<T>], len: usize, k: usize, n: usize) -> &[T] {
    let s = &a[..len][k..k + n];
    // SAFETY: `s` lies in `[0, len)`, which `ensure` wrote in full before setting `len`
    // (every entry, for every channel of the block); `MaybeUninit<T>` has `T`'s layout.
    unsafe { &*(s as *const [MaybeUninit<T>] as *const [T]) }
}

impl Default for ChannelParams {
    fn default() -> ChannelParams {
        ChannelParams::new()
    }
}

impl ChannelParams {
    pub fn new() -> ChannelParams {
        ChannelParams {
            m: [MaybeUninit::uninit(); BLOCK],
            left: [MaybeUninit::uninit(); BLOCK],
            right: [MaybeUninit::uninit(); BLOCK],
            mask: [MaybeUninit::uninit(); BLOCK],
            rmul: [MaybeUninit::uninit(); BLOCK],
            dsp_k: [MaybeUninit::uninit(); BLOCK],
            base: 0,
            len: 0,
            zp: 0,
            general: false,
            lean: false,
            dsp: false,
            #[cfg(target_arch = "x86_64")]
            wide: false,
            #[cfg(target_arch = "x86_64")]
            w: avx512::Wide::new(),
        }
    }

    /// Whether the block as decoded serves a call at channel `c0` that asks for the `wide`
    /// formula or not: a wide block only a wide call whose groups of 16 line up with it (any
    /// other is decoded again), a lean one any call.
    #[inline(always)]
    fn serves(&self, c0: usize, wide: bool) -> bool {
        #[cfg(target_arch = "x86_64")]
        if self.wide {
            return wide && (c0 - self.base).is_multiple_of(16);
        }
        let _ = (c0, wide);
        true
    }

    /// Makes sure channels `[c0, c0 + n)` are decoded (loading from `c0` up to `BLOCK`
    /// channels of the `total` when they are not). `n <= BLOCK`. Without `dsp` (a path with
    /// no DSP requantization: every one but the Cortex-M4's) the DSP formula's constants are
    /// not decoded and `self.dsp` is false, so nothing reads them.
    ///
    /// `wide`: decode for `Isa::requant_wide` where the path has it. Worth it for a block
    /// requantized once (a fully connected layer, a Conv1d step), where the scalar decoding
    /// costs as much as the requantization; a block reused for every pixel of a convolution
    /// keeps the lean formula, whose five parameter loads a group compete less with the
    /// convolution's own loads than the wide formula's nine (measured: the stem and the
    /// pointwise layers about 1 us slower each with it).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn ensure<I: Isa>(
        &mut self,
        isa: I,
        wide: bool,
        q: &ChannelQuant<'_>,
        c0: usize,
        n: usize,
        total: usize,
        zp: i32,
        dsp: bool,
    ) {
        if c0 >= self.base
            && c0 + n <= self.base + self.len
            && (!FOLD_ZP || zp == self.zp)
            && self.serves(c0, wide)
        {
            return;
        }
        self.zp = zp;
        let len = (total - c0).clamp(n, BLOCK);
        #[cfg(target_arch = "x86_64")]
        {
            // Decoded by SIMD, 16 channels at a time, where the path has the wide formula:
            // the scalar decoding below cost about 10 instructions a channel every call.
            self.wide = wide && isa.decode_wide(q, c0, len, &mut self.w);
            if self.wide {
                (self.base, self.len) = (c0, len);
                (self.lean, self.dsp, self.general) = (true, false, false);
                return;
            }
        }
        let _ = (isa, wide);
        let mult = &q.multiplier[4 * c0..4 * (c0 + len)];
        let shift = &q.shift[c0..c0 + len];
        self.lean = true;
        self.dsp = dsp;
        for (j, (m, &s)) in mult.chunks_exact(4).zip(shift).enumerate().take(BLOCK) {
            let m = i32::from_le_bytes([m[0], m[1], m[2], m[3]]);
            let s = s as i8 as i32;
            if !dsp {
                // Off the Cortex-M4 (where `FOLD_ZP` is false): the general entries alone.
                self.lean &= m >= 0;
                self.general_one(j, m, s);
                continue;
            }
            let right = (-s).clamp(0, 31) as u32;
            let khi = 1i32.wrapping_shl(right.wrapping_sub(2));
            // The high word is within about ±1.5 * 2^30; with the zero point's `zp 2^sh`
            // below 2^29 in magnitude the sum cannot overflow.
            let sh = right.saturating_sub(1);
            let folds = !FOLD_ZP || zp.unsigned_abs() < 1u32 << (29u32.saturating_sub(sh));
            let khi = if FOLD_ZP {
                khi.wrapping_add(zp.wrapping_shl(sh))
            } else {
                khi
            };
            self.dsp_k[j].write([m, khi, right as i32 - 1]);
            self.lean &= m >= 0;
            self.dsp &= m >= 0 && s <= -2 && folds;
            if !FOLD_ZP {
                self.general_one(j, m, s);
            }
        }
        (self.base, self.len) = (c0, len);
        // The general formulas' arrays only where they may be read: everywhere off the
        // Cortex-M4 (in the same pass), there only for a block the DSP formula does not cover
        // (decoding them for every block cost it about 20 instructions a channel).
        self.general = !FOLD_ZP || !self.dsp;
        if FOLD_ZP && self.general {
            for (j, (m, &s)) in mult.chunks_exact(4).zip(shift).enumerate().take(BLOCK) {
                let m = i32::from_le_bytes([m[0], m[1], m[2], m[3]]);
                self.general_one(j, m, s as i8 as i32);
            }
        }
    }

    /// The general and lean formulas' entries `j` for multiplier `m` and shift `s`.
    #[inline(always)]
    fn general_one(&mut self, j: usize, m: i32, s: i32) {
        let right = (-s).clamp(0, 31) as u32;
        self.m[j].write(m);
        self.left[j].write(s.clamp(0, 30));
        self.right[j].write(right as i32);
        self.mask[j].write((1u32 << right).wrapping_sub(1) as i32);
        self.rmul[j].write(if right == 0 {
            0
        } else {
            (1u64 << (32 - right)) as u32 as i32
        });
    }

    /// Requantizes `acc` (channels `c0..c0 + acc.len()` of `total`) into `out` (int8 or
    /// int16: the same formulas; the SIMD paths pack to the output's width at the end), with
    /// the groups of instruction set `isa`.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn apply<I: Isa, B: Act>(
        &mut self,
        isa: I,
        q: &ChannelQuant<'_>,
        c0: usize,
        total: usize,
        acc: &[i32],
        oq: &OutQuant,
        out: &mut [B],
    ) {
        let n = acc.len();
        self.ensure(isa, true, q, c0, n, total, oq.out_zp, I::DSP_REQUANT);
        let k = c0 - self.base;
        #[cfg(target_arch = "x86_64")]
        if self.wide {
            return isa.requant_wide(acc, &self.w, k, oq, &mut out[..n]);
        }
        let len = self.len;
        let out = &mut out[..n];
        if I::DSP_REQUANT && self.dsp {
            let dk = written(&self.dsp_k, len, k, n);
            #[cfg(reins_arm_dsp)]
            arm_dsp::run(acc, dk, oq, out);
            #[cfg(not(reins_arm_dsp))]
            for (j, &[m, khi, sh]) in dk.iter().enumerate() {
                // Not folded off the Cortex-M4 (`FOLD_ZP`): `requant_dsp` adds the zero point.
                out[j] = B::put(requant_dsp(acc[j], m, khi, sh as u32, oq));
            }
            return;
        }
        // `general` is set whenever the block is not `dsp` or off the Cortex-M4, which every
        // path from here has; `written` would panic on a range `ensure` left unwritten.
        let glen = if self.general { len } else { 0 };
        let (m, mask) = (
            written(&self.m, glen, k, n),
            written(&self.mask, glen, k, n),
        );
        let (left, right) = (
            written(&self.left, glen, k, n),
            written(&self.right, glen, k, n),
        );
        let rmul = written(&self.rmul, glen, k, n);
        if self.lean {
            // Whole groups with SIMD where the path has it (8 with AVX2, 4 with SSE2); the
            // rest one at a time.
            let done = isa.requant_lean_groups(acc, m, left, right, rmul, mask, oq, out);
            for j in done..n {
                let (l, r) = (left[j] as u32, right[j] as u32);
                out[j] = B::put(requant_lean(acc[j], m[j], l, r, mask[j], oq));
            }
        } else {
            for j in 0..n {
                let s = left[j] - right[j];
                out[j] = B::put(requant(acc[j], m[j], s, oq.out_zp, oq.min, oq.max));
            }
        }
    }

    /// x86_64: the block holding channels `[c0, c0 + n)` decoded for `Isa::requant_wide`
    /// and the offset of `c0` in it, where the path has that formula and the channels allow
    /// it (else `None`, the block decoded for the other formulas); for a kernel that
    /// requantizes its sums in registers, a group's parameters loaded once for many pixels.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn wide_block<I: Isa>(
        &mut self,
        isa: I,
        q: &ChannelQuant<'_>,
        c0: usize,
        n: usize,
        total: usize,
        zp: i32,
    ) -> Option<(&avx512::Wide, usize)> {
        self.ensure(isa, true, q, c0, n, total, zp, I::DSP_REQUANT);
        match self.wide {
            true => Some((&self.w, c0 - self.base)),
            false => None,
        }
    }

    /// x86_64: [`ChannelParams::apply`] for several pixels' sums of the same `n` channels
    /// from `c0`: pixel `j`'s `acc[j][..n]` into `out[j * stride..][..n]`, the block checked
    /// and its parameters sliced once for all of them (per pixel, that bookkeeping cost
    /// about as much as a 16-channel requantization). The x86 paths have no DSP
    /// requantization, so the lean and general formulas alone.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn apply_px<I: Isa, B: Act, const R: usize>(
        &mut self,
        isa: I,
        q: &ChannelQuant<'_>,
        c0: usize,
        total: usize,
        n: usize,
        acc: &[[i32; R]],
        oq: &OutQuant,
        out: &mut [B],
        stride: usize,
    ) {
        let rows = acc.len();
        self.apply_each(
            isa,
            q,
            c0,
            total,
            n,
            rows,
            |j| &acc[j][..n],
            oq,
            out,
            stride,
        )
    }

    /// [`ChannelParams::apply_px`] on sums in one slice: pixel `j`'s at `acc[j * step..]`.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn apply_rows<I: Isa, B: Act>(
        &mut self,
        isa: I,
        q: &ChannelQuant<'_>,
        c0: usize,
        total: usize,
        n: usize,
        acc: &[i32],
        step: usize,
        oq: &OutQuant,
        out: &mut [B],
        stride: usize,
    ) {
        let rows = match n {
            0 => 0,
            _ => (acc.len() + step - n) / step.max(1),
        };
        self.apply_each(
            isa,
            q,
            c0,
            total,
            n,
            rows,
            |j| &acc[j * step..][..n],
            oq,
            out,
            stride,
        )
    }

    /// The body of [`ChannelParams::apply_px`]: `rows` pixels, pixel `j`'s sums `row(j)`.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn apply_each<'a, I: Isa, B: Act>(
        &mut self,
        isa: I,
        q: &ChannelQuant<'_>,
        c0: usize,
        total: usize,
        n: usize,
        rows: usize,
        row: impl Fn(usize) -> &'a [i32],
        oq: &OutQuant,
        out: &mut [B],
        stride: usize,
    ) {
        // Never wide here (`serves`): the wide formula's code stays out of the convolutions'
        // pixel loops, into which this is inlined.
        self.ensure(isa, false, q, c0, n, total, oq.out_zp, I::DSP_REQUANT);
        let (k, len) = (c0 - self.base, self.len);
        let (m, mask) = (written(&self.m, len, k, n), written(&self.mask, len, k, n));
        let (left, right) = (
            written(&self.left, len, k, n),
            written(&self.right, len, k, n),
        );
        let rmul = written(&self.rmul, len, k, n);
        for j in 0..rows {
            let (a, o) = (row(j), &mut out[j * stride..][..n]);
            if self.lean {
                let done = isa.requant_lean_groups(a, m, left, right, rmul, mask, oq, o);
                for i in done..n {
                    let (l, r) = (left[i] as u32, right[i] as u32);
                    o[i] = B::put(requant_lean(a[i], m[i], l, r, mask[i], oq));
                }
            } else {
                for i in 0..n {
                    let s = left[i] - right[i];
                    o[i] = B::put(requant(a[i], m[i], s, oq.out_zp, oq.min, oq.max));
                }
            }
        }
    }
}
