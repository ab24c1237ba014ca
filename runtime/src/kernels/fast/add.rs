//! TFLite's ADD, int8 and int16. int8 tabulates each input's rescaling (256 entries per
//! input) once per call; int16 (65,536 codes: no table) computes the three rescalings with
//! the requantization's 64-bit formulas (`requant::MbqmRight`, `requant_dsp`: one
//! multiply-add and a shift, no saturation guards) where the multipliers are non-negative
//! and the shifts right ones, as the exporter's are, and the reference formula otherwise. One
//! implementation for every kernel path without a SIMD ADD (the AVX2 and AVX-512 paths run
//! `add_x86.rs`); it must equal [`crate::kernels::reference::add`] bit for bit.

use crate::kernels::requant::{dsp_params, requant_dsp, MbqmRight};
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
    if let (Some(a16), Some(b16)) = (A::as_i16(a), A::as_i16(b)) {
        if let Some(o16) = A::as_i16_mut(out) {
            if add_i16(p, a16, b16, o16) {
                return;
            }
        }
    }
    reference::add(p, a, b, out)
}

/// int16 ADD with the inputs' rescalings by `MbqmRight` (one 64-bit multiply-add and a
/// shift each) and the output's by `requant_dsp` where it lies in its domain (`MbqmRight`
/// and the clamp otherwise); false (nothing written) for a negative multiplier or a left
/// shift. The general formula's guards cost the Cortex-M4 about 100 instructions an
/// element.
#[cfg_attr(target_arch = "x86_64", inline(always))]
fn add_i16(p: &AddParams, a: &[i16], b: &[i16], out: &mut [i16]) -> bool {
    let (Some(ra), Some(rb), Some(ro)) = (
        MbqmRight::new(p.a_multiplier, p.a_shift),
        MbqmRight::new(p.b_multiplier, p.b_shift),
        MbqmRight::new(p.out_multiplier, p.out_shift),
    ) else {
        return false;
    };
    assert!(a.len() >= out.len() && b.len() >= out.len());
    let ls = p.left_shift.min(30);
    let oq = OutQuant {
        in_zp: 0,
        out_zp: p.out_zp,
        min: p.min,
        max: p.max,
    };
    // As the reference: the left shift cannot overflow a validated file's codes, and wraps
    // (as its `wrapping_shl`) for a hand-made one.
    let sum = |av: i16, bv: i16| {
        let a1 = (av as i32).wrapping_sub(p.a_zp).wrapping_shl(ls);
        let b1 = (bv as i32).wrapping_sub(p.b_zp).wrapping_shl(ls);
        ra.apply(a1).wrapping_add(rb.apply(b1))
    };
    let pairs = out.iter_mut().zip(a).zip(b);
    match dsp_params(p.out_multiplier, p.out_shift) {
        Some((ko, so)) => {
            for ((o, &av), &bv) in pairs {
                *o = requant_dsp(sum(av, bv), p.out_multiplier, ko, so, &oq) as i16;
            }
        }
        None => {
            for ((o, &av), &bv) in pairs {
                let r = ro.apply(sum(av, bv));
                *o = r.saturating_add(oq.out_zp).clamp(oq.min, oq.max) as i16;
            }
        }
    }
    true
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
