//! AVX-512 with VNNI: `vpdpwssd` multiplies 32 int16 pairs and adds them into 16 int32
//! lanes in one instruction, where AVX2 takes a `vpmaddwd` and a `vpaddd` for 16. Used for
//! the long inner products (fully connected layers, Conv1d: [`Isa::dot4`]) and the
//! channels-in-lanes blocks of prepared dense convolutions ([`Transposed`], 16 channels a
//! register); everything else runs AVX2's code (an [`Avx512`] holds an [`Avx2`]). Must
//! equal the wrapping scalar sums of [`crate::kernels::reference`]: each `vpdpwssd` pair sum
//! is exact (`|x| <= 32768`, `|w| <= 128`: at most 2^23) and the accumulation wraps, as
//! `vpaddd` does.
//!
//! As in `avx2.rs`, the functions here are `#[inline(always)]` into the kernels'
//! `#[target_feature(enable = "avx512f,avx512bw,avx512vnni")]` entries (`fast/avx512.rs`),
//! and only an [`Avx512`] value, which exists only where the CPU has those, calls them.

use super::transposed::{Transposed, CB, PX};
use super::{Avx2, Isa, Pairs};
use crate::kernels::{Act, OutQuant};
use core::arch::x86_64::*;

/// AVX-512F, AVX-512BW and AVX-512 VNNI (Ice Lake and later, Zen 4 and later). The private
/// field keeps construction to [`Avx512::new`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Avx512(Avx2);

impl Avx512 {
    /// The marker, if this CPU has AVX-512F, BW and VNNI (and AVX2): detected at run time with
    /// `std` (which also checks that the OS saves the ZMM registers); without `std`, only when
    /// the build enables them.
    #[inline]
    pub(crate) fn new() -> Option<Avx512> {
        #[cfg(feature = "std")]
        let has = std::is_x86_feature_detected!("avx512f")
            && std::is_x86_feature_detected!("avx512bw")
            && std::is_x86_feature_detected!("avx512vnni");
        #[cfg(not(feature = "std"))]
        let has = cfg!(all(
            target_feature = "avx512f",
            target_feature = "avx512bw",
            target_feature = "avx512vnni"
        ));
        if has {
            Avx2::new().map(Avx512)
        } else {
            None
        }
    }

    /// The AVX2 marker this CPU also has.
    #[inline(always)]
    pub(crate) fn avx2(self) -> Avx2 {
        self.0
    }
}

impl Isa for Avx512 {
    const LANES: usize = <Avx2 as Isa>::LANES;
    const DW_TAPS_INNER: bool = true;
    const PAIRS: Pairs = Pairs::Rows4x2;

    #[inline(always)]
    fn dot4(self, p: &[i16], w: [&[i8]; 4]) -> [i32; 4] {
        let n = p.len();
        let wide = n - n % 32;
        let rows = [&w[0][..n], &w[1][..n], &w[2][..n], &w[3][..n]];
        // SAFETY: `self` is an `Avx512`, which `Avx512::new` returns only after detecting
        // AVX-512F/BW/VNNI: this CPU has them. Every load reads 32 i16 of `p` or 32 i8 of a
        // row at `i`, `i + 32 <= wide <= n` = every row's length.
        let mut out = unsafe { dot4_wide(p, &rows, wide) };
        if wide < n {
            let tail = [
                &rows[0][wide..],
                &rows[1][wide..],
                &rows[2][wide..],
                &rows[3][wide..],
            ];
            let t = self.0.dot4(&p[wide..], tail);
            for (o, t) in out.iter_mut().zip(t) {
                *o = o.wrapping_add(t);
            }
        }
        out
    }

    /// Groups of 16 channels (`requant/avx512.rs`), then one of 8 (AVX2's).
    #[inline(always)]
    fn requant_lean_groups<B: Act>(
        self,
        acc: &[i32],
        m: &[i32],
        left: &[i32],
        right: &[i32],
        rmul: &[i32],
        mask: &[i32],
        oq: &OutQuant,
        out: &mut [B],
    ) -> usize {
        // SAFETY: this CPU has AVX-512F/BW (`self` exists).
        let d =
            unsafe { crate::kernels::requant::avx512::lean16(acc, m, left, right, mask, oq, out) };
        fn rest(s: &[i32], d: usize) -> &[i32] {
            s.get(d..).unwrap_or(&[])
        }
        let tail = out.get_mut(d..).unwrap_or(&mut []);
        d + self.0.requant_lean_groups(
            rest(acc, d),
            rest(m, d),
            rest(left, d),
            rest(right, d),
            rest(rmul, d),
            rest(mask, d),
            oq,
            tail,
        )
    }
}

/// `Σ p[i] * rows[r][i]` over `i < wide` (a multiple of 32) for the four rows, two
/// accumulators a row (alternate steps: `vpdpwssd`'s latency).
///
/// # Safety
/// AVX-512F/BW/VNNI; `wide` at most `p.len()` and every row's length.
#[inline(always)]
unsafe fn dot4_wide(p: &[i16], rows: &[&[i8]; 4], wide: usize) -> [i32; 4] {
    // SAFETY: as the contract states.
    unsafe {
        let z = _mm512_setzero_si512();
        let (mut a, mut b) = ([z; 4], [z; 4]);
        let mut i = 0;
        while i + 64 <= wide {
            let (pa, pb) = (
                _mm512_loadu_si512(p.as_ptr().add(i) as *const _),
                _mm512_loadu_si512(p.as_ptr().add(i + 32) as *const _),
            );
            for r in 0..4 {
                let wa = _mm512_cvtepi8_epi16(_mm256_loadu_si256(
                    rows[r].as_ptr().add(i) as *const __m256i
                ));
                let wb = _mm512_cvtepi8_epi16(_mm256_loadu_si256(
                    rows[r].as_ptr().add(i + 32) as *const __m256i
                ));
                a[r] = _mm512_dpwssd_epi32(a[r], pa, wa);
                b[r] = _mm512_dpwssd_epi32(b[r], pb, wb);
            }
            i += 64;
        }
        if i < wide {
            let pa = _mm512_loadu_si512(p.as_ptr().add(i) as *const _);
            for r in 0..4 {
                let wa = _mm512_cvtepi8_epi16(_mm256_loadu_si256(
                    rows[r].as_ptr().add(i) as *const __m256i
                ));
                a[r] = _mm512_dpwssd_epi32(a[r], pa, wa);
            }
        }
        let mut out = [0i32; 4];
        for r in 0..4 {
            out[r] = _mm512_reduce_add_epi32(_mm512_add_epi32(a[r], b[r]));
        }
        out
    }
}

impl Transposed for Avx512 {
    #[inline(always)]
    fn block(self, p: &[i16], wt: &[i16], coutp: usize, cb: usize, acc: &mut [i32; CB]) {
        let kp = super::transposed::pairs_in_range(p, wt, coutp, cb);
        // SAFETY: this CPU has AVX-512F/BW/VNNI (`self` exists). Pair k reads p[2k..2k + 2]
        // and the 32 i16 of wt at (k * coutp + cb) * 2, in range by `pairs_in_range`; acc is
        // 16 i32.
        unsafe {
            let pp = p.as_ptr() as *const i32;
            let wp = wt.as_ptr().add(cb * 2);
            let mut a = _mm512_loadu_si512(acc.as_ptr() as *const _);
            let mut b = _mm512_setzero_si512();
            let mut k = 0;
            while k + 2 <= kp {
                let x = _mm512_set1_epi32(pp.add(k).read_unaligned());
                let y = _mm512_set1_epi32(pp.add(k + 1).read_unaligned());
                let wa = _mm512_loadu_si512(wp.add(k * coutp * 2) as *const _);
                let wb = _mm512_loadu_si512(wp.add((k + 1) * coutp * 2) as *const _);
                a = _mm512_dpwssd_epi32(a, x, wa);
                b = _mm512_dpwssd_epi32(b, y, wb);
                k += 2;
            }
            if k < kp {
                let x = _mm512_set1_epi32(pp.add(k).read_unaligned());
                a = _mm512_dpwssd_epi32(
                    a,
                    x,
                    _mm512_loadu_si512(wp.add(k * coutp * 2) as *const _),
                );
            }
            _mm512_storeu_si512(acc.as_mut_ptr() as *mut _, _mm512_add_epi32(a, b));
        }
    }

    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn block_px(
        self,
        p: &[i16],
        stride: usize,
        len: usize,
        wt: &[i16],
        coutp: usize,
        cb: usize,
        acc: &mut [[i32; CB]; PX],
    ) {
        let kp = super::transposed::pairs_in_range(&p[(PX - 1) * stride..][..len], wt, coutp, cb);
        assert!(len.is_multiple_of(2) && stride.is_multiple_of(2));
        // SAFETY: AVX-512F/BW/VNNI (`self` exists). Pixel j's pair k reads
        // p[j * stride + 2k..][..2], inside `p` by the slice above; the weights as in
        // `block`; acc is PX x 16 i32.
        unsafe {
            let pp = p.as_ptr() as *const i32;
            let st = stride / 2;
            let wp = wt.as_ptr().add(cb * 2);
            let z = _mm512_setzero_si512();
            let mut a = [z; PX];
            let mut b = [z; PX];
            for (j, a) in a.iter_mut().enumerate() {
                *a = _mm512_loadu_si512(acc[j].as_ptr() as *const _);
            }
            let mut k = 0;
            while k + 2 <= kp {
                let wa = _mm512_loadu_si512(wp.add(k * coutp * 2) as *const _);
                let wb = _mm512_loadu_si512(wp.add((k + 1) * coutp * 2) as *const _);
                for j in 0..PX {
                    let x = _mm512_set1_epi32(pp.add(j * st + k).read_unaligned());
                    let y = _mm512_set1_epi32(pp.add(j * st + k + 1).read_unaligned());
                    a[j] = _mm512_dpwssd_epi32(a[j], x, wa);
                    b[j] = _mm512_dpwssd_epi32(b[j], y, wb);
                }
                k += 2;
            }
            if k < kp {
                let wa = _mm512_loadu_si512(wp.add(k * coutp * 2) as *const _);
                for (j, a) in a.iter_mut().enumerate() {
                    let x = _mm512_set1_epi32(pp.add(j * st + k).read_unaligned());
                    *a = _mm512_dpwssd_epi32(*a, x, wa);
                }
            }
            for ((o, a), b) in acc.iter_mut().zip(a).zip(b) {
                _mm512_storeu_si512(o.as_mut_ptr() as *mut _, _mm512_add_epi32(a, b));
            }
        }
    }
}
