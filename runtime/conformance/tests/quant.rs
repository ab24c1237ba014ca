//! gemmlowp rounding and input quantization, against wide-integer re-implementations and a
//! few values worked out by hand the way TFLite computes them.
use proptest::prelude::*;
use runtime::quant::{mbqm, quantize_f32, quantize_multiplier, rdbpot, requant_i8, srdhm};

/// gemmlowp's SaturatingRoundingDoublingHighMul literally: nudge, then a truncating
/// division, in i128 so nothing can overflow; saturate at the end.
fn srdhm_wide(a: i32, b: i32) -> i32 {
    let ab = a as i128 * b as i128;
    let nudge = if ab >= 0 {
        1i128 << 30
    } else {
        1 - (1i128 << 30)
    };
    let q = (ab + nudge) / (1i128 << 31); // Rust's integer division truncates, as C's does
    q.clamp(i32::MIN as i128, i32::MAX as i128) as i32
}

/// `x / 2^e` rounded to nearest, ties away from zero, in i64.
fn rdbpot_wide(x: i32, e: u32) -> i32 {
    if e == 0 {
        return x;
    }
    let d = 1i64 << e;
    let (x, h) = (x as i64, d / 2);
    let q = if x >= 0 { (x + h) / d } else { -((-x + h) / d) };
    // Ties away from zero on both sides (threshold = mask/2, plus one for negatives).
    q as i32
}

#[test]
fn srdhm_edges() {
    assert_eq!(srdhm(i32::MIN, i32::MIN), i32::MAX);
    assert_eq!(srdhm(i32::MIN, i32::MAX), -i32::MAX);
    assert_eq!(srdhm(i32::MAX, i32::MAX), i32::MAX - 1);
    assert_eq!(srdhm(i32::MIN, 1 << 30), -(1 << 30));
    assert_eq!(srdhm(0, i32::MIN), 0);
    // 1 * 2^30 / 2^31 = 0.5 rounds up; gemmlowp's negative nudge (1 - 2^30) with truncating
    // division sends an exact -0.5 to 0, not -1.
    assert_eq!(srdhm(1, 1 << 30), 1);
    assert_eq!(srdhm(-1, 1 << 30), 0);
    assert_eq!(srdhm(-3, 1 << 30), -1); // -1.5 -> -1
                                        // 3 * 0.25 = 0.75 -> 1; 1 * 0.25 -> 0.
    assert_eq!(srdhm(3, 1 << 29), 1);
    assert_eq!(srdhm(1, 1 << 29), 0);
}

#[test]
fn rdbpot_edges() {
    assert_eq!(rdbpot(5, 1), 3); // 2.5 -> 3
    assert_eq!(rdbpot(-5, 1), -3); // -2.5 -> -3
    assert_eq!(rdbpot(-6, 2), -2); // -1.5 -> -2
    assert_eq!(rdbpot(-2, 2), -1); // -0.5 -> -1
    assert_eq!(rdbpot(-1, 2), 0); // -0.25 -> 0
    assert_eq!(rdbpot(i32::MIN, 31), -1);
    assert_eq!(rdbpot(i32::MAX, 31), 1);
    assert_eq!(rdbpot(i32::MIN, 0), i32::MIN);
    assert_eq!(rdbpot(i32::MIN, 1), -(1 << 30));
    assert_eq!(rdbpot(i32::MAX, 1), 1 << 30);
}

#[test]
fn mbqm_by_hand() {
    // TFLite: acc 1000, real multiplier 0.0123 -> QuantizeMultiplier gives m = 1690499128
    // (0.0123 * 2^6 = 0.7872 in Q31), shift -6; 1000 * 0.0123 = 12.3 -> 12.
    let (m, s) = quantize_multiplier(0.0123);
    assert_eq!((m, s), (1690499128, -6));
    assert_eq!(mbqm(1000, m, s as i32), 12);
    assert_eq!(mbqm(-1000, m, s as i32), -12);
    // Multiplier 0.5 (2^30, shift 0): 7 * 0.5 = 3.5 -> 4; -3.5 -> -3 (SRDHM's negative tie).
    assert_eq!(mbqm(7, 1 << 30, 0), 4);
    assert_eq!(mbqm(-7, 1 << 30, 0), -3);
    // The same through RDBPOT (multiplier 1.0 ~ i32::MAX, shift -1): ties away from zero.
    assert_eq!(mbqm(7, i32::MAX, -1), 4);
    assert_eq!(mbqm(-7, i32::MAX, -1), -4);
    // A left shift saturates before the multiply: i32::MAX * 2^1 saturates, * 0.5.
    assert_eq!(mbqm(i32::MAX, 1 << 30, 1), 1 << 30);
    assert_eq!(mbqm(i32::MIN, i32::MAX, 30), i32::MIN + 1);
    assert_eq!(mbqm(i32::MIN, 0, -31), 0);
    // Requant to int8 saturates through the zero point instead of wrapping.
    assert_eq!(requant_i8(i32::MAX, i32::MAX, 30, 127, -128, 127), 127);
    assert_eq!(requant_i8(i32::MIN, i32::MAX, 30, -128, -128, 127), -128);
    assert_eq!(requant_i8(100, 1 << 30, 0, -10, -10, 127), 40);
    assert_eq!(requant_i8(-100, 1 << 30, 0, 5, 5, 127), 5); // ReLU clamp at zp
}

#[test]
fn scalar_quantization_is_saturating_and_defined() {
    let (s, zp) = (0.01, 3);
    assert_eq!(quantize_f32(0.0, s, zp), 3);
    assert_eq!(quantize_f32(f32::NAN, s, zp), 3);
    assert_eq!(quantize_f32(f32::INFINITY, s, zp), 127);
    assert_eq!(quantize_f32(f32::NEG_INFINITY, s, zp), -128);
    assert_eq!(quantize_f32(1e30, s, zp), 127);
    assert_eq!(quantize_f32(-1e30, s, zp), -128);
    assert_eq!(quantize_f32(0.5, s, zp), 53);
    assert_eq!(quantize_f32(-0.5, s, zp), -47);
    // Half away from zero: 0.025 / 0.01 = 2.5 (in f32, 2.4999998) and 0.125 / 0.25 = 0.5.
    assert_eq!(quantize_f32(0.125, 0.25, 0), 1);
    assert_eq!(quantize_f32(-0.125, 0.25, 0), -1);
    assert_eq!(quantize_f32(0.375, 0.25, 0), 2);
    assert_eq!(quantize_f32(1.0, 0.01, 120), 127);
}

#[test]
fn quantize_multiplier_round_trips() {
    for &r in &[
        1.0e-9,
        3.1e-5,
        0.0123,
        0.5,
        0.999_999_999_9,
        1.0,
        1.5,
        1234.5,
    ] {
        let (m, s) = quantize_multiplier(r);
        let back = m as f64 / (1u64 << 31) as f64 * 2f64.powi(s as i32);
        assert!((back - r).abs() <= r * 1e-9, "{r}: ({m}, {s}) -> {back}");
    }
    assert_eq!(quantize_multiplier(0.0), (0, 0));
    assert_eq!(quantize_multiplier(f64::NAN), (0, 0));
}

/// The exporter once had its own split that saturated at `2^30` where this one kept the
/// mantissa and clamped the shift (a multiplier of `2^31` came back as about `2^30 * 0.5`).
#[test]
fn quantize_multiplier_saturates_at_two_to_the_thirty() {
    let below = 2f64.powi(30) * (1.0 - 1e-12);
    let (m, s) = quantize_multiplier(below);
    assert_eq!(s, 30);
    let back = m as f64 / (1u64 << 31) as f64 * 2f64.powi(30);
    assert!((back - below).abs() <= below * 1e-9, "({m}, {s}) -> {back}");
    for r in [
        2f64.powi(30),
        1.5 * 2f64.powi(30),
        2f64.powi(31),
        1e30,
        f64::MAX,
    ] {
        assert_eq!(quantize_multiplier(r), (i32::MAX, 30), "{r}");
    }
    // The small end: 2^-32 still has a representable shift of -31, half of it does not.
    assert_eq!(quantize_multiplier(2f64.powi(-32)), (1 << 30, -31));
    assert_eq!(quantize_multiplier(2f64.powi(-33)), (0, 0));
    assert_eq!(quantize_multiplier(f64::MIN_POSITIVE), (0, 0));
}

fn edge_i32() -> impl Strategy<Value = i32> {
    prop_oneof![
        any::<i32>(),
        Just(i32::MIN),
        Just(i32::MAX),
        Just(i32::MIN + 1),
        Just(0),
        Just(1),
        Just(-1),
        (-1000i32..1000),
    ]
}

proptest! {
    #[test]
    fn srdhm_matches_wide(a in edge_i32(), b in edge_i32()) {
        prop_assert_eq!(srdhm(a, b), srdhm_wide(a, b));
    }

    #[test]
    fn rdbpot_matches_wide(x in edge_i32(), e in 0u32..32) {
        prop_assert_eq!(rdbpot(x, e as i32), rdbpot_wide(x, e));
    }

    #[test]
    fn mbqm_matches_wide(x in edge_i32(), m in prop_oneof![0..=i32::MAX, Just(i32::MAX), Just(1 << 30)], s in -31i32..=30) {
        let left = s.max(0) as u32;
        let scaled = (x as i64 * (1i64 << left)).clamp(i32::MIN as i64, i32::MAX as i64) as i32;
        let expect = rdbpot_wide(srdhm_wide(scaled, m), (-s).max(0) as u32);
        prop_assert_eq!(mbqm(x, m, s), expect);
    }
}

/// `kernels::requant::requant_dsp` (the 64-bit one-multiply-add requantization the Cortex-M4
/// uses) against `requant_i8`: every edge accumulator and multiplier with every shift it
/// covers (`-31..=-2`, and below -31, which clamps) and several clamps, then a big
/// deterministic random sweep. Ties are hit on purpose: accumulators are also built as
/// `k * 2^e ± 2^(e-1)` over small multiples so the rounding direction is tested.
#[test]
fn requant_dsp_matches_requant_i8() {
    use runtime::kernels::requant::requant_dsp;
    use runtime::kernels::OutQuant;
    let clamps = [
        OutQuant {
            in_zp: 0,
            out_zp: 0,
            min: -128,
            max: 127,
        },
        OutQuant {
            in_zp: 0,
            out_zp: -128,
            min: -128,
            max: 127,
        },
        OutQuant {
            in_zp: 0,
            out_zp: 127,
            min: -5,
            max: 9,
        },
        OutQuant {
            in_zp: 0,
            out_zp: 3,
            min: 3,
            max: 127,
        },
    ];
    let check = |acc: i32, m: i32, s: i32, oq: &OutQuant| {
        let right = (-s).clamp(0, 31) as u32;
        let got = requant_dsp(acc, m, 1 << (right - 2), right - 1, oq) as i8;
        let want = runtime::quant::requant_i8(acc, m, s, oq.out_zp, oq.min, oq.max);
        assert_eq!(got, want, "acc {acc} m {m} s {s} {oq:?}");
    };
    let accs = [
        i32::MIN,
        i32::MIN + 1,
        i32::MIN + 2,
        -(1 << 30) - 1,
        -(1 << 30),
        -(1 << 30) + 1,
        -65536,
        -257,
        -256,
        -255,
        -3,
        -2,
        -1,
        0,
        1,
        2,
        3,
        255,
        256,
        1 << 30,
        (1 << 30) - 1,
        i32::MAX - 1,
        i32::MAX,
    ];
    let mults = [
        0,
        1,
        2,
        3,
        (1 << 30) - 1,
        1 << 30,
        (1 << 30) + 1,
        1_500_000_000,
        i32::MAX - 1,
        i32::MAX,
    ];
    for s in (-40..=-2).rev() {
        for oq in &clamps {
            for &a in &accs {
                for &m in &mults {
                    check(a, m, s, oq);
                }
            }
        }
    }
    // Random sweep (xorshift), including near-tie accumulators.
    let mut st = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = move || {
        st ^= st << 13;
        st ^= st >> 7;
        st ^= st << 17;
        st
    };
    for i in 0..4_000_000u32 {
        let r = next();
        let s = -2 - (r % 30) as i32;
        let m = match (r >> 8) % 4 {
            0 => (next() >> 33) as i32,
            1 => (1 << 30) + (next() >> 34) as i32,
            2 => (next() % 1000) as i32,
            _ => i32::MAX - (next() % 1000) as i32,
        };
        let acc = match (r >> 16) % 3 {
            0 => next() as i32,
            1 => (next() as i32) >> ((r >> 24) % 31),
            _ => {
                // Near a tie of the final rounding, after the high multiply by 2^30 (= / 2).
                let e = (-s) as u32;
                let k = ((next() as i32) >> 12) as i64;
                (((k << e) + (1i64 << (e - 1))) * 2 + ((next() % 5) as i64 - 2))
                    .clamp(i32::MIN as i64, i32::MAX as i64) as i32
            }
        };
        let m = if (r >> 20) % 4 == 0 && (r >> 16) % 3 == 2 {
            1 << 30
        } else {
            m
        };
        check(acc, m, s, &clamps[(i % 4) as usize]);
    }
}

/// `kernels::requant::MbqmRight` and `mbqm_dsp` (the int16 ADD's rescalings on every path
/// without a SIMD ADD) against `quant::mbqm`, unclamped: edge accumulators and multipliers
/// with every right shift (0 and 1 too, the ADD inputs' usual ones), then a deterministic
/// random sweep; and both refuse what their formulas do not cover.
#[test]
fn mbqm_right_and_dsp_match_mbqm() {
    use runtime::kernels::requant::{dsp_params, mbqm_dsp, MbqmRight};
    use runtime::quant::mbqm;
    let check = |acc: i32, m: i32, s: i32| {
        let want = mbqm(acc, m, s);
        let r = MbqmRight::new(m, s).expect("in MbqmRight's domain");
        assert_eq!(r.apply(acc), want, "MbqmRight: acc {acc} m {m} s {s}");
        if let Some((khi, sh)) = dsp_params(m, s) {
            assert_eq!(
                mbqm_dsp(acc, m, khi, sh),
                want,
                "mbqm_dsp: acc {acc} m {m} s {s}"
            );
        }
    };
    let accs = [
        i32::MIN,
        i32::MIN + 1,
        -(1 << 30) - 1,
        -(1 << 30),
        -65536 * 32768,
        -257,
        -3,
        -2,
        -1,
        0,
        1,
        2,
        255,
        32767 << 15,
        1 << 30,
        i32::MAX,
    ];
    let mults = [0, 1, 3, (1 << 30) - 1, 1 << 30, 1_500_000_000, i32::MAX];
    for s in (-40..=0).rev() {
        for &a in &accs {
            for &m in &mults {
                check(a, m, s);
            }
        }
    }
    let mut st = 0x2545_F491_4F6C_DD1Du64;
    let mut next = move || {
        st ^= st << 13;
        st ^= st >> 7;
        st ^= st << 17;
        st
    };
    for _ in 0..1_000_000u32 {
        let r = next();
        let s = -((r % 32) as i32);
        let m = (next() >> 33) as i32;
        let acc = (next() as i32) >> ((r >> 8) % 31);
        check(acc, m, s);
    }
    assert!(MbqmRight::new(-1, 0).is_none());
    assert!(MbqmRight::new(1 << 30, 1).is_none());
    assert_eq!(dsp_params(-1, -5), None);
    assert_eq!(dsp_params(1 << 30, -1), None);
    assert_eq!(dsp_params(1 << 30, 0), None);
    assert_eq!(dsp_params(1 << 30, 3), None);
    assert_eq!(dsp_params(1 << 30, -2), Some((1, 1)));
}
