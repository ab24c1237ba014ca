//! TFLite's ADD, int8 and int16. int8 tabulates each input's rescaling (256 entries per
//! input) once per call; int16 (65,536 codes) runs the reference formula. One implementation
//! for every kernel path (AVX2's entry compiles it with AVX2); it must equal
//! [`crate::kernels::reference::add`] bit for bit.

use crate::kernels::requant::requant_dsp;
use crate::kernels::{reference, Act, AddParams, OutQuant};
use crate::quant::{mbqm, requant_i8};

/// TFLite's ADD. Same contract and bits as [`crate::kernels::reference::add`]. For int8 each input's
/// rescaled value depends only on its code, so the two rescalings are tabulated once per call
/// (2 x 256 entries, computed with the reference formula) and each element costs two
/// lookups, a wrapping add and the output requantization. int16 (65,536 codes: no table)
/// runs the reference formula.
// Inlined into AVX2's entry on x86_64; elsewhere the calls the device's counts were taken with.
#[cfg_attr(target_arch = "x86_64", inline(always))]
pub(super) fn add<A: Act>(p: &AddParams, a: &[A], b: &[A], out: &mut [A]) {
    if let (Some(a8), Some(b8)) = (A::as_i8(a), A::as_i8(b)) {
        if let Some(o8) = A::as_i8_mut(out) {
            return add_i8(p, a8, b8, o8);
        }
    }
    reference::add(p, a, b, out)
}

#[cfg_attr(target_arch = "x86_64", inline(always))]
fn add_i8(p: &AddParams, a: &[i8], b: &[i8], out: &mut [i8]) {
    assert!(a.len() >= out.len() && b.len() >= out.len());
    let ls = p.left_shift.min(30);
    let table = |zp: i32, m: i32, sh: i32| {
        let mut t = [0i32; 256];
        for (v, e) in (-128i32..128).zip(t.iter_mut()) {
            *e = mbqm(v.wrapping_sub(zp).wrapping_shl(ls), m, sh);
        }
        t
    };
    let ta = table(p.a_zp, p.a_multiplier, p.a_shift);
    let tb = table(p.b_zp, p.b_multiplier, p.b_shift);
    let at = |t: &[i32; 256], v: i8| t[(v as i16 + 128) as usize];
    let oq = OutQuant {
        in_zp: 0,
        out_zp: p.out_zp,
        min: p.min,
        max: p.max,
    };
    if p.out_multiplier >= 0 && p.out_shift <= -2 {
        // requant_dsp's domain (every validated file's ADD): see `requant/mod.rs`.
        let right = (-p.out_shift).min(31) as u32;
        let (khi, sh) = (1i32 << (right - 2), right - 1);
        for ((o, &av), &bv) in out.iter_mut().zip(a).zip(b) {
            let sum = at(&ta, av).wrapping_add(at(&tb, bv));
            *o = requant_dsp(sum, p.out_multiplier, khi, sh, &oq) as i8;
        }
    } else {
        for ((o, &av), &bv) in out.iter_mut().zip(a).zip(b) {
            let sum = at(&ta, av).wrapping_add(at(&tb, bv));
            *o = requant_i8(sum, p.out_multiplier, p.out_shift, p.out_zp, p.min, p.max);
        }
    }
}
