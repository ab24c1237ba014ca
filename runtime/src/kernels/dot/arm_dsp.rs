//! Cortex-M4 (ARMv7E-M DSP extension): two 16-bit multiply-accumulates per `SMLAD`.
//!
//! Four weights (i8) load as one word; `SXTB16` sign-extends bytes 0 and 2 into `(w0, w2)`
//! and, rotated by 8, bytes 1 and 3 into `(w1, w3)`. The activations (i16) are stored
//! reordered by [`prepare`] so that two word loads give `(p0, p2)` and `(p1, p3)`. Per 8 MACs
//! (4 activations, 2 rows): 2 + 2 * (1 + 2 + 2) = 12 instructions instead of about 32 for
//! scalar `ldrsb`/`mla`. `SMLAD`'s products are exact and its sum
//! wraps modulo 2^32 (it only sets the Q flag), which is the reference's wrapping sum: every
//! function here must equal the scalar wrapping sums of [`crate::kernels::reference`].
//!
//! Compiled only for the targets `build.rs` marks `reins_arm_dsp` (ARMv7E-M, ARMv7-A/R), the
//! only path such a build has; the embedded check runs it under QEMU against the host.

use super::{Isa, Pairs, PAIR_OFFSET};

// The depthwise blocks, beside this file (`dot/mod.rs` declares the other paths).
#[path = "arm_dw.rs"]
mod arm_dw;
// The four-row dot product, beside this file too.
#[path = "arm_dot4.rs"]
mod arm_dot4;
// The depthwise convolution by tap pairs.
#[path = "arm_dw_pairs.rs"]
mod arm_dw_pairs;
use crate::kernels::Act;
pub(crate) use arm_dw_pairs::depthwise as dw_pairs;
use core::arch::asm;

pub const LANES: usize = 4;

/// The DSP extension's instruction set, which every `reins_arm_dsp` target has.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) struct ArmDsp;

impl Isa for ArmDsp {
    const LANES: usize = LANES;
    const DW_TAPS_INNER: bool = true;
    const PAIRS: Pairs = Pairs::Rows2x2;
    const DSP_REQUANT: bool = true;

    #[inline(always)]
    fn prepare(self, p: &mut [i16]) {
        prepare(p)
    }
    #[inline(always)]
    fn dot(self, p: &[i16], w: &[i8]) -> i32 {
        dot(p, w)
    }
    #[inline(always)]
    fn dot4(self, p: &[i16], w: [&[i8]; 4]) -> [i32; 4] {
        dot4(p, w)
    }
    #[inline(always)]
    fn dot2x2(self, p: &[i16], n: usize, w0: &[i8], w1: &[i8]) -> [i32; 4] {
        dot2x2(p, n.min(PAIR_OFFSET), w0, w1)
    }
    const FUSED: bool = true;
    #[inline(always)]
    fn widen_pair<A: Act>(self, a: &[A], b: &[A], zp: i32, buf: &mut [i16]) {
        super::arm_pair::widen_pair(a, b, zp, buf)
    }
    #[inline(always)]
    fn dot2x2_pair(self, buf: &[i16], n: usize, w0: &[i8], w1: &[i8], bias: [i32; 2]) -> [i32; 4] {
        super::arm_pair::dot2x2_pair(buf, n, w0, w1, bias)
    }
    #[inline(always)]
    fn copy_words(self, dst: &mut [i8], src: &[i8], words: usize) {
        let (dst, src) = (&mut dst[..4 * words], &src[..4 * words]);
        if words == 0 {
            return;
        }
        // SAFETY: `words >= 1` iterations, each reading one word at `s` and writing one at
        // `d` and advancing both by 4: `4 words` bytes of each, the lengths sliced above.
        // Unaligned `LDR`/`STR` are allowed on the Cortex-M4. The count's subtraction writes
        // the flags: no `preserves_flags`.
        unsafe {
            asm!(
                "2:",
                "ldr {t}, [{s}], #4",
                "str {t}, [{d}], #4",
                "subs {n}, {n}, #1",
                "bne 2b",
                s = inout(reg) src.as_ptr() => _,
                d = inout(reg) dst.as_mut_ptr() => _,
                n = inout(reg) words => _,
                t = out(reg) _,
                options(nostack)
            );
        }
    }
    #[inline(always)]
    fn dw_block<A: Act>(
        self,
        x: &[A],
        w: &[i8],
        bias: &[u8],
        win: &[usize; 7],
        zp: i32,
        acc: &mut [i32],
    ) -> bool {
        arm_dw::dw_block(x, w, bias, win, zp, acc)
    }
    #[inline(always)]
    fn dot2x2_pair_rows(
        self,
        buf: &[i16],
        n: usize,
        rows: &[i8],
        bias: &[u8],
        acc_a: &mut [i32],
        acc_b: &mut [i32],
    ) -> usize {
        super::arm_pair::dot2x2_pair_rows(buf, n, rows, bias, acc_a, acc_b)
    }
}

#[inline(always)]
pub(super) fn sxtb16(x: u32) -> u32 {
    let r: u32;
    // SAFETY: a register-only DSP instruction (ARMv7E-M, which every thumbv7em target has);
    // no memory, no stack, no flags.
    unsafe {
        asm!("sxtb16 {r}, {x}", r = lateout(reg) r, x = in(reg) x, options(pure, nomem, nostack, preserves_flags))
    };
    r
}

#[inline(always)]
pub(super) fn sxtb16_ror8(x: u32) -> u32 {
    let r: u32;
    // SAFETY: as `sxtb16`.
    unsafe {
        asm!("sxtb16 {r}, {x}, ror #8", r = lateout(reg) r, x = in(reg) x, options(pure, nomem, nostack, preserves_flags))
    };
    r
}

/// `acc + a.lo * b.lo + a.hi * b.hi` (16-bit halves, signed), wrapping.
#[inline(always)]
fn smlad(a: u32, b: u32, acc: i32) -> i32 {
    let r: i32;
    // SAFETY: register-only, as `sxtb16`. SMLAD may set the sticky Q flag (overflow of the
    // sum), which nothing here reads; it is a flag, so `preserves_flags` must not be claimed.
    unsafe {
        asm!("smlad {r}, {a}, {b}, {acc}", r = lateout(reg) r, a = in(reg) a, b = in(reg) b, acc = in(reg) acc, options(pure, nomem, nostack))
    };
    r
}

/// `acc + a.lo * b.lo` (signed 16-bit halves), wrapping.
#[inline(always)]
fn smlabb(a: u32, b: u32, acc: i32) -> i32 {
    let r: i32;
    // SAFETY: as `smlad` (may set the sticky Q flag: no `preserves_flags`).
    unsafe {
        asm!("smlabb {r}, {a}, {b}, {acc}", r = lateout(reg) r, a = in(reg) a, b = in(reg) b, acc = in(reg) acc, options(pure, nomem, nostack))
    };
    r
}

/// `acc + a.hi * b.hi` (signed 16-bit halves), wrapping.
#[inline(always)]
fn smlatt(a: u32, b: u32, acc: i32) -> i32 {
    let r: i32;
    // SAFETY: as `smlad`.
    unsafe {
        asm!("smlatt {r}, {a}, {b}, {acc}", r = lateout(reg) r, a = in(reg) a, b = in(reg) b, acc = in(reg) acc, options(pure, nomem, nostack))
    };
    r
}

/// `acc + a.lo * b.hi` (signed 16-bit halves), wrapping.
#[inline(always)]
fn smlabt(a: u32, b: u32, acc: i32) -> i32 {
    let r: i32;
    // SAFETY: as `smlad`.
    unsafe {
        asm!("smlabt {r}, {a}, {b}, {acc}", r = lateout(reg) r, a = in(reg) a, b = in(reg) b, acc = in(reg) acc, options(pure, nomem, nostack))
    };
    r
}

/// `acc + a.hi * b.lo` (signed 16-bit halves), wrapping.
#[inline(always)]
fn smlatb(a: u32, b: u32, acc: i32) -> i32 {
    let r: i32;
    // SAFETY: as `smlad`.
    unsafe {
        asm!("smlatb {r}, {a}, {b}, {acc}", r = lateout(reg) r, a = in(reg) a, b = in(reg) b, acc = in(reg) acc, options(pure, nomem, nostack))
    };
    r
}

/// Halfword-wise `a - b` (each half wrapping modulo 2^16).
#[inline(always)]
pub(super) fn ssub16(a: u32, b: u32) -> u32 {
    let r: u32;
    // SAFETY: as `sxtb16`; SSUB16 sets the APSR.GE bits, which nothing here reads (and no
    // flags are declared preserved).
    unsafe {
        asm!("ssub16 {r}, {a}, {b}", r = lateout(reg) r, a = in(reg) a, b = in(reg) b, options(pure, nomem, nostack))
    };
    r
}

/// Channels [`dw_mac`] takes per call.
pub const DW_GROUP: usize = 4;

/// Depthwise step for four channels: `r[j] += (x[j] - zp) * w[j]`. One word of activations
/// and one of weights, split into even and odd bytes by `SXTB16`; `SSUB16` subtracts the
/// zero point from both halves (exact: int8 minus int8 is within ±255); `SMLABB`/`SMLATT`
/// multiply-accumulate each half on its own. 12 instructions for 4 MACs instead of 16.
#[inline(always)]
pub fn dw_mac(r: &mut [i32; DW_GROUP], x: &[i8], w: &[i8], zp: i32) {
    let zp2 = (zp as u16 as u32).wrapping_mul(0x0001_0001);
    let (xw, ww) = (word_i8(x), word_i8(w));
    let (x02, x13) = (ssub16(sxtb16(xw), zp2), ssub16(sxtb16_ror8(xw), zp2));
    let (w02, w13) = (sxtb16(ww), sxtb16_ror8(ww));
    r[0] = smlabb(x02, w02, r[0]);
    r[1] = smlabb(x13, w13, r[1]);
    r[2] = smlatt(x02, w02, r[2]);
    r[3] = smlatt(x13, w13, r[3]);
}

/// Depthwise step for four channels of int16 activations (zero point 0, as every int16
/// tensor has): `r[j] += x[j] * w[j]`. Two words of activations give `(x0, x1)` and
/// `(x2, x3)`, one word of weights `SXTB16`s into `(w0, w2)` and `(w1, w3)`; the four
/// `SMLAxy` pick the matching halves, so no repacking: 9 instructions for 4 MACs.
#[inline(always)]
pub fn dw_mac16(r: &mut [i32; DW_GROUP], x: &[i16], w: &[i8]) {
    let (x01, x23, ww) = (word_i16(x), word_i16(&x[2..]), word_i8(w));
    let (w02, w13) = (sxtb16(ww), sxtb16_ror8(ww));
    r[0] = smlabb(x01, w02, r[0]);
    r[1] = smlatb(x01, w13, r[1]);
    r[2] = smlabt(x23, w02, r[2]);
    r[3] = smlatt(x23, w13, r[3]);
}

/// Reads two i16 as one word (little-endian: the first in the low half).
#[inline(always)]
pub(super) fn word_i16(c: &[i16]) -> u32 {
    let c = &c[..2];
    // SAFETY: `c` holds two i16, i.e. 4 readable bytes; the Cortex-M4 permits unaligned word
    // loads (LDR), and `read_unaligned` makes no alignment assumption anyway.
    unsafe { (c.as_ptr() as *const u32).read_unaligned() }
}

/// Reads four i8 as one word (little-endian: the first in the low byte).
#[inline(always)]
pub(super) fn word_i8(c: &[i8]) -> u32 {
    let c = &c[..4];
    // SAFETY: `c` holds 4 readable bytes; unaligned word loads are allowed (see `word_i16`).
    unsafe { (c.as_ptr() as *const u32).read_unaligned() }
}

/// Reorders each whole group of four activations to `(p0, p2, p1, p3)`, so that one word
/// load gives the `(p0, p2)` pair `SMLAD` multiplies with `SXTB16(w)` and the next gives
/// `(p1, p3)` for `SXTB16(w, ror 8)`: the repacking is paid once per vector instead of once
/// per weight row. A trailing partial group stays in order (the scalar tail reads it).
#[inline(always)]
fn prepare(p: &mut [i16]) {
    for g in p.chunks_exact_mut(4) {
        g.swap(1, 2);
    }
}

/// One group of [`dot2`]'s loop: the activation words `(p0, p2)`, `(p1, p3)` into u, v,
/// each row's weight word split by `SXTB16` into lo and x, 4 `SMLAD` (8 MACs, 12
/// instructions).
macro_rules! group {
    () => {
        concat!(
            "ldr {u}, [{p}], #4\n",
            "ldr {v}, [{p}], #4\n",
            "ldr {x}, [{q0}], #4\n",
            "sxtb16 {lo}, {x}\n",
            "sxtb16 {x}, {x}, ror #8\n",
            "smlad {a0}, {u}, {lo}, {a0}\n",
            "smlad {a0}, {v}, {x}, {a0}\n",
            "ldr {x}, [{q1}], #4\n",
            "sxtb16 {lo}, {x}\n",
            "sxtb16 {x}, {x}, ror #8\n",
            "smlad {a1}, {u}, {lo}, {a1}\n",
            "smlad {a1}, {v}, {x}, {a1}\n",
        )
    };
}

/// `Σ p[i] * w[i]` over a vector laid out by [`prepare`], for two rows at once (both rows
/// share each activation word). The groups of 4 activations go two per pass of an assembly
/// loop: per pass 4 activation words, 4 weight words, 8 `SXTB16`, 8 `SMLAD` (16 MACs) and
/// one count-and-branch, where the compiler's loop took a pass per group (14 instructions
/// per 8 MACs). An odd last group and the partial tail go after it. Not inlined: inlined,
/// its ten registers changed the allocation of the kernels around it (the stem measured
/// 28,000 instructions slower), and a call costs a few instructions per two rows.
#[inline(never)]
fn dot2(p: &[i16], w0: &[i8], w1: &[i8]) -> [i32; 2] {
    let n = p.len();
    let (w0, w1) = (&w0[..n], &w1[..n]);
    let body = n - n % 4;
    let (mut a0, mut a1) = (0i32, 0i32);
    let pairs = body / 8;
    if pairs > 0 {
        // SAFETY: `pairs >= 1` passes; pass `k` reads i16 `8k..8k + 8` of `p` and bytes
        // `8k..8k + 8` of `w0` and `w1`, with `8k + 8 <= body <= n` and all three slices `n`
        // long; the post-indexed loads advance the `p` cursor by 8 i16 and the row cursors
        // by 8 bytes a pass. Unaligned LDR is allowed on the Cortex-M4 (a row starts at any
        // byte of the weight blob). Register-only otherwise; `SUBS` sets the flags and
        // `SMLAD` may set the sticky Q flag, so no `preserves_flags`.
        unsafe {
            asm!(
                "2:",
                group!(),
                group!(),
                "subs {k}, {k}, #1",
                "bne 2b",
                p = inout(reg) p.as_ptr() => _,
                q0 = inout(reg) w0.as_ptr() => _,
                q1 = inout(reg) w1.as_ptr() => _,
                k = inout(reg) pairs => _,
                a0 = inout(reg) a0,
                a1 = inout(reg) a1,
                u = out(reg) _,
                v = out(reg) _,
                x = out(reg) _,
                lo = out(reg) _,
                options(pure, readonly, nostack)
            );
        }
    }
    let done = 8 * pairs;
    let groups = p[done..body]
        .chunks_exact(4)
        .zip(w0[done..body].chunks_exact(4))
        .zip(w1[done..body].chunks_exact(4));
    for ((pc, c0), c1) in groups {
        let (p02, p13) = (word_i16(&pc[..2]), word_i16(&pc[2..]));
        let (x0, x1) = (word_i8(c0), word_i8(c1));
        a0 = smlad(p13, sxtb16_ror8(x0), smlad(p02, sxtb16(x0), a0));
        a1 = smlad(p13, sxtb16_ror8(x1), smlad(p02, sxtb16(x1), a1));
    }
    for i in body..n {
        a0 = a0.wrapping_add(p[i] as i32 * w0[i] as i32);
        a1 = a1.wrapping_add(p[i] as i32 * w1[i] as i32);
    }
    [a0, a1]
}

/// [`Isa::dot2x2`]: vectors `p[..n]` and `p[PAIR_OFFSET..][..n]` against rows `w0`, `w1`
/// (`n <= PAIR_OFFSET`). Per 4 activations: 4 activation words, 2 weight words, 4 `SXTB16`,
/// 8 `SMLAD` (16 MACs).
#[inline(always)]
fn dot2x2(p: &[i16], n: usize, w0: &[i8], w1: &[i8]) -> [i32; 4] {
    const OFF: usize = PAIR_OFFSET;
    // The assembly below addresses the second vector as `#2048` (bytes) past the first.
    const _: () = assert!(OFF * 2 == 2048);
    let (pa, pb) = (&p[..n], &p[OFF..][..n]);
    let (w0, w1) = (&w0[..n], &w1[..n]);
    let body = n - n % 4;
    let (mut a0, mut a1, mut b0, mut b1) = (0i32, 0i32, 0i32, 0i32);
    let (mut pp, mut q0, mut q1) = (p.as_ptr(), w0.as_ptr(), w1.as_ptr());
    for _ in 0..body / 4 {
        // One group of 4 activations of both vectors against both rows, as one block so that
        // only 3 temporaries are live (the compiler's own schedule spills): 22 instructions
        // per 16 MACs, the pointers advanced by the post-indexed loads.
        // SAFETY: the group reads i16 `i..i + 4` of `pa` (at `pp`) and of `pb` (at `pp` +
        // 2 * OFF bytes, the same buffer `p`, which holds OFF + n i16) and bytes `i..i + 4` of
        // `w0` and `w1`, with `i + 4 <= body <= n`, all slices `n` long; `pp` moves by 4 i16
        // and `q0`, `q1` by 4 bytes per group. Unaligned LDR is allowed on the Cortex-M4.
        // Register-only otherwise; SMLAD's Q flag is not read.
        unsafe {
            asm!(
                "ldr {x}, [{q0}], #4",
                "sxtb16 {lo}, {x}",
                "sxtb16 {x}, {x}, ror #8",
                "ldr {v}, [{p}]",
                "smlad {a0}, {v}, {lo}, {a0}",
                "ldr {v}, [{p}, #2048]",
                "smlad {b0}, {v}, {lo}, {b0}",
                "ldr {v}, [{p}, #4]",
                "smlad {a0}, {v}, {x}, {a0}",
                "ldr {v}, [{p}, #2052]",
                "smlad {b0}, {v}, {x}, {b0}",
                "ldr {x}, [{q1}], #4",
                "sxtb16 {lo}, {x}",
                "sxtb16 {x}, {x}, ror #8",
                "ldr {v}, [{p}, #4]",
                "smlad {a1}, {v}, {x}, {a1}",
                "ldr {v}, [{p}, #2052]",
                "smlad {b1}, {v}, {x}, {b1}",
                "ldr {v}, [{p}, #2048]",
                "smlad {b1}, {v}, {lo}, {b1}",
                "ldr {v}, [{p}], #8",
                "smlad {a1}, {v}, {lo}, {a1}",
                p = inout(reg) pp,
                q0 = inout(reg) q0,
                q1 = inout(reg) q1,
                a0 = inout(reg) a0,
                a1 = inout(reg) a1,
                b0 = inout(reg) b0,
                b1 = inout(reg) b1,
                x = out(reg) _,
                lo = out(reg) _,
                v = out(reg) _,
                // No `preserves_flags`: SMLAD may set the sticky Q flag.
                options(pure, readonly, nostack)
            );
        }
    }
    for i in body..n {
        a0 = a0.wrapping_add(pa[i] as i32 * w0[i] as i32);
        a1 = a1.wrapping_add(pa[i] as i32 * w1[i] as i32);
        b0 = b0.wrapping_add(pb[i] as i32 * w0[i] as i32);
        b1 = b1.wrapping_add(pb[i] as i32 * w1[i] as i32);
    }
    [a0, a1, b0, b1]
}

/// Four dot products sharing `p` (laid out by [`prepare`]): the leading pairs of groups by
/// `arm_dot4` (all four rows in one pass), the rest (an odd group, a partial one) by [`dot`]
/// per row; where `arm_dot4` does not apply, two passes of two rows.
#[inline(always)]
fn dot4(p: &[i16], w: [&[i8]; 4]) -> [i32; 4] {
    let (mut r, done) = arm_dot4::dot4_pairs(p, w);
    if done == 0 {
        let [a, b] = dot2(p, w[0], w[1]);
        let [c, d] = dot2(p, w[2], w[3]);
        return [a, b, c, d];
    }
    if done < p.len() {
        // `done` is a multiple of 8: the rest starts at a group of `prepare`'s layout.
        for (s, row) in r.iter_mut().zip(w) {
            *s = s.wrapping_add(dot(&p[done..], &row[done..]));
        }
    }
    r
}

/// One dot product over `p` (laid out by [`prepare`]).
#[inline(always)]
fn dot(p: &[i16], w: &[i8]) -> i32 {
    let n = p.len();
    let w = &w[..n];
    let body = n - n % 4;
    let mut a = 0i32;
    for (pc, c) in p[..body].chunks_exact(4).zip(w[..body].chunks_exact(4)) {
        let (p02, p13, x) = (word_i16(&pc[..2]), word_i16(&pc[2..]), word_i8(c));
        a = smlad(p13, sxtb16_ror8(x), smlad(p02, sxtb16(x), a));
    }
    for i in body..n {
        a = a.wrapping_add(p[i] as i32 * w[i] as i32);
    }
    a
}
