//! x86_64 int16 table lookup with interpolation on AVX2, 16 elements a step: one `vpgatherdd`
//! per 8 reads the two neighbouring samples `t[k]` and `t[k + 1]` as one little-endian dword
//! (at byte `2k`; `k <= 511`, so the last read ends at byte 1026 = the table's size), then
//! the reference's formula lane for lane (its interpolation as one `vpmaddwd` of the pair). Must equal
//! [`crate::kernels::reference::lut16`] bit for bit; the elements past the last whole step
//! go through it. The int8 lookup with AVX-512 VBMI's byte permutes ([`lut8_vbmi`]).

use crate::kernels::reference;
use core::arch::x86_64::*;

/// [`reference::lut16`] with AVX2.
///
/// # Safety
/// The CPU must have AVX2. Call it from an AVX2 entry (see `dot/avx2.rs`).
#[inline(always)]
pub(super) unsafe fn lut16(table: &[u8], x: &[i16], out: &mut [i16]) {
    assert!(table.len() >= model_format::LUT16_BYTES);
    let n = x.len().min(out.len());
    let wide = n - n % 16;
    // SAFETY: AVX2 by the contract. Step i reads 16 i16 of `x` and writes 16 of `out` at `i`,
    // `i + 16 <= wide <= n`; each gathered dword lies at byte `2k` of `table`, `k = (x +
    // 32768) >> 7 <= 511`, so it ends at byte `2k + 4 <= 1026 <= table.len()` (asserted).
    unsafe {
        let base = table.as_ptr() as *const i32;
        let off = _mm256_set1_epi32(32768);
        let (m127, r64) = (_mm256_set1_epi32(127), _mm256_set1_epi32(64));
        let c128 = _mm256_set1_epi32(128);
        #[inline(always)]
        unsafe fn eight(
            base: *const i32,
            v: __m128i,
            off: __m256i,
            m127: __m256i,
            r64: __m256i,
            c128: __m256i,
        ) -> __m256i {
            // SAFETY: AVX2 and the gather's reads in range, as `lut16` states.
            unsafe {
                let u = _mm256_add_epi32(_mm256_cvtepi16_epi32(v), off);
                let (k, f) = (_mm256_srli_epi32(u, 7), _mm256_and_si256(u, m127));
                let g = _mm256_i32gather_epi32::<2>(base, k);
                // `lo + ((hi - lo) f + 64) >> 7 = (lo (128 - f) + hi f + 64) >> 7` (128 lo
                // is a whole multiple of 128), and the gathered dword is the pair `(lo, hi)`:
                // one `vpmaddwd` against `(128 - f, f)` (both in 1..=128) instead of the
                // unpacking and a two-uop `vpmulld`.
                let c = _mm256_add_epi32(_mm256_slli_epi32(f, 16), _mm256_sub_epi32(c128, f));
                _mm256_srai_epi32(_mm256_add_epi32(_mm256_madd_epi16(g, c), r64), 7)
            }
        }
        let mut i = 0;
        while i < wide {
            let v = _mm256_loadu_si256(x.as_ptr().add(i) as *const __m256i);
            let a = eight(base, _mm256_castsi256_si128(v), off, m127, r64, c128);
            let b = eight(base, _mm256_extracti128_si256(v, 1), off, m127, r64, c128);
            // Saturating pack = the reference's clamp to int16; it packs per 128-bit lane.
            let p = _mm256_permute4x64_epi64(_mm256_packs_epi32(a, b), 0b11_01_10_00);
            _mm256_storeu_si256(out.as_mut_ptr().add(i) as *mut __m256i, p);
            i += 16;
        }
    }
    reference::lut16(table, &x[wide..n], &mut out[wide..n]);
}

/// [`crate::kernels::reference::lut`] with AVX-512 VBMI, 64 codes a step: the 256-byte
/// table in four registers, each code's byte with its top bit flipped (`x + 128`) the index;
/// one `vpermi2b` looks up the lower half of the table and one the upper (by the index's low
/// seven bits), and the index's top bit picks between them. The codes past the last whole
/// step go through the reference.
///
/// # Safety
/// The CPU must have AVX-512F/BW and AVX-512 VBMI. Call it from such an entry.
#[inline(always)]
pub(super) unsafe fn lut8_vbmi(table: &[u8; 256], x: &[i8], out: &mut [i8]) {
    let n = x.len().min(out.len());
    let wide = n - n % 64;
    // SAFETY: AVX-512F/BW/VBMI by the contract. The table loads read its 256 bytes; step i
    // reads 64 bytes of `x` and writes 64 of `out` at `i`, `i + 64 <= wide <= n`.
    unsafe {
        let t = |k: usize| _mm512_loadu_si512(table.as_ptr().add(64 * k) as *const _);
        let (t0, t1, t2, t3) = (t(0), t(1), t(2), t(3));
        let flip = _mm512_set1_epi8(-128);
        let mut i = 0;
        while i < wide {
            let v = _mm512_loadu_si512(x.as_ptr().add(i) as *const _);
            let idx = _mm512_xor_si512(v, flip);
            let lo = _mm512_permutex2var_epi8(t0, idx, t1);
            let hi = _mm512_permutex2var_epi8(t2, idx, t3);
            let r = _mm512_mask_blend_epi8(_mm512_movepi8_mask(idx), lo, hi);
            _mm512_storeu_si512(out.as_mut_ptr().add(i) as *mut _, r);
            i += 64;
        }
    }
    crate::kernels::reference::lut(table, &x[wide..n], &mut out[wide..n]);
}
