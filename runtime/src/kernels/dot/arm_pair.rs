//! Cortex-M4 pixel pairs: two output pixels' inputs widened once into one interleaved
//! buffer ([`widen_pair`], the layout of `Isa::widen_pair`), then swept two weight rows at a
//! time ([`dot2x2_pair`]).
//!
//! The interleaving is what lets one `LDM` fetch the four activation words of a group (four
//! inputs of both pixels: `(a0, a2)`, `(a1, a3)`, `(b0, b2)`, `(b1, b3)`, the pairs `SMLAD`
//! multiplies with `SXTB16(w)` and `SXTB16(w, ror 8)`), and with them in registers each
//! weight word serves both pixels: per group and row pair 1 `LDM`, 4 weight loads, 4
//! `SXTB16` and 8 `SMLAD` (16 MACs), 17 instructions instead of the 22 of `dot2x2`. The
//! Cortex-M4 has 12 registers for it (r0-r5, r8-r12, lr): the 4 activations, the 4 sums and
//! 3 pointers leave one temporary, so each weight word is loaded twice (once per
//! `SXTB16`), and the loop's end is kept on the stack rather than in a register. Two groups
//! per iteration halve the loop's cost (3 instructions).
//!
//! Every function must equal the scalar wrapping sums of `Isa`'s default methods (the
//! layout's definition); the embedded check's kernel self-test compares them on the device.

use super::arm_dsp::{sxtb16, sxtb16_ror8, word_i16, word_i8};
use crate::kernels::Act;
use core::arch::asm;

/// Halfword-wise `a - b` (each half wrapping), as `super::arm_dsp`'s.
#[inline(always)]
fn ssub16(a: u32, b: u32) -> u32 {
    super::arm_dsp::ssub16(a, b)
}

/// Writes one word at `buf[i..i + 2]`.
#[inline(always)]
fn put(buf: &mut [i16], i: usize, v: u32) {
    let d = &mut buf[i..i + 2];
    // SAFETY: `d` holds two i16, 4 writable bytes; `write_unaligned` assumes no alignment.
    unsafe { (d.as_mut_ptr() as *mut u32).write_unaligned(v) }
}

/// `Isa::widen_pair` for the Cortex-M4: int8 words split by `SXTB16` (the even and odd bytes,
/// exactly the layout) with the zero point subtracted from both halves by `SSUB16` (exact:
/// int8 minus int8 is within ±255); int16 words repacked with `PKHBT`/`PKHTB`.
#[inline(always)]
pub(super) fn widen_pair<A: Act>(a: &[A], b: &[A], zp: i32, buf: &mut [i16]) {
    let n = a.len();
    let (b, buf) = (&b[..n], &mut buf[..2 * n]);
    let body = n - n % 4;
    let zp2 = (zp as u16 as u32).wrapping_mul(0x0001_0001);
    if let (Some(a), Some(b)) = (A::as_i8(a), A::as_i8(b)) {
        for g in 0..body / 4 {
            let (wa, wb) = (word_i8(&a[4 * g..]), word_i8(&b[4 * g..]));
            put(buf, 8 * g, ssub16(sxtb16(wa), zp2));
            put(buf, 8 * g + 2, ssub16(sxtb16_ror8(wa), zp2));
            put(buf, 8 * g + 4, ssub16(sxtb16(wb), zp2));
            put(buf, 8 * g + 6, ssub16(sxtb16_ror8(wb), zp2));
        }
    } else if let (Some(a), Some(b)) = (A::as_i16(a), A::as_i16(b)) {
        // (x0, x1), (x2, x3) -> (x0, x2), (x1, x3); minus the zero point (0 in every
        // validated file, so the subtraction is skipped then).
        let split = |lo: u32, hi: u32| {
            let (e, o) = ((lo & 0xFFFF) | (hi << 16), (lo >> 16) | (hi & 0xFFFF_0000));
            if zp == 0 {
                (e, o)
            } else {
                (ssub16(e, zp2), ssub16(o, zp2))
            }
        };
        for g in 0..body / 4 {
            let (ea, oa) = split(word_i16(&a[4 * g..]), word_i16(&a[4 * g + 2..]));
            let (eb, ob) = split(word_i16(&b[4 * g..]), word_i16(&b[4 * g + 2..]));
            put(buf, 8 * g, ea);
            put(buf, 8 * g + 2, oa);
            put(buf, 8 * g + 4, eb);
            put(buf, 8 * g + 6, ob);
        }
    }
    for i in body..n {
        buf[2 * i] = a[i].widen1(zp);
        buf[2 * i + 1] = b[i].widen1(zp);
    }
}

/// One group: four activation words by `LDM` (r0-r3, ascending as `LDM` requires), each row's
/// weight word loaded twice into the one temporary.
macro_rules! group {
    () => {
        concat!(
            "ldm {p}!, {{r0, r1, r2, r3}}\n",
            "ldr {t}, [{q0}]\n",
            "sxtb16 {t}, {t}\n",
            "smlad {a0}, r0, {t}, {a0}\n",
            "smlad {b0}, r2, {t}, {b0}\n",
            "ldr {t}, [{q0}], #4\n",
            "sxtb16 {t}, {t}, ror #8\n",
            "smlad {a0}, r1, {t}, {a0}\n",
            "smlad {b0}, r3, {t}, {b0}\n",
            "ldr {t}, [{q1}]\n",
            "sxtb16 {t}, {t}\n",
            "smlad {a1}, r0, {t}, {a1}\n",
            "smlad {b1}, r2, {t}, {b1}\n",
            "ldr {t}, [{q1}], #4\n",
            "sxtb16 {t}, {t}, ror #8\n",
            "smlad {a1}, r1, {t}, {a1}\n",
            "smlad {b1}, r3, {t}, {b1}\n",
        )
    };
}

/// `Isa::dot2x2_pair` for the Cortex-M4 (`buf` from [`widen_pair`], 4-byte aligned).
#[inline(always)]
pub(super) fn dot2x2_pair(buf: &[i16], n: usize, w0: &[i8], w1: &[i8], bias: [i32; 2]) -> [i32; 4] {
    let (buf, w0, w1) = (&buf[..2 * n], &w0[..n], &w1[..n]);
    // LDM needs word-aligned addresses (a fault otherwise, never a wrong sum).
    assert!(buf.as_ptr() as usize % 4 == 0);
    let groups = n / 4;
    let body = 4 * groups;
    let (mut a0, mut a1, mut b0, mut b1) = (bias[0], bias[1], bias[0], bias[1]);
    let (mut p, mut q0, mut q1) = (buf.as_ptr(), w0.as_ptr(), w1.as_ptr());
    if groups % 2 == 1 {
        // SAFETY: reads the first group's 16 bytes of `buf` (8 i16, within its `2 n` as
        // `groups >= 1`) at `p` and 4 bytes of each row at `q0`, `q1` (within their `n`);
        // `p` is word-aligned (asserted) for LDM, unaligned LDR is allowed on the Cortex-M4.
        // The pointers advance past what was read. Registers only otherwise; SMLAD may set
        // the sticky Q flag, which nothing reads: no `preserves_flags`.
        unsafe {
            asm!(
                group!(),
                p = inout(reg) p,
                q0 = inout(reg) q0,
                q1 = inout(reg) q1,
                a0 = inout(reg) a0,
                a1 = inout(reg) a1,
                b0 = inout(reg) b0,
                b1 = inout(reg) b1,
                t = out(reg) _,
                out("r0") _,
                out("r1") _,
                out("r2") _,
                out("r3") _,
                options(pure, readonly, nostack)
            );
        }
    }
    if groups >= 2 {
        // The end of the paired groups (16 bytes a group), pushed: no register is left for it.
        let end = p.wrapping_add(8 * (groups - groups % 2));
        // SAFETY: each iteration reads the next two groups of `buf` (32 bytes at `p`, which
        // stays word-aligned) and 8 bytes of each row at `q0`, `q1`; it runs `groups / 2`
        // times, ending when `p` reaches `end`, so the reads stay within the `2 n` i16 of
        // `buf` and the `n` bytes of each row that the odd group above did not read. The
        // end pointer is pushed below the stack pointer and popped before the block ends (no
        // `nostack`). The compare and SMLAD write flags: no `preserves_flags`.
        unsafe {
            asm!(
                "push {{{t}}}",
                "2:",
                group!(),
                group!(),
                "ldr {t}, [sp]",
                "cmp {p}, {t}",
                "bne 2b",
                "add sp, #4",
                p = inout(reg) p,
                q0 = inout(reg) q0,
                q1 = inout(reg) q1,
                a0 = inout(reg) a0,
                a1 = inout(reg) a1,
                b0 = inout(reg) b0,
                b1 = inout(reg) b1,
                t = inout(reg) end => _,
                out("r0") _,
                out("r1") _,
                out("r2") _,
                out("r3") _,
                options(pure, readonly)
            );
        }
    }
    let _ = (p, q0, q1);
    for i in body..n {
        let (a, b) = (buf[2 * i] as i32, buf[2 * i + 1] as i32);
        let (x0, x1) = (w0[i] as i32, w1[i] as i32);
        a0 = a0.wrapping_add(a * x0);
        a1 = a1.wrapping_add(a * x1);
        b0 = b0.wrapping_add(b * x0);
        b1 = b1.wrapping_add(b * x1);
    }
    [a0, a1, b0, b1]
}
