//! x86_64 table lookups.
//!
//! The int16 lookup with interpolation: on AVX2, 16 elements a step ([`lut16`]): one
//! `vpgatherdd` per 8 reads the two neighbouring samples `t[k]` and `t[k + 1]` as one
//! little-endian dword (at byte `2k`; `k <= 511`, so the last read ends at byte 1026 = the
//! table's size), then the reference's formula lane for lane (its interpolation as one
//! `vpmaddwd` of the pair). With AVX-512 VBMI, 64 elements a step without a gather
//! ([`lut16_vbmi`]): the gathers were two thirds of the AVX2 kernel's time. The table is
//! split once per call into four byte planes of 512 (the low and high bytes of `t[k]` and of
//! `t[k + 1]`), each in eight registers' worth; an element's plane byte is then four
//! `vpermi2b` (128 entries each, by `k`'s low seven bits) and a choice among them by `k`'s
//! two top bits, 64 elements at a time, and the four planes are interleaved back into the
//! pairs the AVX2 kernel gathers.
//!
//! Both must equal [`crate::kernels::reference::lut16`] bit for bit; the elements past the
//! last whole step go through it. The int8 lookup with AVX-512 VBMI's byte permutes
//! ([`lut8_vbmi`]).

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

/// The byte indices `0, 2, .., 126` (`EVEN`) and `1, 3, .., 127` for `vpermi2b`: the low and
/// the high bytes of 64 little-endian i16 held in two registers.
const fn bytes_of_words(high: u8) -> [u8; 64] {
    let mut b = [0u8; 64];
    let mut i = 0;
    while i < 64 {
        b[i] = 2 * i as u8 + high;
        i += 1;
    }
    b
}
const EVEN: [u8; 64] = bytes_of_words(0);
const ODD: [u8; 64] = bytes_of_words(1);

/// `vpshufb` patterns zero-extending bytes `4 j..4 j + 4` of each 128-bit lane into its four
/// dwords (`0x80`: a zero byte).
const fn widen(j: usize) -> [u8; 64] {
    let mut b = [0x80u8; 64];
    let mut i = 0;
    while i < 64 {
        if i % 4 == 0 {
            b[i] = (4 * j + (i % 16) / 4) as u8;
        }
        i += 1;
    }
    b
}
const WIDEN: [[u8; 64]; 4] = [widen(0), widen(1), widen(2), widen(3)];

/// One plane's byte for 64 elements: its eight registers (`p`) as four tables of 128, by
/// the index's low seven bits, chosen among by `m7` and `m8` (the index's bits 7 and 8).
///
/// # Safety
/// AVX-512F/BW/VBMI; `p` holds eight registers.
#[inline(always)]
unsafe fn look(p: &[__m512i], idx: __m512i, m7: __mmask64, m8: __mmask64) -> __m512i {
    // SAFETY: AVX-512F/BW/VBMI by the contract.
    unsafe {
        let s0 = _mm512_permutex2var_epi8(p[0], idx, p[1]);
        let s1 = _mm512_permutex2var_epi8(p[2], idx, p[3]);
        let s2 = _mm512_permutex2var_epi8(p[4], idx, p[5]);
        let s3 = _mm512_permutex2var_epi8(p[6], idx, p[7]);
        let lo = _mm512_mask_blend_epi8(m7, s0, s1);
        let hi = _mm512_mask_blend_epi8(m7, s2, s3);
        _mm512_mask_blend_epi8(m8, lo, hi)
    }
}

/// The reference's interpolation of 16 pairs `g = (t[k], t[k + 1])` by their `f` (dwords):
/// `(t[k] (128 - f) + t[k + 1] f + 64) >> 7`, the weights `(128 - f, f) = 128 + 65535 f`
/// against the pair in one `vpmaddwd`, as in the AVX2 kernel.
///
/// # Safety
/// AVX-512F/BW.
#[inline(always)]
unsafe fn interpolate(g: __m512i, f: __m512i, c128: __m512i, r64: __m512i) -> __m512i {
    // SAFETY: AVX-512F/BW by the contract.
    unsafe {
        let c = _mm512_add_epi32(_mm512_sub_epi32(_mm512_slli_epi32(f, 16), f), c128);
        _mm512_srai_epi32(_mm512_add_epi32(_mm512_madd_epi16(g, c), r64), 7)
    }
}

/// [`reference::lut16`] with AVX-512 VBMI, 64 elements a step (see the module doc).
///
/// # Safety
/// The CPU must have AVX-512F/BW and AVX-512 VBMI. Call it from such an entry.
#[inline(always)]
pub(super) unsafe fn lut16_vbmi(table: &[u8], x: &[i16], out: &mut [i16]) {
    assert!(table.len() >= model_format::LUT16_BYTES);
    let n = x.len().min(out.len());
    let wide = n - n % 64;
    if wide == 0 {
        return reference::lut16(table, x, out);
    }
    // SAFETY: AVX-512F/BW/VBMI by the contract. The plane loads read bytes `128 j + d ..
    // 128 j + d + 128` of `table`, `j <= 7`, `d <= 2`: at most byte 1026 = its asserted
    // size. Step i reads 64 i16 of `x` and writes 64 of `out` at `i`, `i + 64 <= wide <= n`.
    unsafe {
        let (even, odd) = (
            _mm512_loadu_si512(EVEN.as_ptr() as *const _),
            _mm512_loadu_si512(ODD.as_ptr() as *const _),
        );
        // Plane `p`, registers `8 p .. 8 p + 8`: samples `64 r .. 64 r + 64` of the low (p
        // even) or high (p odd) bytes of `t[k]` (p < 2) or `t[k + 1]`.
        let mut planes = [_mm512_setzero_si512(); 32];
        for j in 0..8 {
            for (p, d) in [(0, 0), (2, 2)] {
                let a = _mm512_loadu_si512(table.as_ptr().add(128 * j + d) as *const _);
                let b = _mm512_loadu_si512(table.as_ptr().add(128 * j + d + 64) as *const _);
                planes[8 * p + j] = _mm512_permutex2var_epi8(a, even, b);
                planes[8 * p + 8 + j] = _mm512_permutex2var_epi8(a, odd, b);
            }
        }
        let mut widen = [_mm512_setzero_si512(); 4];
        for (w, p) in widen.iter_mut().zip(&WIDEN) {
            *w = _mm512_loadu_si512(p.as_ptr() as *const _);
        }
        let (one, sign, top6) = (
            _mm512_set1_epi8(1),
            _mm512_set1_epi8(-128),
            _mm512_set1_epi8(0x40),
        );
        let (low7, c128, r64) = (
            _mm512_set1_epi8(127),
            _mm512_set1_epi32(128),
            _mm512_set1_epi32(64),
        );
        // The combining order of the two qword permutes at the end (see below).
        let q0 = _mm512_setr_epi64(0, 1, 8, 9, 2, 3, 10, 11);
        let q1 = _mm512_setr_epi64(4, 5, 12, 13, 6, 7, 14, 15);
        let mut i = 0;
        while i < wide {
            let xa = _mm512_loadu_si512(x.as_ptr().add(i) as *const _);
            let xb = _mm512_loadu_si512(x.as_ptr().add(i + 32) as *const _);
            // Byte e of each: element e's low byte, and the high byte of `u = x + 32768`.
            let lb = _mm512_permutex2var_epi8(xa, even, xb);
            let hb = _mm512_xor_si512(_mm512_permutex2var_epi8(xa, odd, xb), sign);
            // k = u >> 7: its low seven bits (u's bits 7..13) as the permutes' index (their
            // bit 7 is ignored), its bits 7 and 8 (u's 14 and 15) pick among the four.
            let hb2 = _mm512_add_epi8(hb, hb);
            let idx = _mm512_mask_add_epi8(hb2, _mm512_movepi8_mask(lb), hb2, one);
            let (m7, m8) = (_mm512_test_epi8_mask(hb, top6), _mm512_movepi8_mask(hb));
            let ll = look(&planes[0..8], idx, m7, m8);
            let lh = look(&planes[8..16], idx, m7, m8);
            let hl = look(&planes[16..24], idx, m7, m8);
            let hh = look(&planes[24..32], idx, m7, m8);
            // The pairs (t[k], t[k + 1]) as dwords; in lane L, `g[j]` holds elements `16 L + 4
            // j ..`, as the unpacks leave them.
            let (lo_a, lo_b) = (_mm512_unpacklo_epi8(ll, lh), _mm512_unpackhi_epi8(ll, lh));
            let (hi_a, hi_b) = (_mm512_unpacklo_epi8(hl, hh), _mm512_unpackhi_epi8(hl, hh));
            let g = [
                _mm512_unpacklo_epi16(lo_a, hi_a),
                _mm512_unpackhi_epi16(lo_a, hi_a),
                _mm512_unpacklo_epi16(lo_b, hi_b),
                _mm512_unpackhi_epi16(lo_b, hi_b),
            ];
            // f = u & 127, widened to dwords in the same order.
            let f = _mm512_and_si512(lb, low7);
            let mut y = [_mm512_setzero_si512(); 4];
            for j in 0..4 {
                y[j] = interpolate(g[j], _mm512_shuffle_epi8(f, widen[j]), c128, r64);
            }
            // Saturating packs (the reference's clamp): lane L of `a` is elements `16 L ..
            // 16 L + 8`, of `b` the next eight; the qword permutes put them in order.
            let a = _mm512_packs_epi32(y[0], y[1]);
            let b = _mm512_packs_epi32(y[2], y[3]);
            let o = out.as_mut_ptr().add(i);
            _mm512_storeu_si512(o as *mut _, _mm512_permutex2var_epi64(a, q0, b));
            _mm512_storeu_si512(o.add(32) as *mut _, _mm512_permutex2var_epi64(a, q1, b));
            i += 64;
        }
    }
    reference::lut16(table, &x[wide..n], &mut out[wide..n]);
}
