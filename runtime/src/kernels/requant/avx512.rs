//! AVX-512 requantization of 16 channels per step (the `Avx512` path's groups): the formula
//! of [`super::requant_lean`], lane for lane, as `avx2.rs` computes it on 8, with two
//! shortcuts that give the same bits:
//! - a group whose left shifts are all 0 skips the saturating left shift (it is the identity
//!   there); the exporter's files have none (every multiplier below 1);
//! - with an output zero point of 0 (every int16 tensor) the `saturating_add(zp)` is the
//!   identity, so the clamp to ±2^24 that makes the plain add exact elsewhere is skipped.
//!
//! The store narrows with `vpmovsdw`/`vpmovsdb` (saturating), exact on values already clamped
//! to the output's range. Inlined into the `#[target_feature]` entries of `fast/avx512.rs` and
//! called only through an `Avx512` marker (which exists only where the CPU has AVX-512F/BW).

use crate::kernels::{Act, OutQuant};
use core::arch::x86_64::*;

/// [`super::requant_lean`] on 16 channels per step; returns how many were done (a multiple
/// of 16).
///
/// # Safety
/// The CPU must have AVX-512F and AVX-512BW. Call it from such an entry (see `dot/avx2.rs`).
#[inline(always)]
pub(crate) unsafe fn lean16<B: Act>(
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
    let groups = n / 16;
    // SAFETY: AVX-512F/BW by the contract. Group g reads 16 i32 at `16 g` of each parameter
    // slice and writes 16 elements at element `16 g` of `out`; `16 g + 16 <= n`, at most every
    // slice's length.
    unsafe {
        #[inline(always)]
        unsafe fn ld(s: &[i32], g: usize) -> __m512i {
            // SAFETY: in range as the caller's block states; AVX-512F by `lean16`'s contract.
            unsafe { _mm512_loadu_si512(s.as_ptr().add(16 * g) as *const _) }
        }
        let nudge = _mm512_set1_epi64(1 << 30);
        let max = _mm512_set1_epi32(i32::MAX);
        let big = _mm512_set1_epi32(1 << 24);
        let one = _mm512_set1_epi32(1);
        let zp0 = oq.out_zp == 0;
        let (zp, lo, hi) = (
            _mm512_set1_epi32(oq.out_zp),
            _mm512_set1_epi32(oq.min),
            _mm512_set1_epi32(oq.max),
        );
        for g in 0..groups {
            let x = ld(acc, g);
            let (mv, l, r, mk) = (ld(m, g), ld(left, g), ld(right, g), ld(mask, g));
            let x1 = if _mm512_test_epi32_mask(l, l) == 0 {
                x
            } else {
                // saturating_mul(1 << left): where shifting back loses bits, MIN/MAX by sign.
                let sh = _mm512_sllv_epi32(x, l);
                let ok = _mm512_cmpeq_epi32_mask(_mm512_srav_epi32(sh, l), x);
                let sat = _mm512_xor_si512(_mm512_srai_epi32(x, 31), max);
                _mm512_mask_blend_epi32(ok, sat, sh)
            };
            // SRDHM: (x * m + 2^30) >> 31, even lanes in place, odd lanes shifted to the high
            // dword by `<< 1` (bits 31..62 of the 64-bit sum either way).
            let even = _mm512_mul_epi32(x1, mv);
            let odd = _mm512_mul_epi32(_mm512_srli_epi64(x1, 32), _mm512_srli_epi64(mv, 32));
            let even = _mm512_srli_epi64(_mm512_add_epi64(even, nudge), 31);
            let odd = _mm512_slli_epi64(_mm512_add_epi64(odd, nudge), 1);
            let y = _mm512_mask_blend_epi32(0xAAAA, even, odd);
            // Rounding divide by 2^right.
            let q = _mm512_srav_epi32(y, r);
            let rem = _mm512_and_si512(y, mk);
            let thr = _mm512_sub_epi32(_mm512_srai_epi32(mk, 1), _mm512_srai_epi32(y, 31));
            let q = _mm512_mask_add_epi32(q, _mm512_cmpgt_epi32_mask(rem, thr), q, one);
            let q = if zp0 {
                q
            } else {
                let q = _mm512_min_epi32(
                    _mm512_max_epi32(q, _mm512_sub_epi32(_mm512_setzero_si512(), big)),
                    big,
                );
                _mm512_add_epi32(q, zp)
            };
            let q = _mm512_min_epi32(_mm512_max_epi32(q, lo), hi);
            let dst = out.as_mut_ptr().add(16 * g);
            if B::MAX > 127 {
                _mm256_storeu_si256(dst as *mut __m256i, _mm512_cvtsepi32_epi16(q));
            } else {
                _mm_storeu_si128(dst as *mut __m128i, _mm512_cvtsepi32_epi8(q));
            }
        }
    }
    groups * 16
}
