//! AVX-512 VNNI dense layers with few output rows (the fully connected layers: one; the
//! temporal Conv1d: one per output step) by `vpdpbusd`, unsigned activation bytes against
//! signed weight bytes, 64 multiply-adds an instruction, on weights prepared once
//! ([`prepare`]) with 16 output channels side by side: block `b`, input group `g` is 64
//! bytes, `w[16 b + j][4 g + i]` at byte `4 j + i`, the order `vpdpbusd` reads them in
//! (channel `j`'s four inputs in dword `j`). A broadcast of four activation bytes then feeds
//! 16 channels at once, and no sum is ever reduced across lanes; the file's rows, by
//! contrast, need a horizontal sum per channel and their int8 widened per use.
//!
//! Activations become unsigned bytes by flipping their sign bit: an int8 code `x` gives
//! `u = x + 128` and `Σ (x - zp) w = Σ u w - (128 + zp) Σ w`; an int16 one (zero point 0)
//! `u = x + 32768 = 256 h + l` in two byte planes, `Σ x w = Σ l w + 256 Σ h w - 32768 Σ w`.
//! The per-channel `Σ w` is prepared with the weights; every sum is exact in wrapping i32
//! (`dot`'s contract), so the results are the reference's bits.
//!
//! A layer qualifies where each output row's receptive field is one run of its input: a
//! one-column window over a one-column input ([`takes`]: Conv1d's `[T, C]`, a fully
//! connected layer as `[1, n]`). Padding rows hold the zero point, whose terms the
//! correction cancels, as the reference's skipped taps add nothing.

use super::Avx512;
use crate::kernels::requant::{ChannelParams, BLOCK};
use crate::kernels::{Act, ChannelQuant, ConvShape, OutQuant};
use core::arch::x86_64::*;
use core::mem::MaybeUninit;

/// Bytes of each activation plane (on the stack): the padded input, whole groups of four.
const PLANE: usize = 4096;
/// Most output channels (the sums of up to three rows on the stack).
pub(super) const COUT: usize = 1024;

/// Whether [`conv`] takes `s`: a one-column window over a one-column input whose padded
/// input fits a plane, at most [`COUT`] channels.
pub fn takes(s: &ConvShape) -> bool {
    s.w == 1
        && s.wo == 1
        && s.kw == 1
        && s.pad_w == 0
        && s.stride > 0
        && s.ho > 0
        && s.kh > 0
        && s.cin > 0
        && (1..=COUT).contains(&s.cout)
        && padded_rows(s) * s.cin + 4 <= PLANE
}

/// Rows of the padded input the windows reach.
pub(super) fn padded_rows(s: &ConvShape) -> usize {
    (s.ho - 1) * s.stride + s.kh
}

/// Groups of four inputs in a field: one run of the field for [`takes`]' layers, else per
/// kernel row (`kh` runs of `ceil(kw cin / 4)`: each row is a run of the padded input,
/// `vnni_window.rs`); and blocks of 16 channels.
pub(super) fn groups(s: &ConvShape) -> usize {
    match takes(s) {
        true => (s.kh * s.cin).div_ceil(4),
        false => s.kh * row_groups(s),
    }
}
pub(super) fn row_groups(s: &ConvShape) -> usize {
    (s.kw * s.cin).div_ceil(4)
}
pub(super) fn blocks(s: &ConvShape) -> usize {
    s.cout.div_ceil(16)
}

/// Blocks whose weights are interleaved group by group: a sweep of 4 (or 8) blocks then
/// reads one (or two) sequential streams rather than one per block, which the prefetchers
/// follow better (the 1280 -> 512 layer streams 655 KB a step).
const QUAD: usize = 4;

/// Where block `b` of `nb` starts in the prepared weights (bytes; its group 0) and the
/// bytes between its groups: blocks go in regions of [`QUAD`] (the last one of `nb % 4`),
/// each region's blocks side by side within each group.
pub(super) fn block_at(nb: usize, groups: usize, b: usize) -> (usize, usize) {
    let q0 = b / QUAD * QUAD;
    let width = (nb - q0).min(QUAD);
    (q0 * groups * 64 + (b - q0) * 64, width * 64)
}

/// The i16 entries [`prepare`] writes for `s` (0 where neither [`conv`] nor
/// `vnni_window::conv` takes it): each block's 16 weight sums (i32), then the weights,
/// block by block, group by group.
pub fn entries(s: &ConvShape) -> usize {
    match takes(s) || super::vnni_window::takes(s) {
        true => blocks(s) * (32 + 32 * groups(s)),
        false => 0,
    }
}

/// The weights of `s` (rows `w`, `[cout][kh][kw][cin]`) prepared into `out` ([`entries`]
/// long; block by block as [`block_at`] places them), zeros past each group's inputs and
/// the channels.
pub fn prepare(s: &ConvShape, w: &[i8], out: &mut [i16]) {
    let n = entries(s);
    if n == 0 {
        return;
    }
    let out = &mut out[..n];
    out.fill(0);
    // SAFETY: the bytes of `out` (initialised i16, any bit pattern valid for u8 and back).
    let bytes = unsafe { core::slice::from_raw_parts_mut(out.as_mut_ptr() as *mut u8, 2 * n) };
    let (span, g) = (s.kw * s.cin, groups(s));
    let field = s.kh * span;
    let whole = takes(s);
    // Input `f` of the field: its group and its byte in the group.
    let at = |f: usize| match whole {
        true => (f / 4, f % 4),
        false => {
            let (ky, i) = (f / span, f % span);
            (ky * row_groups(s) + i / 4, i % 4)
        }
    };
    let (sums, wb) = bytes.split_at_mut(64 * blocks(s));
    for co in 0..s.cout {
        let row = &w[co * field..][..field];
        let sum: i32 = row.iter().map(|&v| v as i32).sum();
        sums[4 * co..4 * co + 4].copy_from_slice(&sum.to_le_bytes());
        let (b, j) = (co / 16, co % 16);
        for (f, &v) in row.iter().enumerate() {
            let (gi, i) = at(f);
            let (at, gstride) = block_at(blocks(s), g, b);
            wb[at + gi * gstride + 4 * j + i] = v as u8;
        }
    }
}

/// Channels `c0..c0 + base.len()`'s biases with the zero point's correction, `bias - flip Σ
/// w`, from their prepared weight sums `sums` (one little-endian i32 a channel, whole blocks
/// of 16), 16 channels at a time: for the VNNI kernels `flip` is the sign flip (32768 for
/// int16 inputs, `128 + zp` for int8), for the depthwise one the input's zero point.
///
/// # Safety
/// The CPU must have AVX-512F/BW; call it from such an entry. `q` covers `c0 + base.len()`
/// channels and `sums` holds `4 * 16 * ceil(base.len() / 16)` bytes.
#[inline(always)]
pub(super) unsafe fn corrected_biases(
    q: &ChannelQuant<'_>,
    c0: usize,
    sums: &[u8],
    flip: i32,
    base: &mut [i32],
) {
    let n = base.len();
    assert!(q.bias.len() >= 4 * (c0 + n) && sums.len() >= 64 * n.div_ceil(16));
    // SAFETY: AVX-512F/BW by the contract. Group g reads 64 bytes of `sums` at `64 g` (inside,
    // asserted) and the biases of its lanes below `n` from channel `c0 + 16 g` (inside,
    // asserted), and writes `base` at those lanes only (the mask).
    unsafe {
        let fv = _mm512_set1_epi32(flip);
        let bias = q.bias.as_ptr().add(4 * c0);
        for g in 0..n.div_ceil(16) {
            let km = crate::kernels::requant::avx512::lanes_mask(n - 16 * g);
            let sv = _mm512_loadu_si512(sums.as_ptr().add(64 * g) as *const _);
            let bv = _mm512_maskz_loadu_epi32(km, bias.add(64 * g) as *const i32);
            let v = _mm512_sub_epi32(bv, _mm512_mullo_epi32(fv, sv));
            _mm512_mask_storeu_epi32(base.as_mut_ptr().add(16 * g), km, v);
        }
    }
}

/// The layer `s` on its prepared weights `wt`, or `false` (nothing written) for a shape or
/// input it does not take (an int16 zero point other than 0).
///
/// # Safety
/// The CPU must have AVX-512F/BW/VNNI (the caller holds an [`Avx512`]); call it from an
/// entry compiled with them.
#[inline(always)]
pub(super) unsafe fn conv<A: Act, B: Act>(
    isa: Avx512,
    s: &ConvShape,
    x: &[A],
    wt: &[i16],
    q: &ChannelQuant<'_>,
    oq: &OutQuant,
    out: &mut [B],
) -> bool {
    let wide = A::as_i16(x).is_some();
    if !takes(s)
        || wt.len() < entries(s)
        || (wide && oq.in_zp != 0)
        || x.len() < s.in_len()
        || out.len() < s.out_len()
        || !q.covers(s.cout)
    {
        return false;
    }
    let (g, nb) = (groups(s), blocks(s));
    // SAFETY: the prepared entries' bytes, as `prepare` wrote them (checked long enough).
    let wb = unsafe { core::slice::from_raw_parts(wt.as_ptr() as *const u8, 2 * entries(s)) };
    let (sums, wb) = wb.split_at(64 * nb);
    let mut lo = MaybeUninit::<[u8; PLANE]>::uninit();
    let mut hi = MaybeUninit::<[u8; PLANE]>::uninit();
    let len = padded_rows(s) * s.cin + 4;
    // SAFETY: `len <= PLANE` (`takes`); `planes` writes all `len` bytes of each plane.
    let (lo, hi) = unsafe {
        let lo = core::slice::from_raw_parts_mut(lo.as_mut_ptr() as *mut u8, len);
        let hi = core::slice::from_raw_parts_mut(hi.as_mut_ptr() as *mut u8, len);
        byte_planes(s, x, oq.in_zp, (padded_rows(s), 1), lo, Some(hi));
        (&*lo, &*hi)
    };
    // The biases and sums on the stack are written before they are read, so not zeroed (a
    // 16 KiB fill per call cost about a microsecond a step over the layers).
    let mut base = MaybeUninit::<[i32; COUT + 16]>::uninit();
    let flip = match wide {
        true => 32768i32,
        false => 128i32.wrapping_add(oq.in_zp),
    };
    // SAFETY: `16 nb <= COUT + 16` elements, all written here (the padding channels 0).
    let base: &[i32] = unsafe {
        let b = core::slice::from_raw_parts_mut(base.as_mut_ptr() as *mut i32, 16 * nb);
        b[s.cout..].fill(0);
        // `q` covers `cout` (checked above), `sums` holds the layer's blocks.
        corrected_biases(q, 0, sums, flip, &mut b[..s.cout]);
        b
    };
    let mut rq = ChannelParams::new();
    let mut acc = MaybeUninit::<[[i32; COUT + 16]; 3]>::uninit();
    let ap = acc.as_mut_ptr() as *mut i32;
    let row_step = s.stride * s.cin;
    let p = Planes {
        lo: lo.as_ptr(),
        hi: hi.as_ptr(),
        step: row_step,
        groups: g,
        blocks: nb,
        w: wb.as_ptr(),
        base,
    };
    let mut r = 0;
    while r < s.ho {
        let n = (s.ho - r).min(3);
        let at = r * row_step;
        // SAFETY: AVX-512 VNNI by the contract; rows `r..r + n` read `4 g` bytes from
        // `at + k row_step` (`k < n`), inside the `len` written plane bytes (the last row's
        // field ends at `padded_rows * cin`, at most 3 bytes short of the groups' end); the
        // weights `64 g nb` bytes of `wb`.
        unsafe {
            match (n, wide) {
                (1, false) => rows::<1, 1>(&p, at, nb, ap),
                (1, true) => rows::<1, 2>(&p, at, nb, ap),
                (2, false) => rows::<2, 1>(&p, at, nb, ap),
                (2, true) => rows::<2, 2>(&p, at, nb, ap),
                (_, false) => rows::<3, 1>(&p, at, nb, ap),
                (_, true) => rows::<3, 2>(&p, at, nb, ap),
            }
        }
        for k in 0..n {
            // SAFETY: the sweeps wrote row `k`'s `16 nb` sums.
            let a = unsafe { core::slice::from_raw_parts(ap.add(k * (COUT + 16)), 16 * nb) };
            let o = &mut out[(r + k) * s.cout..][..s.cout];
            for c0 in (0..s.cout).step_by(BLOCK) {
                let nc = (s.cout - c0).min(BLOCK);
                rq.apply(isa, q, c0, s.cout, &a[c0..c0 + nc], oq, &mut o[c0..]);
            }
        }
        r += n;
    }
    true
}

/// Writes the input of `s` padded to `hp` rows of `wp` columns (of `cin`) as unsigned bytes:
/// int8 `x + 128` into `lo`; int16 `x + 32768` split into `lo` (low bytes) and `hi` (high,
/// where given; an int16 input needs it). The padding, and every byte past the padded rows
/// (the groups' overhang), the zero point's; `hi` written whole for either type.
/// Shared by this file's one-column layers (`wp = 1`) and `vnni_window.rs`.
#[inline(always)]
pub(super) fn byte_planes<A: Act>(
    s: &ConvShape,
    x: &[A],
    zp: i32,
    (hp, wp): (usize, usize),
    lo: &mut [u8],
    mut hi: Option<&mut [u8]>,
) {
    let u = |v: i32| match A::as_i16(x).is_some() {
        true => (v as u16 ^ 0x8000) as u32,
        false => (v as u8 ^ 0x80) as u32,
    };
    lo.fill(u(zp) as u8);
    if let Some(hi) = hi.as_deref_mut() {
        hi.fill((u(zp) >> 8) as u8);
    }
    let row = wp * s.cin;
    let (c0, c1) = (s.pad_w.min(wp), (s.pad_w + s.w).min(wp));
    if c0 >= c1 || row == 0 {
        return;
    }
    for py in s.pad_h..(s.pad_h + s.h).min(hp) {
        let iy = py - s.pad_h;
        let src = &x[(iy * s.w + c0 - s.pad_w) * s.cin..][..(c1 - c0) * s.cin];
        let at = py * row + c0 * s.cin;
        let l = &mut lo[at..at + src.len()];
        if let Some(x8) = A::as_i8(src) {
            for (l, v) in l.iter_mut().zip(x8) {
                *l = *v as u8 ^ 0x80;
            }
        } else if let (Some(x16), Some(hi)) = (A::as_i16(src), hi.as_deref_mut()) {
            let h = &mut hi[at..at + src.len()];
            for ((l, h), v) in l.iter_mut().zip(h.iter_mut()).zip(x16) {
                let u = *v as u16 ^ 0x8000;
                (*l, *h) = (u as u8, (u >> 8) as u8);
            }
        }
    }
}

/// What [`rows`] reads: the planes, the bytes between output rows' fields, the groups of
/// a field, the blocks, the prepared weights and the corrected biases.
struct Planes<'a> {
    lo: *const u8,
    hi: *const u8,
    step: usize,
    groups: usize,
    blocks: usize,
    w: *const u8,
    base: &'a [i32],
}

/// The sums of `R` output rows (fields at `at + k step` in the planes; `P` planes) over all
/// `nb` blocks into row `k` of `acc` (rows `COUT + 16` apart): blocks in sweeps of as many
/// as the registers hold.
///
/// # Safety
/// AVX-512F/BW/VNNI; the reads in range as [`conv`] states; `acc` valid for writes of `R`
/// rows of `COUT + 16`.
#[inline(always)]
unsafe fn rows<const R: usize, const P: usize>(
    p: &Planes<'_>,
    at: usize,
    nb: usize,
    acc: *mut i32,
) {
    let mut b = 0;
    // SAFETY: as the caller states.
    unsafe {
        if R * P <= 3 {
            while b + 8 <= nb {
                sweep::<R, P, 8>(p, at, b, acc);
                b += 8;
            }
        }
        while b + 4 <= nb {
            sweep::<R, P, 4>(p, at, b, acc);
            b += 4;
        }
        while b + 2 <= nb {
            sweep::<R, P, 2>(p, at, b, acc);
            b += 2;
        }
        while b < nb {
            sweep::<R, P, 1>(p, at, b, acc);
            b += 1;
        }
    }
}

/// Blocks `b0..b0 + NB` of `R` rows over the whole field, the sums in registers (`R P NB`
/// of them), then combined with the corrected biases into `acc`.
///
/// # Safety
/// As [`rows`]; `b0 + NB <= nb`.
#[inline(always)]
// The register tile is indexed `[row][plane][block]` across three arrays at once.
#[allow(clippy::needless_range_loop)]
unsafe fn sweep<const R: usize, const P: usize, const NB: usize>(
    p: &Planes<'_>,
    at: usize,
    b0: usize,
    acc: *mut i32,
) {
    // SAFETY: as the caller states: group `g` of row `k` is 4 bytes at `at + k step + 4 g`
    // of each plane, the weights of block `b`, group `g` 64 bytes where `block_at` says.
    unsafe {
        let mut s = [[[_mm512_setzero_si512(); NB]; P]; R];
        let planes = [p.lo, p.hi];
        let mut wp = [p.w; NB];
        let mut gs = [0usize; NB];
        for (b, (w, g)) in wp.iter_mut().zip(&mut gs).enumerate() {
            let (at, gstride) = block_at(p.blocks, p.groups, b0 + b);
            (*w, *g) = (p.w.add(at), gstride);
        }
        for g in 0..p.groups {
            let mut x = [[_mm512_setzero_si512(); P]; R];
            for (k, xk) in x.iter_mut().enumerate() {
                for (pl, v) in xk.iter_mut().enumerate() {
                    let src = planes[pl].add(at + k * p.step + 4 * g) as *const i32;
                    *v = _mm512_set1_epi32(src.read_unaligned());
                }
            }
            for b in 0..NB {
                let w = _mm512_loadu_si512(wp[b].add(g * gs[b]) as *const _);
                for k in 0..R {
                    for pl in 0..P {
                        s[k][pl][b] = _mm512_dpbusd_epi32(s[k][pl][b], x[k][pl], w);
                    }
                }
            }
        }
        for (k, sk) in s.iter().enumerate() {
            for b in 0..NB {
                let c = 16 * (b0 + b);
                let mut v = _mm512_add_epi32(
                    sk[0][b],
                    _mm512_loadu_si512(p.base.as_ptr().add(c) as *const _),
                );
                if P == 2 {
                    v = _mm512_add_epi32(v, _mm512_slli_epi32(sk[P - 1][b], 8));
                }
                _mm512_storeu_si512(acc.add(k * (COUT + 16) + c) as *mut _, v);
            }
        }
    }
}
