//! Fixed-point requantization with gemmlowp's rounding, and the float-to-int8 input step.
//!
//! These few functions decide every output bit of the network, so they are written once and
//! shared by the reference and the optimised kernels: the kernels may reorder the integer sums
//! (wrapping i32 arithmetic is associative), but they never round differently.

/// gemmlowp's `SaturatingRoundingDoublingHighMul`: `a * b / 2^31` rounded to nearest,
/// the one overflowing case (`i32::MIN * i32::MIN`) saturating to `i32::MAX`.
///
/// gemmlowp adds a nudge of `2^30` (non-negative products) or `1 - 2^30` (negative ones) and
/// divides by `2^31` truncating toward zero. For a negative product `p` that truncation is
/// `floor((p + 1 - 2^30 + 2^31 - 1) / 2^31) = floor((p + 2^30) / 2^31)`, the same expression
/// as for a non-negative one; so the whole function is one arithmetic shift, `(p + 2^30) >>
/// 31` (ties round up: an exact -0.5 gives 0, +0.5 gives 1). On a Cortex-M4 that is `SMULL`
/// and a few adds instead of a 64-bit division. `conformance/tests/quant.rs` checks it against the
/// nudge-and-divide form in i128.
#[inline(always)]
pub fn srdhm(a: i32, b: i32) -> i32 {
    if a == i32::MIN && b == i32::MIN {
        return i32::MAX;
    }
    // |a * b| <= 2^62 here, so the sum cannot overflow and the shifted value fits in i32.
    ((a as i64 * b as i64 + (1 << 30)) >> 31) as i32
}

/// gemmlowp's `RoundingDivideByPOT`: `x / 2^exponent` rounded to nearest, ties away from
/// zero. `exponent` is clamped to `0..=31` (validated shifts never leave that range).
#[inline(always)]
pub fn rdbpot(x: i32, exponent: i32) -> i32 {
    let e = exponent.clamp(0, 31) as u32;
    // In u32, 1 << 31 does not overflow, so the mask is 2^e - 1 for every e in 0..=31.
    let mask = (1u32 << e).wrapping_sub(1) as i32;
    let remainder = x & mask;
    let threshold = (mask >> 1) + (x < 0) as i32;
    (x >> e) + (remainder > threshold) as i32
}

/// TFLite's `MultiplyByQuantizedMultiplier`: `x * m * 2^s / 2^31` with the rounding above.
/// A positive shift is applied (saturating) before the high multiply, a negative one after.
#[inline(always)]
pub fn mbqm(x: i32, multiplier: i32, shift: i32) -> i32 {
    let left = shift.clamp(0, 30);
    let right = (-shift).clamp(0, 31);
    rdbpot(srdhm(x.saturating_mul(1 << left), multiplier), right)
}

/// Requantizes an accumulator to an activation code: `clamp(zp + MBQM(acc), min, max)`.
/// The zero point is added saturating so that a huge `MBQM` result still clamps, not wraps.
#[inline(always)]
pub fn requant(acc: i32, multiplier: i32, shift: i32, zp: i32, min: i32, max: i32) -> i32 {
    mbqm(acc, multiplier, shift)
        .saturating_add(zp)
        .clamp(min, max)
}

/// [`requant`] to an int8 output (`min`, `max` within int8).
#[inline(always)]
pub fn requant_i8(acc: i32, multiplier: i32, shift: i32, zp: i32, min: i32, max: i32) -> i8 {
    requant(acc, multiplier, shift, zp, min, max) as i8
}

/// Quantizes one float input to int8 with `scale` and `zero_point`, saturating.
///
/// `y = x / scale` in f32 (IEEE, the same bits on x86 and the Cortex-M4F); NaN gives the
/// zero point (the code of 0.0); otherwise `y` is rounded half away from zero as
/// `(y + 0.5) as i32` or `(y - 0.5) as i32` (Rust's float-to-int cast saturates, so ±inf and
/// 1e30 reach `i32::MAX`/`MIN`), the zero point is added saturating, and the result is
/// clamped to `[-128, 127]`. So +inf and 1e30 give 127, -inf gives -128.
#[inline]
pub fn quantize_f32(x: f32, scale: f32, zero_point: i32) -> i8 {
    quantize_f32_to(x, scale, zero_point, -128, 127) as i8
}

/// [`quantize_f32`] into the codes `[min, max]` (int16 inputs: `[-32768, 32767]`).
#[inline]
pub fn quantize_f32_to(x: f32, scale: f32, zero_point: i32, min: i32, max: i32) -> i32 {
    let y = x / scale;
    // NaN takes no branch of its own: it fails `y >= 0.0` and `(NaN - 0.5) as i32` is 0, so
    // it reaches the zero point through the same instructions as any input (an early return
    // made NaN scalars 11 instructions cheaper each on the Cortex-M4, a cost that depended on
    // the input).
    let r = if y >= 0.0 {
        (y + 0.5) as i32
    } else {
        (y - 0.5) as i32
    };
    r.saturating_add(zero_point).clamp(min, max)
}

/// Splits a real multiplier into a Q31 multiplier and shift (TFLite's `QuantizeMultiplier`),
/// for exporters and test graphs: `real ~= m / 2^31 * 2^shift`. Zero or a negative or
/// non-finite value gives `(0, 0)`, as does one too small for the validated shift `-31`; one
/// of `2^30` or more saturates to the largest representable, `(i32::MAX, 30)`.
pub fn quantize_multiplier(real: f64) -> (i32, i8) {
    if !(real.is_finite() && real > 0.0) {
        return (0, 0);
    }
    // real = q * 2^shift with q in [0.5, 1): found by halving/doubling (exact in binary
    // floating point, and no libm in no_std).
    let (mut q, mut shift) = (real, 0i32);
    while q >= 1.0 && shift <= 31 {
        q /= 2.0;
        shift += 1;
    }
    while q < 0.5 && shift >= -32 {
        q *= 2.0;
        shift -= 1;
    }
    if shift > 30 {
        return (i32::MAX, 30);
    }
    if shift < -31 {
        return (0, 0);
    }
    let mut m = (q * (1u64 << 31) as f64 + 0.5) as i64;
    if m == 1i64 << 31 {
        m /= 2;
        shift += 1;
        if shift > 30 {
            return (i32::MAX, 30);
        }
    }
    (m as i32, shift as i8)
}
