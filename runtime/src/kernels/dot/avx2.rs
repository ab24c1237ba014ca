//! AVX2 inner products: 16 activations per step, `vpmaddwd` against weights sign-extended by
//! `vpmovsxbw` (then one 8-wide SSE4.1 step for a remaining half). Must equal the wrapping
//! scalar sums of [`crate::kernels::reference`].
//!
//! Every x86_64 build has these functions, whatever its target features: they run inside
//! the kernels' `#[target_feature(enable = "avx2")]` entries (`fast/mod.rs`), into which they
//! are `#[inline(always)]`, so their intrinsics compile to AVX2 instructions there. (An
//! `#[inline]` function with its own `#[target_feature]` was left out of line in the large
//! convolution entry, a call per four rows; stable Rust forbids `#[inline(always)]` with
//! `#[target_feature]`.) Running them on a CPU without AVX2 would be undefined behaviour,
//! hence the marker: an [`Avx2`] value exists only where AVX2 is known to be there
//! ([`Avx2::new`]), and the [`Isa`] methods that call in here take one.

use super::sse2::sum4;
use super::{Isa, Pairs};
use crate::kernels::{Act, OutQuant};
use core::arch::x86_64::*;

/// The AVX2 instruction set. The private field keeps construction to [`Avx2::new`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Avx2(());

impl Avx2 {
    /// The marker, if this CPU has AVX2: detected at run time with `std`
    /// (`is_x86_feature_detected!`, which also checks that the OS saves the YMM registers);
    /// without `std`, only when the build enables AVX2 (`-C target-cpu`/`target-feature`).
    #[inline]
    pub(crate) fn new() -> Option<Avx2> {
        #[cfg(feature = "std")]
        let has = std::is_x86_feature_detected!("avx2");
        #[cfg(not(feature = "std"))]
        let has = cfg!(target_feature = "avx2");
        has.then_some(Avx2(()))
    }
}

impl Isa for Avx2 {
    /// The 16-wide loop ends with one 8-wide step, so multiples of 8 need no scalar tail.
    const LANES: usize = 8;
    const DW_TAPS_INNER: bool = true;
    const PAIRS: Pairs = Pairs::Rows4x2;

    #[inline(always)]
    fn dot4(self, p: &[i16], w: [&[i8]; 4]) -> [i32; 4] {
        // SAFETY: `self` is an `Avx2`, which `Avx2::new` returns only after detecting AVX2
        // (run time with `std`, the build's target features without): this CPU has it.
        unsafe { dot4(p, w) }
    }

    #[inline(always)]
    fn dot4x2(self, a: &[i16], b: &[i16], w: [&[i8]; 4]) -> [[i32; 4]; 2] {
        // SAFETY: this CPU has AVX2, as in `dot4`.
        unsafe { dot4x2(a, b, w) }
    }

    /// Groups of 8 channels (`requant/avx2.rs`).
    #[inline(always)]
    fn requant_lean_groups<B: Act>(
        self,
        acc: &[i32],
        m: &[i32],
        left: &[i32],
        right: &[i32],
        _rmul: &[i32],
        mask: &[i32],
        oq: &OutQuant,
        out: &mut [B],
    ) -> usize {
        // SAFETY: this CPU has AVX2, as in `dot4`.
        unsafe { crate::kernels::requant::avx2::lean8(acc, m, left, right, mask, oq, out) }
    }
}

/// `[dot(p, w[0]), .., dot(p, w[3])]`.
///
/// # Safety
/// The CPU must have AVX2. Call it from an AVX2 entry (else each intrinsic is a call).
#[inline(always)]
unsafe fn dot4(p: &[i16], w: [&[i8]; 4]) -> [i32; 4] {
    let n = p.len();
    let rows = [&w[0][..n], &w[1][..n], &w[2][..n], &w[3][..n]];
    let wide = n - n % 16;
    let body = n - n % 8;
    // SAFETY: the CPU has AVX2 (and so SSE4.1), by this function's contract. Every 256-bit load
    // reads 16 i16 of `p` or 16 i8 of a row at `i` with `i + 16 <= wide`; the half step reads
    // 8 of each at `wide` with `wide + 8 <= body`; `body <= n` = every row's length.
    let mut out = unsafe {
        // Two sets of accumulators (alternate 16-steps), as in the SSE2 version.
        let (mut acc, mut acc2) = ([_mm256_setzero_si256(); 4], [_mm256_setzero_si256(); 4]);
        let mut i = 0;
        while i + 32 <= wide {
            step16(&mut acc, p, &rows, i);
            step16(&mut acc2, p, &rows, i + 16);
            i += 32;
        }
        if i < wide {
            step16(&mut acc, p, &rows, i);
        }
        for r in 0..4 {
            acc[r] = _mm256_add_epi32(acc[r], acc2[r]);
        }
        let mut half = [_mm_setzero_si128(); 4];
        if body > wide {
            let pv = _mm_loadu_si128(p.as_ptr().add(wide) as *const __m128i);
            for r in 0..4 {
                let wb = _mm_loadl_epi64(rows[r].as_ptr().add(wide) as *const __m128i);
                half[r] = _mm_madd_epi16(pv, _mm_cvtepi8_epi16(wb));
            }
        }
        fold(acc, half)
    };
    for r in 0..4 {
        for i in body..n {
            out[r] = out[r].wrapping_add(p[i] as i32 * rows[r][i] as i32);
        }
    }
    out
}

/// `[dot4(a, w), dot4(b, w)]` (`b` at least as long as `a`), each sign-extended weight load
/// shared by the two vectors.
///
/// # Safety
/// The CPU must have AVX2. Call it from an AVX2 entry (else each intrinsic is a call).
#[inline(always)]
unsafe fn dot4x2(a: &[i16], b: &[i16], w: [&[i8]; 4]) -> [[i32; 4]; 2] {
    let n = a.len();
    let b = &b[..n];
    let rows = [&w[0][..n], &w[1][..n], &w[2][..n], &w[3][..n]];
    let wide = n - n % 16;
    let body = n - n % 8;
    // SAFETY: the CPU has AVX2 (and so SSE4.1), by this function's contract. The 256-bit loads
    // read 16 i16 of `a`/`b` or 16 i8 of a row at `i`, `i + 16 <= wide`; the half step 8 of
    // each at `wide`, `wide + 8 <= body`; `body <= n` = every length.
    let mut out = unsafe {
        let (mut acc_a, mut acc_b) = ([_mm256_setzero_si256(); 4], [_mm256_setzero_si256(); 4]);
        let mut i = 0;
        while i < wide {
            let va = _mm256_loadu_si256(a.as_ptr().add(i) as *const __m256i);
            let vb = _mm256_loadu_si256(b.as_ptr().add(i) as *const __m256i);
            for r in 0..4 {
                let wb = _mm_loadu_si128(rows[r].as_ptr().add(i) as *const __m128i);
                let wv = _mm256_cvtepi8_epi16(wb);
                acc_a[r] = _mm256_add_epi32(acc_a[r], _mm256_madd_epi16(va, wv));
                acc_b[r] = _mm256_add_epi32(acc_b[r], _mm256_madd_epi16(vb, wv));
            }
            i += 16;
        }
        let (mut ha, mut hb) = ([_mm_setzero_si128(); 4], [_mm_setzero_si128(); 4]);
        if body > wide {
            let va = _mm_loadu_si128(a.as_ptr().add(wide) as *const __m128i);
            let vb = _mm_loadu_si128(b.as_ptr().add(wide) as *const __m128i);
            for r in 0..4 {
                let wb = _mm_loadl_epi64(rows[r].as_ptr().add(wide) as *const __m128i);
                let wv = _mm_cvtepi8_epi16(wb);
                ha[r] = _mm_madd_epi16(va, wv);
                hb[r] = _mm_madd_epi16(vb, wv);
            }
        }
        [fold(acc_a, ha), fold(acc_b, hb)]
    };
    for r in 0..4 {
        for i in body..n {
            out[0][r] = out[0][r].wrapping_add(a[i] as i32 * rows[r][i] as i32);
            out[1][r] = out[1][r].wrapping_add(b[i] as i32 * rows[r][i] as i32);
        }
    }
    out
}

// The helpers below are functions, not closures: a closure inside these functions has no
// target features of its own, and one left out of line would call each intrinsic.

/// `acc[r] += pmaddwd(p[i..i + 16], sign-extended rows[r][i..i + 16])` for the four rows.
///
/// # Safety
/// The CPU must have AVX2; `i + 16` is at most `p.len()` and every row's length.
#[inline(always)]
unsafe fn step16(acc: &mut [__m256i; 4], p: &[i16], rows: &[&[i8]; 4], i: usize) {
    // SAFETY: AVX2 by the contract; the loads read 16 i16 of `p` and 16 i8 of each row at
    // `i`, in range by the contract.
    unsafe {
        let pv = _mm256_loadu_si256(p.as_ptr().add(i) as *const __m256i);
        for r in 0..4 {
            let wb = _mm_loadu_si128(rows[r].as_ptr().add(i) as *const __m128i);
            let wv = _mm256_cvtepi8_epi16(wb);
            acc[r] = _mm256_add_epi32(acc[r], _mm256_madd_epi16(pv, wv));
        }
    }
}

/// The four sums `Σ acc[r] + Σ half[r]` (all lanes, wrapping).
///
/// # Safety
/// The CPU must have AVX2.
#[inline(always)]
unsafe fn fold(acc: [__m256i; 4], half: [__m128i; 4]) -> [i32; 4] {
    // SAFETY: AVX2 by the contract; register-only operations.
    unsafe {
        let mut q = [_mm_setzero_si128(); 4];
        for r in 0..4 {
            let lo = _mm256_castsi256_si128(acc[r]);
            q[r] = _mm_add_epi32(
                _mm_add_epi32(lo, _mm256_extracti128_si256(acc[r], 1)),
                half[r],
            );
        }
        sum4(q)
    }
}
