//! Cortex-M4 requantization of a run of channels: [`super::requant_dsp`] in a loop written
//! out, because the compiler's (unrolled by four) spills to the stack at about 27
//! instructions an output, and inlined into a kernel it competes with the kernel's own
//! registers. Here: 18 instructions an output with a clamp, 13 when the clamp is the
//! output type's whole range (`SSAT`). Each output must equal `requant_dsp`'s (the embedded
//! check's kernel self-test compares them with the reference on the device).

use crate::kernels::{Act, OutQuant};
use core::arch::asm;

/// One output: `acc` and the channel's `(m, khi, sh)` (by `LDM` into r1-r3) to
/// `requant_dsp`'s code before its clamp, in `{v}`:
/// - `lo = (acc & 2^31) | 2^30`, `hi = khi + (acc >> 31)`: the 64-bit nudge;
/// - `SMLAL` adds `acc * m`; the high word shifted right by `sh` (1..=30 in a block that
///   takes `requant_dsp`: right shifts 2..=31);
/// - plus the zero point: a plain add, exact since `|hi >> sh| <= 2^30` and the zero point
///   lies within int16.
macro_rules! body {
    () => {
        concat!(
            "ldr {a}, [{pa}], #4\n",
            "ldm {pk}!, {{r1, r2, r3}}\n",
            "add r2, r2, {a}, asr #31\n",
            "and {v}, {a}, #0x80000000\n",
            "orr {v}, {v}, #0x40000000\n",
            "smlal {v}, r2, {a}, r1\n",
            "asr {v}, r2, r3\n",
            "add {v}, {v}, {zp}\n",
        )
    };
}

/// The loop over `n` outputs with the clamp `$clamp` and the store `$store`.
macro_rules! run_loop {
    ($clamp:expr, $store:expr, $acc:expr, $dk:expr, $out:expr, $n:expr, $zp:expr, $min:expr, $max:expr) => {
        // SAFETY: each iteration reads one i32 of `acc` (at `pa`), the three i32 of one
        // channel of `dk` (at `pk`, 12 bytes, word-aligned as `[i32; 3]` is) and writes one
        // output element (at `po`); it runs `n` times (`n >= 1`, checked by the caller), and
        // `acc`, `dk` and `out` hold at least `n` each (sliced by the caller), so every
        // access is in bounds. The flags (compare, subtract, `SSAT`'s Q) are written: no
        // `preserves_flags`.
        unsafe {
            asm!(
                "2:",
                body!(),
                $clamp,
                $store,
                "subs {n}, {n}, #1",
                "bne 2b",
                pa = inout(reg) $acc => _,
                pk = inout(reg) $dk => _,
                po = inout(reg) $out => _,
                n = inout(reg) $n => _,
                zp = in(reg) $zp,
                min = in(reg) $min,
                max = in(reg) $max,
                a = out(reg) _,
                v = out(reg) _,
                out("r1") _,
                out("r2") _,
                out("r3") _,
                options(nostack)
            );
        }
    };
}

/// The general clamp to `[min, max]`.
macro_rules! clamp {
    () => {
        "cmp {v}, {min}\nit lt\nmovlt {v}, {min}\ncmp {v}, {max}\nit gt\nmovgt {v}, {max}"
    };
}

/// `out[j] = requant_dsp(acc[j], dk[j].0, dk[j].1, dk[j].2, oq)` for every `j` (int8 or int16
/// outputs), for a block whose channels all take `requant_dsp`.
#[inline(never)]
pub(super) fn run<B: Act>(acc: &[i32], dk: &[[i32; 3]], oq: &OutQuant, out: &mut [B]) {
    let n = acc.len();
    let (dk, out) = (&dk[..n], &mut out[..n]);
    if n == 0 {
        return;
    }
    let (pa, pk) = (acc.as_ptr(), dk.as_ptr());
    let whole = oq.min == B::MIN && oq.max == B::MAX;
    let (zp, min, max) = (oq.out_zp, oq.min, oq.max);
    if let Some(o) = B::as_i8_mut(out) {
        let po = o.as_mut_ptr();
        if whole {
            run_loop!(
                "ssat {v}, #8, {v} @ the whole range, not {min}..{max}",
                "strb {v}, [{po}], #1",
                pa,
                pk,
                po,
                n,
                zp,
                min,
                max
            );
        } else {
            run_loop!(
                clamp!(),
                "strb {v}, [{po}], #1",
                pa,
                pk,
                po,
                n,
                zp,
                min,
                max
            );
        }
    } else if let Some(o) = B::as_i16_mut(out) {
        let po = o.as_mut_ptr();
        if whole {
            run_loop!(
                "ssat {v}, #16, {v} @ the whole range, not {min}..{max}",
                "strh {v}, [{po}], #2",
                pa,
                pk,
                po,
                n,
                zp,
                min,
                max
            );
        } else {
            run_loop!(
                clamp!(),
                "strh {v}, [{po}], #2",
                pa,
                pk,
                po,
                n,
                zp,
                min,
                max
            );
        }
    }
}
