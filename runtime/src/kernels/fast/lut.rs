//! The int16 table lookup with interpolation on the paths without a gather (the Cortex-M4,
//! SSE2, portable): each element's two neighbouring samples read as one unaligned word
//! (`LDR` on the Cortex-M4) instead of four byte loads, the rest the reference's formula.
//! Must equal [`crate::kernels::reference::lut16`] bit for bit (`tests/kernels_match.rs`
//! runs every int16 code through it on the host's SSE2 path).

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
