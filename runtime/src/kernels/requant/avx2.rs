//! AVX2 requantization of 8 channels per step (the `Avx2` path's groups), inlined into the
//! kernels' `#[target_feature(enable = "avx2")]` entries and called only through the `Avx2`
//! marker, which exists only where the CPU has AVX2. Each lane must equal [`super::requant_lean`], the
//! scalar formula of `crate::quant::requant`.

use crate::kernels::{Act, OutQuant};
use core::arch::x86_64::*;

/// [`super::requant_lean`] on 8 channels per step with AVX2; returns how many were done (a
/// multiple of 8). Every lane computes exactly the scalar formula:
/// - `saturating_mul(1 << left)`: `x << left`, and where shifting back does not give `x`
///   the product overflowed and takes `MIN`/`MAX` by the sign of `x`;
/// - the high multiply: `vpmuldq` on even and odd lanes (64-bit products), `+ 2^30`,
///   `>> 31`; the low 32 bits are the same for a logical or an arithmetic shift;
/// - the rounding shift: `vpsravd`, remainder against `(mask >> 1) + (y < 0)`;
/// - `saturating_add(zp)` then the clamp: clamping to ±2^24 first is the same, since any
///   value beyond that clamps to the output's bounds (int8 or int16) either way; with a zero
///   point of 0 the add is the identity and both are skipped;
/// - a group whose left shifts are all 0 skips the saturating shift (the identity there).
///
/// # Safety
/// The CPU must have AVX2. Call it from an AVX2 entry (else each intrinsic is a call; see
/// `dot/avx2.rs`).
#[inline(always)]
pub(crate) unsafe fn lean8<B: Act>(
    acc: &[i32],
    m: &[i32],
    left: &[i32],
    right: &[i32],
    mask: &[i32],
    oq: &OutQuant,
    out: &mut [B],
) -> usize {
    let n = acc
        .len()
        .min(m.len())
        .min(left.len())
        .min(right.len())
        .min(mask.len())
        .min(out.len());
    let groups = n / 8;
    // SAFETY: the CPU has AVX2, by this function's contract. Group g reads 8 i32 at `8 * g` of
    // each parameter slice and writes 8 elements (8 or 16 bytes) at element `8 * g` of `out`;
    // `8 * g + 8 <= n`, and `n` is at most every slice's length.
    unsafe {
        // A function, not a closure: a closure has no target features of its own (see
        // `dot/avx2.rs`).
        #[inline(always)]
        unsafe fn ld(s: &[i32], g: usize) -> __m256i {
            // SAFETY: the caller's reads are in range (see the block's SAFETY); AVX2 by
            // `lean8`'s contract.
            unsafe { _mm256_loadu_si256(s.as_ptr().add(8 * g) as *const __m256i) }
        }
        let big = _mm256_set1_epi32(1 << 24);
        let zp0 = oq.out_zp == 0;
        let (zp, lo, hi) = (
            _mm256_set1_epi32(oq.out_zp),
            _mm256_set1_epi32(oq.min),
            _mm256_set1_epi32(oq.max),
        );
        for g in 0..groups {
            let x = ld(acc, g);
            let (mv, l, r, mk) = (ld(m, g), ld(left, g), ld(right, g), ld(mask, g));
            let q = mbqm8(x, mv, l, r, mk);
            // With a zero point of 0 (every int16 tensor) saturating_add(zp) is the identity.
            let q = if zp0 {
                q
            } else {
                let q = _mm256_min_epi32(
                    _mm256_max_epi32(q, _mm256_sub_epi32(_mm256_setzero_si256(), big)),
                    big,
                );
                _mm256_add_epi32(q, zp)
            };
            let q = _mm256_min_epi32(_mm256_max_epi32(q, lo), hi);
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

/// `quant::mbqm(x, m, s)` per lane for `m >= 0` (no `SRDHM` saturating case), with the
/// shift as `left = clamp(s, 0, 30)`, `right = clamp(-s, 0, 31)` and `mask = 2^right - 1`
/// per lane: the saturating left shift (skipped where every lane's is 0, the identity), the
/// high multiply, the rounding right shift. [`lean8`]'s core, and the int16 ADD's
/// (`fast/add_x86.rs`, with the parameters broadcast).
///
/// # Safety
/// The CPU must have AVX2. Call it from an AVX2 entry (see `dot/avx2.rs`).
#[inline(always)]
pub(crate) unsafe fn mbqm8(
    x: __m256i,
    m: __m256i,
    left: __m256i,
    right: __m256i,
    mask: __m256i,
) -> __m256i {
    // SAFETY: AVX2 by the contract; register-only.
    unsafe {
        let x = if _mm256_testz_si256(left, left) == 1 {
            x
        } else {
            let sh = _mm256_sllv_epi32(x, left);
            let ok = _mm256_cmpeq_epi32(_mm256_srav_epi32(sh, left), x);
            let max = _mm256_set1_epi32(i32::MAX);
            let sat = _mm256_xor_si256(_mm256_srai_epi32(x, 31), max);
            _mm256_blendv_epi8(sat, sh, ok)
        };
        let nudge = _mm256_set1_epi64x(1 << 30);
        let even = _mm256_mul_epi32(x, m);
        let odd = _mm256_mul_epi32(_mm256_srli_epi64(x, 32), _mm256_srli_epi64(m, 32));
        let even = _mm256_srli_epi64(_mm256_add_epi64(even, nudge), 31);
        let odd = _mm256_slli_epi64(_mm256_srli_epi64(_mm256_add_epi64(odd, nudge), 31), 32);
        let y = _mm256_blend_epi32(even, odd, 0b1010_1010);
        let q = _mm256_srav_epi32(y, right);
        let rem = _mm256_and_si256(y, mask);
        let thr = _mm256_sub_epi32(_mm256_srai_epi32(mask, 1), _mm256_srai_epi32(y, 31));
        _mm256_sub_epi32(q, _mm256_cmpgt_epi32(rem, thr))
    }
}
