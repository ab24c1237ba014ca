//! SSE2 inner products (every x86_64 CPU: SSE2 is part of the architecture's baseline, so
//! this path needs no detection): 8 activations per step, `pmaddwd` against weights
//! sign-extended by the unpack-and-shift idiom (SSE2 has no `pmovsxbw`). Must equal the
//! wrapping scalar sums of [`crate::kernels::reference`].

use super::{Isa, Pairs};
use crate::kernels::{Act, OutQuant};
use core::arch::x86_64::*;

/// The SSE2 instruction set, which every x86_64 CPU has.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) struct Sse2;

/// The four horizontal sums of four vectors at once (a transpose-and-add: 8 instructions
/// instead of 4 separate shuffle reductions). The AVX2 path folds into it too.
#[inline(always)]
pub(super) fn sum4(a: [__m128i; 4]) -> [i32; 4] {
    // SAFETY: SSE2 is part of the x86_64 baseline; register-only operations, and the store
    // goes to a local array of exactly 16 bytes.
    unsafe {
        let t0 = _mm_unpacklo_epi32(a[0], a[1]); // a0.0 a1.0 a0.1 a1.1
        let t1 = _mm_unpackhi_epi32(a[0], a[1]); // a0.2 a1.2 a0.3 a1.3
        let t2 = _mm_unpacklo_epi32(a[2], a[3]);
        let t3 = _mm_unpackhi_epi32(a[2], a[3]);
        let u0 = _mm_add_epi32(t0, t1); // a0.02 a1.02 a0.13 a1.13
        let u1 = _mm_add_epi32(t2, t3);
        let s = _mm_add_epi32(_mm_unpacklo_epi64(u0, u1), _mm_unpackhi_epi64(u0, u1));
        let mut out = [0i32; 4];
        _mm_storeu_si128(out.as_mut_ptr() as *mut __m128i, s);
        out
    }
}

impl Isa for Sse2 {
    const LANES: usize = 8;
    const DW_TAPS_INNER: bool = false;
    const PAIRS: Pairs = Pairs::Rows4x2;

    #[inline(always)]
    fn dot4(self, p: &[i16], w: [&[i8]; 4]) -> [i32; 4] {
        let n = p.len();
        let rows = [&w[0][..n], &w[1][..n], &w[2][..n], &w[3][..n]];
        let body = n - n % 8;
        // SAFETY: SSE2 is part of the x86_64 baseline. Every load reads 8 i16 of `p` or
        // 8 i8 of a row at `i`, with `i + 8 <= body <= n` and all rows of length `n`.
        let mut out = unsafe {
            // Two sets of accumulators (alternate 8-steps): eight independent add chains, so
            // long rows are not bound by the pmaddwd + paddd latency.
            let (mut acc, mut acc2) = ([_mm_setzero_si128(); 4], [_mm_setzero_si128(); 4]);
            let step = |acc: &mut [__m128i; 4], i: usize| {
                let pv = _mm_loadu_si128(p.as_ptr().add(i) as *const __m128i);
                for r in 0..4 {
                    let wb = _mm_loadl_epi64(rows[r].as_ptr().add(i) as *const __m128i);
                    let wv = _mm_srai_epi16(_mm_unpacklo_epi8(wb, wb), 8);
                    acc[r] = _mm_add_epi32(acc[r], _mm_madd_epi16(pv, wv));
                }
            };
            let mut i = 0;
            while i + 16 <= body {
                step(&mut acc, i);
                step(&mut acc2, i + 8);
                i += 16;
            }
            if i < body {
                step(&mut acc, i);
            }
            for r in 0..4 {
                acc[r] = _mm_add_epi32(acc[r], acc2[r]);
            }
            sum4(acc)
        };
        for r in 0..4 {
            for i in body..n {
                out[r] = out[r].wrapping_add(p[i] as i32 * rows[r][i] as i32);
            }
        }
        out
    }

    /// Each sign-extended weight load shared by the two vectors.
    #[inline(always)]
    fn dot4x2(self, a: &[i16], b: &[i16], w: [&[i8]; 4]) -> [[i32; 4]; 2] {
        let n = a.len();
        let b = &b[..n];
        let rows = [&w[0][..n], &w[1][..n], &w[2][..n], &w[3][..n]];
        let body = n - n % 8;
        // SAFETY: SSE2 is part of the x86_64 baseline. Every load reads 8 i16 of `a` or `b`
        // or 8 i8 of a row at `i`, with `i + 8 <= body <= n`, all of length `n`.
        let mut out = unsafe {
            let (mut acc_a, mut acc_b) = ([_mm_setzero_si128(); 4], [_mm_setzero_si128(); 4]);
            let mut i = 0;
            while i < body {
                let va = _mm_loadu_si128(a.as_ptr().add(i) as *const __m128i);
                let vb = _mm_loadu_si128(b.as_ptr().add(i) as *const __m128i);
                for r in 0..4 {
                    let wb = _mm_loadl_epi64(rows[r].as_ptr().add(i) as *const __m128i);
                    let wv = _mm_srai_epi16(_mm_unpacklo_epi8(wb, wb), 8);
                    acc_a[r] = _mm_add_epi32(acc_a[r], _mm_madd_epi16(va, wv));
                    acc_b[r] = _mm_add_epi32(acc_b[r], _mm_madd_epi16(vb, wv));
                }
                i += 8;
            }
            [sum4(acc_a), sum4(acc_b)]
        };
        for r in 0..4 {
            for i in body..n {
                out[0][r] = out[0][r].wrapping_add(a[i] as i32 * rows[r][i] as i32);
                out[1][r] = out[1][r].wrapping_add(b[i] as i32 * rows[r][i] as i32);
            }
        }
        out
    }

    /// Groups of 4 channels (`requant/sse2.rs`).
    #[inline(always)]
    fn requant_lean_groups<B: Act>(
        self,
        acc: &[i32],
        m: &[i32],
        left: &[i32],
        _right: &[i32],
        rmul: &[i32],
        mask: &[i32],
        oq: &OutQuant,
        out: &mut [B],
    ) -> usize {
        crate::kernels::requant::sse2::lean4(acc, m, left, rmul, mask, oq, out)
    }
}
