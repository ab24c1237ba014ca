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
//! per iteration halve the loop's cost (3 instructions). A block's whole pairs of rows, when
//! the vectors are whole groups, go through one assembly function instead
//! ([`dot2x2_pair_rows`]), which has 14 registers: each weight word loaded once, 15
//! instructions a group, and the biases, sums and counts handled in it (about 20
//! instructions a row pair where the inlined calls took about 70).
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
    // Whole groups by `chunks_exact`, whose fixed lengths let the compiler drop the bounds
    // checks that indexing by group paid (int8: about 40 instructions a group with them).
    let (head, _) = buf.split_at_mut(2 * body);
    let groups = head.chunks_exact_mut(8);
    if let (Some(a), Some(b)) = (A::as_i8(a), A::as_i8(b)) {
        for ((d, ga), gb) in groups.zip(a.chunks_exact(4)).zip(b.chunks_exact(4)) {
            let (wa, wb) = (word_i8(ga), word_i8(gb));
            put(d, 0, ssub16(sxtb16(wa), zp2));
            put(d, 2, ssub16(sxtb16_ror8(wa), zp2));
            put(d, 4, ssub16(sxtb16(wb), zp2));
            put(d, 6, ssub16(sxtb16_ror8(wb), zp2));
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
        for ((d, ga), gb) in groups.zip(a.chunks_exact(4)).zip(b.chunks_exact(4)) {
            let (ea, oa) = split(word_i16(ga), word_i16(&ga[2..]));
            let (eb, ob) = split(word_i16(gb), word_i16(&gb[2..]));
            put(d, 0, ea);
            put(d, 2, oa);
            put(d, 4, eb);
            put(d, 6, ob);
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
    assert!((buf.as_ptr() as usize).is_multiple_of(4));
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

/// What [`rows_asm`] reads, in the order its first `LDM` takes them.
#[repr(C)]
struct RowsArgs {
    acc_a: *mut i32,
    acc_b: *mut i32,
    bias: *const u8,
    pairs: usize,
    buf: *const i16,
    n: usize,
    rows: *const i8,
}

/// `Isa::dot2x2_pair_rows` for the Cortex-M4: every whole pair of rows of the block through
/// [`rows_asm`], one call for the block instead of one inlined [`dot2x2_pair`] (with its
/// bounds checks, bias loads and stores around) per pair. Taken when `n` is a whole number of
/// groups (every pointwise layer of the paper's network); returns the rows done.
#[inline(always)]
pub(super) fn dot2x2_pair_rows(
    buf: &[i16],
    n: usize,
    rows: &[i8],
    bias: &[u8],
    acc_a: &mut [i32],
    acc_b: &mut [i32],
) -> usize {
    let pairs = acc_a.len().min(acc_b.len()) / 2;
    if n == 0 || !n.is_multiple_of(4) || pairs == 0 {
        return 0;
    }
    let (buf, rows, bias) = (&buf[..2 * n], &rows[..2 * pairs * n], &bias[..8 * pairs]);
    // LDM needs word-aligned addresses (a fault otherwise, never a wrong sum).
    assert!((buf.as_ptr() as usize).is_multiple_of(4));
    let args = RowsArgs {
        acc_a: acc_a.as_mut_ptr(),
        acc_b: acc_b.as_mut_ptr(),
        bias: bias.as_ptr(),
        pairs,
        buf: buf.as_ptr(),
        n,
        rows: rows.as_ptr(),
    };
    // SAFETY: `rows_asm` reads `args` and, for each of the `pairs >= 1` row pairs, the
    // `2 n` i16 of `buf` (word-aligned, asserted), the pair's `2 n` weight bytes (rows
    // `2k, 2k + 1` of `rows`, within its `2 pairs n`) and 8 bias bytes (within the `8 pairs`
    // of `bias`), and writes two i32 of `acc_a` and of `acc_b` (both at least `2 pairs` long,
    // word-aligned as `[i32]` is, which STM needs); `n` is a non-zero multiple of 4, which
    // the group loop's end test relies on. It restores every callee-saved register.
    unsafe { rows_asm(&args) };
    2 * pairs
}

/// One group of four activations of both pixels (r0-r3 by `LDM` from r10) against both rows:
/// each row's weight word (from r11, r12) loaded once and split into r9 and r8 (the one
/// register more a function of its own has), the sums in r4, r5 (pixel a, rows 0 and 1) and r6,
/// r7 (pixel b): 15 instructions per 16 MACs.
macro_rules! group2 {
    () => {
        concat!(
            "ldm r10!, {{r0, r1, r2, r3}}\n",
            "ldr r8, [r11], #4\n",
            "sxtb16 r9, r8\n",
            "sxtb16 r8, r8, ror #8\n",
            "smlad r4, r0, r9, r4\n",
            "smlad r6, r2, r9, r6\n",
            "smlad r4, r1, r8, r4\n",
            "smlad r6, r3, r8, r6\n",
            "ldr r8, [r12], #4\n",
            "sxtb16 r9, r8\n",
            "sxtb16 r8, r8, ror #8\n",
            "smlad r5, r0, r9, r5\n",
            "smlad r7, r2, r9, r7\n",
            "smlad r5, r1, r8, r5\n",
            "smlad r7, r3, r8, r7\n",
        )
    };
}

/// A row pair's start: its two biases (two `LDR`: the file's biases need not be
/// word-aligned, which `LDM` would need) as both pixels' sums, the activation cursor r10
/// and its end lr, the rows' cursors r11 and r12.
macro_rules! row_pair_head {
    () => {
        concat!(
            "ldr r4, [r2], #4\n",
            "ldr r5, [r2], #4\n",
            "str r2, [sp, #8]\n",
            "mov r6, r4\n",
            "mov r7, r5\n",
            "ldrd r10, r8, [sp, #16]\n",
            "mov r11, r12\n",
            "add r12, r11, r8\n",
            "add lr, r10, r8, lsl #2\n",
        )
    };
}

/// A row pair's end: the four sums stored by `STM`, the cursors and the pairs left (its
/// flags for the loop's branch) back to the frame.
macro_rules! row_pair_tail {
    () => {
        concat!(
            "ldm sp, {{r0, r1, r2, r3}}\n",
            "stm r0!, {{r4, r5}}\n",
            "stm r1!, {{r6, r7}}\n",
            "subs r3, r3, #1\n",
            "stm sp, {{r0, r1, r2, r3}}\n",
        )
    };
}

// A function of its own in `global_asm!` (not a naked function, stable only after this
// crate's minimum Rust version), called through the C ABI.
core::arch::global_asm!(
    ".pushsection .text.reins_arm_pair_rows,\"ax\",%progbits",
    ".globl reins_arm_pair_rows",
    ".p2align 2",
    ".type reins_arm_pair_rows,%function",
    ".thumb_func",
    "reins_arm_pair_rows:",
    "push {{r4, r5, r6, r7, r8, r9, r10, r11, lr}}",
    "mov r12, r0",
    "ldm r12, {{r0, r1, r2, r3, r4, r5, r6}}",
    "sub sp, #24",
    // [sp]: acc_a, acc_b, bias, pairs left, buf, n.
    "stm sp, {{r0, r1, r2, r3, r4, r5}}",
    // r12: the next row pair's first row.
    "mov r12, r6",
    // An odd number of groups (the stem's field of 28) takes the loop at 1, which starts
    // each row pair with one group; an even one the loop at 5 (two a pass) or 7, without a
    // test per pair.
    "tst r5, #4",
    "bne 1f",
    // A multiple of four groups: four a pass (one end test per 64 MACs) at 7.
    "tst r5, #8",
    "beq 7f",
    "5:",
    row_pair_head!(),
    "6:",
    group2!(),
    group2!(),
    "cmp r10, lr",
    "bne 6b",
    row_pair_tail!(),
    "bne 5b",
    "b 9f",
    "7:",
    row_pair_head!(),
    "8:",
    group2!(),
    group2!(),
    group2!(),
    group2!(),
    "cmp r10, lr",
    "bne 8b",
    row_pair_tail!(),
    "bne 7b",
    "b 9f",
    "1:",
    row_pair_head!(),
    group2!(),
    "cmp r10, lr",
    "beq 3f",
    "2:",
    group2!(),
    group2!(),
    "cmp r10, lr",
    "bne 2b",
    "3:",
    row_pair_tail!(),
    "bne 1b",
    "9:",
    "add sp, #24",
    "pop {{r4, r5, r6, r7, r8, r9, r10, r11, pc}}",
    ".size reins_arm_pair_rows, . - reins_arm_pair_rows",
    ".popsection",
);

extern "C" {
    /// The row pairs of [`dot2x2_pair_rows`]. A function of its own (`global_asm!`), so that
    /// all of r0-r12 and lr are its own (r6 and r7 are not available to `asm!`): 4
    /// activations, 4 sums, 2 weight temporaries, the activation and two row cursors and the
    /// groups' end. The block's cursors (outputs, biases, pairs left) and constants (`buf`,
    /// `n`) live in a 24-byte frame on the stack and come back by one `LDM` per row pair. The
    /// groups go two per loop pass after an odd first one.
    #[link_name = "reins_arm_pair_rows"]
    fn rows_asm(args: *const RowsArgs);
}
