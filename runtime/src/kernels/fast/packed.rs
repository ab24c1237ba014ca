//! x86_64 dense convolution (the stem, the pointwise layers, any windowed one whose field
//! fits) against weights transposed into input pairs (`dot::transposed`: 16 output
//! channels in SIMD lanes, no horizontal sums). [`PX`] output pixels' receptive fields are
//! widened side by side, then each block of 16 channels sweeps them together, so that one
//! weight load serves every pixel of the group (XNNPACK's and oneDNN's register tile of
//! pixels x channels); the last `pixels % PX` go one at a time. A windowed layer with short
//! kernel rows (the stem) reads its fields in place in a strip of widened input rows instead
//! (`strip.rs`), against its rows padded to whole pairs. The instruction set decides how
//! many blocks a sweep takes ([`Transposed::chunk_px`]: AVX-512 VNNI two or three, their
//! sums in registers across the whole field, and requantized there where the channels allow:
//! `Transposed::chunk_px_requant`; [`Transposed::segs_px`]: the strip's kernel rows in one
//! sweep).
//!
//! The transposed weights come from [`prepare`]: `Policy::new` writes them once into the
//! arena (`crate::prepared`), so a step never transposes; [`super::Fast::conv`] on the file's
//! rows transposes onto the stack per call where they fit. Must equal
//! [`crate::kernels::reference::conv`] bit for bit.

use super::conv::fill_patch;
use super::pointwise::is_pointwise;
use super::rows::load_bias;
use super::strip;
use crate::kernels::dot::transposed::{self as tr, Fields, Transposed, CB, PX, ROW};
use crate::kernels::requant::{ChannelParams, BLOCK};
use crate::kernels::{Act, ChannelQuant, ConvShape, OutQuant};
use core::arch::x86_64::*;
use core::mem::MaybeUninit;

/// Largest receptive field (`kh * kw * cin`) this kernel takes: its [`PX`] patches are on
/// the stack (4 KiB). The paper's stem has 27, its widest pointwise layer 240.
pub const FIELD: usize = 512;

/// The i16 entries [`prepare`] writes for `s`, or 0 where [`conv`] does not take it.
pub fn entries(s: &ConvShape) -> usize {
    if strip::takes(s) {
        return tr::entries(s.kh * strip::span(s), s.cout);
    }
    let field = s.kh * s.kw * s.cin;
    if field == 0 || field > FIELD {
        return 0;
    }
    tr::entries(field, s.cout)
}

/// Writes the transposed weights of `s` (rows `w`, `[cout][kh][kw][cin]`) into `out`, which
/// holds [`entries`] values (nothing for a shape this kernel does not take): for a layer the
/// strip kernel takes, its rows padded to whole pairs first (`strip::padded_weights`).
pub fn prepare(s: &ConvShape, w: &[i8], out: &mut [i16]) {
    let n = entries(s);
    if n == 0 {
        return;
    }
    if strip::takes(s) {
        let (coutp, out) = (tr::padded_cout(s.cout), &mut out[..n]);
        out.fill(0);
        strip::padded_weights(s, w, |co, k, v| {
            out[((k / 2) * coutp + co) * 2 + k % 2] = v as i16;
        });
        return;
    }
    tr::transpose(w, s.kh * s.kw * s.cin, s.cout, &mut out[..n]);
}

/// The convolution `s` against `wt` (from [`prepare`] for `s`).
#[inline(always)]
pub(super) fn conv<I: Transposed, A: Act, B: Act>(
    isa: I,
    s: &ConvShape,
    x: &[A],
    wt: &[i16],
    q: &ChannelQuant<'_>,
    oq: &OutQuant,
    out: &mut [B],
) {
    let field = s.kh * s.kw * s.cin;
    let even = field.div_ceil(2) * 2;
    assert!(field <= FIELD && entries(s) > 0 && wt.len() >= entries(s));
    assert!(x.len() >= s.in_len() && out.len() >= s.out_len() && q.covers(s.cout));
    // Each pixel's patch at `j * even`; the odd field's last pair is completed by a zero.
    let mut rq = ChannelParams::new();
    if strip::takes(s) {
        return conv_strip(isa, s, x, wt, q, oq, out, &mut rq);
    }
    let mut sums = Sums::new();
    let px = s.ho * s.wo;
    // A stride-1 pointwise layer on int16 activations with zero point 0 (every int16 tensor)
    // reads its patches in place: pixel i's inputs are x[i * cin..][..cin].
    let direct = match A::as_i16(x) {
        Some(x16)
            if is_pointwise(s) && s.stride == 1 && s.cin.is_multiple_of(2) && oq.in_zp == 0 =>
        {
            Some(x16)
        }
        _ => None,
    };
    // The patches (4 KiB), zeroed only where they are built.
    let mut patches = MaybeUninit::<[i16; PX * FIELD]>::uninit();
    let p: &mut [i16] = match direct {
        Some(_) => &mut [],
        None => patches.write([0; PX * FIELD]),
    };
    let mut i = 0;
    while i < px {
        let n = (px - i).min(PX);
        let (src, stride): (&[i16], usize) = match direct {
            Some(x16) => (&x16[i * s.cin..], s.cin),
            None => {
                for j in 0..n {
                    let (oy, ox) = ((i + j) / s.wo, (i + j) % s.wo);
                    fill(s, x, oq.in_zp, oy, ox, &mut p[j * even..]);
                    // `fill` may write past the field: the odd field's pad back to 0.
                    p[j * even + field..j * even + even].fill(0);
                }
                (&*p, even)
            }
        };
        let f = Fields {
            buf: src,
            row: 0,
            segs: 1,
            stride,
            len: even,
            wstep: 0,
        };
        tile(
            isa,
            &f,
            n,
            wt,
            q,
            oq,
            &mut rq,
            &mut sums,
            s.cout,
            &mut out[i * s.cout..],
        );
        i += n;
    }
}

/// A layer `strip::takes`: output row by output row, its fields read in the strip.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn conv_strip<I: Transposed, A: Act, B: Act>(
    isa: I,
    s: &ConvShape,
    x: &[A],
    wt: &[i16],
    q: &ChannelQuant<'_>,
    oq: &OutQuant,
    out: &mut [B],
    rq: &mut ChannelParams,
) {
    let sp = strip::span(s);
    let (mut st, mut sums) = (strip::Strip::new(s), Sums::new());
    for oy in 0..s.ho {
        st.rows(s, x, oq.in_zp, oy);
        let mut ox = 0;
        while ox < s.wo {
            let n = (s.wo - ox).min(PX);
            let f = Fields {
                buf: &st.buf()[ox * s.stride * s.cin..],
                row: st.len(),
                segs: s.kh,
                stride: s.stride * s.cin,
                len: sp,
                wstep: (sp / 2) * tr::padded_cout(s.cout) * 2,
            };
            let o = &mut out[(oy * s.wo + ox) * s.cout..][..n * s.cout];
            tile_strip(isa, &f, n, wt, q, oq, rq, &mut sums, s.cout, o);
            ox += n;
        }
    }
}

/// A tile's sums and its channels' biases: the sums zeroed once per call, and only by a call
/// that stores them (4 KiB; per tile it cost a third of the stem, and a kernel that
/// requantizes in registers never touches them); [`tile`] loads the biases once per chunk of
/// channels (once per call for every layer of the paper's) rather than per tile.
struct Sums {
    acc: MaybeUninit<[[i32; ROW]; PX]>,
    zeroed: bool,
    bias: [i32; ROW],
    /// The first channel of the chunk `bias` holds (`usize::MAX`: none yet).
    bias_c0: usize,
}

impl Sums {
    #[inline(always)]
    fn new() -> Sums {
        Sums {
            acc: MaybeUninit::uninit(),
            zeroed: false,
            bias: [0; ROW],
            bias_c0: usize::MAX,
        }
    }

    /// The sums (zeroed the first time) and the biases.
    #[inline(always)]
    fn parts(&mut self) -> (&mut [[i32; ROW]; PX], &mut [i32; ROW], &mut usize) {
        if !self.zeroed {
            self.acc.write([[0; ROW]; PX]);
            self.zeroed = true;
        }
        // SAFETY: written just above or by an earlier call (`zeroed`).
        let acc = unsafe { self.acc.assume_init_mut() };
        (acc, &mut self.bias, &mut self.bias_c0)
    }
}

/// `n <= PX` output pixels of [`conv`] (patches `f`, one segment; outputs `out`, `n * cout`
/// long): every block of 16 channels summed from the biases, then each pixel requantized.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn tile<I: Transposed, B: Act>(
    isa: I,
    f: &Fields<'_>,
    n: usize,
    wt: &[i16],
    q: &ChannelQuant<'_>,
    oq: &OutQuant,
    rq: &mut ChannelParams,
    sums: &mut Sums,
    cout: usize,
    out: &mut [B],
) {
    let coutp = tr::padded_cout(cout);
    // Channels in chunks of up to BLOCK (all of the paper's layers in one): every block of
    // the chunk summed, then each pixel's chunk requantized in one call.
    for c0 in (0..cout).step_by(BLOCK) {
        let nc = (cout - c0).min(BLOCK);
        if sums.bias_c0 != c0 {
            load_bias(q, c0, &mut sums.bias[..nc]);
            sums.bias_c0 = c0;
        }
        let bias = &sums.bias;
        // `chunk_px` takes pixels a whole number of pairs apart (patches are: `cin` even
        // when read in place, `even` apart when built); a last short group goes pixel by
        // pixel.
        if n == PX && f.stride.is_multiple_of(2) {
            // Requantized in registers where the path can (AVX-512, every exporter file's
            // multipliers and shifts): no sums stored and loaded again.
            if let Some(w) = rq.wide_block(isa, q, c0, nc, cout, oq.out_zp) {
                if isa.chunk_px_requant(f, wt, coutp, c0, nc, bias, w, oq, out, cout) {
                    continue;
                }
            }
        }
        let (acc, bias, _) = sums.parts();
        if n == PX && f.stride.is_multiple_of(2) {
            isa.chunk_px(f, wt, coutp, c0, nc, bias, acc);
        } else {
            for cb in (c0..c0 + nc).step_by(CB) {
                // Fixed-size copies (a variable-length one is a `memcpy` call per block).
                let b: [i32; CB] = bias[cb - c0..][..CB].try_into().unwrap_or([0; CB]);
                for (j, a) in acc.iter_mut().enumerate().take(n) {
                    let mut blk = b;
                    for g in 0..f.segs {
                        let (src, w) = (&f.buf[g * f.row + j * f.stride..], &wt[g * f.wstep..]);
                        isa.block(&src[..f.len], w, coutp, cb, &mut blk);
                    }
                    // `acc` has BLOCK + CB columns: a whole block always fits.
                    if let Ok(a) = <&mut [i32; CB]>::try_from(&mut a[cb - c0..][..CB]) {
                        *a = blk;
                    }
                }
            }
        }
        rq.apply_px(isa, q, c0, cout, nc, &acc[..n], oq, &mut out[c0..], cout);
    }
}

/// `n <= PX` output pixels of [`conv_strip`] (fields `f`, a segment per kernel row; outputs
/// `out`, `n * cout` long): every block of 16 channels summed over the rows from the
/// biases, then each pixel requantized. (Kept apart from [`tile`]: the stem measured slower
/// through it and `chunk_px`, its sums in registers or not.)
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn tile_strip<I: Transposed, B: Act>(
    isa: I,
    f: &Fields<'_>,
    n: usize,
    wt: &[i16],
    q: &ChannelQuant<'_>,
    oq: &OutQuant,
    rq: &mut ChannelParams,
    sums: &mut Sums,
    cout: usize,
    out: &mut [B],
) {
    let coutp = tr::padded_cout(cout);
    let (acc, bias, _) = sums.parts();
    // Channels in chunks of up to BLOCK (all of the paper's layers in one): every block of
    // the chunk summed, then each pixel's chunk requantized in one call.
    for c0 in (0..cout).step_by(BLOCK) {
        let nc = (cout - c0).min(BLOCK);
        load_bias(q, c0, &mut bias[..nc]);
        for cb in (c0..c0 + nc).step_by(CB) {
            // Fixed-size copies (a variable-length one is a `memcpy` call per block).
            let b: [i32; CB] = bias[cb - c0..][..CB].try_into().unwrap_or([0; CB]);
            let mut blk = [b; PX];
            // `segs_px` takes pixels a whole number of pairs apart (the stem's are 6 values
            // apart); an odd stride (3 channels at stride 1) goes pixel by pixel.
            if n == PX && f.stride.is_multiple_of(2) {
                isa.segs_px(f, wt, coutp, cb, &mut blk);
            } else {
                for g in 0..f.segs {
                    let (src, w) = (&f.buf[g * f.row..], &wt[g * f.wstep..]);
                    for (j, a) in blk.iter_mut().enumerate().take(n) {
                        isa.block(&src[j * f.stride..][..f.len], w, coutp, cb, a);
                    }
                }
            }
            for (a, b) in acc.iter_mut().zip(&blk).take(n) {
                // `acc` has BLOCK + CB columns: a whole block always fits.
                if let Ok(a) = <&mut [i32; CB]>::try_from(&mut a[cb - c0..][..CB]) {
                    *a = *b;
                }
            }
        }
        rq.apply_px(isa, q, c0, cout, nc, &acc[..n], oq, &mut out[c0..], cout);
    }
}

/// Writes the receptive field of output pixel `(oy, ox)` at the start of `dst` (as
/// `conv::fill_patch`), where each kernel row lies inside the input and spans at most 16
/// activations (the stem: 3 x 3 channels) with whole 16-wide SIMD steps: a row may then write
/// up to 16 values, past its end into the next row's place (written after it) or past the
/// field (the caller restores the pad). Other pixels and shapes take `fill_patch`.
#[inline(always)]
fn fill<A: Act>(s: &ConvShape, x: &[A], zp: i32, oy: usize, ox: usize, dst: &mut [i16]) {
    let field = s.kh * s.kw * s.cin;
    let span = s.kw * s.cin;
    let (y0, y1) = s.taps_y(oy);
    let (x0, x1) = s.taps_x(ox);
    if span > 16 || x0 != 0 || x1 != s.kw {
        return fill_patch(s, x, zp, oy, ox, &mut dst[..field]);
    }
    for ky in 0..s.kh {
        let d = ky * span;
        if !(y0..y1).contains(&ky) {
            dst[d..d + span].fill(0);
            continue;
        }
        // In range: taps_y/taps_x keep the row inside the input.
        let iy = oy * s.stride + ky - s.pad_h;
        let ix = ox * s.stride - s.pad_w;
        let src = &x[(iy * s.w + ix) * s.cin..];
        match dst.get_mut(d..d + 16) {
            Some(out) if src.len() >= 16 => widen16(&src[..16], zp, out),
            _ => A::widen(&src[..span], zp, &mut dst[d..d + span]),
        }
    }
}

/// `out[j] = x[j] - zp` for 16 activations, with SSE2 (the x86_64 baseline).
#[inline(always)]
fn widen16<A: Act>(x: &[A], zp: i32, out: &mut [i16]) {
    assert!(x.len() >= 16 && out.len() >= 16);
    // SAFETY: SSE2 is baseline on x86_64; the loads read 16 elements of `x` and the stores
    // write 16 of `out`, both at least 16 long (asserted).
    unsafe {
        let z = _mm_set1_epi16(zp as i16);
        let (lo, hi) = if let Some(x) = A::as_i8(x) {
            let v = _mm_loadu_si128(x.as_ptr() as *const __m128i);
            (
                _mm_srai_epi16(_mm_unpacklo_epi8(v, v), 8),
                _mm_srai_epi16(_mm_unpackhi_epi8(v, v), 8),
            )
        } else if let Some(x) = A::as_i16(x) {
            (
                _mm_loadu_si128(x.as_ptr() as *const __m128i),
                _mm_loadu_si128(x.as_ptr().add(8) as *const __m128i),
            )
        } else {
            return A::widen(&x[..16], zp, &mut out[..16]);
        };
        _mm_storeu_si128(out.as_mut_ptr() as *mut __m128i, _mm_sub_epi16(lo, z));
        _mm_storeu_si128(
            out.as_mut_ptr().add(8) as *mut __m128i,
            _mm_sub_epi16(hi, z),
        );
    }
}
