//! x86_64: matrix-vector products against a weight matrix transposed into input pairs,
//! `wt[(k * coutp + co) * 2 + t] = w[co][2k + t]` (0 past `n` or `cout`; once, in
//! `Policy::new`, or per call for raw weights), so that [`CB`] output channels sit in SIMD
//! lanes: per input pair one broadcast and one `pmaddwd` per 4 (SSE2) or 8 (AVX2) channels
//! (one `vpdpwssd` per 16 with AVX-512 VNNI, `avx512.rs`), no horizontal sums; [`PX`] pixels
//! at a time share each weight load. The dense convolutions' x86 strategy (`fast/packed.rs`);
//! each block must equal the wrapping scalar sums of [`crate::kernels::reference::conv`].

use super::{Avx2, Isa, Sse2};
use crate::kernels::requant::avx512::Wide;
use crate::kernels::requant::BLOCK;
use crate::kernels::{Act, OutQuant};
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

/// The instruction sets with a transposed block.
pub(crate) trait Transposed: Isa {
    /// `acc[j] += Σ_i p[i] * w[cb + j][i]` for the block of channels starting at `cb` (a
    /// multiple of [`CB`]), `p` of even length `2 * kp` (zero-padded), `wt` from
    /// [`transpose`] with `coutp` padded channels. Wrapping sums (each `pmaddwd` pair is
    /// exact: `|x| <= 32768`, `|w| <= 128`, so a pair sums to at most 2^23).
    fn block(self, p: &[i16], wt: &[i16], coutp: usize, cb: usize, acc: &mut [i32; CB]);

    /// [`Transposed::block`] for [`PX`] pixels at once: `acc[j]` takes the patch at
    /// `p[j * stride..][..len]` (`len` even), so that each weight load serves every pixel.
    /// The default runs `block` per pixel.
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
        for (j, a) in acc.iter_mut().enumerate() {
            self.block(&p[j * stride..][..len], wt, coutp, cb, a);
        }
    }

    /// [`Transposed::block_px`] summed over every segment of `f` (`f.stride` even): the
    /// block of channels from `cb` for [`PX`] pixels, `acc[j]` taking pixel `j`'s fields.
    /// The default runs `block_px` once per segment.
    #[inline(always)]
    fn segs_px(
        self,
        f: &Fields<'_>,
        wt: &[i16],
        coutp: usize,
        cb: usize,
        acc: &mut [[i32; CB]; PX],
    ) {
        for g in 0..f.segs {
            let (src, w) = (&f.buf[g * f.row..], &wt[g * f.wstep..]);
            self.block_px(src, f.stride, f.len, w, coutp, cb, acc);
        }
    }

    /// Every block of channels `[c0, c0 + nc)` (`nc <= BLOCK`, `c0` a multiple of [`CB`])
    /// for [`PX`] pixels with fields `f` (`f.stride` even): `acc[j][cb - c0..][..CB]` =
    /// `bias[cb - c0..][..CB]` plus pixel `j`'s sums over the segments (wrapping). Only the
    /// channels below `nc` are meant; a block's padded ones may hold anything. The default
    /// sweeps one block at a time ([`Transposed::segs_px`]).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn chunk_px(
        self,
        f: &Fields<'_>,
        wt: &[i16],
        coutp: usize,
        c0: usize,
        nc: usize,
        bias: &[i32; ROW],
        acc: &mut [[i32; ROW]; PX],
    ) {
        for cb in (c0..c0 + nc).step_by(CB) {
            // Fixed-size copies (a variable-length one is a `memcpy` call per block).
            let b: [i32; CB] = bias[cb - c0..][..CB].try_into().unwrap_or([0; CB]);
            let mut blk = [b; PX];
            self.segs_px(f, wt, coutp, cb, &mut blk);
            for (a, b) in acc.iter_mut().zip(&blk) {
                // `ROW` is BLOCK + CB: a whole block always fits.
                if let Ok(a) = <&mut [i32; CB]>::try_from(&mut a[cb - c0..][..CB]) {
                    *a = *b;
                }
            }
        }
    }

    /// [`Transposed::chunk_px`] with every pixel's channels requantized as they are summed,
    /// by channels `k..` of the block `w` (the chunk's channel `c0` its channel `k`, decoded
    /// by `Isa::decode_wide`), into `out`: pixel `j`'s channel `co < cout` at `j * cout + co`.
    /// False (nothing written) where the path has no such kernel (every one but AVX-512's).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn chunk_px_requant<B: Act>(
        self,
        f: &Fields<'_>,
        wt: &[i16],
        coutp: usize,
        c0: usize,
        nc: usize,
        bias: &[i32; ROW],
        w: (&Wide, usize),
        oq: &OutQuant,
        out: &mut [B],
        cout: usize,
    ) -> bool {
        let _ = (f, wt, coutp, c0, nc, bias, w, oq, out, cout);
        false
    }
}

/// A tile's sums of a chunk of channels (`BLOCK` of them), one block of spare columns past
/// it: the last block is stored whole (its padded channels are never requantized).
pub const ROW: usize = BLOCK + CB;

/// Where a tile's receptive fields lie: pixel `j`'s field is, for each segment `g < segs`
/// (a kernel row of the stem's strip; the whole patch of a pointwise layer),
/// `buf[g * row + j * stride..][..len]` (`len` even), against the weights from `g * wstep`.
#[derive(Clone, Copy)]
pub(crate) struct Fields<'a> {
    pub(crate) buf: &'a [i16],
    pub(crate) row: usize,
    pub(crate) segs: usize,
    pub(crate) stride: usize,
    pub(crate) len: usize,
    pub(crate) wstep: usize,
}

/// Pixels [`Transposed::block_px`] takes together: 4 x 16 channels are 8 AVX2 accumulators,
/// half the registers, the rest for the weights and broadcasts.
pub const PX: usize = 4;

/// Checks the block's reads are in range and returns the number of input pairs `kp`.
#[inline(always)]
pub(super) fn pairs_in_range(p: &[i16], wt: &[i16], coutp: usize, cb: usize) -> usize {
    let kp = p.len() / 2;
    assert!(cb + CB <= coutp && (kp == 0 || wt.len() >= ((kp - 1) * coutp + cb + CB) * 2));
    kp
}

impl Transposed for Sse2 {
    #[inline(always)]
    fn block(self, p: &[i16], wt: &[i16], coutp: usize, cb: usize, acc: &mut [i32; CB]) {
        let kp = pairs_in_range(p, wt, coutp, cb);
        // SAFETY: SSE2 is baseline on x86_64. Pair k reads p[2k..2k + 2] (2k + 2 <= p.len())
        // and the 2 * CB i16 of wt at (k * coutp + cb) * 2, in range by `pairs_in_range`'s
        // assert; acc is CB i32.
        unsafe {
            let pp = p.as_ptr() as *const i32;
            let wp = wt.as_ptr().add(cb * 2);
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

impl Transposed for Avx2 {
    #[inline(always)]
    fn block(self, p: &[i16], wt: &[i16], coutp: usize, cb: usize, acc: &mut [i32; CB]) {
        // SAFETY: `self` is an `Avx2`, which `Avx2::new` returns only after detecting AVX2
        // (run time with `std`, the build's target features without): this CPU has it.
        unsafe { block_avx2(p, wt, coutp, cb, acc) }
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
        // SAFETY: this CPU has AVX2, as in `block`.
        unsafe { block_px_avx2(p, stride, len, wt, coutp, cb, acc) }
    }
}

/// [`Transposed::block_px`] with 256-bit registers: per input pair, two weight loads (16
/// channels) shared by the [`PX`] pixels' broadcasts, 8 independent accumulators.
///
/// # Safety
/// The CPU must have AVX2. Call it from an AVX2 entry (see `dot/avx2.rs`).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn block_px_avx2(
    p: &[i16],
    stride: usize,
    len: usize,
    wt: &[i16],
    coutp: usize,
    cb: usize,
    acc: &mut [[i32; CB]; PX],
) {
    let kp = pairs_in_range(&p[(PX - 1) * stride..][..len], wt, coutp, cb);
    assert!(len.is_multiple_of(2) && stride.is_multiple_of(2));
    // SAFETY: AVX2 by the contract. Pixel j's pair k reads p[j * stride + 2k..][..2], inside
    // `p` by the slice above (`(PX - 1) * stride + len <= p.len()`, 2k + 2 <= len); the
    // weights as in `block_avx2` (`pairs_in_range`); acc is PX x CB i32.
    unsafe {
        let pp = p.as_ptr() as *const i32;
        let st = stride / 2;
        let mut wp = wt.as_ptr().add(cb * 2);
        // Macros, not closures: a closure has no target features of its own (`dot/avx2.rs`).
        macro_rules! ld {
            ($j:expr, $h:expr) => {
                _mm256_loadu_si256(acc[$j].as_ptr().add(8 * $h) as *const __m256i)
            };
        }
        let (mut a0, mut a1, mut a2, mut a3) = (ld!(0, 0), ld!(0, 1), ld!(1, 0), ld!(1, 1));
        let (mut a4, mut a5, mut a6, mut a7) = (ld!(2, 0), ld!(2, 1), ld!(3, 0), ld!(3, 1));
        for k in 0..kp {
            let w0 = _mm256_loadu_si256(wp as *const __m256i);
            let w1 = _mm256_loadu_si256(wp.add(16) as *const __m256i);
            let x0 = _mm256_set1_epi32(pp.add(k).read_unaligned());
            a0 = _mm256_add_epi32(a0, _mm256_madd_epi16(x0, w0));
            a1 = _mm256_add_epi32(a1, _mm256_madd_epi16(x0, w1));
            let x1 = _mm256_set1_epi32(pp.add(st + k).read_unaligned());
            a2 = _mm256_add_epi32(a2, _mm256_madd_epi16(x1, w0));
            a3 = _mm256_add_epi32(a3, _mm256_madd_epi16(x1, w1));
            let x2 = _mm256_set1_epi32(pp.add(2 * st + k).read_unaligned());
            a4 = _mm256_add_epi32(a4, _mm256_madd_epi16(x2, w0));
            a5 = _mm256_add_epi32(a5, _mm256_madd_epi16(x2, w1));
            let x3 = _mm256_set1_epi32(pp.add(3 * st + k).read_unaligned());
            a6 = _mm256_add_epi32(a6, _mm256_madd_epi16(x3, w0));
            a7 = _mm256_add_epi32(a7, _mm256_madd_epi16(x3, w1));
            wp = wp.add(coutp * 2);
        }
        for (j, [lo, hi]) in [[a0, a1], [a2, a3], [a4, a5], [a6, a7]]
            .into_iter()
            .enumerate()
        {
            _mm256_storeu_si256(acc[j].as_mut_ptr() as *mut __m256i, lo);
            _mm256_storeu_si256(acc[j].as_mut_ptr().add(8) as *mut __m256i, hi);
        }
    }
}

/// [`Transposed::block`] with 256-bit registers: 8 channels per `vpmaddwd`.
///
/// # Safety
/// The CPU must have AVX2. Call it from an AVX2 entry (else each intrinsic is a call; see
/// `dot/avx2.rs`).
#[inline(always)]
unsafe fn block_avx2(p: &[i16], wt: &[i16], coutp: usize, cb: usize, acc: &mut [i32; CB]) {
    let kp = pairs_in_range(p, wt, coutp, cb);
    // SAFETY: the CPU has AVX2, by this function's contract. Pair k reads p[2k..2k + 2]
    // (2k + 2 <= p.len()) and the 2 * CB i16 of wt at (k * coutp + cb) * 2, in range by
    // `pairs_in_range`'s assert; acc is CB i32.
    unsafe {
        let pp = p.as_ptr() as *const i32;
        let wp = wt.as_ptr().add(cb * 2);
        // A function, not a closure: a closure has no target features of its own (see
        // `dot/avx2.rs`).
        #[inline(always)]
        unsafe fn load(wp: *const i16, coutp: usize, k: usize, h: usize) -> __m256i {
            // SAFETY: the caller's reads are in range (see the block's SAFETY); AVX2 by
            // `block_avx2`'s contract.
            unsafe { _mm256_loadu_si256(wp.add(k * coutp * 2 + 16 * h) as *const __m256i) }
        }
        let mut a0 = _mm256_loadu_si256(acc.as_ptr() as *const __m256i);
        let mut a1 = _mm256_loadu_si256(acc.as_ptr().add(8) as *const __m256i);
        // Odd pairs into a second set of accumulators: two independent chains per register
        // (the loop is bound by vpmaddwd + vpaddd latency otherwise).
        let (mut b0, mut b1) = (_mm256_setzero_si256(), _mm256_setzero_si256());
        let mut k = 0;
        while k + 2 <= kp {
            let x = _mm256_set1_epi32(pp.add(k).read_unaligned());
            let y = _mm256_set1_epi32(pp.add(k + 1).read_unaligned());
            a0 = _mm256_add_epi32(a0, _mm256_madd_epi16(x, load(wp, coutp, k, 0)));
            a1 = _mm256_add_epi32(a1, _mm256_madd_epi16(x, load(wp, coutp, k, 1)));
            b0 = _mm256_add_epi32(b0, _mm256_madd_epi16(y, load(wp, coutp, k + 1, 0)));
            b1 = _mm256_add_epi32(b1, _mm256_madd_epi16(y, load(wp, coutp, k + 1, 1)));
            k += 2;
        }
        if k < kp {
            let x = _mm256_set1_epi32(pp.add(k).read_unaligned());
            a0 = _mm256_add_epi32(a0, _mm256_madd_epi16(x, load(wp, coutp, k, 0)));
            a1 = _mm256_add_epi32(a1, _mm256_madd_epi16(x, load(wp, coutp, k, 1)));
        }
        let (a0, a1) = (_mm256_add_epi32(a0, b0), _mm256_add_epi32(a1, b1));
        _mm256_storeu_si256(acc.as_mut_ptr() as *mut __m256i, a0);
        _mm256_storeu_si256(acc.as_mut_ptr().add(8) as *mut __m256i, a1);
    }
}
