//! x86_64 depthwise convolution with AVX-512 VNNI on its own tap pairs ([`prepare`]): for
//! each pair of window taps and 16 channels, both taps' activations in one 512-bit register
//! (the second tap's in the upper half), one `vpermw` interleaves them channel by channel,
//! `(a_0, b_0, a_1, b_1, ..)`, and one `vpdpwssd` against the pair's weights interleaved the
//! same way sums both taps for all 16 channels, in channel order (no reordering after).
//!
//! The input is first copied once, padded on every side with the zero point, so that every
//! output pixel's window lies inside the copy and border pixels run the interior's loop,
//! without per-tap masks, branches or pointer tables (the paper's 4 x 4 layers are mostly
//! border): a pixel's taps are fixed offsets from its window's corner, and the corner moves
//! by `stride` columns a pixel. The zero point never enters the loop: `Σ (x - zp) w = Σ x w
//! - zp Σ w`, the per-channel `Σ w` (over every tap) prepared with the weights and folded into
//! the biases once per call, which also cancels the padding's `zp w`, as the reference's
//! skipped tap adds nothing. Only a block past the last channel masks its loads. Where the
//! channels' multipliers and shifts allow (every exporter file's) each pixel's 16 sums are
//! requantized in registers as they are made, by `requant/avx512.rs`'s one-multiply formula
//! with the block's parameters loaded once a row; otherwise an output row's sums are stored
//! and requantized in one call. Sums wrap in i32 like the reference's. Must
//! equal [`crate::kernels::reference::depthwise`] bit for bit.

use super::vnni::corrected_biases;
use super::Avx512;
use crate::kernels::requant::avx512::{Group16, Out16};
use crate::kernels::requant::{ChannelParams, BLOCK};
use crate::kernels::{Act, ChannelQuant, ConvShape, OutQuant};
use core::arch::x86_64::*;
use core::mem::MaybeUninit;

/// Channels per SIMD block.
const CB: usize = 16;
/// Largest window this kernel takes (5 x 5).
const TAPS: usize = 25;
/// Widest output row (its sums on the stack).
const WO: usize = 32;
/// Elements of the padded copy of the input (on the stack: 64 KiB of int16).
const COPY: usize = 32 * 1024;

/// i16 index `i` of the pair register after `vpermw`: channel `i / 2` of tap `i % 2` (the
/// second tap in the upper half of the source).
const PERM: [i16; 32] = {
    let mut p = [0i16; 32];
    let mut i = 0;
    while i < 32 {
        p[i] = (i / 2 + 16 * (i % 2)) as i16;
        i += 1;
    }
    p
};

/// The i16 entries [`prepare`] writes for the depthwise `s` (0 where [`depthwise`] does not
/// take it): each channel's weight sum (i32, padded to whole blocks), then block by block the
/// tap pairs, 32 values each.
pub fn entries(s: &ConvShape) -> usize {
    let taps = s.kh * s.kw;
    if taps == 0 || taps > TAPS || s.cin != s.cout || s.cout == 0 {
        return 0;
    }
    let blocks = s.cout.div_ceil(CB);
    blocks * CB * 2 + blocks * taps.div_ceil(2) * 32
}

/// Writes the depthwise weights `w` (`[ky][kx][c]`) of `s` into `out` ([`entries`] values):
/// the sums, then block `b`, pair `t`: `w[2t][16 b + j]` at `2 j`, `w[2t + 1][16 b + j]` at
/// `2 j + 1`; missing taps and channels 0.
pub fn prepare(s: &ConvShape, w: &[i8], out: &mut [i16]) {
    let n = entries(s);
    if n == 0 {
        return;
    }
    let (c, taps) = (s.cout, s.kh * s.kw);
    let (blocks, pairs) = (c.div_ceil(CB), taps.div_ceil(2));
    let out = &mut out[..n];
    out.fill(0);
    let (sums, wts) = out.split_at_mut(blocks * CB * 2);
    for ch in 0..c {
        let sum: i32 = (0..taps).map(|t| w[t * c + ch] as i32).sum();
        let v = sum as u32;
        (sums[2 * ch], sums[2 * ch + 1]) = (v as u16 as i16, (v >> 16) as u16 as i16);
        let (b, j) = (ch / CB, ch % CB);
        for t in 0..taps {
            wts[(b * pairs + t / 2) * 32 + 2 * j + t % 2] = w[t * c + ch] as i16;
        }
    }
}

/// The depthwise convolution `s` against `wt` ([`prepare`]'s for `s`), or `false` (nothing
/// written) where it does not take it.
///
/// # Safety
/// The CPU must have AVX-512F/BW/VNNI and AVX2 (the caller holds an [`Avx512`]); call it
/// from an entry compiled with them.
#[inline(always)]
pub(super) unsafe fn depthwise<A: Act, B: Act>(
    isa: Avx512,
    s: &ConvShape,
    x: &[A],
    wt: &[i16],
    q: &ChannelQuant<'_>,
    oq: &OutQuant,
    out: &mut [B],
) -> bool {
    let (c, taps, zp) = (s.cout, s.kh * s.kw, oq.in_zp);
    let n = entries(s);
    // A zero point no code stands for has no padding row (never in a validated file).
    if n == 0
        || wt.len() < n
        || !(A::MIN..=A::MAX).contains(&zp)
        || x.len() < s.in_len()
        || out.len() < s.out_len()
        || !q.covers(c)
    {
        return false;
    }
    let (hp, wp) = ((s.ho - 1) * s.stride + s.kh, (s.wo - 1) * s.stride + s.kw);
    if s.wo > WO || hp * wp * c > COPY {
        return false;
    }
    let (blocks, pairs) = (c.div_ceil(CB), taps.div_ceil(2));
    let (sums, wts) = wt[..n].split_at(blocks * CB * 2);
    // The padded copy: `hp` rows of `wp` pixels, the zero point outside the input (and for
    // the masked block's lanes past `c` of the last pixel: 16 more).
    let mut copy = MaybeUninit::<[A; COPY + CB]>::uninit();
    let row = wp * c;
    // SAFETY: `hp row + CB <= COPY + CB` elements (checked above), every one written by
    // `fill` before the slice is read.
    let copy = unsafe {
        let p = core::slice::from_raw_parts_mut(copy.as_mut_ptr() as *mut A, hp * row + CB);
        fill(s, x, A::put(zp), hp, wp, p);
        &*p
    };
    // Each tap's offset from its window's corner; an odd window's missing last tap reads its
    // last one again (against weights 0).
    let mut delta = [0usize; TAPS + 1];
    for (t, d) in delta.iter_mut().enumerate().take(taps) {
        *d = ((t / s.kw) * wp + t % s.kw) * c;
    }
    delta[taps] = delta[taps - 1];
    let mut rq = ChannelParams::new();
    let mut rq_wide = ChannelParams::new();
    // SAFETY: AVX-512F/BW by the contract.
    let o16 = unsafe { Out16::new::<B>(oq) };
    // An output row's sums, pixel `ox`'s chunk at `ox ncp..` (`ncp`: the chunk's channels
    // in whole blocks); written before read, so not zeroed (a 32 KiB fill per call).
    let mut acc = MaybeUninit::<[i32; WO * BLOCK]>::uninit();
    let mut bias = [0i32; BLOCK];
    // SAFETY: AVX-512F by the contract.
    let perm = unsafe { _mm512_loadu_si512(PERM.as_ptr() as *const _) };
    for c0 in (0..c).step_by(BLOCK) {
        let nc = (c - c0).min(BLOCK);
        // The corrected biases `bias - zp Σ w` (the scalar loop cost as much as a 4 x 4
        // layer's multiply-accumulates); a channel's `Σ w` is its two i16 entries as one
        // little-endian i32.
        // SAFETY: AVX-512F/BW by the contract; `q` covers `c` (checked above), `sums` holds
        // whole blocks of 16 channels' sums, 4 bytes each, so from `c0` the `64 ceil(nc /
        // 16)` bytes `corrected_biases` reads.
        unsafe {
            let sb = core::slice::from_raw_parts(sums.as_ptr() as *const u8, 2 * sums.len());
            corrected_biases(q, c0, &sb[4 * c0..], zp, &mut bias[..nc]);
        }
        // Where the chunk's multipliers and shifts allow (every exporter file's), each
        // block's sums are requantized in registers as they are made, the group's parameters
        // loaded once a row.
        let wide = rq_wide.wide_block(isa, q, c0, nc, c, oq.out_zp);
        let ncp = nc.div_ceil(CB) * CB;
        // SAFETY: `wo ncp <= WO BLOCK` elements; `row` writes every one for each output row
        // (`wo` pixels x the chunk's blocks) before the slice below is read.
        let acc =
            unsafe { core::slice::from_raw_parts_mut(acc.as_mut_ptr() as *mut i32, s.wo * ncp) };
        for oy in 0..s.ho {
            let corner = oy * s.stride * row;
            for b in c0 / CB..(c0 + nc).div_ceil(CB) {
                let ch = CB * b;
                // The block's channels below `c`.
                let km: u16 = if c - ch >= CB {
                    u16::MAX
                } else {
                    (1u16 << (c - ch)) - 1
                };
                let k = Block {
                    perm,
                    w: &wts[b * pairs * 32..(b + 1) * pairs * 32],
                    bias: &bias[ch - c0..ch - c0 + CB],
                    km,
                    step: s.stride * c,
                };
                let at = &copy[corner + ch..];
                let o = &mut out[oy * s.wo * c + ch..];
                // SAFETY: AVX-512 by the contract; pixel `ox`'s tap `t` reads 16 elements
                // (`km`'s, masked) at `ox step + delta[t]` of `at`: inside the copy (its
                // windows are, and the extra pixel), `ch + 16 <= c` or masked to `c`. The
                // fused sink writes pixel `ox`'s lanes of `km` at `ox c` of `o`: output
                // `(oy wo + ox) c + ch + i`, `ch + i < c`, inside `out` (checked above); its
                // group is decoded (`wide_block`: channels `c0..c0 + nc` from `k`, `ch - c0`
                // a multiple of 16 below `nc`).
                unsafe {
                    if let Some((wd, k0)) = wide {
                        let mut sink = Requantized {
                            p: Group16::load(wd, k0 + ch - c0),
                            o: o16,
                            dst: o.as_mut_ptr(),
                            step: c,
                            km,
                        };
                        k.pixels(at, &delta, taps, s.wo, &mut sink);
                    } else {
                        let mut sink = Sums {
                            acc: acc.as_mut_ptr().add(ch - c0),
                            ncp,
                        };
                        k.pixels(at, &delta, taps, s.wo, &mut sink);
                    }
                }
            }
            if wide.is_none() {
                let o = &mut out[oy * s.wo * c + c0..];
                rq.apply_rows(isa, q, c0, c, nc, acc, ncp, oq, o, c);
            }
        }
    }
    true
}

/// Where a row's sums go, pixel by pixel.
trait Sink {
    /// Pixel `ox`'s 16 sums.
    ///
    /// # Safety
    /// AVX-512F/BW, and the sink's own contract for `ox` below the row's width.
    unsafe fn put(&mut self, ox: usize, sum: __m512i);
}

/// Into the row's sums, pixel `ox`'s at `acc + ox ncp`, for `ChannelParams::apply_rows`.
struct Sums {
    acc: *mut i32,
    ncp: usize,
}

impl Sink for Sums {
    #[inline(always)]
    unsafe fn put(&mut self, ox: usize, sum: __m512i) {
        // SAFETY: the caller's: 16 i32 writable at `acc + ox ncp`.
        unsafe { _mm512_storeu_si512(self.acc.add(ox * self.ncp) as *mut _, sum) }
    }
}

/// Requantized on the spot: pixel `ox`'s lanes of `km` as codes at `dst + ox step`.
struct Requantized<B> {
    p: Group16,
    o: Out16,
    dst: *mut B,
    step: usize,
    km: u16,
}

impl<B: Act> Sink for Requantized<B> {
    #[inline(always)]
    unsafe fn put(&mut self, ox: usize, sum: __m512i) {
        // SAFETY: the caller's: the lanes of `km` writable at `dst + ox step`; AVX-512F/BW.
        unsafe {
            let q = self.p.mbqm(sum);
            self.o.store(q, self.dst.add(ox * self.step), self.km)
        }
    }
}

/// One block of 16 channels of a depthwise layer: the interleave, the block's tap pairs, its
/// corrected biases, its channels below the layer's, and the elements between neighbouring
/// pixels' window corners.
struct Block<'a> {
    perm: __m512i,
    w: &'a [i16],
    bias: &'a [i32],
    km: u16,
    step: usize,
}

impl Block<'_> {
    /// The `wo` pixels of an output row into `sink` (pixel `ox`'s window corner at `at[ox
    /// step..]`, its taps `delta` beyond), the pair loop unrolled for the paper's 3 x 3
    /// windows (`taps` 9).
    ///
    /// # Safety
    /// AVX-512F/BW/VNNI; every tap's 16 elements (masked to `km`) inside `at`; `sink` takes
    /// pixels `0..wo`.
    #[inline(always)]
    unsafe fn pixels<A: Act>(
        &self,
        at: &[A],
        delta: &[usize],
        taps: usize,
        wo: usize,
        sink: &mut impl Sink,
    ) {
        let pairs = taps.div_ceil(2);
        // SAFETY: the caller's.
        unsafe {
            match pairs {
                5 => self.row::<5, A>(at, delta, wo, sink),
                _ => self.row::<0, A>(at, &delta[..2 * pairs], wo, sink),
            }
        }
    }

    /// The sums of the block for the `wo` pixels of an output row (pixel `ox`'s window
    /// corner at `at[ox step..]`, its taps `delta` beyond) into `sink`. `P` is the number of
    /// tap pairs where known at compile time (0: `delta.len() / 2`).
    ///
    /// # Safety
    /// AVX-512F/BW/VNNI; every tap's 16 elements (masked to `km`) inside `at`; `sink` takes
    /// pixels `0..wo`.
    #[inline(always)]
    unsafe fn row<const P: usize, A: Act>(
        &self,
        at: &[A],
        delta: &[usize],
        wo: usize,
        sink: &mut impl Sink,
    ) {
        let pairs = if P > 0 { P } else { delta.len() / 2 };
        assert!(self.w.len() >= 32 * pairs && self.bias.len() >= CB);
        assert!(delta.len() >= 2 * pairs);
        // SAFETY: as the caller states; the weights and biases asserted in range.
        unsafe {
            let mut w = [_mm512_setzero_si512(); 13];
            for (t, v) in w.iter_mut().enumerate().take(pairs.min(13)) {
                *v = _mm512_loadu_si512(self.w.as_ptr().add(32 * t) as *const _);
            }
            let bv = _mm512_loadu_si512(self.bias.as_ptr() as *const _);
            let base = at.as_ptr();
            for ox in 0..wo {
                let p = base.add(ox * self.step);
                // Two sums (even and odd pairs) to halve `vpdpwssd`'s dependency chain.
                let (mut s0, mut s1) = (bv, _mm512_setzero_si512());
                for t in 0..pairs {
                    let (ta, tb) = (p.add(delta[2 * t]), p.add(delta[2 * t + 1]));
                    let v = match self.km {
                        u16::MAX => load2(ta, tb),
                        km => load2_masked(ta, tb, km),
                    };
                    let v = _mm512_permutexvar_epi16(self.perm, v);
                    let wv = match t < 13 {
                        true => w[t],
                        false => _mm512_loadu_si512(self.w.as_ptr().add(32 * t) as *const _),
                    };
                    if t % 2 == 0 {
                        s0 = _mm512_dpwssd_epi32(s0, v, wv);
                    } else {
                        s1 = _mm512_dpwssd_epi32(s1, v, wv);
                    }
                }
                sink.put(ox, _mm512_add_epi32(s0, s1));
            }
        }
    }
}

/// Writes the padded copy of `s`'s input `x`: `hp` rows of `wp` pixels, `zp` outside the
/// input, and `zp` in the last `CB` elements.
#[inline(always)]
fn fill<A: Act>(s: &ConvShape, x: &[A], zp: A, hp: usize, wp: usize, copy: &mut [A]) {
    let (c, row) = (s.cout, wp * s.cout);
    let (c0, c1) = (s.pad_w.min(wp), (s.pad_w + s.w).min(wp));
    for py in 0..hp {
        let dst = &mut copy[py * row..][..row];
        let iy = py.wrapping_sub(s.pad_h);
        if iy >= s.h || c0 >= c1 {
            dst.fill(zp);
            continue;
        }
        dst[..c0 * c].fill(zp);
        dst[c1 * c..].fill(zp);
        let src = &x[(iy * s.w + c0 - s.pad_w) * c..][..(c1 - c0) * c];
        dst[c0 * c..c1 * c].copy_from_slice(src);
    }
    copy[hp * row..].fill(zp);
}

/// 16 activations of the first tap from `a` into the low half of the register, as i16, and
/// those of the second from `b` into the high half.
///
/// # Safety
/// AVX-512F/BW and AVX2; `a..a + 16` and `b..b + 16` readable.
#[inline(always)]
unsafe fn load2<A: Act>(a: *const A, b: *const A) -> __m512i {
    // SAFETY: as the caller states.
    unsafe {
        if A::MAX > 127 {
            let va = _mm256_loadu_si256(a as *const __m256i);
            let vb = _mm256_loadu_si256(b as *const __m256i);
            _mm512_inserti64x4(_mm512_castsi256_si512(va), vb, 1)
        } else {
            let va = _mm_loadu_si128(a as *const __m128i);
            let vb = _mm_loadu_si128(b as *const __m128i);
            _mm512_cvtepi8_epi16(_mm256_inserti128_si256(_mm256_castsi128_si256(va), vb, 1))
        }
    }
}

/// [`load2`] of the channels `km` only (zeros for the others).
///
/// # Safety
/// AVX-512F/BW and AVX2; `a + j` and `b + j` readable for each bit `j` of `km`.
#[inline(always)]
unsafe fn load2_masked<A: Act>(a: *const A, b: *const A, km: u16) -> __m512i {
    // SAFETY: as the caller states (masked-off elements are not read).
    unsafe {
        if A::MAX > 127 {
            let va = _mm512_maskz_loadu_epi16(km as u32, a as *const i16);
            let vb = _mm512_maskz_loadu_epi16(km as u32, b as *const i16);
            _mm512_inserti64x4(va, _mm512_castsi512_si256(vb), 1)
        } else {
            let va = _mm512_castsi512_si128(_mm512_maskz_loadu_epi8(km as u64, a as *const i8));
            let vb = _mm512_castsi512_si128(_mm512_maskz_loadu_epi8(km as u64, b as *const i8));
            _mm512_cvtepi8_epi16(_mm256_inserti128_si256(_mm256_castsi128_si256(va), vb, 1))
        }
    }
}
