//! x86_64 depthwise convolution with AVX2, against taps prepared in pairs: for each pair of
//! window taps and each block of 16 channels, the two taps' weights interleaved as int16 in
//! the order `vpunpcklwd`/`vpunpckhwd` interleave the two taps' activations, so that one
//! `vpmaddwd` sums two taps for 8 channels (32 multiply-accumulates in 10 instructions where
//! the row kernels' per-channel multiplies take about 40). A tap outside the input (the
//! padding) is an activation vector of zeros, which adds exactly nothing, as the reference's
//! skipped tap does. Must equal [`crate::kernels::reference::depthwise`] bit for bit.

use super::rows::load_bias;
use crate::kernels::dot::Isa;
use crate::kernels::requant::{ChannelParams, BLOCK};
use crate::kernels::{Act, ChannelQuant, ConvShape, OutQuant};
use core::arch::x86_64::*;

/// Largest window this kernel takes (5 x 5).
pub const TAPS: usize = 25;
/// Channels per SIMD block.
const CB: usize = 16;

/// The i16 entries [`prepare`] writes for the depthwise `s`, or 0 where [`depthwise`] does
/// not take it.
pub fn entries(s: &ConvShape) -> usize {
    let taps = s.kh * s.kw;
    if taps == 0 || taps > TAPS || s.cin != s.cout || s.cout == 0 {
        return 0;
    }
    taps.div_ceil(2) * s.cout.div_ceil(CB) * CB * 2
}

/// Writes the tap pairs of the depthwise weights `w` (`[ky][kx][c]`) into `out` ([`entries`]
/// values): pair `t`, block `b`, then the low and the high interleave (16 values each),
/// channel `j` of the block at pair position `j % 4 + 4 * (j / 8)` of vector `(j / 4) % 2`,
/// tap `2t` first; missing taps and channels are 0.
pub fn prepare(s: &ConvShape, w: &[i8], out: &mut [i16]) {
    let n = entries(s);
    if n == 0 {
        return;
    }
    let (c, taps) = (s.cout, s.kh * s.kw);
    let blocks = c.div_ceil(CB);
    let out = &mut out[..n];
    out.fill(0);
    for t in 0..taps {
        for ch in 0..c {
            let (b, j) = (ch / CB, ch % CB);
            let (vec, pos) = ((j / 4) % 2, j % 4 + 4 * (j / 8));
            let at = (((t / 2) * blocks + b) * 2 + vec) * 16 + 2 * pos + t % 2;
            if let Some(&v) = w.get(t * c + ch) {
                out[at] = v as i16;
            }
        }
    }
}

/// The depthwise convolution `s` against `wt` (from [`prepare`] for `s`).
///
/// `isa` requantizes (AVX2's groups of 8, or AVX-512's of 16).
///
/// # Safety
/// The CPU must have AVX2, and `isa`'s instructions (the caller holds an `Avx2` or an
/// `Avx512`); call it from an entry compiled with them.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn depthwise<I: Isa, A: Act, B: Act>(
    isa: I,
    s: &ConvShape,
    x: &[A],
    wt: &[i16],
    q: &ChannelQuant<'_>,
    oq: &OutQuant,
    out: &mut [B],
) {
    let (c, taps) = (s.cout, s.kh * s.kw);
    assert!(entries(s) > 0 && wt.len() >= entries(s));
    assert!(x.len() >= s.in_len() && out.len() >= s.out_len() && q.covers(c));
    let (pairs, blocks) = (taps.div_ceil(2), c.div_ceil(CB));
    let mut rq = ChannelParams::new();
    let mut acc = [0i32; BLOCK];
    // Each tap's first activation in `x` for this pixel, `None` outside the input (and for
    // the missing second tap of an odd window's last pair).
    let mut at = [None; TAPS + 1];
    // Each tap's offset from the window's first in `x`.
    let mut delta = [0usize; TAPS];
    for (t, d) in delta.iter_mut().enumerate().take(taps) {
        *d = ((t / s.kw) * s.w + t % s.kw) * c;
    }
    for oy in 0..s.ho {
        let (y0, y1) = s.taps_y(oy);
        for ox in 0..s.wo {
            let (x0, x1) = s.taps_x(ox);
            if y0 == 0 && y1 == s.kh && x0 == 0 && x1 == s.kw {
                // The whole window inside the input: fixed steps from its first tap.
                let first = ((oy * s.stride - s.pad_h) * s.w + ox * s.stride - s.pad_w) * c;
                for (a, d) in at.iter_mut().zip(&delta).take(taps) {
                    *a = Some(first + d);
                }
            } else {
                for (t, a) in at.iter_mut().enumerate().take(taps) {
                    let (ky, kx) = (t / s.kw, t % s.kw);
                    *a = ((y0..y1).contains(&ky) && (x0..x1).contains(&kx)).then(|| {
                        let iy = oy * s.stride + ky - s.pad_h;
                        let ix = ox * s.stride + kx - s.pad_w;
                        (iy * s.w + ix) * c
                    });
                }
            }
            let o = &mut out[(oy * s.wo + ox) * c..][..c];
            for c0 in (0..c).step_by(BLOCK) {
                let n = (c - c0).min(BLOCK);
                for b in (c0 / CB)..(c0 + n).div_ceil(CB).min(blocks) {
                    // SAFETY: AVX2 by the contract. `block` reads each tap's 16 activations
                    // at `at[t] + 16 b` where the block is whole (`16 b + 16 <= c`, and
                    // `at[t] + c <= in_len`: taps_y/taps_x keep the tap inside the input),
                    // else a copy; the weights at `((t * blocks + b) * 2 + v) * 16`, below
                    // `entries(s) <= wt.len()`; it writes 16 i32 of `acc` at `16 b - c0`,
                    // inside `acc` (`BLOCK` is a multiple of 16).
                    unsafe { block(x, &at, pairs, blocks, b, c, oq.in_zp, wt, q, &mut acc, c0) };
                }
                rq.apply(isa, q, c0, c, &acc[..n], oq, &mut o[c0..]);
            }
        }
    }
}

/// The sums over the window of channels `16 b..16 b + 16` into `acc[16 b - c0..]`.
///
/// # Safety
/// AVX2; the reads and writes in range as `depthwise` states.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn block<A: Act>(
    x: &[A],
    at: &[Option<usize>; TAPS + 1],
    pairs: usize,
    blocks: usize,
    b: usize,
    c: usize,
    zp: i32,
    wt: &[i16],
    q: &ChannelQuant<'_>,
    acc: &mut [i32; BLOCK],
    c0: usize,
) {
    let ch = CB * b;
    let part = match c - ch {
        r if r >= CB => Part::Whole,
        8 => Part::Half,
        _ => Part::Copy,
    };
    let whole = part == Part::Whole;
    // SAFETY: as the caller states.
    unsafe {
        let zpv = _mm256_set1_epi16(zp as i16);
        let (mut lo, mut hi) = (_mm256_setzero_si256(), _mm256_setzero_si256());
        for t in 0..pairs {
            let xa = load(x, at[2 * t], ch, c, part, zp, zpv);
            let xb = load(x, at[2 * t + 1], ch, c, part, zp, zpv);
            let wp = wt.as_ptr().add((t * blocks + b) * 2 * 16);
            let (wl, wh) = (
                _mm256_loadu_si256(wp as *const __m256i),
                _mm256_loadu_si256(wp.add(16) as *const __m256i),
            );
            lo = _mm256_add_epi32(lo, _mm256_madd_epi16(_mm256_unpacklo_epi16(xa, xb), wl));
            hi = _mm256_add_epi32(hi, _mm256_madd_epi16(_mm256_unpackhi_epi16(xa, xb), wh));
        }
        // lo holds channels 0-3 and 8-11, hi 4-7 and 12-15 (the interleaves work per lane).
        let (s0, s1) = (
            _mm256_permute2x128_si256(lo, hi, 0x20),
            _mm256_permute2x128_si256(lo, hi, 0x31),
        );
        let p = acc.as_mut_ptr().add(ch - c0);
        if whole {
            // The biases of a whole block: 64 bytes at `4 ch`, inside `q.bias` (`q.covers(c)`).
            let bp = q.bias.as_ptr().add(4 * ch);
            let b0 = _mm256_loadu_si256(bp as *const __m256i);
            let b1 = _mm256_loadu_si256(bp.add(32) as *const __m256i);
            _mm256_storeu_si256(p as *mut __m256i, _mm256_add_epi32(s0, b0));
            _mm256_storeu_si256(p.add(8) as *mut __m256i, _mm256_add_epi32(s1, b1));
        } else {
            _mm256_storeu_si256(p as *mut __m256i, s0);
            _mm256_storeu_si256(p.add(8) as *mut __m256i, s1);
            let mut bias = [0i32; CB];
            load_bias(q, ch, &mut bias[..c - ch]);
            for (j, b) in bias.iter().enumerate().take(c - ch) {
                *p.add(j) = (*p.add(j)).wrapping_add(*b);
            }
        }
    }
}

/// How much of a block of 16 channels is there: all, exactly 8 (a 128-bit load, the upper
/// half zero: the paper's 72, 88 and 120 channels end so), or another count (a copy).
#[derive(Clone, Copy, PartialEq, Eq)]
enum Part {
    Whole,
    Half,
    Copy,
}

/// 16 activations of one tap from channel `ch`, widened as `x - zp`: zeros for `None`
/// (outside the input); past the last channel (a partial block), zeros.
///
/// # Safety
/// AVX2; `at + c <= x.len()`, and `ch + 16 <= c` for `Whole`, `ch + 8 == c` for `Half`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn load<A: Act>(
    x: &[A],
    at: Option<usize>,
    ch: usize,
    c: usize,
    part: Part,
    zp: i32,
    zpv: __m256i,
) -> __m256i {
    // SAFETY: as the caller states.
    unsafe {
        let Some(at) = at else {
            return _mm256_setzero_si256();
        };
        let v = match (part, A::as_i16(x), A::as_i8(x)) {
            (Part::Whole, Some(x), _) => {
                _mm256_loadu_si256(x.as_ptr().add(at + ch) as *const __m256i)
            }
            (Part::Whole, None, Some(x)) => {
                _mm256_cvtepi8_epi16(_mm_loadu_si128(x.as_ptr().add(at + ch) as *const __m128i))
            }
            (Part::Half, Some(x), _) => {
                _mm256_zextsi128_si256(_mm_loadu_si128(x.as_ptr().add(at + ch) as *const __m128i))
            }
            (Part::Half, None, Some(x)) => _mm256_zextsi128_si256(_mm_cvtepi8_epi16(
                _mm_loadl_epi64(x.as_ptr().add(at + ch) as *const __m128i),
            )),
            _ => {
                let mut tmp = [0i16; CB];
                for (j, t) in tmp.iter_mut().enumerate().take(c - ch) {
                    *t = x[at + ch + j].widen1(zp);
                }
                return _mm256_loadu_si256(tmp.as_ptr() as *const __m256i);
            }
        };
        match part {
            // The upper half stays 0 (beyond the channels), not -zp.
            Part::Half => _mm256_sub_epi16(v, _mm256_zextsi128_si256(_mm256_castsi256_si128(zpv))),
            _ => _mm256_sub_epi16(v, zpv),
        }
    }
}
