//! x86_64 windowed convolutions (the stem: 3x3, stride 2, on the 64x64x3 frame) by input
//! rows: the `kh` input rows an output row's windows touch are widened once into a strip
//! (`x - zp` as int16, the padding columns 0), and each output pixel's field is then `kh`
//! runs of the strip read in place, one per kernel row, against weights whose rows are
//! padded to whole pairs (`kw * cin`, 9 for the stem, becomes 10: the extra weight is 0, so
//! the activation it meets, the next pixel's first channel, adds nothing). No patch is built
//! per pixel: building them (27 values widened, 16-wide stores) took about a third of the
//! stem. The weights are prepared once (`packed::prepare`: the padded rows transposed into
//! input pairs, 16 output channels in SIMD lanes) and swept by `packed.rs`'s tiles.
//!
//! The strip holds one output row's input rows in kernel-row order, a fixed distance apart,
//! rewritten for each output row (a ring keeping the row two output rows share would save a
//! third of the widening, a few percent of the stem, and scatter a pixel's runs).
//!
//! Must equal [`crate::kernels::reference::conv`] bit for bit.

use super::pointwise::is_pointwise;
use crate::kernels::{Act, ConvShape};

/// Longest kernel row taken (`kw * cin`, rounded up to even): the stem's is 10.
pub const SPAN: usize = 64;
/// Most kernel rows taken.
pub const KH: usize = 7;
/// The strip's capacity (i16, on the stack): `kh` widened rows.
const STRIP: usize = 1536;

/// A kernel row's length in the prepared weights and the strip: `kw * cin`, even.
#[inline(always)]
pub fn span(s: &ConvShape) -> usize {
    (s.kw * s.cin).div_ceil(2) * 2
}

/// One widened input row: every column an output row's windows touch, then one more value
/// (the last pixel's padded pair reads one past its row), even so that each row starts on a
/// word.
#[inline(always)]
fn row_len(s: &ConvShape) -> usize {
    (((s.wo.max(1) - 1) * s.stride + s.kw) * s.cin + 1).div_ceil(2) * 2
}

/// Whether the strip kernels take `s`: a windowed convolution (not pointwise) with short
/// kernel rows whose strip fits.
#[inline(always)]
pub fn takes(s: &ConvShape) -> bool {
    !is_pointwise(s)
        && s.ho > 0
        && s.wo > 0
        && s.cout > 0
        && (1..=KH).contains(&s.kh)
        && s.kw > 0
        && s.stride > 0
        && span(s) <= SPAN
        && s.kh * row_len(s) <= STRIP
}

/// `f(co, k, v)` for every entry of the row-padded weights: `v` is weight `k` (of
/// `kh * span`) of output channel `co`, 0 in each row's padding. `w` is `[cout][kh][kw][cin]`.
#[inline(always)]
pub fn padded_weights(s: &ConvShape, w: &[i8], mut f: impl FnMut(usize, usize, i8)) {
    let (run, sp) = (s.kw * s.cin, span(s));
    for co in 0..s.cout {
        for ky in 0..s.kh {
            let row = &w[(co * s.kh + ky) * run..][..run];
            for j in 0..sp {
                f(co, ky * sp + j, row.get(j).copied().unwrap_or(0));
            }
        }
    }
}

/// The widened input rows of one output row, kernel row `ky` at `ky * len`.
pub(super) struct Strip {
    buf: [i16; STRIP],
    /// The input row each slot holds (`ZERO`: the padding's zeros; `NONE`: not yet written).
    have: [usize; KH],
    len: usize,
}

/// [`Strip::have`]'s marks besides an input row.
const ZERO: usize = usize::MAX;
const NONE: usize = usize::MAX - 1;

impl Strip {
    /// An empty strip for `s` (one [`takes`]): every value zero, which is each row's padding.
    #[inline(always)]
    pub(super) fn new(s: &ConvShape) -> Strip {
        Strip {
            buf: [0; STRIP],
            have: [NONE; KH],
            len: row_len(s),
        }
    }

    /// The strip's values: kernel row `ky` of the current output row at `ky * len()`, output
    /// pixel `ox`'s run of it `ox * stride * cin` further.
    #[inline(always)]
    pub(super) fn buf(&self) -> &[i16] {
        &self.buf
    }

    /// The distance between kernel rows in [`Strip::buf`].
    #[inline(always)]
    pub(super) fn len(&self) -> usize {
        self.len
    }

    /// Widens the input rows output row `oy` reads (zeros for a kernel row outside the
    /// input), skipping a slot that already holds its row.
    #[inline(always)]
    pub(super) fn rows<A: Act>(&mut self, s: &ConvShape, x: &[A], zp: i32, oy: usize) {
        let (y0, y1) = s.taps_y(oy);
        // Columns [pad_w, pad_w + cols) of a slot hold input columns [0, cols).
        let cols = ((s.wo - 1) * s.stride + s.kw)
            .saturating_sub(s.pad_w)
            .min(s.w);
        for ky in 0..s.kh {
            let want = match (y0..y1).contains(&ky) {
                // In range: taps_y keeps the row inside the input.
                true => oy * s.stride + ky - s.pad_h,
                false => ZERO,
            };
            if self.have[ky] == want {
                continue;
            }
            let dst = &mut self.buf[ky * self.len + s.pad_w * s.cin..][..cols * s.cin];
            match want {
                ZERO => dst.fill(0),
                iy => A::widen(&x[iy * s.w * s.cin..][..cols * s.cin], zp, dst),
            }
            self.have[ky] = want;
        }
    }
}
