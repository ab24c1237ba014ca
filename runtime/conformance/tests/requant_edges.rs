//! The requantization of every kernel path at its edges, against the reference: layers whose
//! weights are all zero, so each output channel requantizes exactly its bias, with biases
//! chosen at the formula's edges (i32::MIN and MAX, 0 and ±1, rounding ties of SRDHM and of
//! the right shift, and their neighbours) for every right shift 0..=31 and multipliers from 0
//! to i32::MAX, int8 and int16 outputs, every kind of clamp, through the fully connected,
//! pointwise and depthwise kernels. The property tests
//! (`kernels_match.rs`) draw such values only now and then; a failure here names the path,
//! the output type and the channel's `(acc, multiplier, shift)`.
mod support;

use runtime::kernels::fast::{self, Fast};
use runtime::kernels::{reference, Act, ChannelQuant, ConvShape, OutQuant};
use support::testgraph::Rng;

/// Channels per case: past one decoded block (256) and not a whole number of 16-groups.
const CHANNELS: usize = 16 * 17 + 5;

/// Biases for channel `j` of case `case`: the accumulator whose SRDHM or rounding divide
/// sits on (or next to) a tie for that channel's multiplier and shift.
fn acc_for(rng: &mut Rng, case: usize, m: i32, e: u32) -> i32 {
    let edges = [i32::MIN, i32::MIN + 1, -1, 0, 1, i32::MAX - 1, i32::MAX];
    match case % 4 {
        0 => edges[rng.range(0, edges.len() as i64 - 1) as usize],
        1 if m > 0 => {
            // acc m close to (2k + 1) 2^(30 + e): SRDHM's result is a tie of the divide by 2^e.
            let k = rng.range(-(1 << 12), 1 << 12) as i128;
            let target = (2 * k + 1) << (30 + e);
            let acc = target / m as i128 + rng.range(-2, 2) as i128;
            acc.clamp(i32::MIN as i128, i32::MAX as i128) as i32
        }
        2 if m > 0 => {
            // acc m close to (2k + 1) 2^30: SRDHM's own nudge on a tie.
            let k = rng.range(-(1 << 20), 1 << 20) as i128;
            let acc = ((2 * k + 1) << 30) / m as i128 + rng.range(-2, 2) as i128;
            acc.clamp(i32::MIN as i128, i32::MAX as i128) as i32
        }
        _ => rng.range(i32::MIN as i64, i32::MAX as i64) as i32,
    }
}

struct Case {
    bias: Vec<u8>,
    mult: Vec<u8>,
    shift: Vec<u8>,
}

impl Case {
    fn new(case: usize) -> Case {
        let mut rng = Rng(0x5eed + case as u64);
        let ms = [0, 1, 2, 1 << 30, (1 << 30) + 12345, i32::MAX - 1, i32::MAX];
        let (mut bias, mut mult, mut shift) = (vec![], vec![], vec![]);
        for j in 0..CHANNELS {
            let e = (j + case) % 32;
            let m = match rng.range(0, 3) {
                0 => ms[rng.range(0, ms.len() as i64 - 1) as usize],
                _ => rng.range(1 << 30, i32::MAX as i64) as i32,
            };
            bias.extend_from_slice(&acc_for(&mut rng, case, m, e as u32).to_le_bytes());
            mult.extend_from_slice(&m.to_le_bytes());
            shift.push((-(e as i8)) as u8);
        }
        Case { bias, mult, shift }
    }

    fn q(&self) -> ChannelQuant<'_> {
        ChannelQuant {
            bias: &self.bias,
            multiplier: &self.mult,
            shift: &self.shift,
        }
    }
}

/// The clamps an output of type `B` takes: its whole range, ReLU at the zero point, a
/// narrow window; int8 with a non-zero zero point.
fn out_quants<B: Act>() -> Vec<OutQuant> {
    let zp = if B::MAX > 127 { 0 } else { -7 };
    [(B::MIN, B::MAX), (zp, B::MAX), (B::MIN / 3, B::MAX / 5)]
        .into_iter()
        .map(|(min, max)| OutQuant {
            in_zp: 0,
            out_zp: zp,
            min,
            max,
        })
        .collect()
}

/// A pointwise layer over `px` pixels with zero weights: pixel `i`, channel `j` is `bias[j]`
/// requantized.
fn pointwise(px: usize, cin: usize) -> ConvShape {
    ConvShape {
        h: 1,
        w: px,
        cin,
        ho: 1,
        wo: px,
        cout: CHANNELS,
        kh: 1,
        kw: 1,
        stride: 1,
        pad_h: 0,
        pad_w: 0,
    }
}

/// A 3 x 3 depthwise layer (padding 1, stride 1) over a 3 x 3 input with zero weights:
/// every output pixel's channel `j` is `bias[j]` requantized (the sums of the depthwise
/// kernels are requantized row by row, or in registers as they are made).
fn depthwise() -> ConvShape {
    ConvShape {
        h: 3,
        w: 3,
        cin: CHANNELS,
        ho: 3,
        wo: 3,
        cout: CHANNELS,
        kh: 3,
        kw: 3,
        stride: 1,
        pad_h: 1,
        pad_w: 1,
    }
}

fn check<B: Act + PartialEq + std::fmt::Debug>(c: &Case, case: usize) {
    let q = c.q();
    for oq in out_quants::<B>() {
        // Fully connected (one call per block) and a pointwise layer of 5 pixels (the pixel
        // tiles' requantization of several rows at once), on the file's and prepared weights.
        let n = 4;
        let (x, w) = (vec![0i16; n], vec![0i8; n * CHANNELS]);
        let s = pointwise(5, n);
        let xs = vec![0i16; s.in_len()];
        let xs8 = vec![0i8; s.in_len()];
        let mut want_fc = vec![B::default(); CHANNELS];
        reference::fc(n, CHANNELS, &x, &w, &q, &oq, &mut want_fc);
        let mut want_pw = vec![B::default(); s.out_len()];
        reference::conv(&s, &xs, &w, &q, &oq, &mut want_pw);
        let d = depthwise();
        let (xd, wd) = (vec![0i16; d.in_len()], vec![0i8; 9 * CHANNELS]);
        let xd8 = vec![0i8; d.in_len()];
        let mut want_dw = vec![B::default(); d.out_len()];
        reference::depthwise(&d, &xd, &wd, &q, &oq, &mut want_dw);
        for f in support::kernel_paths() {
            let mut got = vec![B::default(); CHANNELS];
            f.fc(n, CHANNELS, &x, &w, &q, &oq, &mut got);
            report(&want_fc, &got, c, &oq, f, "fc", case);
            let mut wt = vec![0i16; fast::prepared_fc_len(n, CHANNELS)];
            fast::prepare_fc(n, CHANNELS, &w, &mut wt);
            f.fc_prepared(n, CHANNELS, &x, &w, &wt, &q, &oq, &mut got);
            report(&want_fc, &got, c, &oq, f, "fc_prepared", case);
            let mut got = vec![B::default(); s.out_len()];
            let mut wt = vec![0i16; fast::prepared_len(&s, false)];
            fast::prepare(&s, false, &w, &mut wt);
            f.conv_prepared(&s, &xs, &w, &wt, &q, &oq, &mut got);
            report(&want_pw, &got, c, &oq, f, "pointwise", case);
            // On int8 activations (the AVX-512 VNNI windowed kernel's, 16 pixels a sweep).
            f.conv_prepared(&s, &xs8, &w, &wt, &q, &oq, &mut got);
            report(&want_pw, &got, c, &oq, f, "pointwise on int8", case);
            let mut got = vec![B::default(); d.out_len()];
            f.depthwise(&d, &xd, &wd, &q, &oq, &mut got);
            report(&want_dw, &got, c, &oq, f, "depthwise", case);
            let mut wt = vec![0i16; fast::prepared_len(&d, true)];
            fast::prepare(&d, true, &wd, &mut wt);
            f.depthwise_prepared(&d, &xd, &wd, &wt, &q, &oq, &mut got);
            report(&want_dw, &got, c, &oq, f, "depthwise_prepared", case);
            f.depthwise_prepared(&d, &xd8, &wd, &wt, &q, &oq, &mut got);
            report(
                &want_dw,
                &got,
                c,
                &oq,
                f,
                "depthwise_prepared on int8",
                case,
            );
        }
    }
}

fn report<B: Act + PartialEq + std::fmt::Debug>(
    want: &[B],
    got: &[B],
    c: &Case,
    oq: &OutQuant,
    f: Fast,
    kernel: &str,
    case: usize,
) {
    if let Some(i) = (0..want.len()).find(|&i| want[i] != got[i]) {
        let j = i % CHANNELS;
        let word =
            |b: &[u8]| i32::from_le_bytes([b[4 * j], b[4 * j + 1], b[4 * j + 2], b[4 * j + 3]]);
        panic!(
            "path {} {kernel} ({} outputs, case {case}, {oq:?}): output {i} (channel {j}, acc {}, \
             multiplier {}, shift {}) is {:?}, the reference's {:?}",
            f.path(),
            if B::MAX > 127 { "int16" } else { "int8" },
            word(&c.bias),
            word(&c.mult),
            c.shift[j] as i8,
            got[i],
            want[i],
        );
    }
}

#[test]
#[cfg_attr(miri, ignore = "seconds natively, many minutes under Miri")]
fn requantization_edges_match_the_reference_on_every_path() {
    for case in 0..12 {
        let c = Case::new(case);
        check::<i8>(&c, case);
        check::<i16>(&c, case);
    }
}
