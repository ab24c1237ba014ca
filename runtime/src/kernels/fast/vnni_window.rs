//! AVX-512 VNNI dense convolutions on int8 activations (the stem on the frame, every dense
//! layer of an int8 policy): `vpdpbusd` of four activation bytes, broadcast, against 16
//! channels' weights (`vnni.rs`'s layout, grouped per kernel row), 16 output pixels of a
//! row at a time with their sums in 16 registers. The input is first written once as a
//! plane of unsigned bytes (`x + 128`) padded on every side with the zero point's, so each
//! pixel's kernel row is one run of the plane: a group of four is a 4-byte load at a fixed
//! offset from the pixel (no patches, no borders). A row's last group may read up to three
//! bytes past the row (the next pixel's or the plane's slack), which meet zero weights.
//!
//! `Σ (x - zp) w = Σ u w - (128 + zp) Σ w` exactly in wrapping i32, the correction folded
//! into the biases once per call (`vnni::corrected_biases`), and the padding, `u(zp)`,
//! cancels: the reference's bits. Where the channels' multipliers and shifts allow (every
//! exporter file's) a sweep's sums are requantized in registers (`requant/avx512.rs`'s
//! one-multiply formula, the block's parameters loaded once a sweep).

use super::vnni::{block_at, blocks, byte_planes, corrected_biases, groups, row_groups, COUT};
use super::Avx512;
use crate::kernels::dot::transposed::ROW;
use crate::kernels::requant::avx512::{lanes_mask, Group16, Out16};
use crate::kernels::requant::{ChannelParams, BLOCK};
use crate::kernels::{Act, ChannelQuant, ConvShape, OutQuant};
use core::arch::x86_64::*;
use core::mem::MaybeUninit;

/// Bytes of the padded input plane (on the stack): the paper's stem (66 x 66 x 3) fits.
const PLANE: usize = 16 * 1024;
/// Most groups of four in a field (the group offsets on the stack).
const GROUPS: usize = 256;
/// Output pixels a sweep sums together (one register each).
const PX: usize = 16;

/// Rows and columns of the padded input the windows reach.
fn padded(s: &ConvShape) -> (usize, usize) {
    ((s.ho - 1) * s.stride + s.kh, (s.wo - 1) * s.stride + s.kw)
}

/// Whether [`conv`] takes `s` (with int8 activations): a dense window whose padded input
/// fits the plane, at most [`GROUPS`] groups and [`COUT`] channels; not a one-column layer
/// (`vnni::conv` takes those).
pub fn takes(s: &ConvShape) -> bool {
    if s.ho == 0 || s.wo == 0 || s.kh == 0 || s.kw == 0 || s.cin == 0 || s.stride == 0 {
        return false;
    }
    let (hp, wp) = padded(s);
    !super::vnni::takes(s)
        && (1..=COUT).contains(&s.cout)
        && s.kh * row_groups(s) <= GROUPS
        && hp * wp * s.cin + 4 <= PLANE
}

/// The convolution `s` on its prepared weights `wt` (`vnni::prepare`'s), or `false`
/// (nothing written) for int16 activations or a shape it does not take.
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
    let n = super::vnni::entries(s);
    let Some(x8) = A::as_i8(x) else { return false };
    if !takes(s)
        || n == 0
        || wt.len() < n
        || x8.len() < s.in_len()
        || out.len() < s.out_len()
        || !q.covers(s.cout)
    {
        return false;
    }
    let (hp, wp) = padded(s);
    let (g, nb) = (groups(s), blocks(s));
    // SAFETY: the prepared entries' bytes, as `vnni::prepare` wrote them (checked long
    // enough).
    let wb = unsafe { core::slice::from_raw_parts(wt.as_ptr() as *const u8, 2 * n) };
    let (sums, wb) = wb.split_at(64 * nb);
    let mut plane = MaybeUninit::<[u8; PLANE]>::uninit();
    let len = hp * wp * s.cin + 4;
    // SAFETY: `len <= PLANE` (`takes`); `byte_planes` writes all `len` bytes.
    let plane = unsafe {
        let p = core::slice::from_raw_parts_mut(plane.as_mut_ptr() as *mut u8, len);
        byte_planes(s, x8, oq.in_zp, (hp, wp), p, None);
        &*p
    };
    let mut base = [0i32; COUT + 16];
    // SAFETY: AVX-512F/BW by the contract; `q` covers `cout` (checked above), `sums` holds
    // the layer's blocks.
    unsafe {
        corrected_biases(
            q,
            0,
            sums,
            128i32.wrapping_add(oq.in_zp),
            &mut base[..s.cout],
        )
    };
    // Group `(ky, j)`'s offset from its pixel's first byte.
    let mut offs = [0usize; GROUPS];
    let rg = row_groups(s);
    for (k, o) in offs.iter_mut().enumerate().take(g) {
        *o = (k / rg) * wp * s.cin + 4 * (k % rg);
    }
    let t = Tile {
        offs: &offs[..g],
        step: s.stride * s.cin,
    };
    let mut rq = ChannelParams::new();
    let mut rq_wide = ChannelParams::new();
    // SAFETY: AVX-512F by the contract.
    let o16 = unsafe { Out16::new::<B>(oq) };
    // The tile's sums (17 KiB), zeroed only for a chunk that stores them.
    let mut acc = MaybeUninit::<[[i32; ROW]; PX]>::uninit();
    let mut zeroed = false;
    for c0 in (0..s.cout).step_by(BLOCK) {
        let nc = (s.cout - c0).min(BLOCK);
        // Where the chunk's multipliers and shifts allow (every exporter file's), each sweep's
        // sums are requantized in registers, the block's parameters loaded once for its
        // pixels; otherwise stored and requantized a tile at a time.
        let wide = rq_wide.wide_block(isa, q, c0, nc, s.cout, oq.out_zp);
        if wide.is_none() && !zeroed {
            acc.write([[0; ROW]; PX]);
            zeroed = true;
        }
        for oy in 0..s.ho {
            let mut ox = 0;
            while ox < s.wo {
                let n = (s.wo - ox).min(PX);
                let at = (oy * s.stride * wp + ox * s.stride) * s.cin;
                let o = &mut out[(oy * s.wo + ox) * s.cout..];
                for b in c0 / 16..(c0 + nc).div_ceil(16) {
                    let (at_w, gstride) = block_at(nb, g, b);
                    let w = Weights {
                        w: &wb[at_w..],
                        gstride,
                    };
                    let bias = &base[16 * b..16 * b + 16];
                    let col = 16 * b - c0;
                    // SAFETY: AVX-512 VNNI by the contract; pixel `ox + r`'s groups read 4
                    // bytes at `at + r step + offs[k]`, at most its window's last row's
                    // start plus `4 rg <= kw cin + 3`, inside the `len` plane bytes; the
                    // weights of block `b` (`sweep` checks them against `w`). A fused
                    // store writes pixel `ox + r`'s channels `16 b + i < cout` (the mask),
                    // inside `out` (checked above), from the block's decoded group `k +
                    // col` (`wide_block`: channels `c0..c0 + nc` from `k`).
                    unsafe {
                        let p = plane.as_ptr().add(at);
                        let mut sink = match wide {
                            Some((wd, k)) => Sink::Out {
                                p: Group16::load(wd, k + col),
                                o: &o16,
                                dst: o.as_mut_ptr().add(16 * b),
                                step: s.cout,
                                km: lanes_mask(s.cout - 16 * b),
                            },
                            // Zeroed above for a chunk that is not wide.
                            None => Sink::Acc {
                                acc: acc.assume_init_mut(),
                                col,
                            },
                        };
                        let mut r = 0;
                        for chunk in [16usize, 8, 4, 2, 1] {
                            while r + chunk <= n {
                                let p = p.add(r * t.step);
                                let w = &w;
                                match chunk {
                                    16 => sink.put(r, &sweep::<16>(&t, p, w, bias)),
                                    8 => sink.put(r, &sweep::<8>(&t, p, w, bias)),
                                    4 => sink.put(r, &sweep::<4>(&t, p, w, bias)),
                                    2 => sink.put(r, &sweep::<2>(&t, p, w, bias)),
                                    _ => sink.put(r, &sweep::<1>(&t, p, w, bias)),
                                }
                                r += chunk;
                            }
                        }
                    }
                }
                if wide.is_none() {
                    // SAFETY: zeroed above for a chunk that is not wide.
                    let acc = unsafe { acc.assume_init_ref() };
                    rq.apply_px(isa, q, c0, s.cout, nc, &acc[..n], oq, &mut o[c0..], s.cout);
                }
                ox += n;
            }
        }
    }
    true
}

/// Where a sweep's sums go: into the tile's sums (columns `col..col + 16`), or requantized
/// by the block's group `p` into codes, pixel `r`'s lanes of `km` at `dst + r step`. (One
/// per block, its group meant for registers: the variants' sizes do not matter.)
#[allow(clippy::large_enum_variant)]
enum Sink<'a, B> {
    Acc {
        acc: &'a mut [[i32; ROW]; PX],
        col: usize,
    },
    Out {
        p: Group16,
        o: &'a Out16,
        dst: *mut B,
        step: usize,
        km: u16,
    },
}

impl<B: Act> Sink<'_, B> {
    /// Pixels `r..r + v.len()`'s sums `v`.
    ///
    /// # Safety
    /// AVX-512F/BW; those pixels inside the tile (`Acc`) or their lanes of `km` writable
    /// (`Out`).
    #[inline(always)]
    unsafe fn put(&mut self, r: usize, v: &[__m512i]) {
        // SAFETY: as the caller states; `col + 16 <= ROW` for a tile's block.
        unsafe {
            match self {
                Sink::Acc { acc, col } => {
                    for (a, &sr) in acc[r..r + v.len()].iter_mut().zip(v) {
                        _mm512_storeu_si512(a.as_mut_ptr().add(*col) as *mut _, sr);
                    }
                }
                Sink::Out {
                    p,
                    o,
                    dst,
                    step,
                    km,
                } => {
                    for (i, &sr) in v.iter().enumerate() {
                        o.store(p.mbqm(sr), dst.add((r + i) * *step), *km);
                    }
                }
            }
        }
    }
}

/// What [`sweep`] reads besides its pixels and weights: the groups' offsets and the bytes
/// between neighbouring output pixels.
struct Tile<'a> {
    offs: &'a [usize],
    step: usize,
}

/// One block's prepared weights: group `k` at `w[k gstride..][..64]` (`vnni::block_at`).
struct Weights<'a> {
    w: &'a [u8],
    gstride: usize,
}

/// `R` neighbouring output pixels (the first's bytes at `p`, the next `t.step` on) against
/// one block's weights `w` over every group, plus the block's corrected biases.
///
/// # Safety
/// AVX-512F/BW/VNNI; the reads in range as [`conv`] states.
#[inline(always)]
unsafe fn sweep<const R: usize>(
    t: &Tile<'_>,
    p: *const u8,
    w: &Weights<'_>,
    bias: &[i32],
) -> [__m512i; R] {
    let last = t.offs.len().saturating_sub(1) * w.gstride + 64;
    assert!(bias.len() == 16 && w.w.len() >= last);
    // SAFETY: as the caller states; the weight loads read up to `last <= w.w.len()` bytes.
    unsafe {
        let mut s = [_mm512_setzero_si512(); R];
        for (k, &o) in t.offs.iter().enumerate() {
            let wv = _mm512_loadu_si512(w.w.as_ptr().add(k * w.gstride) as *const _);
            let q = p.add(o);
            for (r, sr) in s.iter_mut().enumerate() {
                let x = _mm512_set1_epi32((q.add(r * t.step) as *const i32).read_unaligned());
                *sr = _mm512_dpbusd_epi32(*sr, x, wv);
            }
        }
        let b = _mm512_loadu_si512(bias.as_ptr() as *const _);
        for sr in s.iter_mut() {
            *sr = _mm512_add_epi32(*sr, b);
        }
        s
    }
}
