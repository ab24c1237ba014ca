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
        let nudge = _mm256_set1_epi64x(1 << 30);
        let max = _mm256_set1_epi32(i32::MAX);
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
            // No left shift in the group (the exporter's files have none): the identity.
            let x1 = if _mm256_testz_si256(l, l) == 1 {
                x
            } else {
                let sh = _mm256_sllv_epi32(x, l);
                let ok = _mm256_cmpeq_epi32(_mm256_srav_epi32(sh, l), x);
                let sat = _mm256_xor_si256(_mm256_srai_epi32(x, 31), max);
                _mm256_blendv_epi8(sat, sh, ok)
            };
            let even = _mm256_mul_epi32(x1, mv);
            let odd = _mm256_mul_epi32(_mm256_srli_epi64(x1, 32), _mm256_srli_epi64(mv, 32));
            let even = _mm256_srli_epi64(_mm256_add_epi64(even, nudge), 31);
            let odd = _mm256_slli_epi64(_mm256_srli_epi64(_mm256_add_epi64(odd, nudge), 31), 32);
            let y = _mm256_blend_epi32(even, odd, 0b1010_1010);
            let q = _mm256_srav_epi32(y, r);
            let rem = _mm256_and_si256(y, mk);
            let thr = _mm256_sub_epi32(_mm256_srai_epi32(mk, 1), _mm256_srai_epi32(y, 31));
            let q = _mm256_sub_epi32(q, _mm256_cmpgt_epi32(rem, thr));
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
