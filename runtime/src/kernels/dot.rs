//! The inner products every weighted kernel spends its time in: a vector of widened,
//! zero-point-corrected activations (`i16`: int8 codes minus their zero point, within ±255, or
//! int16 codes, zero point 0) against rows of int8 weights.
//!
//! One implementation per target, chosen at compile time (the runtime is `no_std`, so there
//! is no run-time feature detection): on x86_64, SSE2 (the baseline) or AVX2 when the build
//! enables it (`-C target-cpu=native` on a recent x86); the Cortex-M4's DSP dual 16-bit multiply-accumulate (`SMLAD`) on 32-bit
//! ARM (see `arm_dsp.rs`); elsewhere portable loops shaped like a SIMD multiply-add. Each product is exact in i32 and the sums wrap, so every
//! implementation returns the same bits in any order.

/// Writes `x[i] - zp` as i16 (exact: int8 minus an int8 zero point is within ±255).
#[inline(always)]
pub fn widen(x: &[i8], zp: i32, out: &mut [i16]) {
    let zp = zp as i16;
    for (o, &v) in out.iter_mut().zip(x) {
        *o = (v as i16).wrapping_sub(zp);
    }
}

/// Puts a widened vector into the layout [`dot`] and [`dot4`] read (a no-op except on the
/// Cortex-M4, which pairs activations differently; see `arm_dsp.rs`). Call it once per
/// vector, after widening and before the dot products.
#[inline(always)]
pub fn prepare(p: &mut [i16]) {
    #[cfg(reins_arm_dsp)]
    imp::prepare(p);
    #[cfg(not(reins_arm_dsp))]
    let _ = p;
}

/// `Σ p[i] * w[i]` for `i < p.len()`, wrapping. `w` must be at least as long as `p`.
#[inline(always)]
pub fn dot(p: &[i16], w: &[i8]) -> i32 {
    #[cfg(reins_arm_dsp)]
    return imp::dot(p, w);
    #[cfg(not(reins_arm_dsp))]
    {
        let w = &w[..p.len()];
        let mut acc = 0i32;
        for (&a, &b) in p.iter().zip(w) {
            acc = acc.wrapping_add(a as i32 * b as i32);
        }
        acc
    }
}

/// Activations [`dot4`] consumes per SIMD step; a vector whose length is a multiple of it
/// takes no scalar tail.
pub const LANES: usize = imp::LANES;

/// Channels a depthwise step ([`dw_mac`]) handles at once.
#[cfg(reins_arm_dsp)]
pub const DW_GROUP: usize = imp::DW_GROUP;
/// Channels a depthwise step ([`dw_mac`]) handles at once.
#[cfg(not(reins_arm_dsp))]
pub const DW_GROUP: usize = 16;

/// One depthwise tap for [`DW_GROUP`] channels: `r[j] += (x[j] - zp) * w[j]`, wrapping
/// (`x`, `w` at least `DW_GROUP` long). The Cortex-M4 uses its DSP halfword multiplies;
/// elsewhere a fixed-width loop the compiler vectorises.
#[inline(always)]
pub fn dw_mac(r: &mut [i32; DW_GROUP], x: &[i8], w: &[i8], zp: i32) {
    #[cfg(reins_arm_dsp)]
    imp::dw_mac(r, x, w, zp);
    #[cfg(not(reins_arm_dsp))]
    {
        let (x, w) = (&x[..DW_GROUP], &w[..DW_GROUP]);
        for j in 0..DW_GROUP {
            r[j] = r[j].wrapping_add((x[j] as i32 - zp) * w[j] as i32);
        }
    }
}

/// [`dw_mac`] for int16 activations: `r[j] += (x[j] - zp) * w[j]`, wrapping. The Cortex-M4
/// takes its halfword multiplies when `zp` is 0 (every validated int16 tensor); anything
/// else, and every other target, runs the loop (which the compiler vectorises).
#[inline(always)]
pub fn dw_mac16(r: &mut [i32; DW_GROUP], x: &[i16], w: &[i8], zp: i32) {
    #[cfg(reins_arm_dsp)]
    if zp == 0 {
        imp::dw_mac16(r, x, w);
        return;
    }
    let (x, w) = (&x[..DW_GROUP], &w[..DW_GROUP]);
    for j in 0..DW_GROUP {
        r[j] = r[j].wrapping_add((x[j] as i32).wrapping_sub(zp).wrapping_mul(w[j] as i32));
    }
}

/// Offset of the second vector in a pair buffer (see [`dot2x2`]).
pub const PAIR_OFFSET: usize = 1024;

/// Two vectors against two rows: with `a = &p[..n]` and `b = &p[PAIR_OFFSET..][..n]` (both
/// laid out by [`prepare`]), `[dot(a, w0), dot(a, w1), dot(b, w0), dot(b, w1)]`. `n` must be
/// at most `PAIR_OFFSET`. On the Cortex-M4 one pass loads each weight word once for both
/// vectors (each activation word once for both rows); elsewhere it is four [`dot`]s.
#[inline(always)]
pub fn dot2x2(p: &[i16], n: usize, w0: &[i8], w1: &[i8]) -> [i32; 4] {
    let n = n.min(PAIR_OFFSET);
    #[cfg(reins_arm_dsp)]
    return imp::dot2x2(p, n, w0, w1);
    #[cfg(not(reins_arm_dsp))]
    {
        let (a, b) = (&p[..n], &p[PAIR_OFFSET..][..n]);
        [dot(a, w0), dot(a, w1), dot(b, w0), dot(b, w1)]
    }
}

/// x86_64: [`dot4`] of two vectors against the same four rows, each weight load and
/// sign extension shared: `[dot4(a, w), dot4(b, w)]` (`b` at least as long as `a`).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub fn dot4x2(a: &[i16], b: &[i16], w: [&[i8]; 4]) -> [[i32; 4]; 2] {
    imp::dot4x2(a, b, w)
}

/// Four dot products sharing `p`: `[dot(p, w[0]), .., dot(p, w[3])]`.
#[inline(always)]
pub fn dot4(p: &[i16], w: [&[i8]; 4]) -> [i32; 4] {
    imp::dot4(p, w)
}

#[cfg(not(any(target_arch = "x86_64", reins_arm_dsp)))]
mod imp {
    const L: usize = 16;
    const H: usize = L / 2;
    pub const LANES: usize = L;

    /// Portable (any other target): pairs of products summed per lane, the shape of a SIMD
    /// multiply-add (`pmaddwd`, `smlal`), with eight i32 lanes per row.
    #[inline(always)]
    pub fn dot4(p: &[i16], w: [&[i8]; 4]) -> [i32; 4] {
        let n = p.len();
        let rows = [&w[0][..n], &w[1][..n], &w[2][..n], &w[3][..n]];
        let mut lanes = [[0i32; H]; 4];
        let body = n - n % L;
        for i in (0..body).step_by(L) {
            let pc = &p[i..i + L];
            for (acc, row) in lanes.iter_mut().zip(rows) {
                let wc = &row[i..i + L];
                for j in 0..H {
                    let pair = pc[2 * j] as i32 * wc[2 * j] as i32
                        + pc[2 * j + 1] as i32 * wc[2 * j + 1] as i32;
                    acc[j] = acc[j].wrapping_add(pair);
                }
            }
        }
        let mut out = [0i32; 4];
        for r in 0..4 {
            let mut s = lanes[r].iter().fold(0i32, |a, &b| a.wrapping_add(b));
            for i in body..n {
                s = s.wrapping_add(p[i] as i32 * rows[r][i] as i32);
            }
            out[r] = s;
        }
        out
    }
}

#[cfg(target_arch = "x86_64")]
mod sse {
    use core::arch::x86_64::*;

    /// The four horizontal sums of four vectors at once (a transpose-and-add: 8
    /// instructions instead of 4 separate shuffle reductions).
    #[inline(always)]
    pub fn sum4(a: [__m128i; 4]) -> [i32; 4] {
        // SAFETY: SSE2 is part of the x86_64 baseline; register-only operations, and the
        // store goes to a local array of exactly 16 bytes.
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
}

#[cfg(all(target_arch = "x86_64", not(target_feature = "avx2")))]
mod imp {
    use super::sse::sum4;
    use core::arch::x86_64::*;

    pub const LANES: usize = 8;

    /// SSE2 (every x86_64): 8 activations per step, `pmaddwd` against weights sign-extended
    /// by the unpack-and-shift idiom (SSE2 has no `pmovsxbw`).
    #[inline(always)]
    pub fn dot4(p: &[i16], w: [&[i8]; 4]) -> [i32; 4] {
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
    /// [`dot4`] for two vectors sharing each sign-extended weight load:
    /// `[dot4(a, w), dot4(b, w)]` (`b` at least as long as `a`).
    #[inline(always)]
    pub fn dot4x2(a: &[i16], b: &[i16], w: [&[i8]; 4]) -> [[i32; 4]; 2] {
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
}

#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
mod imp {
    use core::arch::x86_64::*;

    /// The 16-wide loop ends with one 8-wide step, so multiples of 8 need no scalar tail.
    pub const LANES: usize = 8;

    /// AVX2: 16 activations per step, `vpmaddwd` against sign-extended weights (then one
    /// 8-wide SSE4.1 step for a remaining half).
    #[inline(always)]
    pub fn dot4(p: &[i16], w: [&[i8]; 4]) -> [i32; 4] {
        let n = p.len();
        let rows = [&w[0][..n], &w[1][..n], &w[2][..n], &w[3][..n]];
        let wide = n - n % 16;
        let body = n - n % 8;
        // SAFETY: AVX2 (and so SSE4.1) is enabled for this build (cfg above). Every 256-bit
        // load reads 16 i16 of `p` or 16 i8 of a row at `i` with `i + 16 <= wide`; the half
        // step reads 8 of each at `wide` with `wide + 8 <= body`; `body <= n` = every row's
        // length.
        let mut out = unsafe {
            // Two sets of accumulators (alternate 16-steps), as in the SSE2 version.
            let (mut acc, mut acc2) = ([_mm256_setzero_si256(); 4], [_mm256_setzero_si256(); 4]);
            let step = |acc: &mut [__m256i; 4], i: usize| {
                let pv = _mm256_loadu_si256(p.as_ptr().add(i) as *const __m256i);
                for r in 0..4 {
                    let wb = _mm_loadu_si128(rows[r].as_ptr().add(i) as *const __m128i);
                    let wv = _mm256_cvtepi8_epi16(wb);
                    acc[r] = _mm256_add_epi32(acc[r], _mm256_madd_epi16(pv, wv));
                }
            };
            let mut i = 0;
            while i + 32 <= wide {
                step(&mut acc, i);
                step(&mut acc2, i + 16);
                i += 32;
            }
            if i < wide {
                step(&mut acc, i);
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
            let mut q = [_mm_setzero_si128(); 4];
            for r in 0..4 {
                let lo = _mm256_castsi256_si128(acc[r]);
                q[r] = _mm_add_epi32(
                    _mm_add_epi32(lo, _mm256_extracti128_si256(acc[r], 1)),
                    half[r],
                );
            }
            super::sse::sum4(q)
        };
        for r in 0..4 {
            for i in body..n {
                out[r] = out[r].wrapping_add(p[i] as i32 * rows[r][i] as i32);
            }
        }
        out
    }
    /// [`dot4`] for two vectors sharing each sign-extended weight load:
    /// `[dot4(a, w), dot4(b, w)]` (`b` at least as long as `a`).
    #[inline(always)]
    pub fn dot4x2(a: &[i16], b: &[i16], w: [&[i8]; 4]) -> [[i32; 4]; 2] {
        let n = a.len();
        let b = &b[..n];
        let rows = [&w[0][..n], &w[1][..n], &w[2][..n], &w[3][..n]];
        let wide = n - n % 16;
        let body = n - n % 8;
        // SAFETY: AVX2 (and so SSE4.1) is enabled for this build (cfg above). The 256-bit
        // loads read 16 i16 of `a`/`b` or 16 i8 of a row at `i`, `i + 16 <= wide`; the half
        // step 8 of each at `wide`, `wide + 8 <= body`; `body <= n` = every length.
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
            let fold = |acc: [__m256i; 4], half: [__m128i; 4]| {
                let mut q = [_mm_setzero_si128(); 4];
                for r in 0..4 {
                    let lo = _mm256_castsi256_si128(acc[r]);
                    q[r] = _mm_add_epi32(
                        _mm_add_epi32(lo, _mm256_extracti128_si256(acc[r], 1)),
                        half[r],
                    );
                }
                super::sse::sum4(q)
            };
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
}

#[cfg(reins_arm_dsp)]
#[path = "arm_dsp.rs"]
mod imp;

/// x86_64: matrix-vector products against a weight matrix transposed once per kernel call
/// into input pairs, `wt[(k * coutp + co) * 2 + t] = w[co][2k + t]` (0 past `n` or `cout`),
/// so that [`CB`](tr::CB) output channels sit in SIMD lanes: per input pair one broadcast and
/// one `pmaddwd` per 4 (SSE2) or 8 (AVX2) channels, no horizontal sums.
#[cfg(target_arch = "x86_64")]
pub mod tr {
    use core::arch::x86_64::*;

    /// Output channels per block (one block's accumulators stay in registers).
    pub const CB: usize = 16;
    /// Largest transposed matrix kept on the stack (i16 entries; 32 KiB).
    pub const TW: usize = 16384;

    /// Channels padded to whole blocks.
    pub fn padded_cout(cout: usize) -> usize {
        cout.div_ceil(CB) * CB
    }

    /// Entries [`transpose`] writes for an `n`-input, `cout`-output matrix.
    pub fn entries(n: usize, cout: usize) -> usize {
        n.div_ceil(2) * padded_cout(cout) * 2
    }

    /// Writes the transposed pairs of the `[cout][n]` matrix `w` into `wt` (which must hold
    /// [`entries`] values).
    pub fn transpose(w: &[i8], n: usize, cout: usize, wt: &mut [i16]) {
        let coutp = padded_cout(cout);
        let wt = &mut wt[..entries(n, cout)];
        wt.fill(0);
        for (co, row) in w.chunks_exact(n.max(1)).take(cout).enumerate() {
            for (i, &v) in row.iter().enumerate() {
                wt[((i / 2) * coutp + co) * 2 + i % 2] = v as i16;
            }
        }
    }

    /// `acc[j] += Σ_i p[i] * w[cb + j][i]` for the block of channels starting at `cb` (a
    /// multiple of [`CB`]), `p` of even length `2 * kp` (zero-padded), `wt` from
    /// [`transpose`] with `coutp` padded channels. Wrapping sums (each `pmaddwd` pair is
    /// exact: `|x| <= 32768`, `|w| <= 128`, so a pair sums to at most 2^23).
    #[inline(always)]
    pub fn block(p: &[i16], wt: &[i16], coutp: usize, cb: usize, acc: &mut [i32; CB]) {
        let kp = p.len() / 2;
        assert!(cb + CB <= coutp && (kp == 0 || wt.len() >= ((kp - 1) * coutp + cb + CB) * 2));
        // SAFETY: SSE2 is baseline on x86_64 and the AVX2 path is compiled only when the
        // build enables AVX2. Pair k reads p[2k..2k + 2] (2k + 2 <= p.len()) and the 2 * CB
        // i16 of wt at (k * coutp + cb) * 2, in range by the assert above; acc is CB i32.
        unsafe {
            let pp = p.as_ptr() as *const i32;
            let wp = wt.as_ptr().add(cb * 2);
            #[cfg(target_feature = "avx2")]
            {
                let ld = |k: usize, h: usize| {
                    _mm256_loadu_si256(wp.add(k * coutp * 2 + 16 * h) as *const __m256i)
                };
                let mut a0 = _mm256_loadu_si256(acc.as_ptr() as *const __m256i);
                let mut a1 = _mm256_loadu_si256(acc.as_ptr().add(8) as *const __m256i);
                // Odd pairs into a second set of accumulators: two independent chains per
                // register (the loop is bound by vpmaddwd + vpaddd latency otherwise).
                let (mut b0, mut b1) = (_mm256_setzero_si256(), _mm256_setzero_si256());
                let mut k = 0;
                while k + 2 <= kp {
                    let x = _mm256_set1_epi32(pp.add(k).read_unaligned());
                    let y = _mm256_set1_epi32(pp.add(k + 1).read_unaligned());
                    a0 = _mm256_add_epi32(a0, _mm256_madd_epi16(x, ld(k, 0)));
                    a1 = _mm256_add_epi32(a1, _mm256_madd_epi16(x, ld(k, 1)));
                    b0 = _mm256_add_epi32(b0, _mm256_madd_epi16(y, ld(k + 1, 0)));
                    b1 = _mm256_add_epi32(b1, _mm256_madd_epi16(y, ld(k + 1, 1)));
                    k += 2;
                }
                if k < kp {
                    let x = _mm256_set1_epi32(pp.add(k).read_unaligned());
                    a0 = _mm256_add_epi32(a0, _mm256_madd_epi16(x, ld(k, 0)));
                    a1 = _mm256_add_epi32(a1, _mm256_madd_epi16(x, ld(k, 1)));
                }
                let (a0, a1) = (_mm256_add_epi32(a0, b0), _mm256_add_epi32(a1, b1));
                _mm256_storeu_si256(acc.as_mut_ptr() as *mut __m256i, a0);
                _mm256_storeu_si256(acc.as_mut_ptr().add(8) as *mut __m256i, a1);
            }
            #[cfg(not(target_feature = "avx2"))]
            {
                let ld = |k: usize, h: usize| {
                    _mm_loadu_si128(wp.add(k * coutp * 2 + 8 * h) as *const __m128i)
                };
                let la = |j: usize| _mm_loadu_si128(acc.as_ptr().add(4 * j) as *const __m128i);
                let (mut a0, mut a1, mut a2, mut a3) = (la(0), la(1), la(2), la(3));
                // Odd pairs into a second set (as in the AVX2 path: latency-bound otherwise).
                let z = _mm_setzero_si128();
                let (mut b0, mut b1, mut b2, mut b3) = (z, z, z, z);
                let mut k = 0;
                while k + 2 <= kp {
                    let x = _mm_set1_epi32(pp.add(k).read_unaligned());
                    let y = _mm_set1_epi32(pp.add(k + 1).read_unaligned());
                    a0 = _mm_add_epi32(a0, _mm_madd_epi16(x, ld(k, 0)));
                    a1 = _mm_add_epi32(a1, _mm_madd_epi16(x, ld(k, 1)));
                    a2 = _mm_add_epi32(a2, _mm_madd_epi16(x, ld(k, 2)));
                    a3 = _mm_add_epi32(a3, _mm_madd_epi16(x, ld(k, 3)));
                    b0 = _mm_add_epi32(b0, _mm_madd_epi16(y, ld(k + 1, 0)));
                    b1 = _mm_add_epi32(b1, _mm_madd_epi16(y, ld(k + 1, 1)));
                    b2 = _mm_add_epi32(b2, _mm_madd_epi16(y, ld(k + 1, 2)));
                    b3 = _mm_add_epi32(b3, _mm_madd_epi16(y, ld(k + 1, 3)));
                    k += 2;
                }
                if k < kp {
                    let x = _mm_set1_epi32(pp.add(k).read_unaligned());
                    a0 = _mm_add_epi32(a0, _mm_madd_epi16(x, ld(k, 0)));
                    a1 = _mm_add_epi32(a1, _mm_madd_epi16(x, ld(k, 1)));
                    a2 = _mm_add_epi32(a2, _mm_madd_epi16(x, ld(k, 2)));
                    a3 = _mm_add_epi32(a3, _mm_madd_epi16(x, ld(k, 3)));
                }
                let sums = [
                    _mm_add_epi32(a0, b0),
                    _mm_add_epi32(a1, b1),
                    _mm_add_epi32(a2, b2),
                    _mm_add_epi32(a3, b3),
                ];
                for (j, a) in sums.into_iter().enumerate() {
                    _mm_storeu_si128(acc.as_mut_ptr().add(4 * j) as *mut __m128i, a);
                }
            }
        }
    }
}
