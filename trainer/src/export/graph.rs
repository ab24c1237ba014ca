//! The integer graph under construction: [`Graph`] adds quantized tensors and ops, each from
//! a calibrated float layer; `lower` walks the network's steps through it.
//!
//! Tensor quantization comes from calibrated ranges (see `calibrate`); weights are quantized
//! per output channel. The five per-scalar MLPs become two block-diagonal fully connected
//! layers (exactly the same function; the zero blocks quantize to zero).
//!
//! Activations are int8 (asymmetric) or int16 (symmetric, TFLite's 16x8 scheme), one type
//! for every tensor but the frame (always int8: it is a u8 image). With int16 the runtime's
//! i32 accumulators could overflow (a code is up to 2^15, a weight up to 2^7), so the
//! exporter proves they cannot: for every weighted op and channel,
//! `|bias| + max|input code| * Σ|w|` must stay below 2^31, where the largest code of a tensor
//! comes from its producer's clamp or table (Concat and AvgPool: their inputs' bounds
//! rescaled). Where it would not, the input tensor gets fewer codes (`[-qmax, qmax]`, its
//! producer clamping there, or a coarser scale, which shrinks the bias codes) and the graph is
//! lowered again; a graph that cannot be made safe is an error, never a file; see [`lower`].

use std::collections::BTreeMap;

use model_format::owned::{OwnedOp, OwnedWeights};
use model_format::{Clamp, DType, Op, Tensor, TensorId};

use super::float_net::{Conv, Dense};
use super::gptq::Rounded;
use super::quant::{lut, lut16, quantize_multiplier, quantize_weights, requant_blobs, QParams};
use super::topology::Site;
use super::ExportError;

/// Calibrated ranges by site (min, max).
pub type Ranges = BTreeMap<Site, (f32, f32)>;

/// Fixed quantization of the scalars (SPEC §2 puts them in [-1, 1]).
pub const SCALAR_Q: QParams = QParams {
    scale: 1.0 / 127.0,
    zero_point: 0,
};
/// The same for int16 scalars.
pub const SCALAR_Q16: QParams = QParams {
    scale: 1.0 / 32767.0,
    zero_point: 0,
};
/// The largest int16 code magnitude a tensor uses by default.
pub const QMAX16: i32 = 32767;
/// The accumulator bound every weighted op must stay under (a little below 2^31).
pub(super) const ACC_LIMIT: f64 = 2_147_000_000.0;

/// The graph under construction.
pub struct Graph<'r> {
    pub tensors: Vec<Tensor>,
    pub q: Vec<QParams>,
    pub ops: Vec<OwnedOp>,
    pub(super) ranges: Ranges,
    /// The activation type.
    pub(super) act: DType,
    /// int16 code range by tensor, where an accumulator needed headroom (else [`QMAX16`]).
    pub(super) qmax: BTreeMap<Site, i32>,
    /// Per tensor: the site it was quantized from, and the largest `|code - zero point|` it
    /// can hold (from its producer's clamp or table).
    pub(super) names: Vec<Option<Site>>,
    pub(super) bound: Vec<i64>,
    /// Weights already rounded to the int8 grid (GPTQ), by the site a layer writes; others
    /// round to nearest.
    pub(super) rounded: &'r Rounded,
}

/// Where the runtime feeds and reads (ids into `Graph::tensors`).
pub struct GraphIo {
    pub frame: TensorId,
    pub latent: TensorId,
    pub history: TensorId,
    pub scalars: TensorId,
    pub logits: TensorId,
    pub value: TensorId,
    pub encoder_ops: u16,
}

impl Graph<'_> {
    pub(super) fn qmax_of(&self, site: Site) -> i32 {
        self.qmax.get(&site).copied().unwrap_or(QMAX16)
    }

    /// The quantization of `site` from its calibrated range; a site calibration never saw
    /// is an error (a network and calibration out of step), never a made-up range.
    pub(super) fn range(&self, site: Site) -> Result<QParams, ExportError> {
        let (lo, hi) = self
            .ranges
            .get(&site)
            .copied()
            .ok_or(ExportError::NoRange { site })?;
        Ok(match self.act {
            DType::I16 => QParams::symmetric16(lo, hi, self.qmax_of(site)),
            _ => QParams::from_range(lo, hi),
        })
    }

    /// The fused activation of an output tensor named `name` (ReLU or none), within its
    /// codes: int16 ones stay within `[-qmax, qmax]`.
    fn clamp(&self, q: QParams, site: Site, relu: bool) -> Clamp {
        let (lo, hi) = match self.act {
            DType::I16 => {
                let m = self.qmax_of(site);
                (-m, m)
            }
            _ => (-128, 127),
        };
        let lo = if relu { q.zero_point.clamp(lo, hi) } else { lo };
        Clamp {
            min: lo as i16,
            max: hi as i16,
        }
    }

    /// A new activation tensor quantized from the range of `site` (the graph's type).
    pub(super) fn act_tensor(&mut self, dims: &[usize], q: QParams, site: Site) -> TensorId {
        let t = self.tensor(dims, self.act, q);
        self.names[t as usize] = Some(site);
        t
    }

    /// Records the code bound of `t`, written by a rescaling op (Concat, AvgPool: a mean or
    /// a copy of `inputs`, rescaled to `t`'s scale and rounded): each input's bound in `t`'s
    /// codes, plus one for the rounding, within `t`'s type.
    pub(super) fn rescaled(&mut self, t: TensorId, inputs: &[TensorId]) {
        let s_out = self.q[t as usize].scale as f64;
        let from = inputs
            .iter()
            .map(|&i| {
                let b = self.bound[i as usize] as f64 * self.q[i as usize].scale as f64 / s_out;
                b.ceil() as i64 + 1
            })
            .max()
            .unwrap_or(0);
        self.bound[t as usize] = self.bound[t as usize].min(from);
    }

    /// Records that the op just added writes `t` clamped to `c`.
    pub(super) fn clamped(&mut self, t: TensorId, c: Clamp) {
        let zp = self.q[t as usize].zero_point as i64;
        self.bound[t as usize] = (c.min as i64 - zp).abs().max((c.max as i64 - zp).abs());
    }

    pub(super) fn tensor(&mut self, dims: &[usize], dtype: DType, q: QParams) -> TensorId {
        let mut shape = [0u16; 3];
        for (s, d) in shape.iter_mut().zip(dims) {
            *s = *d as u16;
        }
        self.tensors.push(Tensor {
            shape,
            rank: dims.len() as u8,
            dtype,
            scale: q.scale,
            zero_point: q.zero_point,
            offset: 0,
        });
        self.q.push(q);
        self.names.push(None);
        // Until a producer says less: any code of the type, less the zero point.
        let (lo, hi) = dtype.range();
        let zp = q.zero_point as i64;
        self.bound.push((lo - zp).abs().max((hi - zp).abs()));
        (self.tensors.len() - 1) as TensorId
    }

    pub(super) fn dims(&self, t: TensorId) -> Vec<usize> {
        self.tensors[t as usize]
            .dims()
            .iter()
            .map(|d| *d as usize)
            .collect()
    }

    /// A convolution writing a new tensor for `site` (its calibrated range).
    pub(super) fn conv(
        &mut self,
        c: &Conv,
        input: TensorId,
        site: Site,
        relu: bool,
        one_d: bool,
    ) -> Result<TensorId, ExportError> {
        let d = self.dims(input);
        let out_dims = if one_d {
            vec![d[0] + 2 * c.pad + 1 - c.k, c.cout]
        } else {
            let o = |n: usize| (n + 2 * c.pad - c.k) / c.stride + 1;
            vec![o(d[0]), o(d[1]), c.cout]
        };
        let qo = self.range(site)?;
        let out = self.act_tensor(&out_dims, qo, site);
        let params = self.blobs(site, &c.w, &c.b, c.cout, c.depthwise, input, qo.scale);
        let act = self.clamp(qo, site, relu);
        self.clamped(out, act);
        let (output, kernel, stride, pad) = (out, c.k as u8, c.stride as u8, c.pad as u8);
        self.ops.push(if one_d {
            OwnedOp::Conv1d {
                input,
                output,
                kernel,
                pad,
                act,
                params,
            }
        } else {
            OwnedOp::Conv2d {
                depthwise: c.depthwise,
                input,
                output,
                kernel,
                stride,
                pad,
                act,
                params,
            }
        });
        Ok(out)
    }

    /// The blobs of the layer writing `site`: its int8 weights and the requantization of
    /// its accumulators (from `input`'s scale to `s_out`).
    #[allow(clippy::too_many_arguments)]
    fn blobs(
        &self,
        site: Site,
        w: &[f32],
        bias: &[f32],
        cout: usize,
        depthwise: bool,
        input: TensorId,
        s_out: f32,
    ) -> OwnedWeights {
        let (weights, sw) = self.weights(site, w, cout, depthwise);
        let (bias, multiplier, shift) =
            requant_blobs(bias, self.q[input as usize].scale, &sw, s_out);
        OwnedWeights {
            weights,
            bias,
            multiplier,
            shift,
        }
    }

    /// The int8 weights and per-channel scales of the layer writing `site`: GPTQ's where
    /// given, else nearest rounding.
    pub(super) fn weights(
        &self,
        site: Site,
        w: &[f32],
        cout: usize,
        depthwise: bool,
    ) -> (Vec<u8>, Vec<f32>) {
        match self.rounded.get(&site) {
            Some((b, s)) if b.len() == w.len() && s.len() == cout => (b.clone(), s.clone()),
            _ => quantize_weights(w, cout, depthwise),
        }
    }

    /// The fully connected layer writing `site`: an int32 tensor for the logits and the
    /// value, else an activation with `site`'s calibrated range.
    pub(super) fn fc(
        &mut self,
        d: &Dense,
        input: TensorId,
        site: Site,
        relu: bool,
    ) -> Result<TensorId, ExportError> {
        let (weights, sw) = self.weights(site, &d.w, d.out, false);
        let s_in = self.q[input as usize].scale;
        let (out, qo, act) = if site.is_int32() {
            // One unit = the coarsest channel's accumulator step: every multiplier <= 1.
            let max_w = sw.iter().copied().fold(0f32, f32::max);
            let qo = QParams {
                scale: s_in * max_w,
                zero_point: 0,
            };
            (self.tensor(&[d.out], DType::I32, qo), qo, Clamp::NONE)
        } else {
            let qo = self.range(site)?;
            let t = self.act_tensor(&[d.out], qo, site);
            let act = self.clamp(qo, site, relu);
            self.clamped(t, act);
            (t, qo, act)
        };
        let (bias, multiplier, shift) = requant_blobs(&d.b, s_in, &sw, qo.scale);
        self.ops.push(OwnedOp::FullyConnected {
            input,
            output: out,
            act,
            params: OwnedWeights {
                weights,
                bias,
                multiplier,
                shift,
            },
        });
        Ok(out)
    }

    pub(super) fn hswish(&mut self, input: TensorId, site: Site) -> Result<TensorId, ExportError> {
        let qi = self.q[input as usize];
        let qo = self.range(site)?;
        let dims = self.dims(input);
        let out = self.act_tensor(&dims, qo, site);
        let f = |x| super::float_net::act(super::float_net::Act::HSwish, x);
        let table = if self.act == DType::I16 {
            let m = self.qmax_of(site);
            self.bound[out as usize] = m as i64;
            lut16(qi, qo, m, f)
        } else {
            lut(qi, qo, f)
        };
        self.ops.push(OwnedOp::Lut {
            input,
            output: out,
            table,
        });
        Ok(out)
    }

    pub(super) fn add(
        &mut self,
        a: TensorId,
        b: TensorId,
        site: Site,
    ) -> Result<TensorId, ExportError> {
        let (qa, qb, qo) = (self.q[a as usize], self.q[b as usize], self.range(site)?);
        let dims = self.dims(a);
        let out = self.act_tensor(&dims, qo, site);
        // TFLite's ADD parameters (int8: left shift 20; int16: 15).
        let left_shift = if self.act == DType::I16 { 15u8 } else { 20 };
        let act = self.clamp(qo, site, false);
        self.clamped(out, act);
        let twice_max = 2.0 * (qa.scale.max(qb.scale) as f64);
        let (am, ash) = quantize_multiplier(qa.scale as f64 / twice_max);
        let (bm, bsh) = quantize_multiplier(qb.scale as f64 / twice_max);
        let (om, osh) =
            quantize_multiplier(twice_max / ((1u64 << left_shift) as f64 * qo.scale as f64));
        self.ops.push(OwnedOp::Plain(Op::Add {
            a,
            b,
            output: out,
            left_shift,
            a_multiplier: am,
            a_shift: ash,
            b_multiplier: bm,
            b_shift: bsh,
            out_multiplier: om,
            out_shift: osh,
            act,
        }));
        Ok(out)
    }
}
