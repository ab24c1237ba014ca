//! SSE2 requantization of 4 channels per step (the `Sse2` path's groups); each lane must
//! equal [`super::requant_lean`], the scalar formula of `crate::quant::requant`.

use crate::kernels::{Act, OutQuant};
use core::arch::x86_64::*;

/// [`super::requant_lean`] on 4 channels per step with SSE2 (every x86_64 CPU); stops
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
#[inline(always)]
pub(crate) fn lean4<B: Act>(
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
