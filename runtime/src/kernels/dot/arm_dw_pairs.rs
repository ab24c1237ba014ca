//! Cortex-M4 depthwise by tap pairs: `SMLAD` multiplies two taps of one channel at once.
//!
//! A depthwise sum is per channel, so `SMLAD`'s two halves must hold one channel at two
//! taps: the activations of taps `A` and `B` (one word of four int8 channels each, or two of
//! int16) are repacked by `PKHBT`/`PKHTB` into `(x_A, x_B)` per channel, and the weights are
//! packed once per call into the same `(w_A, w_B)` halfword pairs ([`pack`]). Per group of
//! four channels and tap pair: int8 2 table loads, 2 activation words, 4 `SXTB16`, 4 `PKH`,
//! 4 weight words and 4 `SMLAD`, 20 instructions for 8 MACs (the per-tap kernel of
//! `arm_dw.rs` takes 30), 22 in the counted loop of a kernel other than 3x3; int16 18 (20).
//! An odd last tap goes alone with `SMLAxy`.
//!
//! The zero point leaves the inner loop: `Σ (x - zp) w = Σ x w - zp Σ w`, so the biases are
//! folded once per call (`bias - zp Σ_taps w`, wrapping, as the reference's sum wraps), the
//! raw activations are multiplied, and a tap outside the input reads a row of the zero point
//! (`zp w - zp w = 0`, exactly what the reference's skipped tap adds). Every pixel, border or
//! not, then runs the same loop over a table of its taps' addresses. Each sum must equal the
//! reference's; the embedded check's kernel self-test compares them on the device.

use super::ArmDsp;
use crate::kernels::requant::ChannelParams;
use crate::kernels::{Act, ChannelQuant, ConvShape, OutQuant};
use core::mem::MaybeUninit;

/// The most channels a layer may have here (its packed weights, folded biases and sums are
/// on the stack: 6.6 KiB at this size).
const CHANNELS: usize = 256;
/// The most taps a window may have here (a 3x3 kernel; larger ones take `arm_dw.rs`).
const TAPS: usize = 9;
/// Packed weight words a group of four channels needs at most: 4 per tap pair, 2 for an
/// odd last tap.
const GROUP_WORDS: usize = 4 * (TAPS / 2) + 2 * (TAPS % 2);

/// What the assembly reads, in its `LDM`'s order.
#[repr(C)]
struct Args {
    /// The taps' addresses (`taps` of them), less `base` (wrapping).
    tbl: *const usize,
    /// The packed weights, `4 pairs + 2 odd` words a group.
    w: *const u32,
    /// The folded biases, four a group.
    bias: *const i32,
    /// The sums, four a group.
    acc: *mut i32,
    groups: usize,
    pairs: usize,
    odd: usize,
    /// The pixel's base address, which every table entry is relative to (wrapping).
    base: usize,
}

/// A row of the zero point, which taps outside the input read (word-aligned for `LDRD`).
#[repr(C, align(4))]
struct ZeroRow<A>([A; CHANNELS]);

/// The depthwise convolution `s` (3x3 or smaller, channels a multiple of four, at most
/// [`CHANNELS`]) by tap pairs, requantized into `out`; false (nothing written) where it does
/// not apply, for the caller's general kernel. The slices cover the shape (the caller
/// asserted it).
#[inline(never)]
pub(crate) fn depthwise<A: Act, B: Act>(
    s: &ConvShape,
    x: &[A],
    w: &[i8],
    q: &ChannelQuant<'_>,
    oq: &OutQuant,
    out: &mut [B],
    rq: &mut ChannelParams,
) -> bool {
    let (c, taps) = (s.cout, s.kh * s.kw);
    let wide = A::as_i16(x).is_some();
    // LDRD (int16) needs word-aligned addresses: the tensor, and every tap's offset, a whole
    // number of groups of four channels from it.
    let aligned = (x.as_ptr() as usize).is_multiple_of(4);
    if taps == 0 || taps > TAPS || c == 0 || c > CHANNELS || !c.is_multiple_of(4) {
        return false;
    }
    if (wide && !aligned) || !(A::MIN..=A::MAX).contains(&oq.in_zp) {
        return false;
    }
    let (pairs, odd) = (taps / 2, taps % 2);
    let words = 4 * pairs + 2 * odd;
    let zrow = ZeroRow([A::put(oq.in_zp); CHANNELS]);
    // Not zeroed (7 KiB a call): `pack` writes the packed weights and biases of the `c`
    // channels the assembly reads, the assembly the `c` sums read after it.
    let mut packed = [MaybeUninit::<u32>::uninit(); CHANNELS / 4 * GROUP_WORDS];
    let mut bias = [MaybeUninit::<i32>::uninit(); CHANNELS];
    let mut acc = [MaybeUninit::<i32>::uninit(); CHANNELS];
    pack(
        w,
        q.bias,
        c,
        taps,
        wide,
        oq.in_zp,
        &mut packed[..c / 4 * words],
        &mut bias[..c],
    );
    let size = core::mem::size_of::<A>();
    let (xp, zp_at) = (x.as_ptr() as usize, zrow.0.as_ptr() as usize);
    let (px, row) = (c * size, s.w * c * size);
    // Each tap's offset from the window's first (kernel row 0, column 0) in the input: the
    // table of every pixel whose window lies inside it, then relative to that first tap's
    // address. Border pixels get a table of their own, the outside taps pointing at `zrow`.
    let mut off = [0usize; TAPS];
    for (t, o) in off.iter_mut().enumerate().take(taps) {
        *o = (t / s.kw) * row + (t % s.kw) * px;
    }
    let mut tbl = [0usize; TAPS];
    for oy in 0..s.ho {
        let (y0, y1) = s.taps_y(oy);
        // The kernel's first row and column in the input (wrapping below 0: the address
        // arithmetic wraps the same way back).
        let iy0 = (oy * s.stride).wrapping_sub(s.pad_h);
        for ox in 0..s.wo {
            let (x0, x1) = s.taps_x(ox);
            let ix0 = (ox * s.stride).wrapping_sub(s.pad_w);
            let base = xp
                .wrapping_add(iy0.wrapping_mul(row))
                .wrapping_add(ix0.wrapping_mul(px));
            let table = if (y0, y1, x0, x1) == (0, s.kh, 0, s.kw) {
                &off
            } else {
                // Bit `t` set for the taps inside: the columns' run in each row inside.
                let cols = (1u32 << x1) - (1u32 << x0);
                let inside = (y0..y1).fold(0u32, |m, ky| m | cols << (ky * s.kw));
                let zrel = zp_at.wrapping_sub(base);
                for (t, (e, &o)) in tbl.iter_mut().zip(&off).enumerate().take(taps) {
                    *e = if inside >> t & 1 != 0 { o } else { zrel };
                }
                &tbl
            };
            let args = Args {
                tbl: table.as_ptr(),
                w: packed.as_ptr() as *const u32,
                bias: bias.as_ptr() as *const i32,
                acc: acc.as_mut_ptr() as *mut i32,
                groups: c / 4,
                pairs,
                odd,
                base,
            };
            // SAFETY: the assembly reads `args`; for each of the `c / 4 >= 1` groups `g`,
            // from each of the `taps` table entries `p`, 4 bytes (int8) or 8 (int16, by LDRD:
            // `p` word-aligned, as `x` is, checked, and every pixel's offset a multiple of
            // four channels) at `p + 4 g size`: an inside tap's `p` addresses channel 0 of an
            // input pixel (`iy < h`, `ix < w` by taps_y/taps_x), so its reads end within that
            // pixel's `c` channels, inside `x` (`in_len <= x.len()`, asserted by the caller);
            // the others read the `CHANNELS >= c` zero points of `zrow`. It reads `words`
            // packed words and four biases a group (within `packed`, `bias`) and writes four
            // sums a group (within `acc`, word-aligned for STM). It restores every
            // callee-saved register.
            unsafe {
                match (wide, taps == 9) {
                    (true, true) => reins_arm_dw9_pairs16(&args),
                    (true, false) => reins_arm_dw_pairs16(&args),
                    (false, true) => reins_arm_dw9_pairs8(&args),
                    (false, false) => reins_arm_dw_pairs8(&args),
                }
            };
            // SAFETY: the assembly has just written `acc[..c]` (four sums a group, `c / 4`
            // groups); `MaybeUninit<i32>` has `i32`'s layout.
            let sums = unsafe { core::slice::from_raw_parts(acc.as_ptr() as *const i32, c) };
            let o = &mut out[(oy * s.wo + ox) * c..][..c];
            rq.apply(ArmDsp, q, 0, c, sums, oq, o);
        }
    }
    true
}

/// The weights packed for the assembly (`out`: `c / 4` groups of `words` words) and the
/// biases folded (`bias[ch] = bias(ch) - zp Σ_taps w[t][ch]`, wrapping): per group of four
/// channels, per tap pair `(2k, 2k + 1)`, one word per channel `(w_2k, w_2k+1)` in the order
/// the kernel takes them (int8 `c0, c2, c1, c3`, as `SXTB16` splits the activations; int16
/// `c0..c3`), then for an odd last tap two words of two channels each, `(c0, c2), (c1, c3)`
/// (int8: `SXTB16`'s own split) or `(c0, c1), (c2, c3)` (int16). Built from each tap's word
/// of four weights by the same split and repacking the kernel applies to the activations.
#[allow(clippy::too_many_arguments)]
fn pack(
    w: &[i8],
    file_bias: &[u8],
    c: usize,
    taps: usize,
    wide: bool,
    zp: i32,
    out: &mut [MaybeUninit<u32>],
    bias: &mut [MaybeUninit<i32>],
) {
    let pairs = taps / 2;
    let words = 4 * pairs + 2 * (taps % 2);
    let w = &w[..taps * c];
    let word = |t: usize, g: usize| super::word_i8(&w[t * c + 4 * g..][..4]);
    let lo_hi = |a: u32, b: u32| (a & 0xFFFF) | (b << 16);
    let hi_hi = |a: u32, b: u32| (a >> 16) | (b & 0xFFFF_0000);
    for (g, (dst, b)) in out
        .chunks_exact_mut(words)
        .zip(bias.chunks_exact_mut(4))
        .enumerate()
    {
        // The four channels' sums, as (c0, c2) and (c1, c3) halfwords (each within ±9 * 128).
        let (mut s02, mut s13) = (0u32, 0u32);
        for k in 0..pairs {
            let (wa, wb) = (word(2 * k, g), word(2 * k + 1, g));
            let (ea, eb) = (super::sxtb16(wa), super::sxtb16(wb));
            let (oa, ob) = (super::sxtb16_ror8(wa), super::sxtb16_ror8(wb));
            s02 = sadd16(s02, sadd16(ea, eb));
            s13 = sadd16(s13, sadd16(oa, ob));
            let (c0, c2, c1, c3) = (lo_hi(ea, eb), hi_hi(ea, eb), lo_hi(oa, ob), hi_hi(oa, ob));
            let v = if wide {
                [c0, c1, c2, c3]
            } else {
                [c0, c2, c1, c3]
            };
            for (d, v) in dst[4 * k..][..4].iter_mut().zip(v) {
                d.write(v);
            }
        }
        if taps % 2 == 1 {
            let wt = word(taps - 1, g);
            let (e, o) = (super::sxtb16(wt), super::sxtb16_ror8(wt));
            s02 = sadd16(s02, e);
            s13 = sadd16(s13, o);
            let v = if wide {
                [lo_hi(e, o), hi_hi(e, o)]
            } else {
                [e, o]
            };
            for (d, v) in dst[4 * pairs..][..2].iter_mut().zip(v) {
                d.write(v);
            }
        }
        let sums = [
            s02 as i16,
            s13 as i16,
            (s02 >> 16) as i16,
            (s13 >> 16) as i16,
        ];
        for j in 0..4 {
            let fb = model_format::le_i32(file_bias, 4 * g + j);
            b[j].write(fb.wrapping_sub(zp.wrapping_mul(sums[j] as i32)));
        }
    }
}

/// Halfword-wise `a + b` (each half wrapping; the sums here never do).
#[inline(always)]
fn sadd16(a: u32, b: u32) -> u32 {
    let r: u32;
    // SAFETY: a register-only DSP instruction; it sets the GE flags, which nothing reads.
    unsafe {
        core::arch::asm!("sadd16 {r}, {a}, {b}", r = lateout(reg) r, a = in(reg) a, b = in(reg) b, options(pure, nomem, nostack))
    };
    r
}

/// Pair and single-tap steps for int8: r0-r3 the sums of channels 0-3, r10 the table
/// cursor, r11 the pixel's base address plus the group's byte offset (a table entry plus r11
/// is the tap's address), r12 the packed weights.
macro_rules! pair8 {
    () => {
        concat!(
            "ldr r6, [r10], #4\n",
            "ldr r4, [r6, r11]\n",
            "ldr r6, [r10], #4\n",
            "ldr r5, [r6, r11]\n",
            "sxtb16 r6, r4\n",
            "sxtb16 r4, r4, ror #8\n",
            "sxtb16 r7, r5\n",
            "sxtb16 r5, r5, ror #8\n",
            "pkhbt r8, r6, r7, lsl #16\n",
            "pkhtb r7, r7, r6, asr #16\n",
            "ldr r6, [r12], #4\n",
            "smlad r0, r8, r6, r0\n",
            "ldr r6, [r12], #4\n",
            "smlad r2, r7, r6, r2\n",
            "pkhbt r8, r4, r5, lsl #16\n",
            "pkhtb r5, r5, r4, asr #16\n",
            "ldr r6, [r12], #4\n",
            "smlad r1, r8, r6, r1\n",
            "ldr r6, [r12], #4\n",
            "smlad r3, r5, r6, r3\n",
        )
    };
}

macro_rules! single8 {
    () => {
        concat!(
            "ldr r6, [r10]\n",
            "ldr r4, [r6, r11]\n",
            "sxtb16 r6, r4\n",
            "sxtb16 r4, r4, ror #8\n",
            "ldr r7, [r12], #4\n",
            "smlabb r0, r6, r7, r0\n",
            "smlatt r2, r6, r7, r2\n",
            "ldr r7, [r12], #4\n",
            "smlabb r1, r4, r7, r1\n",
            "smlatt r3, r4, r7, r3\n",
        )
    };
}

/// The int16 steps: each tap's two words `(c0, c1)`, `(c2, c3)` by LDRD.
macro_rules! pair16 {
    () => {
        concat!(
            "ldr r8, [r10], #4\n",
            "add r8, r8, r11\n",
            "ldrd r4, r5, [r8]\n",
            "ldr r8, [r10], #4\n",
            "add r8, r8, r11\n",
            "ldrd r6, r7, [r8]\n",
            "pkhbt r8, r4, r6, lsl #16\n",
            "ldr lr, [r12], #4\n",
            "smlad r0, r8, lr, r0\n",
            "pkhtb r8, r6, r4, asr #16\n",
            "ldr lr, [r12], #4\n",
            "smlad r1, r8, lr, r1\n",
            "pkhbt r8, r5, r7, lsl #16\n",
            "ldr lr, [r12], #4\n",
            "smlad r2, r8, lr, r2\n",
            "pkhtb r8, r7, r5, asr #16\n",
            "ldr lr, [r12], #4\n",
            "smlad r3, r8, lr, r3\n",
        )
    };
}

macro_rules! single16 {
    () => {
        concat!(
            "ldr r8, [r10]\n",
            "add r8, r8, r11\n",
            "ldrd r4, r5, [r8]\n",
            "ldr lr, [r12], #4\n",
            "smlabb r0, r4, lr, r0\n",
            "smlatt r1, r4, lr, r1\n",
            "ldr lr, [r12], #4\n",
            "smlabb r2, r5, lr, r2\n",
            "smlatt r3, r5, lr, r3\n",
        )
    };
}

/// The function `$name`: `$setup` once, then per group `$group` (the group's sums in r0-r3,
/// from its biases), the sums stored by `STM`, the group's offset r11 advanced by `$step`
/// bytes. The frame on the stack: table, biases, sums, groups left, pairs, odd.
macro_rules! dw_fn {
    ($name:literal, $setup:expr, $group:expr, $step:literal) => {
        core::arch::global_asm!(
            concat!(".pushsection .text.", $name, ",\"ax\",%progbits"),
            concat!(".globl ", $name),
            ".p2align 2",
            concat!(".type ", $name, ",%function"),
            ".thumb_func",
            concat!($name, ":"),
            "push {{r4, r5, r6, r7, r8, r9, r10, r11, lr}}",
            "ldm r0, {{r1, r2, r3, r4, r5, r6, r7, r8}}",
            "sub sp, #24",
            "stm sp, {{r1, r3, r4, r5, r6, r7}}",
            "mov r12, r2",
            "mov r11, r8",
            $setup,
            "1:",
            $group,
            "ldr lr, [sp, #8]",
            "stm lr!, {{r0, r1, r2, r3}}",
            "str lr, [sp, #8]",
            concat!("add r11, r11, #", $step),
            "ldr lr, [sp, #12]",
            "subs lr, lr, #1",
            "str lr, [sp, #12]",
            "bne 1b",
            "add sp, #24",
            "pop {{r4, r5, r6, r7, r8, r9, r10, r11, pc}}",
            concat!(".size ", $name, ", . - ", $name),
            ".popsection",
        );
    };
}

/// Any number of taps: the biases through lr, the tap pairs (`$pair`) counted in r9, the odd
/// tap (`$single`) if the frame says so.
macro_rules! counted {
    ($pair:expr, $single:expr) => {
        concat!(
            "ldr lr, [sp, #4]\n",
            "ldm lr!, {{r0, r1, r2, r3}}\n",
            "str lr, [sp, #4]\n",
            "ldr r10, [sp, #0]\n",
            "ldr r9, [sp, #16]\n",
            "cmp r9, #0\n",
            "beq 3f\n",
            "2:\n",
            $pair,
            "subs r9, r9, #1\n",
            "bne 2b\n",
            "3:\n",
            "ldr r9, [sp, #20]\n",
            "cmp r9, #0\n",
            "beq 4f\n",
            $single,
            "4:\n",
        )
    };
}

/// The 3x3 kernel: four pairs and the odd tap written out, no counts; r9 (free of the count)
/// keeps the biases' cursor, set by the setup `"ldr r9, [sp, #4]"`.
macro_rules! nine {
    ($pair:expr, $single:expr) => {
        concat!(
            "ldm r9!, {{r0, r1, r2, r3}}\n",
            "ldr r10, [sp, #0]\n",
            $pair,
            $pair,
            $pair,
            $pair,
            $single,
        )
    };
}

dw_fn!(
    "reins_arm_dw_pairs8",
    "",
    counted!(pair8!(), single8!()),
    "4"
);
dw_fn!(
    "reins_arm_dw_pairs16",
    "",
    counted!(pair16!(), single16!()),
    "8"
);
dw_fn!(
    "reins_arm_dw9_pairs8",
    "ldr r9, [sp, #4]",
    nine!(pair8!(), single8!()),
    "4"
);
dw_fn!(
    "reins_arm_dw9_pairs16",
    "ldr r9, [sp, #4]",
    nine!(pair16!(), single16!()),
    "8"
);

extern "C" {
    /// The int8 groups of one pixel (see [`Args`]); all of r0-r12 and lr are its own.
    fn reins_arm_dw_pairs8(args: *const Args);
    /// The int16 groups of one pixel.
    fn reins_arm_dw_pairs16(args: *const Args);
    /// [`reins_arm_dw_pairs8`] for nine taps (r9 free: it keeps the biases' cursor).
    fn reins_arm_dw9_pairs8(args: *const Args);
    /// [`reins_arm_dw_pairs16`] for nine taps.
    fn reins_arm_dw9_pairs16(args: *const Args);
}
