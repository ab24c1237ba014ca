//! The optimised kernels give the reference kernels' bits, always: one property-test macro
//! over random shapes, values and quantization parameters (rounding edges included: extreme
//! multipliers and shifts, biases near i32::MIN/MAX so sums wrap, every clamp), for int8 and
//! int16 activations (every input/output type pair the weighted kernels take). Every case
//! runs on each kernel path this CPU has (`support::kernel_paths`, which reports the others
//! as skipped).
mod support;

use proptest::prelude::*;
use runtime::kernels::fast::Fast;
use runtime::kernels::{
    fast, reference, Act, AddParams, ChannelQuant, ConvShape, KernelPath, OutQuant,
};
use support::testgraph::Rng;

/// Per-channel blobs: mostly realistic multipliers and shifts, sometimes the extremes.
struct Quant {
    bias: Vec<u8>,
    mult: Vec<u8>,
    shift: Vec<u8>,
}

impl Quant {
    /// Realistic parameters map an accumulator over `fan_in` terms onto about ±60 codes, so
    /// an off-by-one in any sum shows in the output; one channel in eight gets an extreme
    /// bias (sums wrap), multiplier or shift instead.
    fn new<A: Act, B: Act>(rng: &mut Rng, c: usize, fan_in: usize) -> Quant {
        let (mut bias, mut mult, mut shift) = (vec![], vec![], vec![]);
        let spread = (fan_in as f64).sqrt() * 75.0 * 75.0 * widening::<A>();
        let target = 60.0 * widening::<B>();
        for _ in 0..c {
            let (mut m, mut s) =
                runtime::quant::quantize_multiplier(target / spread * (0.25 + rng.unit()));
            let mut b = rng.range(-(spread as i64), spread as i64) as i32;
            match rng.range(0, 15) {
                0 => b = i32::MAX - rng.range(0, 1000) as i32,
                1 => b = i32::MIN + rng.range(0, 1000) as i32,
                2 => m = i32::MAX,
                3 => m = rng.range(0, 3) as i32,
                4 => s = rng.range(-31, 30) as i8,
                6 | 7 => s = 0, // no right shift: the SIMD paths special-case it
                // Invalid in a file (validation refuses it), defined for the kernels.
                5 => m = -(rng.range(1, i32::MAX as i64) as i32),
                _ => {}
            }
            bias.extend_from_slice(&b.to_le_bytes());
            mult.extend_from_slice(&m.to_le_bytes());
            shift.push(s as u8);
        }
        Quant { bias, mult, shift }
    }
    fn q(&self) -> ChannelQuant<'_> {
        ChannelQuant {
            bias: &self.bias,
            multiplier: &self.mult,
            shift: &self.shift,
        }
    }
}

/// Codes per int8 code: 1 for int8, 256 for int16.
fn widening<A: Act>() -> f64 {
    (A::MAX as f64 + 1.0) / 128.0
}

fn bytes(rng: &mut Rng, n: usize) -> Vec<i8> {
    acts(rng, n)
}

/// Uniform codes over the type's whole range.
fn acts<A: Act>(rng: &mut Rng, n: usize) -> Vec<A> {
    (0..n)
        .map(|_| A::put(rng.range(A::MIN as i64, A::MAX as i64) as i32))
        .collect()
}

/// A zero point of type `A`: any int8 one; int16 tensors are symmetric (0), as validated.
fn zp<A: Act>(rng: &mut Rng) -> i32 {
    let z = rng.range(-128, 127) as i32;
    if A::MAX > 127 {
        0
    } else {
        z
    }
}

/// Zero points and a clamp for an `A` -> `B` op (input zero point of `A`, clamp within `B`).
fn out_quant_of<A: Act, B: Act>(rng: &mut Rng) -> OutQuant {
    let (lo, hi) = (B::MIN as i64, B::MAX as i64);
    let (a, b) = (rng.range(lo, hi) as i32, rng.range(lo, hi) as i32);
    let out_zp = zp::<B>(rng);
    let (min, max) = match rng.range(0, 3) {
        0 => (a.min(b), a.max(b)),
        1 => (out_zp, B::MAX), // ReLU at the zero point
        _ => (B::MIN, B::MAX),
    };
    OutQuant {
        in_zp: zp::<A>(rng),
        out_zp,
        min,
        max,
    }
}

/// Run under Miri (`cargo +nightly miri test -p runtime-conformance --test kernels_match`, in CI).
const MIRI: bool = cfg!(miri);

/// A convolution case: geometry from proptest, contents from a seed.
#[derive(Debug, Clone)]
struct Conv {
    s: ConvShape,
    seed: u64,
}

fn conv_case(depthwise: bool, one_d: bool) -> impl Strategy<Value = Conv> {
    // Under Miri, which checks memory accesses at thousands of times the cost, maps small
    // enough for seconds a case, still past one SIMD block of channels, and no 5 x 5 window:
    // with its padding of up to four a side, one such case took minutes.
    let (hw, c) = if MIRI { (4, 20) } else { (10, 40) };
    let k = if MIRI {
        vec![1usize, 2, 3]
    } else {
        vec![1, 2, 3, 5]
    };
    (
        1usize..hw,
        1usize..hw,
        1usize..c,
        1usize..if MIRI { 20 } else { 24 },
        prop::sample::select(k),
        1usize..4,
        0usize..5,
        any::<u64>(),
    )
        .prop_filter_map(
            "window must fit",
            move |(h, w, cin, cout, k, stride, pad, seed)| {
                let (w, kw, stride, pad_w) = if one_d {
                    (1, 1, 1, 0)
                } else {
                    (w, k, stride, pad % k)
                };
                let pad_h = pad % k;
                if h + 2 * pad_h < k || w + 2 * pad_w < kw {
                    return None;
                }
                let cout = if depthwise { cin } else { cout };
                let ho = (h + 2 * pad_h - k) / stride + 1;
                let wo = (w + 2 * pad_w - kw) / stride + 1;
                let s = ConvShape {
                    h,
                    w,
                    cin,
                    ho,
                    wo,
                    cout,
                    kh: k,
                    kw,
                    stride,
                    pad_h,
                    pad_w,
                };
                Some(Conv { s, seed })
            },
        )
}

/// A dense case with many output channels: the x86 prepared kernels sum them one, two or
/// three blocks of 16 at a time and in chunks of 256, so every grouping and a second chunk
/// are crossed (past 48 and past 256 channels); kernels 1 (pointwise, read in place with
/// int16 inputs) and 3 (the stem's strip).
fn wide_conv_case() -> impl Strategy<Value = Conv> {
    let (hw, cin, cout) = if MIRI { (3, 8, 70) } else { (6, 48, 300) };
    (
        1usize..hw,
        1usize..hw,
        1usize..cin,
        prop_oneof![17usize..cout.min(120), 250usize..cout.max(251)],
        prop::sample::select(vec![1usize, 3]),
        1usize..3,
        any::<u64>(),
    )
        .prop_filter_map("window must fit", |(h, w, cin, cout, k, stride, seed)| {
            let pad = k / 2;
            let ho = (h + 2 * pad).checked_sub(k)? / stride + 1;
            let wo = (w + 2 * pad).checked_sub(k)? / stride + 1;
            let s = ConvShape {
                h,
                w,
                cin,
                ho,
                wo,
                cout,
                kh: k,
                kw: k,
                stride,
                pad_h: pad,
                pad_w: pad,
            };
            Some(Conv { s, seed })
        })
}

/// A Conv1d case with many output channels and steps: the AVX-512 VNNI kernel sums one to
/// three output steps together over sweeps of 8, 4, 2 and 1 blocks of 16 channels, and
/// requantizes in chunks of 256, so each combination and a second chunk are crossed.
fn wide_conv1d_case() -> impl Strategy<Value = Conv> {
    let (h, cin, cout) = if MIRI { (5, 12, 70) } else { (12, 70, 300) };
    (
        1usize..h,
        1usize..cin,
        prop_oneof![1usize..40, 60usize..cout.min(150), 250usize..cout.max(251)],
        1usize..4,
        0usize..3,
        any::<u64>(),
    )
        .prop_filter_map("window must fit", |(h, cin, cout, k, pad, seed)| {
            let pad_h = pad % k;
            let ho = (h + 2 * pad_h).checked_sub(k)? + 1;
            let s = ConvShape {
                h,
                w: 1,
                cin,
                ho,
                wo: 1,
                cout,
                kh: k,
                kw: 1,
                stride: 1,
                pad_h,
                pad_w: 0,
            };
            Some(Conv { s, seed })
        })
}

/// A case's data: activations, weights, per-channel quantization and the output's.
fn conv_data<A: Act, B: Act>(c: &Conv, depthwise: bool) -> (Vec<A>, Vec<i8>, Quant, OutQuant) {
    let mut rng = Rng(c.seed);
    let s = &c.s;
    let x = acts::<A>(&mut rng, s.in_len());
    let w = bytes(
        &mut rng,
        if depthwise {
            s.depthwise_weights()
        } else {
            s.dense_weights()
        },
    );
    let fan = if depthwise {
        s.kh * s.kw
    } else {
        s.kh * s.kw * s.cin
    };
    let q = Quant::new::<A, B>(&mut rng, s.cout, fan);
    let oq = out_quant_of::<A, B>(&mut rng);
    (x, w, q, oq)
}

/// Runs the reference kernel (`k` = `None`) or a path's fast one on a case's data and
/// returns the output.
fn run_conv<A: Act, B: Act>(c: &Conv, depthwise: bool, k: Option<Fast>) -> Vec<B> {
    let s = &c.s;
    let (x, w, q, oq) = conv_data::<A, B>(c, depthwise);
    let mut out = vec![B::default(); s.out_len()];
    let (q, o) = (q.q(), &mut out);
    match (depthwise, k) {
        (false, None) => reference::conv(s, &x, &w, &q, &oq, o),
        (false, Some(f)) => f.conv(s, &x, &w, &q, &oq, o),
        (true, None) => reference::depthwise(s, &x, &w, &q, &oq, o),
        (true, Some(f)) => f.depthwise(s, &x, &w, &q, &oq, o),
    }
    out
}

/// [`run_conv`] with the fast kernels on weights prepared by `fast::prepare` (what a
/// `Policy` runs: on x86_64 the channels-in-lanes and tap-pair kernels; elsewhere nothing is
/// prepared and the file's weights run).
fn run_conv_prepared<A: Act, B: Act>(c: &Conv, depthwise: bool, k: Option<Fast>) -> Vec<B> {
    let Some(f) = k else {
        return run_conv::<A, B>(c, depthwise, None);
    };
    let s = &c.s;
    let (x, w, q, oq) = conv_data::<A, B>(c, depthwise);
    let mut wt = vec![0i16; fast::prepared_len(s, depthwise)];
    fast::prepare(s, depthwise, &w, &mut wt);
    let mut out = vec![B::default(); s.out_len()];
    let (q, o) = (q.q(), &mut out);
    match depthwise {
        false => f.conv_prepared(s, &x, &w, &wt, &q, &oq, o),
        true => f.depthwise_prepared(s, &x, &w, &wt, &q, &oq, o),
    }
    out
}

#[derive(Debug, Clone)]
struct Fc {
    n: usize,
    cout: usize,
    seed: u64,
}

fn fc_case() -> impl Strategy<Value = Fc> {
    // Up to past CHUNK (512 inputs) and ACC (256 outputs), so both blockings are crossed.
    let dims = if MIRI {
        // Under Miri one blocking at a time: both at once was half a minute a case.
        prop_oneof![(500usize..530, 1usize..20), (1usize..40, 250usize..258)].boxed()
    } else {
        (
            prop_oneof![1usize..40, 500usize..1100],
            prop_oneof![1usize..20, 250usize..270],
        )
            .boxed()
    };
    (dims, any::<u64>()).prop_map(|((n, cout), seed)| Fc { n, cout, seed })
}

fn fc_data<A: Act, B: Act>(c: &Fc) -> (Vec<A>, Vec<i8>, Quant, OutQuant) {
    let mut rng = Rng(c.seed);
    let x = acts::<A>(&mut rng, c.n);
    let w = bytes(&mut rng, c.n * c.cout);
    let q = Quant::new::<A, B>(&mut rng, c.cout, c.n);
    (x, w, q, out_quant_of::<A, B>(&mut rng))
}

fn run_fc<A: Act, B: Act>(c: &Fc, k: Option<Fast>) -> Vec<B> {
    let (x, w, q, oq) = fc_data::<A, B>(c);
    let mut out = vec![B::default(); c.cout];
    match k {
        None => reference::fc(c.n, c.cout, &x, &w, &q.q(), &oq, &mut out),
        Some(f) => f.fc(c.n, c.cout, &x, &w, &q.q(), &oq, &mut out),
    }
    out
}

/// [`run_fc`] on weights prepared by `fast::prepare_fc` (what a `Policy` runs: on x86_64
/// with AVX-512 VNNI the layout of `vpdpbusd`, 16 channels side by side).
fn run_fc_prepared<A: Act, B: Act>(c: &Fc, k: Option<Fast>) -> Vec<B> {
    let Some(f) = k else {
        return run_fc::<A, B>(c, None);
    };
    let (x, w, q, oq) = fc_data::<A, B>(c);
    let mut wt = vec![0i16; fast::prepared_fc_len(c.n, c.cout)];
    fast::prepare_fc(c.n, c.cout, &w, &mut wt);
    let mut out = vec![B::default(); c.cout];
    f.fc_prepared(c.n, c.cout, &x, &w, &wt, &q.q(), &oq, &mut out);
    out
}

fn run_fc_i32<A: Act>(c: &Fc, k: Option<Fast>) -> Vec<u8> {
    let (x, w, q, oq) = fc_data::<A, i8>(c);
    let mut out = vec![0u8; 4 * c.cout];
    match k {
        None => reference::fc_i32(c.n, c.cout, &x, &w, &q.q(), oq.in_zp, &mut out),
        Some(f) => f.fc_i32(c.n, c.cout, &x, &w, &q.q(), oq.in_zp, &mut out),
    }
    out
}

#[derive(Debug, Clone)]
struct Add {
    len: usize,
    seed: u64,
}

fn add_case() -> impl Strategy<Value = Add> {
    (1usize..300, any::<u64>()).prop_map(|(len, seed)| Add { len, seed })
}

/// A multiplier and shift: mostly realistic (TFLite's ADD: inputs rescaled by at most 1/2
/// after the left shift, the output by about 2^-20), sometimes any value at all.
fn add_mult(rng: &mut Rng, real: f64) -> (i32, i32) {
    let (m, s) = runtime::quant::quantize_multiplier(real * (0.5 + rng.unit()));
    match rng.range(0, 10) {
        0 => (
            rng.range(i32::MIN as i64, i32::MAX as i64) as i32,
            rng.range(-40, 35) as i32,
        ),
        1 => (i32::MAX, s as i32),
        2 => (m, rng.range(-3, 2) as i32),
        _ => (m, s as i32),
    }
}

fn run_add<A: Act>(c: &Add, k: Option<Fast>) -> Vec<A> {
    let mut rng = Rng(c.seed);
    let (a, b) = (acts::<A>(&mut rng, c.len), acts::<A>(&mut rng, c.len));
    let oq = out_quant_of::<A, A>(&mut rng);
    let usual = if A::MAX > 127 { 15 } else { 20 };
    let left_shift = match rng.range(0, 6) {
        0 => rng.range(0, 40) as u32,
        _ => usual,
    };
    let (a_multiplier, a_shift) = add_mult(&mut rng, 0.5);
    let (b_multiplier, b_shift) = add_mult(&mut rng, 0.25);
    let (out_multiplier, out_shift) = add_mult(&mut rng, 2.0 / (1u32 << usual) as f64);
    let p = AddParams {
        a_zp: zp::<A>(&mut rng),
        b_zp: zp::<A>(&mut rng),
        out_zp: oq.out_zp,
        left_shift,
        a_multiplier,
        a_shift,
        b_multiplier,
        b_shift,
        out_multiplier,
        out_shift,
        min: oq.min,
        max: oq.max,
    };
    let mut out = vec![A::default(); c.len];
    match k {
        None => reference::add(&p, &a, &b, &mut out),
        Some(f) => f.add(&p, &a, &b, &mut out),
    }
    out
}

/// The one macro: for every case of `$strategy`, `$run` with the fast kernels of each path
/// (`$k = Some(..)`) gives the output it gives with the reference kernels (`$k = None`), bit
/// for bit.
macro_rules! same_bits {
    ($($(#[$meta:meta])* $name:ident: $strategy:expr => |$case:ident, $k:ident| $run:expr;)*) => {
        proptest! {
            // One under Miri, which checks the memory accesses rather than the arithmetic (a
            // new random case each run; the normal run takes 160).
            #![proptest_config(ProptestConfig::with_cases(if MIRI { 1 } else { 160 }))]
            $(
                #[test]
                $(#[$meta])*
                fn $name($case in $strategy) {
                    let reference = {
                        let $k: Option<Fast> = None;
                        $run
                    };
                    for fast in support::kernel_paths() {
                        let $k = Some(fast);
                        prop_assert_eq!(&reference, &$run, "path {}", fast.path());
                    }
                }
            )*
        }
    };
}

same_bits! {
    conv2d: conv_case(false, false) => |c, k| run_conv::<i8, i8>(&c, false, k);
    depthwise: conv_case(true, false) => |c, k| run_conv::<i8, i8>(&c, true, k);
    conv1d: conv_case(false, true) => |c, k| run_conv::<i8, i8>(&c, false, k);
    fc_i8: fc_case() => |c, k| run_fc::<i8, i8>(&c, k);
    fc_i32: fc_case() => |c, k| run_fc_i32::<i8>(&c, k);
    add: add_case() => |c, k| run_add::<i8>(&c, k);
    // 16x8: int16 activations, int8 weights; the stem (int8 frame -> int16) and a demotion.
    conv2d_i16: conv_case(false, false) => |c, k| run_conv::<i16, i16>(&c, false, k);
    conv2d_i8_to_i16: conv_case(false, false) => |c, k| run_conv::<i8, i16>(&c, false, k);
    conv2d_i16_to_i8: conv_case(false, false) => |c, k| run_conv::<i16, i8>(&c, false, k);
    depthwise_i16: conv_case(true, false) => |c, k| run_conv::<i16, i16>(&c, true, k);
    conv1d_i16: conv_case(false, true) => |c, k| run_conv::<i16, i16>(&c, false, k);
    fc_i16: fc_case() => |c, k| run_fc::<i16, i16>(&c, k);
    fc_i32_from_i16: fc_case() => |c, k| run_fc_i32::<i16>(&c, k);
    add_i16: add_case() => |c, k| run_add::<i16>(&c, k);
    // On weights prepared as a `Policy` prepares them.
    conv2d_prepared: conv_case(false, false) => |c, k| run_conv_prepared::<i8, i8>(&c, false, k);
    conv2d_i16_prepared: conv_case(false, false) => |c, k| run_conv_prepared::<i16, i16>(&c, false, k);
    conv2d_i8_to_i16_prepared: conv_case(false, false) => |c, k| run_conv_prepared::<i8, i16>(&c, false, k);
    conv1d_i16_prepared: conv_case(false, true) => |c, k| run_conv_prepared::<i16, i16>(&c, false, k);
    depthwise_prepared: conv_case(true, false) => |c, k| run_conv_prepared::<i8, i8>(&c, true, k);
    depthwise_i16_prepared: conv_case(true, false) => |c, k| run_conv_prepared::<i16, i16>(&c, true, k);
    depthwise_i16_to_i8_prepared: conv_case(true, false) => |c, k| run_conv_prepared::<i16, i8>(&c, true, k);
    conv2d_i16_wide_prepared: wide_conv_case() => |c, k| run_conv_prepared::<i16, i16>(&c, false, k);
    conv2d_i8_to_i16_wide_prepared: wide_conv_case() => |c, k| run_conv_prepared::<i8, i16>(&c, false, k);
    #[cfg_attr(miri, ignore = "repeats conv2d_prepared's paths under Miri, for minutes")]
    conv2d_wide_prepared: wide_conv_case() => |c, k| run_conv_prepared::<i8, i8>(&c, false, k);
    // The AVX-512 VNNI layouts' cases. Under Miri (no AVX-512, so nothing of theirs is
    // prepared) they would only repeat the cases above on the same paths, for minutes.
    #[cfg_attr(miri, ignore = "repeats conv1d on Miri's paths (no AVX-512 VNNI under Miri)")]
    conv1d_prepared: conv_case(false, true) => |c, k| run_conv_prepared::<i8, i8>(&c, false, k);
    #[cfg_attr(miri, ignore = "repeats conv1d_i16 on Miri's paths (no AVX-512 VNNI under Miri)")]
    conv1d_i16_to_i8_prepared: conv_case(false, true) => |c, k| run_conv_prepared::<i16, i8>(&c, false, k);
    #[cfg_attr(miri, ignore = "repeats conv1d_i16 on Miri's paths (no AVX-512 VNNI under Miri)")]
    conv1d_i16_wide_prepared: wide_conv1d_case() => |c, k| run_conv_prepared::<i16, i16>(&c, false, k);
    #[cfg_attr(miri, ignore = "repeats conv1d on Miri's paths (no AVX-512 VNNI under Miri)")]
    conv1d_wide_prepared: wide_conv1d_case() => |c, k| run_conv_prepared::<i8, i8>(&c, false, k);
    #[cfg_attr(miri, ignore = "repeats fc_i8 on Miri's paths (no AVX-512 VNNI under Miri)")]
    fc_prepared: fc_case() => |c, k| run_fc_prepared::<i8, i8>(&c, k);
    #[cfg_attr(miri, ignore = "repeats fc_i16 on Miri's paths (no AVX-512 VNNI under Miri)")]
    fc_i16_prepared: fc_case() => |c, k| run_fc_prepared::<i16, i16>(&c, k);
    #[cfg_attr(miri, ignore = "repeats fc_i16 on Miri's paths (no AVX-512 VNNI under Miri)")]
    fc_i16_to_i8_prepared: fc_case() => |c, k| run_fc_prepared::<i16, i8>(&c, k);
}

/// On x86_64 the shapes of the paper network's stem, pointwise and depthwise layers are
/// prepared (so a `Policy` runs the prepared kernels on them), and with AVX-512 VNNI its
/// Conv1d and fully connected layers; on the portable path nothing is. (The Cortex-M4 prepares the stem alone, as int16 rows; the embedded check runs it.)
#[test]
fn which_paper_layers_are_prepared() {
    let shape = |h: usize, cin: usize, cout: usize, k: usize, stride: usize| ConvShape {
        h,
        w: h,
        cin,
        ho: h / stride,
        wo: h / stride,
        cout,
        kh: k,
        kw: k,
        stride,
        pad_h: k / 2,
        pad_w: k / 2,
    };
    let stem = shape(64, 3, 16, 3, 2);
    let pointwise = shape(4, 240, 40, 1, 1);
    let dw = shape(8, 96, 96, 3, 2);
    let x86 = cfg!(target_arch = "x86_64");
    // Stem: its kernel rows (9 values) padded to 10, 15 input pairs x 16 channels x 2;
    // pointwise 120 x 48 x 2; depthwise 5 tap pairs x 96 channels x 2.
    let expect = |n: usize| if x86 { n } else { 0 };
    // With AVX-512 VNNI each also 16 channels side by side in groups of four inputs (per
    // kernel row: the stem's 9 bytes in 3 groups): the blocks' sums and 64 bytes a block and
    // group.
    let vnni = |blocks: usize, groups: usize| match KernelPath::Avx512Vnni.is_available() {
        true => blocks * (32 + 32 * groups),
        false => 0,
    };
    assert_eq!(
        fast::prepared_len(&stem, false),
        expect(15 * 16 * 2 + vnni(1, 9))
    );
    assert_eq!(
        fast::prepared_len(&pointwise, false),
        expect(120 * 48 * 2 + vnni(3, 60))
    );
    // Depthwise with AVX-512 VNNI also in its own pairs (channel by channel), after the
    // channels' sums: 6 blocks x (16 x 2 + 5 pairs x 32).
    let dw512 = match KernelPath::Avx512Vnni.is_available() {
        true => 6 * (16 * 2 + 5 * 32),
        false => 0,
    };
    assert_eq!(fast::prepared_len(&dw, true), expect(5 * 96 * 2 + dw512));
    // A receptive field past the kernel's patch is not prepared.
    assert_eq!(fast::prepared_len(&shape(4, 300, 8, 3, 1), false), 0);
    // The temporal Conv1d (4 x 512 -> 3 x 128, k = 2) and the encoder's 1280 -> 512 fully
    // connected layer: in that layout only.
    let conv1d = ConvShape {
        h: 4,
        w: 1,
        cin: 512,
        ho: 3,
        wo: 1,
        cout: 128,
        kh: 2,
        kw: 1,
        stride: 1,
        pad_h: 0,
        pad_w: 0,
    };
    assert_eq!(fast::prepared_len(&conv1d, false), vnni(8, 256));
    assert_eq!(fast::prepared_fc_len(1280, 512), vnni(32, 320));
}

/// The reference's output and each path's fast one agree on `c` (int8 and int16).
fn assert_conv_paths_match(c: &Conv, dw: bool) {
    let (r8, r16) = (
        run_conv::<i8, i8>(c, dw, None),
        run_conv::<i16, i16>(c, dw, None),
    );
    for f in support::kernel_paths() {
        let what = format!("path {} {:?}", f.path(), c.s);
        assert_eq!(r8, run_conv::<i8, i8>(c, dw, Some(f)), "int8 {what}");
        assert_eq!(r16, run_conv::<i16, i16>(c, dw, Some(f)), "int16 {what}");
    }
}

/// Wide channels (past the depthwise block of 64) and a pointwise layer with many inputs.
#[test]
#[cfg_attr(
    miri,
    ignore = "minutes under Miri; the property tests cover the same code on smaller maps"
)]
fn wide_channels_match() {
    for (seed, dw, cin, cout) in [
        (1u64, true, 140usize, 140usize),
        (2, false, 300, 37),
        (3, false, 64, 8),
    ] {
        let s = ConvShape {
            h: 3,
            w: 4,
            cin,
            ho: if dw { 2 } else { 3 },
            wo: if dw { 2 } else { 4 },
            cout,
            kh: if dw { 3 } else { 1 },
            kw: if dw { 3 } else { 1 },
            stride: if dw { 2 } else { 1 },
            pad_h: if dw { 1 } else { 0 },
            pad_w: if dw { 1 } else { 0 },
        };
        assert_conv_paths_match(&Conv { s, seed }, dw);
        let c = Conv { s, seed };
        let r = run_conv::<i16, i16>(&c, dw, None);
        for f in support::kernel_paths() {
            let fast = run_conv_prepared::<i16, i16>(&c, dw, Some(f));
            assert_eq!(r, fast, "prepared, path {} {:?}", f.path(), c.s);
        }
    }
    // A 3x3 layer too wide for the x86 transposed-weights path (576 x 40): its pixel pairs
    // go through the pair path (the Cortex-M4's for every windowed layer), an odd last
    // column alone, and the padding on every side.
    let s = ConvShape {
        h: 5,
        w: 5,
        cin: 64,
        ho: 5,
        wo: 5,
        cout: 40,
        kh: 3,
        kw: 3,
        stride: 1,
        pad_h: 1,
        pad_w: 1,
    };
    for seed in 10..14 {
        assert_conv_paths_match(&Conv { s, seed }, false);
    }
    // A receptive field larger than the fast kernel's patch takes the reference path.
    let s = ConvShape {
        h: 3,
        w: 3,
        cin: 300,
        ho: 1,
        wo: 1,
        cout: 3,
        kh: 3,
        kw: 3,
        stride: 1,
        pad_h: 0,
        pad_w: 0,
    };
    assert!(s.kh * s.kw * s.cin > fast::PATCH);
    assert_conv_paths_match(&Conv { s, seed: 9 }, false);
}

/// Depthwise layers past the AVX-512 kernel's limits (an output row of more than 32
/// pixels, a padded input of more than 32 Ki elements) take AVX2's tap pairs, prepared
/// beside its own; 300 channels cross a second chunk of 256. Same bits on every path.
#[test]
#[cfg_attr(
    miri,
    ignore = "seconds a case under Miri; the property tests cover the kernels"
)]
fn depthwise_past_the_avx512_kernels_limits_matches() {
    for (seed, h, w, c) in [
        (5u64, 3usize, 40usize, 16usize),
        (6, 40, 30, 40),
        (7, 4, 4, 300),
    ] {
        let s = ConvShape {
            h,
            w,
            cin: c,
            ho: h,
            wo: w,
            cout: c,
            kh: 3,
            kw: 3,
            stride: 1,
            pad_h: 1,
            pad_w: 1,
        };
        let case = Conv { s, seed };
        for f in support::kernel_paths() {
            let what = format!("path {} {:?}", f.path(), s);
            let (r8, r16) = (
                run_conv::<i8, i8>(&case, true, None),
                run_conv::<i16, i16>(&case, true, None),
            );
            assert_eq!(
                r8,
                run_conv_prepared::<i8, i8>(&case, true, Some(f)),
                "int8 {what}"
            );
            assert_eq!(
                r16,
                run_conv_prepared::<i16, i16>(&case, true, Some(f)),
                "{what}"
            );
        }
    }
}

/// The int16 table: exact at the samples, linear between them, clamped.
#[test]
fn int16_lookup_interpolates_between_samples() {
    // t[k] = 100 k - 25600: a straight line, so every input maps to x * 100 / 128 + ... .
    let table: Vec<u8> = (0..513i32)
        .flat_map(|k| ((100 * k - 25600).clamp(-32768, 32767) as i16).to_le_bytes())
        .collect();
    let x: Vec<i16> = vec![-32768, -32767, -32704, 0, 64, 127, 128, 32767];
    let mut out = vec![0i16; x.len()];
    reference::lut16(&table, &x, &mut out);
    for (&xi, &o) in x.iter().zip(&out) {
        let u = xi as i32 + 32768;
        let (k, f) = (u >> 7, u & 127);
        let want = (100 * k - 25600) + ((100 * f + 64) >> 7);
        assert_eq!(o as i32, want, "x = {xi}");
    }
    assert_eq!(out[0], -25600); // sample 0 exactly
    assert_eq!(out[3], 0); // x = 0 is sample 256
}

/// Every int16 code through each path's table lookup gives the reference's value, on a
/// random table whose neighbouring samples differ by up to the whole int16 range (the
/// interpolation's widest products), in slices of every length up to two steps of 64 (the
/// SIMD tails of the AVX2 and the VBMI kernels).
#[test]
fn int16_lookup_paths_match_on_every_code() {
    let mut rng = Rng(77);
    let table: Vec<u8> = (0..513)
        .flat_map(|_| (rng.next_u64() as i16).to_le_bytes())
        .collect();
    // Under Miri (which checks the accesses, not the arithmetic) every 61st code.
    let x: Vec<i16> = (i16::MIN..=i16::MAX)
        .step_by(if MIRI { 61 } else { 1 })
        .collect();
    let mut want = vec![0i16; x.len()];
    reference::lut16(&table, &x, &mut want);
    for f in support::kernel_paths() {
        let mut got = vec![0i16; x.len()];
        f.lut16(&table, &x, &mut got);
        assert_eq!(want, got, "path {}", f.path());
        // From code 1000 on, or earlier where Miri's every 61st code leaves too few.
        let at = 1000.min(x.len() - 130);
        for n in 0..130 {
            let mut short = vec![0i16; n];
            f.lut16(&table, &x[at..at + n], &mut short);
            assert_eq!(
                &want[at..at + n],
                &short[..],
                "path {} length {n}",
                f.path()
            );
        }
    }
}

/// The int8 table lookup of every path equals the reference's on every code (each in every
/// position of a 64-code step: AVX-512 VBMI's), in slices of every length up to two steps
/// and a half (the tail).
#[test]
fn int8_lookup_paths_match_on_every_code() {
    let mut rng = Rng(78);
    let mut table = [0u8; 256];
    table.iter_mut().for_each(|t| *t = rng.next_u64() as u8);
    // Under Miri (which checks the accesses, not the arithmetic) each code once.
    let len = if MIRI { 256 } else { 64 * 256 };
    let x: Vec<i8> = (0..len).map(|i| (i * 97 % 256) as u8 as i8).collect();
    let mut want = vec![0i8; x.len()];
    reference::lut(&table, &x, &mut want);
    for f in support::kernel_paths() {
        let mut got = vec![0i8; x.len()];
        f.lut(&table, &x, &mut got);
        assert_eq!(want, got, "path {}", f.path());
        for n in 0..if MIRI { 70 } else { 160 } {
            let mut short = vec![0i8; n];
            f.lut(&table, &x[7..7 + n], &mut short);
            assert_eq!(&want[7..7 + n], &short[..], "path {} length {n}", f.path());
        }
    }
}

/// The prepared depthwise kernel's last block of 9 channels (neither 16 nor exactly 8, the
/// half-register case) sums all 9: a 128-bit load there once dropped the ninth.
#[test]
fn depthwise_prepared_sums_every_channel_of_a_partial_block() {
    for (c, seed) in [(9usize, 21u64), (25, 22), (24, 23), (8, 24)] {
        let s = ConvShape {
            h: 4,
            w: 4,
            cin: c,
            ho: 4,
            wo: 4,
            cout: c,
            kh: 3,
            kw: 3,
            stride: 1,
            pad_h: 1,
            pad_w: 1,
        };
        let case = Conv { s, seed };
        let r = run_conv::<i16, i16>(&case, true, None);
        for f in support::kernel_paths() {
            let got = run_conv_prepared::<i16, i16>(&case, true, Some(f));
            assert_eq!(r, got, "{c} channels, path {}", f.path());
        }
    }
}
