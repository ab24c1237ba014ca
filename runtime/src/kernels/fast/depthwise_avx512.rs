//! x86_64 depthwise convolution with AVX-512 against the tap pairs `depthwise_x86.rs`
//! prepares (same layout): for each pair of window taps and 16 channels, both taps'
//! activations in one 512-bit register (the second tap's in the upper half), `vpermw`
//! interleaves them as the 64 bytes of prepared weights expect (the low and the high vector
//! side by side), and one `vpdpwssd` sums the two taps for all 16 channels.
//!
//! A tap outside the input (the padding) reads a row of the input zero point instead, whose
//! `x - zp` is 0 and adds exactly nothing, as the reference's skipped tap does; so border
//! pixels run the interior's loop, without per-tap masks or branches (the paper's 4 x 4
//! layers are mostly border). Only a block past the last channel masks its loads (zeros
//! beyond `c`). Sums wrap in i32 like the reference's. Must equal
//! [`crate::kernels::reference::depthwise`] bit for bit.

use super::depthwise_x86::{entries, TAPS};
use super::Avx512;
use crate::kernels::requant::{ChannelParams, BLOCK};
use crate::kernels::{Act, ChannelQuant, ConvShape, OutQuant};
use core::arch::x86_64::*;

/// Channels per SIMD block (the prepared layout's).
const CB: usize = 16;

/// i16 index `i` of the 32 in a pair's register after `vpermw`: the activation at `i` of the
/// prepared weights (`depthwise_x86::prepare`): vector `i / 16`, pair position `(i % 16) / 2`,
/// tap `i % 2` (the second tap in the upper half of the source).
const PERM: [i16; 32] = {
    let mut p = [0i16; 32];
    let mut i = 0;
    while i < 32 {
        let (v, pos) = (i / 16, (i % 16) / 2);
        p[i] = (16 * (i % 2) + 8 * (pos / 4) + 4 * v + pos % 4) as i16;
        i += 1;
    }
    p
};

/// For channel `j` of a block, the dword of the accumulator that holds it (the inverse of
/// the layout's channel order: vector `(j / 4) % 2`, pair position `j % 4 + 4 (j / 8)`).
const ORDER: [i32; 16] = {
    let mut o = [0i32; 16];
    let mut j = 0;
    while j < 16 {
        o[j] = (8 * ((j / 4) % 2) + 4 * (j / 8) + j % 4) as i32;
        j += 1;
    }
    o
};

/// The depthwise convolution `s` against `wt` (from `depthwise_x86::prepare` for `s`).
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
) {
    let (c, taps, zp) = (s.cout, s.kh * s.kw, oq.in_zp);
    if !(A::MIN..=A::MAX).contains(&zp) {
        // No code stands for the zero point (no padding row): the AVX2 kernel's Options.
        // SAFETY: AVX2 and AVX-512F/BW by the contract.
        return unsafe { super::depthwise_x86::depthwise(isa, s, x, wt, q, oq, out) };
    }
    assert!(entries(s) > 0 && wt.len() >= entries(s));
    assert!(x.len() >= s.in_len() && out.len() >= s.out_len() && q.covers(c));
    let blocks = c.div_ceil(CB);
    let mut rq = ChannelParams::new();
    let mut acc = [0i32; BLOCK];
    // The padding: channels `c0..c0 + BLOCK` of a tap outside the input read `pad[..BLOCK]`.
    let pad = [A::put(zp); BLOCK];
    // Each tap's offset from the window's first in `x`.
    let mut delta = [0usize; TAPS];
    for (t, d) in delta.iter_mut().enumerate().take(taps) {
        *d = ((t / s.kw) * s.w + t % s.kw) * c;
    }
    // SAFETY: AVX-512F by the contract.
    let (perm, order) = unsafe {
        (
            _mm512_loadu_si512(PERM.as_ptr() as *const _),
            _mm512_loadu_si512(ORDER.as_ptr() as *const _),
        )
    };
    // Where channel `ch` of each tap lies for this pixel: at `rows[t] + ch`, inside `x` for
    // an inside tap (its first activation plus `c` is at most `in_len`: taps_y/taps_x keep
    // it in the input), in `pad` for an outside one (bit `t` of `outside`: `rows[t] = pad -
    // c0`, `ch - c0 < BLOCK`). An odd window's missing last tap is never read.
    let mut rows = [pad.as_ptr(); TAPS + 1];
    let mut outside: u32;
    for oy in 0..s.ho {
        let (y0, y1) = s.taps_y(oy);
        for ox in 0..s.wo {
            let (x0, x1) = s.taps_x(ox);
            if y0 == 0 && y1 == s.kh && x0 == 0 && x1 == s.kw {
                // The whole window inside the input: fixed steps from its first tap.
                let first = ((oy * s.stride - s.pad_h) * s.w + ox * s.stride - s.pad_w) * c;
                let base = x[first..].as_ptr();
                for (r, d) in rows.iter_mut().zip(&delta).take(taps) {
                    // SAFETY: `first + d + c <= in_len <= x.len()`, as above.
                    *r = unsafe { base.add(*d) };
                }
                outside = 0;
            } else {
                // Row by row (no division by the window's width per tap).
                let (mut t, base) = (0, x.as_ptr());
                outside = 0;
                for ky in 0..s.kh {
                    for kx in 0..s.kw {
                        rows[t] = if (y0..y1).contains(&ky) && (x0..x1).contains(&kx) {
                            let iy = oy * s.stride + ky - s.pad_h;
                            let ix = ox * s.stride + kx - s.pad_w;
                            // SAFETY: `(iy w + ix) c + c <= in_len <= x.len()`, as above.
                            unsafe { base.add((iy * s.w + ix) * c) }
                        } else {
                            outside |= 1 << t;
                            pad.as_ptr()
                        };
                        t += 1;
                    }
                }
            }
            let o = &mut out[(oy * s.wo + ox) * c..][..c];
            for c0 in (0..c).step_by(BLOCK) {
                let n = (c - c0).min(BLOCK);
                if c0 > 0 {
                    for (t, r) in rows.iter_mut().enumerate().take(taps) {
                        if outside & (1 << t) != 0 {
                            *r = pad.as_ptr().wrapping_sub(c0);
                        }
                    }
                }
                for b in (c0 / CB)..(c0 + n).div_ceil(CB).min(blocks) {
                    // SAFETY: AVX-512 by the contract. `block` reads each tap's activations
                    // at `rows[t] + 16 b + j` for `16 b + j < c` (masked loads past it), in
                    // `x` or `pad` as above (`16 b + j < c0 + BLOCK`); the weights 32 i16
                    // at `(t * blocks + b) * 32`, below `entries(s) <= wt.len()`; the biases
                    // of the block's channels below `4 c <= q.bias.len()` (masked); it writes
                    // 16 i32 of `acc` at `16 b - c0`, inside `acc` (`BLOCK` is a multiple of
                    // 16).
                    unsafe {
                        let args = (&rows, blocks, b, c, zp, wt, q, &mut acc, c0);
                        match taps {
                            // The paper's 3 x 3 windows: the pair loop unrolled.
                            9 => block(9, perm, order, args),
                            t => block(t, perm, order, args),
                        }
                    }
                }
                rq.apply(isa, q, c0, c, &acc[..n], oq, &mut o[c0..]);
            }
        }
    }
}

/// `block`'s data: where each tap's channels lie, the blocks, the block, the channels, the
/// input zero point, the weights, the quantization, the accumulators and their first channel.
type Args<'a, 'b, A> = (
    &'a [*const A; TAPS + 1],
    usize,
    usize,
    usize,
    i32,
    &'a [i16],
    &'a ChannelQuant<'b>,
    &'a mut [i32; BLOCK],
    usize,
);

/// The biased sums over the window of channels `16 b..16 b + 16` (those below `c`) into
/// `acc[16 b - c0..]`.
///
/// # Safety
/// AVX-512F/BW/VNNI; the reads and writes in range as `depthwise` states.
#[inline(always)]
unsafe fn block<A: Act>(
    taps: usize,
    perm: __m512i,
    order: __m512i,
    (rows, blocks, b, c, zp, wt, q, acc, c0): Args<'_, '_, A>,
) {
    let ch = CB * b;
    // The block's channels below `c`.
    let km: u16 = if c - ch >= CB {
        u16::MAX
    } else {
        (1u16 << (c - ch)) - 1
    };
    let whole = km == u16::MAX;
    // SAFETY: as the caller states.
    unsafe {
        let zpv = _mm512_set1_epi16(zp as i16);
        // Two sums (even and odd pairs) to halve `vpdpwssd`'s dependency chain.
        let (mut s0, mut s1) = (_mm512_setzero_si512(), _mm512_setzero_si512());
        for t in 0..taps.div_ceil(2) {
            // An odd window's last pair has no second tap (its weights are 0): zeros.
            let second = 2 * t + 1 < taps;
            let (a, b2) = (
                rows[2 * t].wrapping_add(ch),
                rows[2 * t + 1].wrapping_add(ch),
            );
            let v = match whole {
                true => load2(a, b2, second),
                false => load2_masked(a, b2, km, second),
            };
            // `x - zp` where there are activations (0 past `c` and without a second tap).
            let v = match zp {
                0 => v,
                _ => _mm512_maskz_sub_epi16(lanes(km, second), v, zpv),
            };
            let v = _mm512_permutexvar_epi16(perm, v);
            let w = _mm512_loadu_si512(wt.as_ptr().add((t * blocks + b) * 2 * CB) as *const _);
            if t % 2 == 0 {
                s0 = _mm512_dpwssd_epi32(s0, v, w);
            } else {
                s1 = _mm512_dpwssd_epi32(s1, v, w);
            }
        }
        let sum = _mm512_permutexvar_epi32(order, _mm512_add_epi32(s0, s1));
        let bias = _mm512_maskz_loadu_epi32(km, q.bias.as_ptr().add(4 * ch) as *const i32);
        let p = acc.as_mut_ptr().add(ch - c0);
        _mm512_storeu_si512(p as *mut _, _mm512_add_epi32(sum, bias));
    }
}

/// The lanes of a pair's register that hold activations: the channels `km` of the first
/// tap (low half) and, with a second tap, of the second (high half).
#[inline(always)]
fn lanes(km: u16, second: bool) -> u32 {
    match second {
        true => km as u32 | ((km as u32) << 16),
        false => km as u32,
    }
}

/// 16 activations of the first tap from `a` into the low half of the register, as i16, and
/// with `second` those of the second from `b` into the high half (else 0).
///
/// # Safety
/// AVX-512F/BW and AVX2; `a..a + 16` readable, and `b..b + 16` if `second`.
#[inline(always)]
unsafe fn load2<A: Act>(a: *const A, b: *const A, second: bool) -> __m512i {
    // SAFETY: as the caller states.
    unsafe {
        if A::MAX > 127 {
            let va = _mm256_loadu_si256(a as *const __m256i);
            if !second {
                return _mm512_zextsi256_si512(va);
            }
            let vb = _mm256_loadu_si256(b as *const __m256i);
            _mm512_inserti64x4(_mm512_castsi256_si512(va), vb, 1)
        } else {
            let va = _mm_loadu_si128(a as *const __m128i);
            let v = if second {
                let vb = _mm_loadu_si128(b as *const __m128i);
                _mm256_inserti128_si256(_mm256_castsi128_si256(va), vb, 1)
            } else {
                _mm256_zextsi128_si256(va)
            };
            _mm512_cvtepi8_epi16(v)
        }
    }
}

/// [`load2`] of the channels `km` only (zeros for the others).
///
/// # Safety
/// AVX-512F/BW and AVX2; `a + j` readable for each bit `j` of `km`, and `b + j` if `second`.
#[inline(always)]
unsafe fn load2_masked<A: Act>(a: *const A, b: *const A, km: u16, second: bool) -> __m512i {
    // SAFETY: as the caller states (masked-off elements are not read).
    unsafe {
        if A::MAX > 127 {
            let va = _mm512_maskz_loadu_epi16(km as u32, a as *const i16);
            if !second {
                return va;
            }
            let vb = _mm512_maskz_loadu_epi16(km as u32, b as *const i16);
            _mm512_inserti64x4(va, _mm512_castsi512_si256(vb), 1)
        } else {
            let va = _mm512_castsi512_si128(_mm512_maskz_loadu_epi8(km as u64, a as *const i8));
            let v = if second {
                let vb = _mm512_maskz_loadu_epi8(km as u64, b as *const i8);
                _mm256_inserti128_si256(_mm256_castsi128_si256(va), _mm512_castsi512_si128(vb), 1)
            } else {
                _mm256_zextsi128_si256(va)
            };
            _mm512_cvtepi8_epi16(v)
        }
    }
}
