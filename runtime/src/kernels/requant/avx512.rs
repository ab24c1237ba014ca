//! AVX-512 requantization of 16 channels per step (the `Avx512` path's groups): the formula
//! of [`super::requant_lean`], lane for lane, as `avx2.rs` computes it on 8, with two
//! shortcuts that give the same bits:
//! - a group whose left shifts are all 0 skips the saturating left shift (it is the identity
//!   there); the exporter's files have none (every multiplier below 1);
//! - with an output zero point of 0 (every int16 tensor) the `saturating_add(zp)` is the
//!   identity, so the clamp to ±2^24 that makes the plain add exact elsewhere is skipped.
//!
//! Where a block's multipliers are non-negative and its shifts right ones (every exporter
//! file's), [`decode`] decodes it 16 channels at a time and [`right16`] requantizes by one
//! 64-bit multiply-add and shift per lane instead.
//!
//! The store narrows with `vpmovsdw`/`vpmovsdb` (saturating), exact on values already clamped
//! to the output's range. Inlined into the `#[target_feature]` entries of `fast/avx512.rs` and
//! called only through an `Avx512` marker (which exists only where the CPU has AVX-512F/BW).

use super::BLOCK;
use crate::kernels::{Act, ChannelQuant, OutQuant};
use core::arch::x86_64::*;
use core::mem::MaybeUninit;

/// [`super::requant_lean`] on 16 channels per step; returns how many were done (a multiple
/// of 16).
///
/// # Safety
/// The CPU must have AVX-512F and AVX-512BW. Call it from such an entry (see `dot/avx2.rs`).
#[inline(always)]
pub(crate) unsafe fn lean16<B: Act>(
    acc: &[i32],
    m: &[i32],
    left: &[i32],
    right: &[i32],
    mask: &[i32],
    oq: &OutQuant,
    out: &mut [B],
) -> usize {
    let n = acc
        .len()
        .min(m.len())
        .min(left.len())
        .min(right.len())
        .min(mask.len())
        .min(out.len());
    let groups = n / 16;
    // SAFETY: AVX-512F/BW by the contract. Group g reads 16 i32 at `16 g` of each parameter
    // slice and writes 16 elements at element `16 g` of `out`; `16 g + 16 <= n`, at most every
    // slice's length.
    unsafe {
        #[inline(always)]
        unsafe fn ld(s: &[i32], g: usize) -> __m512i {
            // SAFETY: in range as the caller's block states; AVX-512F by `lean16`'s contract.
            unsafe { _mm512_loadu_si512(s.as_ptr().add(16 * g) as *const _) }
        }
        let nudge = _mm512_set1_epi64(1 << 30);
        let max = _mm512_set1_epi32(i32::MAX);
        let big = _mm512_set1_epi32(1 << 24);
        let one = _mm512_set1_epi32(1);
        let zp0 = oq.out_zp == 0;
        let (zp, lo, hi) = (
            _mm512_set1_epi32(oq.out_zp),
            _mm512_set1_epi32(oq.min),
            _mm512_set1_epi32(oq.max),
        );
        for g in 0..groups {
            let x = ld(acc, g);
            let (mv, l, r, mk) = (ld(m, g), ld(left, g), ld(right, g), ld(mask, g));
            let x1 = if _mm512_test_epi32_mask(l, l) == 0 {
                x
            } else {
                // saturating_mul(1 << left): where shifting back loses bits, MIN/MAX by sign.
                let sh = _mm512_sllv_epi32(x, l);
                let ok = _mm512_cmpeq_epi32_mask(_mm512_srav_epi32(sh, l), x);
                let sat = _mm512_xor_si512(_mm512_srai_epi32(x, 31), max);
                _mm512_mask_blend_epi32(ok, sat, sh)
            };
            // SRDHM: (x * m + 2^30) >> 31, even lanes in place, odd lanes shifted to the high
            // dword by `<< 1` (bits 31..62 of the 64-bit sum either way).
            let even = _mm512_mul_epi32(x1, mv);
            let odd = _mm512_mul_epi32(_mm512_srli_epi64(x1, 32), _mm512_srli_epi64(mv, 32));
            let even = _mm512_srli_epi64(_mm512_add_epi64(even, nudge), 31);
            let odd = _mm512_slli_epi64(_mm512_add_epi64(odd, nudge), 1);
            let y = _mm512_mask_blend_epi32(0xAAAA, even, odd);
            // Rounding divide by 2^right.
            let q = _mm512_srav_epi32(y, r);
            let rem = _mm512_and_si512(y, mk);
            let thr = _mm512_sub_epi32(_mm512_srai_epi32(mk, 1), _mm512_srai_epi32(y, 31));
            let q = _mm512_mask_add_epi32(q, _mm512_cmpgt_epi32_mask(rem, thr), q, one);
            let q = if zp0 {
                q
            } else {
                let q = _mm512_min_epi32(
                    _mm512_max_epi32(q, _mm512_sub_epi32(_mm512_setzero_si512(), big)),
                    big,
                );
                _mm512_add_epi32(q, zp)
            };
            let q = _mm512_min_epi32(_mm512_max_epi32(q, lo), hi);
            let dst = out.as_mut_ptr().add(16 * g);
            if B::MAX > 127 {
                _mm256_storeu_si256(dst as *mut __m256i, _mm512_cvtsepi32_epi16(q));
            } else {
                _mm_storeu_si128(dst as *mut __m128i, _mm512_cvtsepi32_epi8(q));
            }
        }
    }
    groups * 16
}

/// One block's channels decoded for [`right16`]: per channel the multiplier `m`, the 64-bit
/// nudge `k = 2^30 + [e >= 1] 2^(30 + e)`, the shift `31 + e` and the sign term `[e >= 1]
/// 2^31`, where `e = min(-shift, 31)` is the right shift. Group `g` of 16 channels holds 64
/// entries from `64 g`: for each of the four (at [`M`], [`K`], [`S`], [`SM`]) a vector of the
/// group's even channels' 64-bit lanes, then one of its odd channels' (the order `vpmuldq`
/// reads them in).
pub(crate) struct Wide {
    p: [MaybeUninit<i64>; 4 * BLOCK],
}

/// Offsets of the four parameters within a [`Wide`] group (side by side: a group's eight
/// loads read one run of 512 bytes).
const M: usize = 0;
const K: usize = 16;
const S: usize = 32;
const SM: usize = 48;

impl Wide {
    pub(crate) const fn new() -> Wide {
        Wide {
            p: [MaybeUninit::uninit(); 4 * BLOCK],
        }
    }
}

/// Decodes channels `c0..c0 + len` of `q` (`len <= BLOCK`, `q` covering them) into `w`, 16
/// at a time (the last group's lanes past `len` as multiplier 0, shift 0); false where one
/// has a negative multiplier or a left shift ([`right16`]'s formula does not cover it).
///
/// # Safety
/// The CPU must have AVX-512F and AVX-512BW. Call it from such an entry.
#[inline(always)]
pub(crate) unsafe fn decode(q: &ChannelQuant<'_>, c0: usize, len: usize, w: &mut Wide) -> bool {
    assert!(len <= BLOCK && q.covers(c0 + len));
    // SAFETY: AVX-512F/BW by the contract. Group g reads the multipliers' bytes `4 (c0 + 16 g
    // + i)..` and the shifts' `c0 + 16 g + i` for the lanes `i` of its mask only (`16 g + i <
    // len`, covered as asserted; masked-off lanes are not read) and writes 16 entries at `16 g`
    // of each array, `16 g + 16 <= BLOCK`.
    unsafe {
        let zero = _mm512_setzero_si512();
        let (low, thirty_one) = (_mm512_set1_epi64(0xFFFF_FFFF), _mm512_set1_epi64(31));
        let (half, sign) = (_mm512_set1_epi64(1 << 30), _mm512_set1_epi64(1 << 31));
        let one = _mm512_set1_epi64(1);
        for g in 0..len.div_ceil(16) {
            let lanes = (len - 16 * g).min(16);
            let km = ((1u32 << lanes) - 1) as u16;
            let c = c0 + 16 * g;
            let mv = _mm512_maskz_loadu_epi32(km, q.multiplier.as_ptr().add(4 * c) as *const i32);
            let sb = _mm512_maskz_loadu_epi8(km as u64, q.shift.as_ptr().add(c) as *const i8);
            let sv = _mm512_cvtepi8_epi32(_mm512_castsi512_si128(sb));
            if _mm512_cmplt_epi32_mask(mv, zero) | _mm512_cmpgt_epi32_mask(sv, zero) != 0 {
                return false;
            }
            let e = _mm512_min_epi32(_mm512_sub_epi32(zero, sv), _mm512_set1_epi32(31));
            let halves = [
                (_mm512_and_si512(e, low), mv),
                (_mm512_srli_epi64(e, 32), _mm512_srli_epi64(mv, 32)),
            ];
            for (h, (eh, mh)) in halves.into_iter().enumerate() {
                let right = _mm512_cmpgt_epi64_mask(eh, zero);
                let shift = _mm512_add_epi64(eh, thirty_one);
                let big = _mm512_sllv_epi64(one, _mm512_sub_epi64(shift, one));
                let k = _mm512_add_epi64(half, _mm512_maskz_mov_epi64(right, big));
                let at = 64 * g + 8 * h;
                let mut st = |field: usize, v: __m512i| {
                    _mm512_storeu_si512(w.p.as_mut_ptr().add(at + field) as *mut _, v)
                };
                st(M, mh);
                st(K, k);
                st(S, shift);
                st(SM, _mm512_maskz_mov_epi64(right, sign));
            }
        }
    }
    true
}

/// The clamped codes of `quant::requant` for `acc` (channels `k..k + acc.len()` of `w`'s
/// block, `k` a multiple of 16, every one decoded) into `out`: per lane one 64-bit
/// multiply-add and one arithmetic shift, `floor((acc m + k - [acc < 0] sm) / 2^s)`, which
/// is SRDHM and the rounding divide by `2^e` in one (the derivation at
/// [`super::requant_dsp`] and [`super::MbqmRight`], where `[acc < 0]` stands for `[y < 0]`
/// from `e = 1`; `e = 0` is SRDHM alone). About 12 vector instructions a group of 16 where
/// [`lean16`]'s two-step formula takes 21; the last partial group is masked.
///
/// # Safety
/// The CPU must have AVX-512F and AVX-512BW (an `Avx512` entry); `w` decoded by [`decode`]
/// for at least `k + acc.len()` channels rounded up to 16.
#[inline(always)]
pub(crate) unsafe fn right16<B: Act>(
    acc: &[i32],
    w: &Wide,
    k: usize,
    oq: &OutQuant,
    out: &mut [B],
) {
    let n = acc.len().min(out.len());
    assert!(k.is_multiple_of(16) && k + n.div_ceil(16) * 16 <= BLOCK);
    // SAFETY: AVX-512F/BW by the contract. Group g reads and writes the lanes of its mask
    // (`16 g + i < n`: inside `acc` and `out`) and reads 16 entries at `k + 16 g` of each of
    // `w`'s arrays, inside BLOCK (asserted) and decoded (the contract).
    unsafe {
        let o = Out16::new::<B>(oq);
        for g in 0..n.div_ceil(16) {
            let lanes = (n - 16 * g).min(16);
            let km = lanes_mask(lanes);
            // A masked load is not forwarded the kernel's store of these sums just before
            // (it waits for the store to reach the cache): whole groups load plainly.
            let x = match lanes {
                16 => _mm512_loadu_si512(acc.as_ptr().add(16 * g) as *const _),
                _ => _mm512_maskz_loadu_epi32(km, acc.as_ptr().add(16 * g)),
            };
            let p = Group16::load(w, k + 16 * g);
            o.store(p.mbqm(x), out.as_mut_ptr().add(16 * g), km);
        }
    }
}

/// The mask of the first `lanes` (at most 16) of 16.
#[inline(always)]
pub(crate) fn lanes_mask(lanes: usize) -> u16 {
    match lanes {
        16.. => u16::MAX,
        _ => ((1u32 << lanes) - 1) as u16,
    }
}

/// One group of 16 channels of a [`Wide`] block in registers: loaded once, it requantizes
/// those channels for every pixel of a row or a tile (eight loads a group, not a pixel).
#[derive(Clone, Copy)]
pub(crate) struct Group16 {
    even: [__m512i; 4],
    odd: [__m512i; 4],
}

impl Group16 {
    /// Channels `k..k + 16` of `w`'s block (`k` a multiple of 16).
    ///
    /// # Safety
    /// The CPU must have AVX-512F; `w` decoded by [`decode`] for at least `k + 16` channels
    /// rounded up to 16, `k + 16 <= BLOCK`.
    #[inline(always)]
    pub(crate) unsafe fn load(w: &Wide, k: usize) -> Group16 {
        debug_assert!(k.is_multiple_of(16) && k + 16 <= BLOCK);
        // SAFETY: entries `4 k..4 k + 64` of `w.p`, decoded by the contract.
        unsafe {
            let ld = |at: usize| _mm512_loadu_si512(w.p.as_ptr().add(at) as *const _);
            let lanes_of = |at: usize| [ld(at + M), ld(at + K), ld(at + S), ld(at + SM)];
            Group16 {
                even: lanes_of(4 * k),
                odd: lanes_of(4 * k + 8),
            }
        }
    }

    /// `quant::mbqm` of each of the group's 16 channels' sums `x` (before the zero point and
    /// the clamp).
    ///
    /// # Safety
    /// The CPU must have AVX-512F.
    #[inline(always)]
    pub(crate) unsafe fn mbqm(&self, x: __m512i) -> __m512i {
        // SAFETY: AVX-512F by the contract; register-only.
        unsafe { mbqm16(x, self.even, self.odd) }
    }
}

/// The output side of a requantization on 16 lanes: the zero point, the clamp and the
/// narrowing store to `B`, its constants in registers.
#[derive(Clone, Copy)]
pub(crate) struct Out16 {
    zp: __m512i,
    big: __m512i,
    lo: __m512i,
    hi: __m512i,
    has_zp: bool,
    clamp_lo: bool,
    clamp_hi: bool,
    wide: bool,
}

impl Out16 {
    /// For outputs of type `B` quantized as `oq`.
    ///
    /// # Safety
    /// The CPU must have AVX-512F.
    #[inline(always)]
    pub(crate) unsafe fn new<B: Act>(oq: &OutQuant) -> Out16 {
        // SAFETY: AVX-512F by the contract; register-only.
        unsafe {
            Out16 {
                zp: _mm512_set1_epi32(oq.out_zp),
                big: _mm512_set1_epi32(1 << 24),
                lo: _mm512_set1_epi32(oq.min),
                hi: _mm512_set1_epi32(oq.max),
                has_zp: oq.out_zp != 0,
                // The narrowing store saturates to the output type: a clamp to its own range
                // is it.
                clamp_lo: oq.min > B::MIN,
                clamp_hi: oq.max < B::MAX,
                wide: B::MAX > 127,
            }
        }
    }

    /// `q.saturating_add(zp).clamp(min, max)` on each lane, stored as `B` to the lanes of
    /// `km` from `dst`.
    ///
    /// # Safety
    /// The CPU must have AVX-512F/BW; `dst + i` writable for each bit `i` of `km`, `B` the
    /// type [`Out16::new`] was given.
    #[inline(always)]
    pub(crate) unsafe fn store<B: Act>(&self, q: __m512i, dst: *mut B, km: u16) {
        // SAFETY: AVX-512F/BW by the contract; the stores write the lanes of `km` only (all 16
        // for a whole mask), each writable by the contract.
        unsafe {
            let mut q = q;
            if self.has_zp {
                // saturating_add(zp) then the clamp: clamping to ±2^24 first is the same.
                let nbig = _mm512_sub_epi32(_mm512_setzero_si512(), self.big);
                q = _mm512_add_epi32(
                    _mm512_min_epi32(_mm512_max_epi32(q, nbig), self.big),
                    self.zp,
                );
            }
            if self.clamp_lo {
                q = _mm512_max_epi32(q, self.lo);
            }
            if self.clamp_hi {
                q = _mm512_min_epi32(q, self.hi);
            }
            match (self.wide, km == u16::MAX) {
                (true, true) => _mm256_storeu_si256(dst as *mut __m256i, _mm512_cvtsepi32_epi16(q)),
                (true, false) => _mm512_mask_cvtsepi32_storeu_epi16(dst as *mut i16, km, q),
                (false, true) => _mm_storeu_si128(dst as *mut __m128i, _mm512_cvtsepi32_epi8(q)),
                (false, false) => _mm512_mask_cvtsepi32_storeu_epi8(dst as *mut i8, km, q),
            }
        }
    }
}

/// `quant::mbqm(x, m, s)` on 16 lanes for one multiplier `m >= 0` and a right shift (`s <=
/// 0`), broadcast: [`right16`]'s formula (the int16 ADD's three rescalings).
#[derive(Clone, Copy)]
pub(crate) struct Rescale16 {
    m: __m512i,
    k: __m512i,
    s: __m512i,
    sm: __m512i,
}

impl Rescale16 {
    /// The rescaling, or `None` outside the formula's domain (a negative multiplier, a left
    /// shift).
    ///
    /// # Safety
    /// The CPU must have AVX-512F (an `Avx512` entry).
    #[inline(always)]
    pub(crate) unsafe fn new(m: i32, s: i32) -> Option<Rescale16> {
        if m < 0 || s > 0 {
            return None;
        }
        let e = (-s).min(31) as i64;
        let (k, sm) = match e {
            0 => (1i64 << 30, 0),
            _ => ((1i64 << 30) + (1i64 << (30 + e)), 1i64 << 31),
        };
        // SAFETY: AVX-512F by the contract; register-only.
        unsafe {
            Some(Rescale16 {
                m: _mm512_set1_epi64(m as i64),
                k: _mm512_set1_epi64(k),
                s: _mm512_set1_epi64(31 + e),
                sm: _mm512_set1_epi64(sm),
            })
        }
    }

    /// `quant::mbqm` of each lane of `x`.
    ///
    /// # Safety
    /// The CPU must have AVX-512F (an `Avx512` entry).
    #[inline(always)]
    pub(crate) unsafe fn apply(&self, x: __m512i) -> __m512i {
        // SAFETY: AVX-512F by the contract; register-only.
        unsafe {
            let p = [self.m, self.k, self.s, self.sm];
            mbqm16(x, p, p)
        }
    }
}

/// [`right16`]'s formula on the 16 lanes of `x`: `even` and `odd` each `[m, k, s, sm]` as
/// 64-bit lanes for the even and the odd lanes of `x` (the multiplier in each lane's low
/// dword). Per half one `vpmuldq`, the nudge and one `vpsravq`; the odd lanes' results are
/// shuffled back into place.
///
/// # Safety
/// The CPU must have AVX-512F (an `Avx512` entry).
#[inline(always)]
unsafe fn mbqm16(x: __m512i, even: [__m512i; 4], odd: [__m512i; 4]) -> __m512i {
    // SAFETY: AVX-512F by the contract; register-only.
    unsafe {
        let half = |x: __m512i, [m, k, s, sm]: [__m512i; 4]| {
            let p = _mm512_mul_epi32(x, m);
            _mm512_srav_epi64(
                _mm512_add_epi64(p, _mm512_sub_epi64(k, _mm512_and_si512(x, sm))),
                s,
            )
        };
        // The odd lanes' sums into the low dwords (`vpmuldq` reads those): a shuffle rather
        // than a shift, which would compete with the multiplies for port 0.
        let xo = _mm512_shuffle_epi32(x, _MM_PERM_DDBB);
        // The odd lanes' results (low dwords of their half) into the odd lanes.
        _mm512_mask_shuffle_epi32(half(x, even), 0xAAAA, half(xo, odd), _MM_PERM_CCAA)
    }
}
