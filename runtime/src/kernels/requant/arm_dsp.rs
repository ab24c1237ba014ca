//! Cortex-M4 requantization of a run of channels: [`super::requant_dsp`] in a loop written
//! out, because the compiler's (unrolled by four) spills to the stack at about 27
//! instructions an output, and inlined into a kernel it competes with the kernel's own
//! registers. Here, in groups of four channels (`run`): 8 to 10¼ instructions an output,
//! the clamp of the four in one go on packed lanes; one at a time (the rest of a block): 17
//! with a clamp, 11 when the clamp is the output type's whole range (`SSAT`). The output's
//! zero point is folded into the constants `ChannelParams` decodes (`khi`), so no output
//! adds it. Each output must equal `requant_dsp`'s (the embedded check's kernel self-test
//! compares them with the reference on the device).

use crate::kernels::{Act, OutQuant};
use core::arch::asm;

/// One output: `acc` and the channel's `(m, khi, sh)` (by `LDM` into r1-r3) to
/// `requant_dsp`'s code before its clamp, in `{v}`:
/// - `lo = (acc & 2^31) | 2^30`, `hi = khi + (acc >> 31)`: the 64-bit nudge;
/// - `SMLAL` adds `acc * m`; the high word shifted right by `sh` (1..=30 in a block that
///   takes `requant_dsp`: right shifts 2..=31);
/// - the zero point is in `khi` already (`zp 2^sh`, folded by `ChannelParams`), so the
///   shifted high word is the code before the clamp.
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
        )
    };
}

/// The loop over `n` outputs with the clamp `$clamp` and the store `$store`.
macro_rules! run_loop {
    ($clamp:expr, $store:expr, $acc:expr, $dk:expr, $out:expr, $n:expr, $min:expr, $max:expr) => {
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

/// One channel of a group: `requant_dsp`'s code before the zero point and the clamp, from the
/// accumulator in `$a` into `$v` (the channel's `(m, khi, sh)` by `LDM` into r1-r3), as
/// `body!` does it.
macro_rules! half {
    ($a:literal, $v:literal) => {
        concat!(
            "ldm {pk}!, {{r1, r2, r3}}\n",
            "add r2, r2, ",
            $a,
            ", asr #31\n",
            "and ",
            $v,
            ", ",
            $a,
            ", #0x80000000\n",
            "orr ",
            $v,
            ", ",
            $v,
            ", #0x40000000\n",
            "smlal ",
            $v,
            ", r2, ",
            $a,
            ", r1\n",
            "asr ",
            $v,
            ", r2, r3\n",
        )
    };
}

/// Int8 group: saturated to int8 (`SSAT`; the zero point is folded into `khi`) and the
/// byte put into r0 at bit `$at` (`BFI`; the first one is r0 itself).
macro_rules! put8 {
    ($v:literal, 0) => {
        concat!("ssat ", $v, ", #8, ", $v, "\n")
    };
    ($v:literal, $at:literal) => {
        concat!("ssat ", $v, ", #8, ", $v, "\n", "bfi r0, ", $v, ", #", $at, ", #8\n",)
    };
}

/// The loop over `n` groups of four int8 outputs: the accumulators two at a time by `LDM`
/// (r4, r5), the four bytes gathered in r0, then `$post` (the clamp of all four bytes at
/// once, with the byte-replicated `min` and `max` that the block pushed and `LDM` reads back
/// from the stack into r1, r2) and one `STR`.
macro_rules! quad8_loop {
    ($post:expr, $acc:expr, $dk:expr, $out:expr, $n:expr, $k:expr) => {
        // SAFETY: each iteration reads four i32 of `acc` (at `pa`, word-aligned as `[i32]`
        // is, which `LDM` needs), the twelve i32 of four channels of `dk` (at `pk`,
        // word-aligned as `[i32; 3]` is) and writes four output bytes (at `po`; unaligned
        // stores are allowed on the Cortex-M4); it runs `n` times (`n >= 1`, checked by the
        // caller), and `acc`, `dk` and `out` hold at least `4 n` each (sliced by the caller),
        // so every access is in bounds. The two constants are pushed below the stack pointer
        // and dropped before the block ends (no `nostack`). The flags (`SSAT`'s Q, `SSUB8`'s
        // GE, the loop's count) are written: no `preserves_flags`.
        unsafe {
            asm!(
                "push {{r1, r2}}",
                "2:",
                "ldm {pa}!, {{r4, r5}}",
                half!("r4", "r0"),
                put8!("r0", 0),
                half!("r5", "r4"),
                put8!("r4", "8"),
                "ldm {pa}!, {{r4, r5}}",
                half!("r4", "{t}"),
                put8!("{t}", "16"),
                half!("r5", "r4"),
                put8!("r4", "24"),
                $post,
                "str r0, [{po}], #4",
                "subs {n}, {n}, #1",
                "bne 2b",
                "add sp, #8",
                pa = inout(reg) $acc => _,
                pk = inout(reg) $dk => _,
                po = inout(reg) $out => _,
                n = inout(reg) $n => _,
                t = out(reg) _,
                inout("r1") $k[0] => _,
                inout("r2") $k[1] => _,
                out("r3") _,
                out("r0") _,
                out("r4") _,
                out("r5") _,
            );
        }
    };
}

/// Int16 pair: both values saturated to int16 (`SSAT`) and packed, `$lo` in the low half
/// (`PKHBT`).
macro_rules! pack16 {
    ($lo:literal, $hi:literal) => {
        concat!(
            "ssat ",
            $lo,
            ", #16, ",
            $lo,
            "\n",
            "ssat ",
            $hi,
            ", #16, ",
            $hi,
            "\n",
            "pkhbt ",
            $lo,
            ", ",
            $lo,
            ", ",
            $hi,
            ", lsl #16\n",
        )
    };
}

/// The loop over `n` groups of four int16 outputs: the accumulators two at a
/// time by `LDM` (r4, r5), the pairs packed into r0 and `{t}`, then `$post` (the clamp of
/// both words' halves, with the halfword-replicated `min` and `max` that the block pushed
/// and `LDM` reads back from the stack into r1, r2) and two `STR` (not `STRD`, which would
/// need a word-aligned address).
macro_rules! quad16_loop {
    ($post:expr, $acc:expr, $dk:expr, $out:expr, $n:expr, $k:expr) => {
        // SAFETY: as `quad8_loop!`'s, with four i16 outputs (8 bytes at `po`) an iteration.
        unsafe {
            asm!(
                "push {{r1, r2}}",
                "2:",
                "ldm {pa}!, {{r4, r5}}",
                half!("r4", "r0"),
                half!("r5", "r4"),
                pack16!("r0", "r4"),
                "ldm {pa}!, {{r4, r5}}",
                half!("r4", "{t}"),
                half!("r5", "r4"),
                pack16!("{t}", "r4"),
                $post,
                "str r0, [{po}], #4",
                "str {t}, [{po}], #4",
                "subs {n}, {n}, #1",
                "bne 2b",
                "add sp, #8",
                pa = inout(reg) $acc => _,
                pk = inout(reg) $dk => _,
                po = inout(reg) $out => _,
                n = inout(reg) $n => _,
                t = out(reg) _,
                inout("r1") $k[0] => _,
                inout("r2") $k[1] => _,
                out("r3") _,
                out("r0") _,
                out("r4") _,
                out("r5") _,
            );
        }
    };
}

/// `x`'s low byte in every byte of a word.
#[inline(always)]
fn bytes4(x: i32) -> i32 {
    (x as u8 as u32).wrapping_mul(0x0101_0101) as i32
}

/// `x`'s low halfword in both halfwords of a word.
#[inline(always)]
fn halves2(x: i32) -> i32 {
    (x as u16 as u32).wrapping_mul(0x0001_0001) as i32
}

/// `out[j] = requant_dsp(acc[j], dk[j].0, dk[j].1, dk[j].2, oq)` for every `j` (int8 or int16
/// outputs), for a block whose channels all take `requant_dsp`.
///
/// Whole groups of four channels go at once: the outputs saturated to the output type
/// (`SSAT`), gathered into words and clamped all together (`SSUB8`/`SSUB16` set each lane's
/// GE bits where the difference is non-negative, `SEL` picks by them), stored by word: per
/// four outputs 36 instructions (int8, the whole range), 41 (int8 with a clamp), 36 (int16,
/// the whole range), 41 (int16 clamped below only), 45 (int16 clamped), instead of 44 to 68
/// one at a time. Exact because
/// the clamp range lies within the output type (checked, else one at a time): a value
/// beyond it clamps to the same bound whether saturated first or not. The clamps go in
/// `i32::clamp`'s order (`max` wins should `min > max`, which no validated file has). The
/// last `n % 4` go one at a time. `dk`'s `khi` hold the zero point (`ChannelParams` on this
/// target).
#[inline(never)]
pub(super) fn run<B: Act>(acc: &[i32], dk: &[[i32; 3]], oq: &OutQuant, out: &mut [B]) {
    let n = acc.len();
    let (dk, out) = (&dk[..n], &mut out[..n]);
    if n == 0 {
        return;
    }
    let (pa, pk) = (acc.as_ptr(), dk.as_ptr());
    let quads = n / 4;
    let whole = oq.min == B::MIN && oq.max == B::MAX;
    let in_range = |x: i32| (B::MIN..=B::MAX).contains(&x);
    let fits = quads > 0 && in_range(oq.min) && in_range(oq.max);
    let mut done = 0;
    if let Some(o) = B::as_i8_mut(out) {
        let po = o.as_mut_ptr();
        if fits {
            if whole {
                quad8_loop!("", pa, pk, po, quads, [0, 0]);
            } else {
                let k = [bytes4(oq.min), bytes4(oq.max)];
                quad8_loop!(
                    "ldm sp, {{r1, r2}}\nssub8 r4, r0, r1\nsel r0, r0, r1\nssub8 r4, r2, r0\nsel r0, r0, r2",
                    pa,
                    pk,
                    po,
                    quads,
                    k
                );
            }
            done = 4 * quads;
        }
    } else if let Some(o) = B::as_i16_mut(out) {
        let po = o.as_mut_ptr();
        if fits {
            let k = [halves2(oq.min), halves2(oq.max)];
            if whole {
                quad16_loop!("", pa, pk, po, quads, k);
            } else if oq.max == B::MAX {
                // The upper bound is SSAT's: only the lower one.
                quad16_loop!(
                    "ldr r1, [sp]\nssub16 r4, r0, r1\nsel r0, r0, r1\nssub16 r4, {t}, r1\nsel {t}, {t}, r1",
                    pa,
                    pk,
                    po,
                    quads,
                    k
                );
            } else {
                quad16_loop!(
                    concat!(
                        "ldm sp, {{r1, r2}}\n",
                        "ssub16 r4, r0, r1\nsel r0, r0, r1\nssub16 r4, r2, r0\nsel r0, r0, r2\n",
                        "ssub16 r4, {t}, r1\nsel {t}, {t}, r1\nssub16 r4, r2, {t}\nsel {t}, {t}, r2",
                    ),
                    pa,
                    pk,
                    po,
                    quads,
                    k
                );
            }
            done = 4 * quads;
        }
    }
    if done < n {
        run_single(&acc[done..], &dk[done..], oq, &mut out[done..]);
    }
}

/// [`run`] one output at a time (`acc` not empty).
#[inline(always)]
fn run_single<B: Act>(acc: &[i32], dk: &[[i32; 3]], oq: &OutQuant, out: &mut [B]) {
    let n = acc.len();
    let (dk, out) = (&dk[..n], &mut out[..n]);
    let (pa, pk) = (acc.as_ptr(), dk.as_ptr());
    let whole = oq.min == B::MIN && oq.max == B::MAX;
    let (min, max) = (oq.min, oq.max);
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
                min,
                max
            );
        } else {
            run_loop!(clamp!(), "strb {v}, [{po}], #1", pa, pk, po, n, min, max);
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
                min,
                max
            );
        } else {
            run_loop!(clamp!(), "strh {v}, [{po}], #2", pa, pk, po, n, min, max);
        }
    }
}
