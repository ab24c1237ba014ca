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

use super::{Act, ChannelQuant, OutQuant};
use crate::quant::requant;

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
/// `tests/quant.rs` checks it against `requant_i8` over the edges and a random sweep.
#[inline(always)]
pub fn requant_dsp(acc: i32, m: i32, khi: i32, sh: u32, oq: &OutQuant) -> i32 {
    let lo = ((acc as u32) & 0x8000_0000) | 0x4000_0000;
    let hi = khi.wrapping_add(acc >> 31);
    let nudge = ((hi as i64) << 32) | lo as i64;
    let t = nudge.wrapping_add(acc as i64 * m as i64);
    let r = ((t >> 32) as i32) >> (sh & 31);
    r.saturating_add(oq.out_zp).clamp(oq.min, oq.max)
}

/// Decoded multipliers and shifts of channels `[base, base + len)`.
pub struct ChannelParams {
    m: [i32; BLOCK],
    left: [i32; BLOCK],
    right: [i32; BLOCK],
    mask: [i32; BLOCK],
    /// `2^(32 - right)` as a u32 bit pattern (0 for `right = 0`): the SSE2 path's variable
    /// right shift is a multiply-high by it.
    rmul: [i32; BLOCK],
    /// `2^(right - 2)` and `right - 1`, for [`requant_dsp`] (meaningful when `dsp`).
    khi: [i32; BLOCK],
    sh: [i32; BLOCK],
    base: usize,
    len: usize,
    /// Every multiplier of the block is non-negative (the lean path is exact).
    lean: bool,
    /// Every channel of the block has `m >= 0`, no left shift and `right >= 2`
    /// ([`requant_dsp`] is exact).
    dsp: bool,
}

impl Default for ChannelParams {
    fn default() -> ChannelParams {
        ChannelParams::new()
    }
}

impl ChannelParams {
    pub fn new() -> ChannelParams {
        ChannelParams {
            m: [0; BLOCK],
            left: [0; BLOCK],
            right: [0; BLOCK],
            mask: [0; BLOCK],
            rmul: [0; BLOCK],
            khi: [0; BLOCK],
            sh: [0; BLOCK],
            base: 0,
            len: 0,
            lean: false,
            dsp: false,
        }
    }

    /// Makes sure channels `[c0, c0 + n)` are decoded (loading from `c0` up to `BLOCK`
    /// channels of the `total` when they are not). `n <= BLOCK`.
    #[inline(always)]
    fn ensure(&mut self, q: &ChannelQuant<'_>, c0: usize, n: usize, total: usize) {
        if c0 >= self.base && c0 + n <= self.base + self.len {
            return;
        }
        let len = (total - c0).clamp(n, BLOCK);
        let mult = &q.multiplier[4 * c0..4 * (c0 + len)];
        let shift = &q.shift[c0..c0 + len];
        self.lean = true;
        self.dsp = true;
        for (j, (m, &s)) in mult.chunks_exact(4).zip(shift).enumerate().take(BLOCK) {
            let m = i32::from_le_bytes([m[0], m[1], m[2], m[3]]);
            let s = s as i8 as i32;
            let right = (-s).clamp(0, 31) as u32;
            self.m[j] = m;
            self.left[j] = s.clamp(0, 30);
            self.right[j] = right as i32;
            self.mask[j] = (1u32 << right).wrapping_sub(1) as i32;
            self.rmul[j] = if right == 0 {
                0
            } else {
                (1u64 << (32 - right)) as u32 as i32
            };
            self.khi[j] = 1i32.wrapping_shl(right.wrapping_sub(2));
            self.sh[j] = right as i32 - 1;
            self.lean &= m >= 0;
            self.dsp &= m >= 0 && s <= -2;
        }
        (self.base, self.len) = (c0, len);
    }

    /// Requantizes `acc` (channels `c0..c0 + acc.len()` of `total`) into `out` (int8 or
    /// int16: the same formulas; the SIMD paths pack to the output's width at the end).
    #[inline(always)]
    pub fn apply<B: Act>(
        &mut self,
        q: &ChannelQuant<'_>,
        c0: usize,
        total: usize,
        acc: &[i32],
        oq: &OutQuant,
        out: &mut [B],
    ) {
        let n = acc.len();
        self.ensure(q, c0, n, total);
        let k = c0 - self.base;
        let (m, mask) = (&self.m[k..k + n], &self.mask[k..k + n]);
        let (left, right) = (&self.left[k..k + n], &self.right[k..k + n]);
        let rmul = &self.rmul[k..k + n];
        let out = &mut out[..n];
        let (khi, sh) = (&self.khi[k..k + n], &self.sh[k..k + n]);
        #[cfg(reins_arm_dsp)]
        if self.dsp {
            for j in 0..n {
                out[j] = B::put(requant_dsp(acc[j], m[j], khi[j], sh[j] as u32, oq));
            }
            return;
        }
        if self.lean {
            // Whole groups of 8 with AVX2 where the build has it; the rest one at a time.
            let done = lean8(acc, m, left, right, mask, oq, out);
            let done = done
                + lean4(
                    &acc[done..],
                    &m[done..],
                    &left[done..],
                    &rmul[done..],
                    &mask[done..],
                    oq,
                    &mut out[done..],
                );
            for j in done..n {
                out[j] = B::put(if self.dsp {
                    requant_dsp(acc[j], m[j], khi[j], sh[j] as u32, oq)
                } else {
                    let (l, r) = (left[j] as u32, right[j] as u32);
                    requant_lean(acc[j], m[j], l, r, mask[j], oq)
                });
            }
        } else {
            for j in 0..n {
                let s = left[j] - right[j];
                out[j] = B::put(requant(acc[j], m[j], s, oq.out_zp, oq.min, oq.max));
            }
        }
    }
}

/// Not x86_64, or AVX2 (which did the groups already): nothing more done in groups.
#[cfg(any(not(target_arch = "x86_64"), target_feature = "avx2"))]
#[inline(always)]
fn lean4<B: Act>(
    _acc: &[i32],
    _m: &[i32],
    _left: &[i32],
    _rmul: &[i32],
    _mask: &[i32],
    _oq: &OutQuant,
    _out: &mut [B],
) -> usize {
    0
}

/// [`requant_lean`] on 4 channels per step with SSE2 only (the portable x86_64 build); stops
/// at the first group with a left shift (rare: a multiplier above 1) and returns how many
/// were done. SSE2 has neither a signed 32x32->64 multiply nor per-lane shifts, so:
/// - the high multiply uses the unsigned `pmuludq`: for `m >= 0`,
///   `(x * m + 2^30) >> 31 = ((x_u * m + 2^30) >> 31) - 2m * [x < 0]` exactly (the
///   correction is a multiple of 2^31), taken modulo 2^32;
/// - the arithmetic right shift by `r` is `((y ^ s) >>> r) ^ s` (`s` = the sign mask), the
///   logical shift a multiply-high by `2^(32 - r)`, and `r = 0` lanes keep `y`;
/// - `saturating_add(zp)` and the clamp run in i16 after a saturating pack (any value beyond
///   ±32767 clamps to the output's bounds either way; an int16 output takes this path only with
///   zero point 0, where saturating to ±32767 first is the same clamp).
#[cfg(all(target_arch = "x86_64", not(target_feature = "avx2")))]
#[inline(always)]
fn lean4<B: Act>(
    acc: &[i32],
    m: &[i32],
    left: &[i32],
    rmul: &[i32],
    mask: &[i32],
    oq: &OutQuant,
    out: &mut [B],
) -> usize {
    if B::MAX > 127 && oq.out_zp != 0 {
        return 0;
    }
    use core::arch::x86_64::*;
    let n = acc
        .len()
        .min(m.len())
        .min(left.len())
        .min(rmul.len())
        .min(mask.len())
        .min(out.len());
    let mut done = 0;
    // SAFETY: SSE2 is part of the x86_64 baseline. Each group reads 4 i32 at `done` of every
    // parameter slice with `done + 4 <= n`, and `n` is at most every slice's length; int8
    // results are copied out through a local array, int16 ones stored as 4 elements (8
    // bytes) at element `done` of `out`.
    unsafe {
        let ld = |s: &[i32], i: usize| _mm_loadu_si128(s.as_ptr().add(i) as *const __m128i);
        let zero = _mm_setzero_si128();
        let nudge = _mm_set_epi32(0, 1 << 30, 0, 1 << 30);
        let low = _mm_set_epi32(0, -1, 0, -1);
        let (zp, lo, hi) = (
            _mm_set1_epi16(oq.out_zp as i16),
            _mm_set1_epi16(oq.min as i16),
            _mm_set1_epi16(oq.max as i16),
        );
        while done + 4 <= n {
            let l = ld(left, done);
            if _mm_movemask_epi8(_mm_cmpeq_epi32(l, zero)) != 0xFFFF {
                break;
            }
            let (x, mv, f, mk) = (ld(acc, done), ld(m, done), ld(rmul, done), ld(mask, done));
            // y = (x * m + 2^30) >> 31 (see above).
            let even = _mm_srli_epi64(_mm_add_epi64(_mm_mul_epu32(x, mv), nudge), 31);
            let odd = _mm_mul_epu32(_mm_srli_epi64(x, 32), _mm_srli_epi64(mv, 32));
            let odd = _mm_slli_epi64(_mm_srli_epi64(_mm_add_epi64(odd, nudge), 31), 32);
            let yu = _mm_or_si128(_mm_and_si128(even, low), odd);
            let y = _mm_sub_epi32(
                yu,
                _mm_and_si128(_mm_srai_epi32(x, 31), _mm_add_epi32(mv, mv)),
            );
            // q = y >> r (arithmetic), by multiply-high of y ^ s.
            let s = _mm_srai_epi32(y, 31);
            let t = _mm_xor_si128(y, s);
            let qe = _mm_srli_epi64(_mm_mul_epu32(t, f), 32);
            let qo = _mm_mul_epu32(_mm_srli_epi64(t, 32), _mm_srli_epi64(f, 32));
            let sh = _mm_or_si128(qe, _mm_andnot_si128(low, qo));
            let r0 = _mm_cmpeq_epi32(mk, zero);
            let sh = _mm_or_si128(_mm_and_si128(r0, t), _mm_andnot_si128(r0, sh));
            let q = _mm_xor_si128(sh, s);
            // Rounding: + (remainder > (mask >> 1) + (y < 0)).
            let thr = _mm_sub_epi32(_mm_srai_epi32(mk, 1), s);
            let q = _mm_sub_epi32(q, _mm_cmpgt_epi32(_mm_and_si128(y, mk), thr));
            // + zp, clamp, to int8.
            let q16 = _mm_packs_epi32(q, q);
            let q16 = _mm_min_epi16(_mm_max_epi16(_mm_adds_epi16(q16, zp), lo), hi);
            if B::MAX > 127 {
                // Four i16 lanes: the low 8 bytes (`done + 4 <= n <= out.len()`).
                _mm_storel_epi64(out.as_mut_ptr().add(done) as *mut __m128i, q16);
            } else {
                let b = _mm_cvtsi128_si32(_mm_packs_epi16(q16, q16)).to_le_bytes();
                for (o, v) in out[done..done + 4].iter_mut().zip(b) {
                    *o = B::put(v as i8 as i32);
                }
            }
            done += 4;
        }
    }
    done
}

/// Without AVX2: nothing done in groups of 8.
#[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
#[inline(always)]
fn lean8<B: Act>(
    _acc: &[i32],
    _m: &[i32],
    _left: &[i32],
    _right: &[i32],
    _mask: &[i32],
    _oq: &OutQuant,
    _out: &mut [B],
) -> usize {
    0
}

/// [`requant_lean`] on 8 channels per step with AVX2; returns how many were done (a
/// multiple of 8). Every lane computes exactly the scalar formula:
/// - `saturating_mul(1 << left)`: `x << left`, and where shifting back does not give `x`
///   the product overflowed and takes `MIN`/`MAX` by the sign of `x`;
/// - the high multiply: `vpmuldq` on even and odd lanes (64-bit products), `+ 2^30`,
///   `>> 31`; the low 32 bits are the same for a logical or an arithmetic shift;
/// - the rounding shift: `vpsravd`, remainder against `(mask >> 1) + (y < 0)`;
/// - `saturating_add(zp)` then the clamp: clamping to ±2^24 first is the same, since any
///   value beyond that clamps to the output's bounds (int8 or int16) either way.
#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
#[inline(always)]
fn lean8<B: Act>(
    acc: &[i32],
    m: &[i32],
    left: &[i32],
    right: &[i32],
    mask: &[i32],
    oq: &OutQuant,
    out: &mut [B],
) -> usize {
    use core::arch::x86_64::*;
    let n = acc
        .len()
        .min(m.len())
        .min(left.len())
        .min(right.len())
        .min(mask.len())
        .min(out.len());
    let groups = n / 8;
    // SAFETY: AVX2 is enabled for this build (cfg above). Group g reads 8 i32 at `8 * g` of
    // each parameter slice and writes 8 elements (8 or 16 bytes) at element `8 * g` of `out`;
    // `8 * g + 8 <= n`, and `n` is at most every slice's length.
    unsafe {
        let ld = |s: &[i32], g: usize| _mm256_loadu_si256(s.as_ptr().add(8 * g) as *const __m256i);
        let nudge = _mm256_set1_epi64x(1 << 30);
        let max = _mm256_set1_epi32(i32::MAX);
        let big = _mm256_set1_epi32(1 << 24);
        let (zp, lo, hi) = (
            _mm256_set1_epi32(oq.out_zp),
            _mm256_set1_epi32(oq.min),
            _mm256_set1_epi32(oq.max),
        );
        for g in 0..groups {
            let x = ld(acc, g);
            let (mv, l, r, mk) = (ld(m, g), ld(left, g), ld(right, g), ld(mask, g));
            let sh = _mm256_sllv_epi32(x, l);
            let ok = _mm256_cmpeq_epi32(_mm256_srav_epi32(sh, l), x);
            let sat = _mm256_xor_si256(_mm256_srai_epi32(x, 31), max);
            let x1 = _mm256_blendv_epi8(sat, sh, ok);
            let even = _mm256_mul_epi32(x1, mv);
            let odd = _mm256_mul_epi32(_mm256_srli_epi64(x1, 32), _mm256_srli_epi64(mv, 32));
            let even = _mm256_srli_epi64(_mm256_add_epi64(even, nudge), 31);
            let odd = _mm256_slli_epi64(_mm256_srli_epi64(_mm256_add_epi64(odd, nudge), 31), 32);
            let y = _mm256_blend_epi32(even, odd, 0b1010_1010);
            let q = _mm256_srav_epi32(y, r);
            let rem = _mm256_and_si256(y, mk);
            let thr = _mm256_sub_epi32(_mm256_srai_epi32(mk, 1), _mm256_srai_epi32(y, 31));
            let q = _mm256_sub_epi32(q, _mm256_cmpgt_epi32(rem, thr));
            let q = _mm256_min_epi32(
                _mm256_max_epi32(q, _mm256_sub_epi32(_mm256_setzero_si256(), big)),
                big,
            );
            let q = _mm256_min_epi32(_mm256_max_epi32(_mm256_add_epi32(q, zp), lo), hi);
            let p16 = _mm_packs_epi32(_mm256_castsi256_si128(q), _mm256_extracti128_si256(q, 1));
            if B::MAX > 127 {
                // Clamped within int16 already: the pack is exact; 16 bytes of i16 lanes.
                _mm_storeu_si128(out.as_mut_ptr().add(8 * g) as *mut __m128i, p16);
            } else {
                let p8 = _mm_packs_epi16(p16, p16);
                _mm_storel_epi64(out.as_mut_ptr().add(8 * g) as *mut __m128i, p8);
            }
        }
    }
    groups * 8
}
