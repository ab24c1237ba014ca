//! The int16 table lookup with interpolation on the paths without a gather (the Cortex-M4,
//! SSE2, portable): each element's two neighbouring samples read as one unaligned word
//! (`LDR` on the Cortex-M4) instead of four byte loads, the rest the reference's formula.
//! Must equal [`crate::kernels::reference::lut16`] bit for bit
//! (`conformance/tests/kernels_match.rs` runs every int16 code through it on the host's SSE2
//! path).

use model_format::LUT16_BYTES;

/// [`crate::kernels::reference::lut16`]: `u = x + 32768`, `k = u >> 7`, `f = u & 127`,
/// `out = clamp(t[k] + (((t[k + 1] - t[k]) * f + 64) >> 7))`, samples i16 LE.
// A call off x86_64 (as the reference's): inlined into the op loop it competed with the
// loop's registers.
#[cfg_attr(target_arch = "x86_64", inline(always))]
#[cfg_attr(not(target_arch = "x86_64"), inline(never))]
pub(super) fn lut16(table: &[u8], x: &[i16], out: &mut [i16]) {
    let t = &table[..LUT16_BYTES];
    for (o, &v) in out.iter_mut().zip(x) {
        let u = (v as i32 + 32768) as usize;
        let (k, f) = (u >> 7, (u & 127) as i32);
        // SAFETY: u < 65536, so k <= 511 and the word's bytes 2k..2k + 4 end at most at
        // 1026 = LUT16_BYTES = t.len(); `read_unaligned` assumes no alignment.
        let w = u32::from_le(unsafe { (t.as_ptr().add(2 * k) as *const u32).read_unaligned() });
        let (lo, hi) = (w as u16 as i16 as i32, (w as i32) >> 16);
        let y = lo + (((hi - lo) * f + 64) >> 7);
        *o = y.clamp(-32768, 32767) as i16;
    }
}

/// [`crate::kernels::reference::lut`] on the Cortex-M4: four codes a word, each index
/// (`x + 128`, the byte with its top bit flipped: one `EOR` for the four) extracted and
/// looked up by `LDRB`, the four results gathered into one word and stored; 16
/// instructions per four elements where the compiled loop took 23. The last `n % 4` go
/// through the reference.
#[cfg(reins_arm_dsp)]
#[inline(never)]
pub(super) fn lut8(table: &[u8; 256], x: &[i8], out: &mut [i8]) {
    let n = x.len().min(out.len());
    let (x, out) = (&x[..n], &mut out[..n]);
    let words = n / 4;
    if words > 0 {
        // SAFETY: `words >= 1` iterations, each reading one word of `x` and writing one of
        // `out` (4 of their `n >= 4 words` bytes; unaligned `LDR`/`STR` are allowed on the
        // Cortex-M4) and four bytes of `table` at indices below 256 (each a byte). The
        // count's subtraction writes the flags: no `preserves_flags`.
        unsafe {
            core::arch::asm!(
                "2:",
                "ldr {w}, [{x}], #4",
                "eor {w}, {w}, #0x80808080",
                "uxtb {a}, {w}",
                "ldrb {a}, [{t}, {a}]",
                "ubfx {b}, {w}, #8, #8",
                "ldrb {b}, [{t}, {b}]",
                "orr {a}, {a}, {b}, lsl #8",
                "ubfx {b}, {w}, #16, #8",
                "ldrb {b}, [{t}, {b}]",
                "orr {a}, {a}, {b}, lsl #16",
                "lsr {b}, {w}, #24",
                "ldrb {b}, [{t}, {b}]",
                "orr {a}, {a}, {b}, lsl #24",
                "str {a}, [{o}], #4",
                "subs {n}, {n}, #1",
                "bne 2b",
                x = inout(reg) x.as_ptr() => _,
                o = inout(reg) out.as_mut_ptr() => _,
                n = inout(reg) words => _,
                t = in(reg) table.as_ptr(),
                w = out(reg) _,
                a = out(reg) _,
                b = out(reg) _,
                options(nostack)
            );
        }
    }
    let done = 4 * words;
    crate::kernels::reference::lut(table, &x[done..], &mut out[done..]);
}
