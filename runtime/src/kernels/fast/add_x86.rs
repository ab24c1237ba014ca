//! x86_64 ADD: TFLite's formula of [`crate::kernels::reference::add`] lane for lane
//! (both inputs rescaled by `MBQM`, summed, requantized). On AVX2, 8 elements a step with
//! `requant/avx2.rs`'s `mbqm8` on broadcast parameters, for files whose three multipliers are
//! non-negative (every validated one), where `SRDHM`'s one saturating case (`MIN * MIN`)
//! cannot occur (int16); on AVX-512, int8 and int16 16 a step with `requant/avx512.rs`'s one multiply-add and shift
//! per rescaling, for files whose shifts are also right ones (the exporter's). Any other,
//! and the elements past the last whole step, run the reference. Must equal it bit for bit.

use crate::kernels::requant::avx2::mbqm8;
use crate::kernels::requant::avx512::Rescale16;
use crate::kernels::{reference, Act, AddParams};
use core::arch::x86_64::*;

/// [`reference::add`] on int16 with AVX2.
///
/// # Safety
/// The CPU must have AVX2. Call it from an AVX2 entry (see `dot/avx2.rs`).
#[inline(always)]
pub(super) unsafe fn add16(p: &AddParams, a: &[i16], b: &[i16], out: &mut [i16]) {
    let n = out.len().min(a.len()).min(b.len());
    let lean = p.a_multiplier >= 0 && p.b_multiplier >= 0 && p.out_multiplier >= 0;
    let wide = if lean { n - n % 8 } else { 0 };
    // SAFETY: AVX2 by the contract. Step i reads 8 i16 of `a` and `b` and writes 8 of `out` at
    // `i`, `i + 8 <= wide <= n`, at most every slice's length.
    unsafe {
        let ls = _mm_cvtsi32_si128(p.left_shift.min(30) as i32);
        let (za, zb) = (_mm256_set1_epi32(p.a_zp), _mm256_set1_epi32(p.b_zp));
        let (ra, rb, ro) = (
            Rescale::new(p.a_multiplier, p.a_shift),
            Rescale::new(p.b_multiplier, p.b_shift),
            Rescale::new(p.out_multiplier, p.out_shift),
        );
        let big = _mm256_set1_epi32(1 << 24);
        let (zo, lo, hi) = (
            _mm256_set1_epi32(p.out_zp),
            _mm256_set1_epi32(p.min),
            _mm256_set1_epi32(p.max),
        );
        let mut i = 0;
        while i < wide {
            let av = _mm256_cvtepi16_epi32(_mm_loadu_si128(a.as_ptr().add(i) as *const __m128i));
            let bv = _mm256_cvtepi16_epi32(_mm_loadu_si128(b.as_ptr().add(i) as *const __m128i));
            let a1 = ra.apply(_mm256_sll_epi32(_mm256_sub_epi32(av, za), ls));
            let b1 = rb.apply(_mm256_sll_epi32(_mm256_sub_epi32(bv, zb), ls));
            let q = ro.apply(_mm256_add_epi32(a1, b1));
            // saturating_add(zp) then the clamp: clamping to ±2^24 first is the same, since
            // any value beyond that clamps to int16's bounds either way.
            let q = _mm256_min_epi32(
                _mm256_max_epi32(q, _mm256_sub_epi32(_mm256_setzero_si256(), big)),
                big,
            );
            let q = _mm256_min_epi32(_mm256_max_epi32(_mm256_add_epi32(q, zo), lo), hi);
            let packed = _mm_packs_epi32(_mm256_castsi256_si128(q), _mm256_extracti128_si256(q, 1));
            _mm_storeu_si128(out.as_mut_ptr().add(i) as *mut __m128i, packed);
            i += 8;
        }
    }
    reference::add(p, &a[wide..n], &b[wide..n], &mut out[wide..n]);
}

/// [`reference::add`] on int8 or int16 with AVX-512, or `false` (nothing written) where a
/// multiplier is negative or a shift a left one. (For int8 this replaces AVX2's per-call
/// tables, whose 512 scalar rescalings cost more than a paper layer's whole ADD.)
///
/// # Safety
/// The CPU must have AVX-512F/BW and AVX2. Call it from such an entry.
#[inline(always)]
pub(super) unsafe fn add_avx512<A: Act>(p: &AddParams, a: &[A], b: &[A], out: &mut [A]) -> bool {
    // SAFETY: AVX-512F by the contract (register-only constructors).
    let (Some(ra), Some(rb), Some(ro)) = (unsafe {
        (
            Rescale16::new(p.a_multiplier, p.a_shift),
            Rescale16::new(p.b_multiplier, p.b_shift),
            Rescale16::new(p.out_multiplier, p.out_shift),
        )
    }) else {
        return false;
    };
    let n = out.len().min(a.len()).min(b.len());
    let wide = n - n % 16;
    let int16 = A::MAX > 127;
    // SAFETY: AVX-512F/BW by the contract. Step i reads 16 elements of `a` and `b` and writes
    // 16 of `out` at `i`, `i + 16 <= wide <= n`, at most every slice's length.
    unsafe {
        let ls = _mm_cvtsi32_si128(p.left_shift.min(30) as i32);
        let (za, zb) = (_mm512_set1_epi32(p.a_zp), _mm512_set1_epi32(p.b_zp));
        let big = _mm512_set1_epi32(1 << 24);
        let (zo, lo, hi) = (
            _mm512_set1_epi32(p.out_zp),
            _mm512_set1_epi32(p.min),
            _mm512_set1_epi32(p.max),
        );
        let mut i = 0;
        while i < wide {
            let ld = |s: &[A]| match int16 {
                true => {
                    _mm512_cvtepi16_epi32(_mm256_loadu_si256(s.as_ptr().add(i) as *const __m256i))
                }
                false => _mm512_cvtepi8_epi32(_mm_loadu_si128(s.as_ptr().add(i) as *const __m128i)),
            };
            // As the reference: the left shift cannot overflow a validated file's codes, and
            // wraps (as its `wrapping_shl`) for a hand-made one.
            let a1 = ra.apply(_mm512_sll_epi32(_mm512_sub_epi32(ld(a), za), ls));
            let b1 = rb.apply(_mm512_sll_epi32(_mm512_sub_epi32(ld(b), zb), ls));
            let q = ro.apply(_mm512_add_epi32(a1, b1));
            // saturating_add(zp) then the clamp: clamping to ±2^24 first is the same.
            let nbig = _mm512_sub_epi32(_mm512_setzero_si512(), big);
            let q = _mm512_add_epi32(_mm512_min_epi32(_mm512_max_epi32(q, nbig), big), zo);
            // Clamped within the type's range: the saturating narrowing is exact.
            let q = _mm512_min_epi32(_mm512_max_epi32(q, lo), hi);
            let dst = out.as_mut_ptr().add(i);
            match int16 {
                true => _mm256_storeu_si256(dst as *mut __m256i, _mm512_cvtsepi32_epi16(q)),
                false => _mm_storeu_si128(dst as *mut __m128i, _mm512_cvtsepi32_epi8(q)),
            }
            i += 16;
        }
    }
    reference::add(p, &a[wide..n], &b[wide..n], &mut out[wide..n]);
    true
}

/// One `MBQM` (multiplier `m >= 0`, shift `s`) broadcast to 8 lanes, for
/// `requant::avx2::mbqm8`.
#[derive(Clone, Copy)]
struct Rescale {
    m: __m256i,
    left: __m256i,
    right: __m256i,
    mask: __m256i,
}

impl Rescale {
    /// # Safety
    /// AVX2 (an AVX2 entry).
    #[inline(always)]
    unsafe fn new(m: i32, s: i32) -> Rescale {
        let (left, right) = (s.clamp(0, 30), (-s).clamp(0, 31));
        // SAFETY: AVX2 by the contract; register-only.
        unsafe {
            Rescale {
                m: _mm256_set1_epi32(m),
                left: _mm256_set1_epi32(left),
                right: _mm256_set1_epi32(right),
                mask: _mm256_set1_epi32((1u32 << right).wrapping_sub(1) as i32),
            }
        }
    }

    /// `mbqm(x, m, s)` per lane.
    ///
    /// # Safety
    /// AVX2 (an AVX2 entry).
    #[inline(always)]
    unsafe fn apply(&self, x: __m256i) -> __m256i {
        // SAFETY: AVX2 by the contract.
        unsafe { mbqm8(x, self.m, self.left, self.right, self.mask) }
    }
}
