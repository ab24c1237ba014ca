//! The one matrix product every fast kernel uses: a checked, safe wrapper over the `gemm`
//! crate, always single-threaded. Parallelism lives one level up (fixed chunks of a
//! minibatch), so a product's summation order never depends on how many threads run.

/// A strided matrix view: element `(r, c)` is at `r * rs + c * cs`.
#[derive(Clone, Copy, Debug)]
pub struct View {
    pub rows: usize,
    pub cols: usize,
    pub rs: usize,
    pub cs: usize,
}

impl View {
    /// A dense row-major `rows x cols` matrix.
    pub fn rm(rows: usize, cols: usize) -> View {
        View {
            rows,
            cols,
            rs: cols,
            cs: 1,
        }
    }

    /// A row-major matrix whose rows are `rs` apart (a column block of a wider matrix).
    pub fn rows_apart(rows: usize, cols: usize, rs: usize) -> View {
        View {
            rows,
            cols,
            rs,
            cs: 1,
        }
    }

    /// The transpose, without moving data.
    pub fn t(self) -> View {
        View {
            rows: self.cols,
            cols: self.rows,
            rs: self.cs,
            cs: self.rs,
        }
    }

    /// One past the largest index the view touches.
    fn extent(&self) -> usize {
        if self.rows == 0 || self.cols == 0 {
            0
        } else {
            (self.rows - 1) * self.rs + (self.cols - 1) * self.cs + 1
        }
    }
}

/// `dst = a @ b` (or `dst += a @ b` when `accumulate`).
///
/// Panics if the shapes disagree or a view reaches past its slice: the kernels call this
/// with shapes derived from one [`HeadLayout`](super::HeadLayout), so a mismatch is a bug.
pub fn matmul(
    dst: &mut [f32],
    d: View,
    a: &[f32],
    av: View,
    b: &[f32],
    bv: View,
    accumulate: bool,
) {
    assert_eq!(av.cols, bv.rows, "matmul: inner dimensions");
    assert_eq!((d.rows, d.cols), (av.rows, bv.cols), "matmul: output shape");
    assert!(d.extent() <= dst.len(), "matmul: dst view past its slice");
    assert!(av.extent() <= a.len(), "matmul: lhs view past its slice");
    assert!(bv.extent() <= b.len(), "matmul: rhs view past its slice");
    if d.rows == 0 || d.cols == 0 {
        return;
    }
    if av.cols == 0 {
        if !accumulate {
            for r in 0..d.rows {
                for c in 0..d.cols {
                    dst[r * d.rs + c * d.cs] = 0.0;
                }
            }
        }
        return;
    }
    // SAFETY: the asserts above keep every index the kernel reads or writes inside its slice
    // (the views' extents), and `dst` is borrowed mutably, so it aliases neither input.
    unsafe {
        gemm::gemm(
            d.rows,
            d.cols,
            av.cols,
            dst.as_mut_ptr(),
            d.cs as isize,
            d.rs as isize,
            accumulate,
            a.as_ptr(),
            av.cs as isize,
            av.rs as isize,
            b.as_ptr(),
            bv.cs as isize,
            bv.rs as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive(a: &[f32], av: View, b: &[f32], bv: View) -> Vec<f32> {
        let mut out = vec![0.0; av.rows * bv.cols];
        for r in 0..av.rows {
            for c in 0..bv.cols {
                out[r * bv.cols + c] = (0..av.cols)
                    .map(|k| a[r * av.rs + k * av.cs] * b[k * bv.rs + c * bv.cs])
                    .sum();
            }
        }
        out
    }

    #[test]
    fn strided_and_transposed_products_match_the_naive_sum() {
        let a: Vec<f32> = (0..7 * 5).map(|i| (i as f32 * 0.37).sin()).collect();
        let b: Vec<f32> = (0..5 * 9).map(|i| (i as f32 * 0.11).cos()).collect();
        let (av, bv) = (View::rm(7, 5), View::rm(5, 9));
        let mut d = vec![0.0; 63];
        matmul(&mut d, View::rm(7, 9), &a, av, &b, bv, false);
        for (x, y) in d.iter().zip(naive(&a, av, &b, bv)) {
            assert!((x - y).abs() < 1e-5, "{x} vs {y}");
        }
        // a^T a through a transposed view, then accumulated a second time.
        let mut g = vec![0.0; 25];
        matmul(&mut g, View::rm(5, 5), &a, av.t(), &a, av, false);
        matmul(&mut g, View::rm(5, 5), &a, av.t(), &a, av, true);
        let want = naive(&a, av.t(), &a, av);
        for (x, y) in g.iter().zip(want) {
            assert!((x - 2.0 * y).abs() < 1e-4, "{x} vs 2 * {y}");
        }
    }

    #[test]
    #[should_panic(expected = "past its slice")]
    fn a_view_past_its_slice_is_refused() {
        let a = vec![0.0; 10];
        let mut d = vec![0.0; 4];
        matmul(
            &mut d,
            View::rm(2, 2),
            &a,
            View::rm(2, 6),
            &a,
            View::rm(6, 2),
            false,
        );
    }
}
