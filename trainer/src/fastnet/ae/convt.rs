//! The decoder's 3x3 stride-2 transposed convolution (padding 1, output padding 1: the side
//! doubles), forward and backward on one chunk, as a matrix product and a gather. The
//! reference is burn's `ConvTranspose2d` as the decoder of `autoencoder.rs` builds it.
//!
//! Input pixel `(iy, ix)` and tap `(ky, kx)` reach output pixel `(2 iy - 1 + ky, 2 ix - 1 +
//! kx)`. With burn's weight `[cin, cout, 3, 3]` swapped to `[cin, 9, cout]`
//! (`conv::swap_last2`) and read as a `[cin, 9 * cout]` matrix, `x @ w` gives every input
//! pixel's contribution to each (tap, output channel); each output pixel gathers the
//! contributions that land on it (one, two or four).

use crate::fastnet::gemm::{matmul, View};

/// The `(input row, tap row)` pairs that reach output row `o` of a map whose input side is
/// `h`, and how many there are.
fn taps(o: usize, h: usize) -> ([(usize, usize); 2], usize) {
    if o.is_multiple_of(2) {
        // 2 iy - 1 + ky even: ky = 1, iy = o / 2.
        ([(o / 2, 1), (0, 0)], 1)
    } else {
        // ky = 2 from iy = (o - 1) / 2; ky = 0 from iy = (o + 1) / 2 unless past the edge.
        let m = (o - 1) / 2;
        if m + 1 < h {
            ([(m, 2), (m + 1, 0)], 2)
        } else {
            ([(m, 2), (0, 0)], 1)
        }
    }
}

/// `dst.copy_from_slice(src)`, inlined for the decoder's last layer (3 channels: copies of 3
/// and 9 floats), which a call to `memcpy` per pixel would dominate.
#[inline(always)]
fn copy(dst: &mut [f32], src: &[f32]) {
    assert_eq!(dst.len(), src.len(), "copy: lengths");
    match dst.len() {
        3 => dst[..3].copy_from_slice(&src[..3]),
        9 => dst[..9].copy_from_slice(&src[..9]),
        _ => dst.copy_from_slice(src),
    }
}

/// Shapes of one transposed convolution on a chunk.
#[derive(Clone, Copy, Debug)]
pub struct ConvT {
    /// Frames in the chunk.
    pub n: usize,
    /// Input side (the output's is twice it).
    pub h: usize,
    pub cin: usize,
    pub cout: usize,
}

impl ConvT {
    /// Floats of the per-tap scratch (`[n * h * h, cout * 9]`).
    pub fn cols_len(&self) -> usize {
        self.n * self.h * self.h * self.cout * 9
    }

    /// `z [n, 2h, 2h, cout] = conv_t(x [n, h, h, cin]) + b`, `w` `[cin, 9, cout]`; `cols` is
    /// scratch.
    pub fn forward(&self, x: &[f32], w: &[f32], b: &[f32], cols: &mut [f32], z: &mut [f32]) {
        let (n, h, co) = (self.n, self.h, self.cout);
        let k = co * 9;
        matmul(
            cols,
            View::rm(n * h * h, k),
            x,
            View::rm(n * h * h, self.cin),
            w,
            View::rm(self.cin, k),
            false,
        );
        let ho = 2 * h;
        let row_len = ho * co;
        for f in 0..n {
            let cf = &cols[f * h * h * k..(f + 1) * h * h * k];
            let zf = &mut z[f * ho * ho * co..(f + 1) * ho * ho * co];
            for (oy, out) in zf.chunks_exact_mut(row_len).enumerate() {
                for px in out.chunks_exact_mut(co) {
                    copy(px, b);
                }
                let (ty, ny) = taps(oy, h);
                for &(iy, ky) in &ty[..ny] {
                    // Input pixel ix's taps kx = 0, 1, 2 (contiguous in `cols`) land on
                    // output pixels 2 ix - 1, 2 ix, 2 ix + 1 (contiguous in the row).
                    for ix in 0..h {
                        let at = (iy * h + ix) * k + ky * 3 * co;
                        let (src, dst) = if ix == 0 {
                            (&cf[at + co..at + 3 * co], &mut out[..2 * co])
                        } else {
                            (
                                &cf[at..at + 3 * co],
                                &mut out[(2 * ix - 1) * co..(2 * ix + 2) * co],
                            )
                        };
                        dst.iter_mut().zip(src).for_each(|(o, v)| *o += v);
                    }
                }
            }
        }
    }

    /// Backward: from `dz` `[n, 2h, 2h, cout]`, the weight gradient `dw` `[cin, 9, cout]`
    /// (the forward's order), the bias gradient `db` and, when asked, `dx` `[n, h, h, cin]`
    /// (all overwritten); `cols` is scratch.
    #[allow(clippy::too_many_arguments)]
    pub fn backward(
        &self,
        x: &[f32],
        w: &[f32],
        dz: &[f32],
        cols: &mut [f32],
        dw: &mut [f32],
        db: &mut [f32],
        dx: Option<&mut [f32]>,
    ) {
        let (n, h, co) = (self.n, self.h, self.cout);
        let k = co * 9;
        let ho = 2 * h;
        // Each (input pixel, tap, output channel) takes the gradient of the output pixel it
        // reached, zero where that fell outside the map (the padding): per tap row, the
        // three taps' output pixels are contiguous (see the forward).
        let row_len = ho * co;
        for f in 0..n {
            let cf = &mut cols[f * h * h * k..(f + 1) * h * h * k];
            let df = &dz[f * ho * ho * co..(f + 1) * ho * ho * co];
            for iy in 0..h {
                for ky in 0..3 {
                    let oy = (2 * iy + ky).wrapping_sub(1);
                    for ix in 0..h {
                        let at = (iy * h + ix) * k + ky * 3 * co;
                        let dst = &mut cf[at..at + 3 * co];
                        if oy >= ho {
                            dst.fill(0.0);
                        } else if ix == 0 {
                            dst[..co].fill(0.0);
                            let from = oy * row_len;
                            dst[co..].copy_from_slice(&df[from..from + 2 * co]);
                        } else {
                            let from = oy * row_len + (2 * ix - 1) * co;
                            copy(dst, &df[from..from + 3 * co]);
                        }
                    }
                }
            }
        }
        let (xv, cv) = (View::rm(n * h * h, self.cin), View::rm(n * h * h, k));
        matmul(dw, View::rm(self.cin, k), x, xv.t(), cols, cv, false);
        super::conv::column_sums(&dz[..n * ho * ho * co], db);
        if let Some(dx) = dx {
            matmul(dx, xv, cols, cv, w, View::rm(self.cin, k).t(), false);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::taps;

    #[test]
    fn every_output_row_gathers_the_taps_that_reach_it() {
        let h = 4;
        for o in 0..2 * h {
            let (t, n) = taps(o, h);
            let mut want: Vec<(usize, usize)> = (0..h)
                .flat_map(|i| (0..3).map(move |k| (i, k)))
                .filter(|&(i, k)| 2 * i + k == o + 1)
                .collect();
            let mut got = t[..n].to_vec();
            want.sort();
            got.sort();
            assert_eq!(got, want, "output row {o}");
        }
    }
}
