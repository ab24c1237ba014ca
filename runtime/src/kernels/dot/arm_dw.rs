//! Cortex-M4 depthwise blocks: the sums of a block's whole groups of [`DW_GROUP`] channels
//! over one output pixel's window in one assembly block, every loop inside it (groups, kernel
//! rows, taps along a row), where the compiled loops of `fast/depthwise.rs` around
//! `dw_mac`/`dw_mac16` paid about a hundred instructions a group for bias loads, bounds
//! checks and counts kept on the stack. Per tap, int16 (zero point 0): 2 activation words, 1
//! weight word split by `SXTB16`, 4 `SMLAxy` (no repacking, as `dw_mac16`), 2 pointer steps
//! and the count: 13 instructions for 4 MACs, 11 in a row of three taps (written out);
//! int8: one activation word split and zero-point corrected as `dw_mac` does, 17 (15). Each sum must equal the reference's wrapping
//! sum; the embedded check's kernel self-test compares the depthwise kernel with the
//! reference on the device.

use super::DW_GROUP;
use crate::kernels::Act;
use core::arch::asm;

/// The block: its frame (`$f`, 12 words: see [`dw_block`]) copied onto the stack, then per
/// group the biases into r0-r3, `[sp, #36]` kernel rows of `$row` (the taps of one), the
/// sums stored by `STM`, the group's start moved by `$xstep` bytes of `x`.
macro_rules! block {
    ($row:expr, $xstep:literal, $f:expr, $c:expr) => {
        // SAFETY: the caller's checks (see `dw_block`) keep every read inside `x`, `w` and
        // the biases and every write inside the sums (word-aligned as `[i32]` is, which
        // STM needs); unaligned LDR is allowed on the Cortex-M4. The frame is read from
        // `$f` (12 words, word-aligned) and kept in 48 bytes below the stack pointer,
        // dropped before the block ends (no `nostack`). The flags (the counts, SMLAxy's Q,
        // SSUB16's GE) are written: no `preserves_flags`.
        unsafe {
            asm!(
                "sub sp, #48",
                "ldrd {a}, {b}, [{k}, #0]",
                "strd {a}, {b}, [sp, #0]",
                "ldrd {a}, {b}, [{k}, #8]",
                "strd {a}, {b}, [sp, #8]",
                "ldrd {a}, {b}, [{k}, #16]",
                "strd {a}, {b}, [sp, #16]",
                "ldrd {a}, {b}, [{k}, #24]",
                "strd {a}, {b}, [sp, #24]",
                "ldrd {a}, {b}, [{k}, #32]",
                "strd {a}, {b}, [sp, #32]",
                "ldrd {a}, {b}, [{k}, #40]",
                "strd {a}, {b}, [sp, #40]",
                "3:",
                "ldrd {xp}, {wp}, [sp, #16]",
                "ldr {a}, [sp, #24]",
                "ldr r0, [{a}], #4",
                "ldr r1, [{a}], #4",
                "ldr r2, [{a}], #4",
                "ldr r3, [{a}], #4",
                "str {a}, [sp, #24]",
                "ldr {a}, [sp, #36]",
                "str {a}, [sp]",
                "1:",
                $row,
                "ldrd {a}, {b}, [sp, #8]",
                "add {xp}, {xp}, {a}",
                "add {wp}, {wp}, {b}",
                "ldr {a}, [sp]",
                "subs {a}, {a}, #1",
                "str {a}, [sp]",
                "bne 1b",
                "ldr {a}, [sp, #28]",
                "stm {a}!, {{r0, r1, r2, r3}}",
                "str {a}, [sp, #28]",
                "ldrd {xp}, {wp}, [sp, #16]",
                concat!("add {xp}, {xp}, #", $xstep),
                "add {wp}, {wp}, #4",
                "strd {xp}, {wp}, [sp, #16]",
                "ldr {a}, [sp, #32]",
                "subs {a}, {a}, #1",
                "str {a}, [sp, #32]",
                "bne 3b",
                "add sp, #48",
                c = in(reg) $c,
                k = inout(reg) $f => _,
                xp = out(reg) _,
                wp = out(reg) _,
                a = out(reg) _,
                b = out(reg) _,
                t = out(reg) _,
                u = out(reg) _,
                out("r0") _,
                out("r1") _,
                out("r2") _,
                out("r3") _,
            );
        }
    };
}

/// A row of `[sp, #4]` taps of `$tap`, counted; three written out (no count) where the
/// window's row is the 3x3 kernel's whole row, as inside the input it always is.
macro_rules! row {
    ($tap:expr) => {
        concat!(
            "ldr {k}, [sp, #4]\n",
            "2:\n",
            $tap,
            "subs {k}, {k}, #1\n",
            "bne 2b\n"
        )
    };
    ($tap:expr, 3) => {
        concat!($tap, $tap, $tap)
    };
}

/// One int16 tap (zero point 0): `(x0, x1)`, `(x2, x3)`, the weights split into `(w0, w2)`,
/// `(w1, w3)`, each `SMLAxy` picking its halves (as `dw_mac16`).
macro_rules! tap16 {
    () => {
        concat!(
            "ldr {a}, [{xp}]\n",
            "ldr {b}, [{xp}, #4]\n",
            "ldr {t}, [{wp}]\n",
            "sxtb16 {u}, {t}\n",
            "sxtb16 {t}, {t}, ror #8\n",
            "smlabb r0, {a}, {u}, r0\n",
            "smlatb r1, {a}, {t}, r1\n",
            "smlabt r2, {b}, {u}, r2\n",
            "smlatt r3, {b}, {t}, r3\n",
            "add {xp}, {xp}, {c}, lsl #1\n",
            "add {wp}, {wp}, {c}\n",
        )
    };
}

/// One int8 tap: the activations split into `(x0, x2)`, `(x1, x3)` less the zero point
/// (`[sp, #40]`, both halves; `SSUB16` is exact: int8 minus an int8 zero point is within
/// ±255, as `dw_mac`), the weights into `(w0, w2)`, `(w1, w3)`.
macro_rules! tap8 {
    () => {
        concat!(
            "ldr {a}, [{xp}]\n",
            "ldr {t}, [{wp}]\n",
            "sxtb16 {b}, {a}\n",
            "sxtb16 {a}, {a}, ror #8\n",
            "ldr {u}, [sp, #40]\n",
            "ssub16 {b}, {b}, {u}\n",
            "ssub16 {a}, {a}, {u}\n",
            "sxtb16 {u}, {t}\n",
            "sxtb16 {t}, {t}, ror #8\n",
            "smlabb r0, {b}, {u}, r0\n",
            "smlabb r1, {a}, {t}, r1\n",
            "smlatt r2, {b}, {u}, r2\n",
            "smlatt r3, {a}, {t}, r3\n",
            "add {xp}, {xp}, {c}\n",
            "add {wp}, {wp}, {c}\n",
        )
    };
}

/// `acc[4 g + j] = bias(4 g + j) + Σ_taps (x[t + 4 g + j] - zp) * w[u + 4 g + j]` for every
/// whole group `g` of `acc` (`acc.len() / DW_GROUP` of them, `j < DW_GROUP`; the biases i32
/// LE from `bias`), the taps `t = xi + ty xrow + tx c`, `u = wi + ty wrow + tx c` of `win`
/// (`Isa::dw_block`'s `[xi, wi, ny, nx, xrow, wrow, c]`). Returns false (and writes nothing)
/// where it does not apply: no whole group, an empty window, int16 with a zero point, or a
/// window or bias reaching past its slice (never, for what `fast/depthwise.rs` passes).
#[inline(always)]
pub(super) fn dw_block<A: Act>(
    x: &[A],
    w: &[i8],
    bias: &[u8],
    win: &[usize; 7],
    zp: i32,
    acc: &mut [i32],
) -> bool {
    let [xi, wi, ny, nx, xrow, wrow, c] = *win;
    let groups = acc.len() / DW_GROUP;
    if groups == 0 || ny == 0 || nx == 0 || nx * c > xrow || nx * c > wrow {
        return false;
    }
    // The last group's last tap must lie inside both slices, its biases inside `bias`.
    let last = |at: usize, row: usize| at + (ny - 1) * row + (nx - 1) * c + DW_GROUP * groups;
    if last(xi, xrow) > x.len() || last(wi, wrow) > w.len() || bias.len() < 4 * DW_GROUP * groups {
        return false;
    }
    // The frame: rows left, taps a row, the steps between kernel rows (bytes of `x`, of `w`:
    // the row step less the taps the row advanced by), the group's first tap in `x` and
    // `w`, the biases, the sums, the groups left, the rows, the zero point in both halves.
    let sums = acc.as_mut_ptr() as usize;
    let frame = |xp: usize, xskip: usize| {
        [
            ny,
            nx,
            xskip,
            wrow - nx * c,
            xp,
            w.as_ptr().wrapping_add(wi) as usize,
            bias.as_ptr() as usize,
            sums,
            groups,
            ny,
            (zp as u16 as usize).wrapping_mul(0x0001_0001),
            0,
        ]
    };
    if let Some(x) = A::as_i16(x) {
        if zp != 0 {
            return false;
        }
        let f = frame(x.as_ptr().wrapping_add(xi) as usize, 2 * (xrow - nx * c));
        if nx == 3 {
            block!(row!(tap16!(), 3), "8", f.as_ptr(), c);
        } else {
            block!(row!(tap16!()), "8", f.as_ptr(), c);
        }
    } else if let Some(x) = A::as_i8(x) {
        let f = frame(x.as_ptr().wrapping_add(xi) as usize, xrow - nx * c);
        if nx == 3 {
            block!(row!(tap8!(), 3), "4", f.as_ptr(), c);
        } else {
            block!(row!(tap8!()), "4", f.as_ptr(), c);
        }
    } else {
        return false;
    }
    true
}
