//! Per-op checks: shapes, blob lengths, parameter ranges, and the MACs each op costs.
//!
//! After these pass, a kernel can index every blob and tensor its op names without a
//! bounds check failing; this is what lets the runtime step without further checks.

use crate::error::FormatError;
use crate::types::{Clamp, DType, Op, Requant, Tensor, TensorId, Weights, MAX_CONCAT};

/// The tensors an op reads (`inputs[..n]`) and the one it writes.
#[derive(Clone, Copy, Debug)]
pub struct OpIo {
    pub inputs: [TensorId; MAX_CONCAT],
    pub n_inputs: usize,
    pub output: TensorId,
}

impl OpIo {
    pub fn inputs(&self) -> &[TensorId] {
        &self.inputs[..self.n_inputs]
    }
}

/// The tensors `op` reads and writes.
pub fn op_io(op: &Op<'_>) -> OpIo {
    let mut inputs = [0; MAX_CONCAT];
    let (n, output) = match *op {
        Op::Conv2d { input, output, .. }
        | Op::DepthwiseConv2d { input, output, .. }
        | Op::FullyConnected { input, output, .. }
        | Op::Conv1d { input, output, .. }
        | Op::AvgPool { input, output, .. }
        | Op::Lut { input, output, .. } => {
            inputs[0] = input;
            (1, output)
        }
        Op::Add { a, b, output, .. } => {
            inputs[0] = a;
            inputs[1] = b;
            (2, output)
        }
        Op::Concat {
            inputs: ins,
            count,
            output,
            ..
        } => {
            let n = (count as usize).min(MAX_CONCAT);
            inputs[..n].copy_from_slice(&ins[..n]);
            (n, output)
        }
    };
    OpIo {
        inputs,
        n_inputs: n,
        output,
    }
}

/// A short name of the op kind, for listings and errors.
pub fn op_name(op: &Op<'_>) -> &'static str {
    match op {
        Op::Conv2d { kernel: 1, .. } => "Pointwise",
        Op::Conv2d { .. } => "Conv2d",
        Op::DepthwiseConv2d { .. } => "DepthwiseConv2d",
        Op::FullyConnected { .. } => "FullyConnected",
        Op::Conv1d { .. } => "Conv1d",
        Op::Add { .. } => "Add",
        Op::Concat { .. } => "Concat",
        Op::AvgPool { .. } => "AvgPool",
        Op::Lut { .. } => "Lut",
    }
}

struct Ctx<'t> {
    op: u16,
    tensors: &'t [Tensor],
}

impl Ctx<'_> {
    fn t(&self, id: TensorId) -> Result<&Tensor, FormatError> {
        self.tensors
            .get(id as usize)
            .ok_or(FormatError::BadTensorId {
                op: self.op,
                id,
                count: self.tensors.len() as u16,
            })
    }
    /// An activation tensor: int8 or int16.
    fn act(&self, id: TensorId) -> Result<&Tensor, FormatError> {
        let t = self.t(id)?;
        if !t.dtype.is_activation() {
            return Err(FormatError::WrongDType {
                op: self.op,
                tensor: id,
                expected: "int8 or int16",
            });
        }
        Ok(t)
    }
    /// Tensor `id` has the type of `like` (ops whose inputs and output share one type).
    fn same(&self, id: TensorId, like: &Tensor) -> Result<(), FormatError> {
        if self.t(id)?.dtype == like.dtype {
            return Ok(());
        }
        Err(FormatError::WrongDType {
            op: self.op,
            tensor: id,
            expected: like.dtype.name(),
        })
    }
    fn rank(&self, t: &Tensor, what: &'static str, rank: u8) -> Result<(), FormatError> {
        self.eq(what, rank as u64, t.rank as u64)
    }
    fn eq(&self, what: &'static str, expected: u64, found: u64) -> Result<(), FormatError> {
        if expected == found {
            Ok(())
        } else {
            Err(FormatError::ShapeMismatch {
                op: self.op,
                what,
                expected,
                found,
            })
        }
    }
    fn blob(&self, blob: &'static str, b: &[u8], expected: u64) -> Result<(), FormatError> {
        if b.len() as u64 == expected {
            Ok(())
        } else {
            Err(FormatError::BlobLength {
                op: self.op,
                blob,
                expected,
                found: b.len() as u64,
            })
        }
    }
    fn param(&self, param: &'static str, value: i64, lo: i64, hi: i64) -> Result<(), FormatError> {
        if (lo..=hi).contains(&value) {
            Ok(())
        } else {
            Err(FormatError::BadParam {
                op: self.op,
                param,
                value,
            })
        }
    }
    /// A Q31 multiplier (non-negative) and its shift (the gemmlowp range).
    fn mult(&self, m: i32, s: i8) -> Result<(), FormatError> {
        self.param("multiplier", m as i64, 0, i32::MAX as i64)?;
        self.param("shift", s as i64, -31, 30)
    }
    fn requant(&self, r: &Requant<'_>, channels: u64) -> Result<(), FormatError> {
        self.blob("bias", r.bias, 4 * channels)?;
        self.blob("multiplier", r.multiplier, 4 * channels)?;
        self.blob("shift", r.shift, channels)?;
        for c in 0..channels as usize {
            let m = i32::from_le_bytes([
                r.multiplier[4 * c],
                r.multiplier[4 * c + 1],
                r.multiplier[4 * c + 2],
                r.multiplier[4 * c + 3],
            ]);
            self.mult(m, r.shift[c] as i8)?;
        }
        Ok(())
    }
    fn weights(&self, w: &Weights<'_>, len: u64, channels: u64) -> Result<(), FormatError> {
        self.blob("weights", w.weights, len)?;
        self.requant(&w.requant, channels)
    }
    /// The clamp lies within the output type's codes (int32 outputs take none) and
    /// `min <= max`.
    fn clamp(&self, c: Clamp, out: &Tensor) -> Result<(), FormatError> {
        if out.dtype == DType::I32 {
            if c != Clamp::NONE {
                return Err(FormatError::BadParam {
                    op: self.op,
                    param: "activation on an int32 output",
                    value: 1,
                });
            }
            return Ok(());
        }
        let (lo, hi) = out.dtype.range();
        self.param("clamp min", c.min as i64, lo, hi)?;
        self.param("clamp max", c.max as i64, c.min as i64, hi)
    }
    fn window(&self, kernel: u8, stride: u8, pad: u8) -> Result<(), FormatError> {
        self.param("kernel", kernel as i64, 1, 7)?;
        self.param("stride", stride as i64, 1, 4)?;
        self.param("pad", pad as i64, 0, kernel as i64 - 1)
    }
}

/// Output length of a window sweep; `None` when the window never fits.
fn out_len(n: u16, kernel: u8, stride: u8, pad: u8) -> Option<u64> {
    let span = n as u64 + 2 * pad as u64;
    if span < kernel as u64 {
        return None;
    }
    Some((span - kernel as u64) / stride as u64 + 1)
}

/// Checks one op against the tensor table; returns its MACs.
pub fn check_op(index: u16, op: &Op<'_>, tensors: &[Tensor]) -> Result<u64, FormatError> {
    let cx = Ctx { op: index, tensors };
    match *op {
        Op::Conv2d {
            input,
            output,
            kernel,
            stride,
            pad,
            act,
            ref params,
        }
        | Op::DepthwiseConv2d {
            input,
            output,
            kernel,
            stride,
            pad,
            act,
            ref params,
        } => {
            let depthwise = matches!(op, Op::DepthwiseConv2d { .. });
            let (i, o) = (cx.act(input)?, cx.act(output)?);
            cx.clamp(act, o)?;
            cx.rank(i, "input rank", 3)?;
            cx.rank(o, "output rank", 3)?;
            cx.window(kernel, stride, pad)?;
            let bad = |what| FormatError::ShapeMismatch {
                op: index,
                what,
                expected: kernel as u64,
                found: 0,
            };
            let ho =
                out_len(i.shape[0], kernel, stride, pad).ok_or(bad("kernel vs input height"))?;
            let wo =
                out_len(i.shape[1], kernel, stride, pad).ok_or(bad("kernel vs input width"))?;
            cx.eq("output height", ho, o.shape[0] as u64)?;
            cx.eq("output width", wo, o.shape[1] as u64)?;
            let (cin, cout, k2) = (i.shape[2] as u64, o.shape[2] as u64, (kernel as u64).pow(2));
            if depthwise {
                cx.eq("depthwise channels", cin, cout)?;
                cx.weights(params, k2 * cout, cout)?;
                Ok(ho * wo * cout * k2)
            } else {
                cx.weights(params, cout * k2 * cin, cout)?;
                Ok(ho * wo * cout * k2 * cin)
            }
        }
        Op::FullyConnected {
            input,
            output,
            act,
            ref params,
        } => {
            let i = cx.act(input)?;
            let o = cx.t(output)?;
            cx.clamp(act, o)?;
            cx.rank(o, "output rank", 1)?;
            let (n, cout) = (i.elements(), o.shape[0] as u64);
            cx.weights(params, cout * n, cout)?;
            Ok(cout * n)
        }
        Op::Conv1d {
            input,
            output,
            kernel,
            pad,
            act,
            ref params,
        } => {
            let (i, o) = (cx.act(input)?, cx.act(output)?);
            cx.clamp(act, o)?;
            cx.rank(i, "input rank", 2)?;
            cx.rank(o, "output rank", 2)?;
            cx.window(kernel, 1, pad)?;
            let to = out_len(i.shape[0], kernel, 1, pad).ok_or(FormatError::ShapeMismatch {
                op: index,
                what: "kernel vs input length",
                expected: kernel as u64,
                found: i.shape[0] as u64,
            })?;
            cx.eq("output length", to, o.shape[0] as u64)?;
            let (cin, cout) = (i.shape[1] as u64, o.shape[1] as u64);
            cx.weights(params, cout * kernel as u64 * cin, cout)?;
            Ok(to * cout * kernel as u64 * cin)
        }
        Op::Add {
            a,
            b,
            output,
            left_shift,
            a_multiplier,
            a_shift,
            b_multiplier,
            b_shift,
            out_multiplier,
            out_shift,
            act,
        } => {
            let (ta, tb, to) = (cx.act(a)?, cx.act(b)?, cx.act(output)?);
            cx.same(b, ta)?;
            cx.same(output, ta)?;
            cx.clamp(act, to)?;
            for t in [tb, to] {
                cx.eq("rank", ta.rank as u64, t.rank as u64)?;
                for d in 0..ta.rank as usize {
                    cx.eq("dimension", ta.shape[d] as u64, t.shape[d] as u64)?;
                }
            }
            // TFLite's shifts: 20 for int8, 15 for int16 (|q| <= 2^15, so 2^30 at most).
            let max_shift = if ta.dtype == DType::I16 { 15 } else { 20 };
            cx.param("left_shift", left_shift as i64, 0, max_shift)?;
            cx.mult(a_multiplier, a_shift)?;
            cx.mult(b_multiplier, b_shift)?;
            cx.mult(out_multiplier, out_shift)?;
            Ok(0)
        }
        Op::Concat {
            inputs,
            count,
            output,
            multipliers,
            shifts,
        } => {
            cx.param("count", count as i64, 1, MAX_CONCAT as i64)?;
            let o = cx.act(output)?;
            let mut channels = 0u64;
            for k in 0..count as usize {
                let t = cx.act(inputs[k])?;
                cx.eq("rank", o.rank as u64, t.rank as u64)?;
                for d in 0..(o.rank as usize).saturating_sub(1) {
                    cx.eq("leading dimension", o.shape[d] as u64, t.shape[d] as u64)?;
                }
                channels += t.channels() as u64;
                cx.mult(multipliers[k], shifts[k])?;
            }
            cx.eq("concatenated channels", o.channels() as u64, channels)?;
            Ok(0)
        }
        Op::AvgPool {
            input,
            output,
            multiplier,
            shift,
        } => {
            let (i, o) = (cx.act(input)?, cx.act(output)?);
            if i.rank < 2 {
                return Err(FormatError::ShapeMismatch {
                    op: index,
                    what: "input rank (at least)",
                    expected: 2,
                    found: i.rank as u64,
                });
            }
            cx.rank(o, "output rank", 1)?;
            cx.eq("channels", i.channels() as u64, o.shape[0] as u64)?;
            cx.mult(multiplier, shift)?;
            Ok(i.elements())
        }
        Op::Lut {
            input,
            output,
            table,
        } => {
            let (i, o) = (cx.act(input)?, cx.act(output)?);
            cx.same(output, i)?;
            cx.eq("elements", i.elements(), o.elements())?;
            let len = if i.dtype == DType::I16 {
                crate::LUT16_BYTES as u64
            } else {
                256
            };
            cx.blob("table", table, len)?;
            Ok(0)
        }
    }
}
