//! Activation ranges from calibration data: the plain min/max, or the range that minimises
//! the expected int8 quantization error (clipping rare outliers buys a finer step for the
//! common values). Both are sequential scalar code over a fixed-size histogram, so the chosen
//! ranges do not depend on SIMD or threads.

use std::collections::BTreeMap;

use super::topology::Site;

/// Bins per tensor histogram (over the tensor's calibrated min..max).
pub const BINS: usize = 2048;
/// Candidate clip points per side (fractions k/STEPS of the full extent).
const STEPS: usize = 64;

/// How export turns calibration data into activation ranges.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum RangeMethod {
    /// Smallest and largest value seen.
    MinMax,
    /// The sub-range of min..max with the least expected squared quantization error.
    #[default]
    Mse,
}

/// A histogram of one tensor's values over a fixed `[lo, hi]`.
#[derive(Clone, Debug)]
pub struct Histogram {
    pub lo: f32,
    pub hi: f32,
    pub counts: Vec<u64>,
}

impl Histogram {
    pub fn new(lo: f32, hi: f32) -> Histogram {
        Histogram {
            lo,
            hi,
            counts: vec![0; BINS],
        }
    }

    fn width(&self) -> f64 {
        (self.hi as f64 - self.lo as f64).max(1e-12) / BINS as f64
    }

    pub fn add(&mut self, v: &[f32]) {
        let (lo, w) = (self.lo as f64, self.width());
        for x in v {
            let b = ((*x as f64 - lo) / w).floor();
            let b = if b.is_nan() {
                0.0
            } else {
                b.clamp(0.0, (BINS - 1) as f64)
            };
            self.counts[b as usize] += 1;
        }
    }

    /// Expected squared error of 8-bit quantization of these values to `[l, h]`:
    /// clipping error outside, rounding error (step^2 / 12) inside.
    pub fn quant_error(&self, l: f64, h: f64) -> f64 {
        let step = (h - l).max(1e-12) / 255.0;
        let (lo, w) = (self.lo as f64, self.width());
        let mut e = 0.0;
        for (i, &c) in self.counts.iter().enumerate() {
            if c == 0 {
                continue;
            }
            let x = lo + (i as f64 + 0.5) * w;
            let d = if x < l {
                (l - x) * (l - x)
            } else if x > h {
                (x - h) * (x - h)
            } else {
                step * step / 12.0
            };
            e += d * c as f64;
        }
        e
    }

    /// The range of least [`Histogram::quant_error`] among `lo + i/STEPS * extent` ..
    /// `hi - j/STEPS * extent` (i, j < 7/8 STEPS), always keeping 0 inside (ReLU outputs keep
    /// their lower end at 0). Ties keep the wider range.
    pub fn mse_range(&self) -> (f32, f32) {
        let (lo, hi) = (self.lo as f64, self.hi as f64);
        let ext = hi - lo;
        if ext <= 0.0 {
            return (self.lo, self.hi);
        }
        let mut best = (self.quant_error(lo, hi), lo, hi);
        for i in 0..STEPS * 7 / 8 {
            let l = (lo + ext * i as f64 / STEPS as f64).min(0.0);
            for j in 0..STEPS * 7 / 8 {
                let h = (hi - ext * j as f64 / STEPS as f64).max(0.0);
                if h - l <= 1e-6 {
                    continue;
                }
                let e = self.quant_error(l, h);
                if e < best.0 {
                    best = (e, l, h);
                }
            }
        }
        (best.1 as f32, best.2 as f32)
    }
}

/// Per-tensor histograms over the min/max `ranges` of a first calibration pass.
pub fn histograms(ranges: &BTreeMap<Site, (f32, f32)>) -> BTreeMap<Site, Histogram> {
    ranges
        .iter()
        .map(|(k, (lo, hi))| (*k, Histogram::new(*lo, *hi)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_thin_tail_is_clipped_and_a_uniform_range_is_kept() {
        // A million values in [0, 1) and ten stragglers up to 3: the step bought by clipping
        // the stragglers is worth more than their clipping error.
        let mut v: Vec<f32> = (0..1_000_000).map(|i| i as f32 / 1e6).collect();
        v.extend((0..10).map(|i| 1.5 + i as f32 / 6.0));
        let mut h = Histogram::new(0.0, 3.0);
        h.add(&v);
        let (l, hi) = h.mse_range();
        assert_eq!(l, 0.0);
        assert!(hi > 1.0 && hi < 2.9, "clip at {hi}");
        assert!(h.quant_error(0.0, hi as f64) < h.quant_error(0.0, 3.0));

        // A lone far outlier among few values is not clipped: its squared error would
        // outweigh all the rounding error it saves (the criterion is MSE, not a percentile).
        let mut o = Histogram::new(0.0, 100.0);
        let mut w: Vec<f32> = (0..10_000).map(|i| (i % 1000) as f32 / 1000.0).collect();
        w.push(100.0);
        o.add(&w);
        let (l, hi) = o.mse_range();
        assert!(l == 0.0 && hi > 95.0, "the far outlier was clipped to {hi}");

        let mut u = Histogram::new(-1.0, 1.0);
        u.add(
            &(0..10_000)
                .map(|i| i as f32 / 5000.0 - 1.0)
                .collect::<Vec<_>>(),
        );
        let (l, hi) = u.mse_range();
        assert!(
            l <= -0.95 && hi >= 0.95,
            "uniform data keeps ~its range, got {l}..{hi}"
        );
    }

    #[test]
    fn clipped_error_is_never_worse_than_min_max() {
        let mut h = Histogram::new(-3.0, 9.0);
        let v: Vec<f32> = (0..5000)
            .map(|i| ((i * 37) % 1200) as f32 / 100.0 - 3.0)
            .collect();
        h.add(&v);
        let (l, hi) = h.mse_range();
        assert!(h.quant_error(l as f64, hi as f64) <= h.quant_error(-3.0, 9.0));
    }
}
