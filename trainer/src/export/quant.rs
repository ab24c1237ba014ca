//! Float -> int8 arithmetic of the TFLite scheme: per-tensor asymmetric activations,
//! per-channel symmetric weights, int32 biases, Q31 multipliers with shifts.
//!
//! All of it is plain scalar f64/f32 code in a fixed order, so the policy file bytes do not
//! depend on the CPU's SIMD features or the thread count.

/// Asymmetric int8 quantization of one tensor: `real = scale * (q - zero_point)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QParams {
    pub scale: f32,
    pub zero_point: i32,
}

impl QParams {
    /// From a calibrated range, widened to contain 0 and at least `1e-3` wide.
    pub fn from_range(min: f32, max: f32) -> QParams {
        let min = min.min(0.0);
        let max = max.max(0.0).max(min + 1e-3);
        let scale = (max as f64 - min as f64) / 255.0;
        let zp = (-128.0 - min as f64 / scale).round().clamp(-128.0, 127.0) as i32;
        QParams {
            scale: scale as f32,
            zero_point: zp,
        }
    }

    /// Symmetric int16 quantization (zero point 0) of a calibrated range onto the codes
    /// `[-qmax, qmax]` (`qmax` = 32767, or less to leave accumulators headroom).
    pub fn symmetric16(min: f32, max: f32, qmax: i32) -> QParams {
        let m = (min.abs().max(max.abs()) as f64).max(1e-3);
        QParams {
            scale: (m / qmax as f64) as f32,
            zero_point: 0,
        }
    }
    /// The code of `x` within `[lo, hi]` (int16: `[-32768, 32767]`).
    pub fn quantize_to(&self, x: f32, lo: i32, hi: i32) -> i32 {
        let q = (x as f64 / self.scale as f64).round() + self.zero_point as f64;
        q.clamp(lo as f64, hi as f64) as i32
    }
    pub fn quantize(&self, x: f32) -> i8 {
        let q = (x as f64 / self.scale as f64).round() + self.zero_point as f64;
        q.clamp(-128.0, 127.0) as i8
    }

    pub fn dequantize(&self, q: i32) -> f32 {
        self.scale * (q - self.zero_point) as f32
    }
}

use model_format::owned::{lut16_table, lut8_table};
/// The runtime's own split of a real multiplier into a Q31 multiplier and shift: the
/// exporter and the kernels' tests share one definition.
pub use runtime::quant::quantize_multiplier;

/// Per-output-channel symmetric int8 weights: returns the bytes and the per-channel scales.
/// `w` is `[channels][per]`, or with `interleaved` (depthwise `[k][k][c]`) channel-minor.
pub fn quantize_weights(w: &[f32], channels: usize, interleaved: bool) -> (Vec<u8>, Vec<f32>) {
    let per = w.len() / channels;
    let at = |c: usize, i: usize| {
        if interleaved {
            i * channels + c
        } else {
            c * per + i
        }
    };
    let scales: Vec<f32> = (0..channels)
        .map(|c| {
            let m = (0..per).map(|i| w[at(c, i)].abs()).fold(0f32, f32::max);
            if m > 0.0 {
                m / 127.0
            } else {
                1.0
            }
        })
        .collect();
    let mut out = vec![0u8; w.len()];
    for c in 0..channels {
        for i in 0..per {
            let q = (w[at(c, i)] as f64 / scales[c] as f64)
                .round()
                .clamp(-127.0, 127.0) as i8;
            out[at(c, i)] = q as u8;
        }
    }
    (out, scales)
}

/// Bias, multiplier and shift blobs for an op with per-channel weight scales.
pub fn requant_blobs(
    bias: &[f32],
    s_in: f32,
    s_w: &[f32],
    s_out: f32,
) -> (Vec<u8>, Vec<u8>, Vec<u8>) {
    let mut b = Vec::with_capacity(4 * bias.len());
    let mut m = Vec::with_capacity(4 * bias.len());
    let mut s = Vec::with_capacity(bias.len());
    for (c, bv) in bias.iter().enumerate() {
        let acc_scale = s_in as f64 * s_w[c] as f64;
        let q = (*bv as f64 / acc_scale)
            .round()
            .clamp(i32::MIN as f64, i32::MAX as f64) as i32;
        b.extend_from_slice(&q.to_le_bytes());
        let (mm, sh) = quantize_multiplier(acc_scale / s_out as f64);
        m.extend_from_slice(&mm.to_le_bytes());
        s.push(sh as u8);
    }
    (b, m, s)
}

/// The 256-entry table of an elementwise function from `inp` to `out` quantization.
pub fn lut(inp: QParams, out: QParams, f: impl Fn(f32) -> f32) -> Vec<u8> {
    lut8_table(|q| out.quantize(f(inp.dequantize(q))))
}

/// The int16 table of `f` (`model_format::Op::Lut`, sampled every 128 input codes; the
/// runtime interpolates), its outputs within `[-qmax, qmax]` so every interpolated code is too.
pub fn lut16(inp: QParams, out: QParams, qmax: i32, f: impl Fn(f32) -> f32) -> Vec<u8> {
    lut16_table(|q| {
        let x = inp.scale as f64 * q as f64;
        out.quantize_to(f(x as f32), -32768, 32767)
            .clamp(-qmax, qmax) as i16
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantize_multiplier_matches_tflite_examples() {
        assert_eq!(quantize_multiplier(0.5), (1 << 30, 0));
        assert_eq!(quantize_multiplier(1.0), (1 << 30, 1));
        assert_eq!(quantize_multiplier(0.25), (1 << 30, -1));
        let (m, s) = quantize_multiplier(0.3);
        let back = m as f64 / (1u64 << 31) as f64 * 2f64.powi(s as i32);
        assert!((back - 0.3).abs() < 1e-9);
        assert_eq!(quantize_multiplier(1e-20), (0, 0));
        assert_eq!(quantize_multiplier(0.0), (0, 0));
    }

    #[test]
    fn range_contains_zero_exactly() {
        let q = QParams::from_range(0.0, 6.0);
        assert_eq!(q.zero_point, -128);
        assert_eq!(q.quantize(0.0), -128);
        let q = QParams::from_range(-1.0, 3.0);
        assert_eq!(q.dequantize(q.quantize(0.0) as i32), 0.0);
    }

    #[test]
    fn symmetric16_spans_the_larger_side() {
        let q = QParams::symmetric16(-0.5, 2.0, 32767);
        assert_eq!(q.zero_point, 0);
        assert_eq!(q.quantize_to(2.0, -32768, 32767), 32767);
        assert_eq!(q.quantize_to(-0.5, -32768, 32767), -8192);
        assert_eq!(q.quantize_to(0.0, -32768, 32767), 0);
    }

    #[test]
    fn lut16_is_exact_at_the_samples_of_a_line() {
        let inp = QParams::symmetric16(-1.0, 1.0, 32767);
        let t = lut16(inp, inp, 32768, |x| x);
        assert_eq!(t.len(), model_format::LUT16_BYTES);
        let at = |k: usize| i16::from_le_bytes([t[2 * k], t[2 * k + 1]]);
        assert_eq!(at(256), 0);
        assert_eq!(at(0), -32768);
        assert_eq!(at(512), 32767); // the code 32768 clamps
        assert_eq!(at(300), 44 * 128);
        let narrow = lut16(inp, inp, 1000, |x| x);
        assert_eq!(i16::from_le_bytes([narrow[0], narrow[1]]), -1000);
        assert_eq!(i16::from_le_bytes([narrow[1024], narrow[1025]]), 1000);
    }

    #[test]
    fn per_channel_weights_use_full_range() {
        let w = [0.5, -1.0, 0.25, 2.0];
        let (q, s) = quantize_weights(&w, 2, false);
        assert_eq!(s, vec![1.0 / 127.0, 2.0 / 127.0]);
        assert_eq!(
            q.iter().map(|b| *b as i8).collect::<Vec<_>>(),
            vec![64, -127, 16, 127]
        );
    }
}
