//! Running one op of a validated file on the arena.
//!
//! An op reads up to eight tensors and writes one; all live in the same arena. The output's
//! bytes are split off with `split_at_mut`, and each input is found on the left or right of
//! it: `model_format` validated that an op's inputs and output are live together, hence
//! share no bytes, so every input lies wholly on one side. Nothing here can panic for a
//! validated file: ranges come from `get` and an op whose tensors did not resolve is skipped
//! (unreachable after validation, and still no panic if it were reached).

use crate::kernels::fast::Fast;
use crate::kernels::{reference, AddParams, ChannelQuant, ConvShape, OutQuant, Rescale};
use model_format::{Clamp, DType, Op, Tensor, Weights};

/// Which kernel implementation runs the weighted ops.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kernels {
    /// The plain scalar kernels that define the bits.
    Reference,
    /// The optimised kernels (the default; same bits), on the policy's
    /// [`crate::KernelPath`].
    Fast,
}

/// Byte range of a tensor in the arena.
#[inline]
pub(crate) fn range(t: &Tensor) -> (usize, usize) {
    let start = t.offset as usize;
    (start, start + t.bytes() as usize)
}

/// Reinterprets bytes as i8.
#[inline(always)]
pub(crate) fn as_i8(b: &[u8]) -> &[i8] {
    // SAFETY: i8 and u8 have the same size, alignment and validity (every bit pattern is a
    // valid value of both); the lifetime and length carry over unchanged.
    unsafe { core::slice::from_raw_parts(b.as_ptr() as *const i8, b.len()) }
}

/// Reinterprets bytes as i8, mutably.
#[inline(always)]
pub(crate) fn as_i8_mut(b: &mut [u8]) -> &mut [i8] {
    // SAFETY: as in `as_i8`; the exclusive borrow of `b` is moved into the result.
    unsafe { core::slice::from_raw_parts_mut(b.as_mut_ptr() as *mut i8, b.len()) }
}

/// Reinterprets bytes as native-endian (little-endian: see `lib.rs`) i16, if they are
/// 2-byte aligned and of even length (int16 tensors lie at even offsets of an arena that
/// `Policy::new` aligned, so always for a validated file).
#[inline(always)]
pub(crate) fn as_i16(b: &[u8]) -> Option<&[i16]> {
    if !(b.as_ptr() as usize).is_multiple_of(2) || !b.len().is_multiple_of(2) {
        return None;
    }
    // SAFETY: aligned for i16 and a whole number of them (checked above); every bit pattern
    // is a valid i16; the lifetime carries over.
    Some(unsafe { core::slice::from_raw_parts(b.as_ptr() as *const i16, b.len() / 2) })
}

/// [`as_i16`], mutably.
#[inline(always)]
pub(crate) fn as_i16_mut(b: &mut [u8]) -> Option<&mut [i16]> {
    if !(b.as_ptr() as usize).is_multiple_of(2) || !b.len().is_multiple_of(2) {
        return None;
    }
    // SAFETY: as in `as_i16`; the exclusive borrow of `b` is moved into the result.
    Some(unsafe { core::slice::from_raw_parts_mut(b.as_mut_ptr() as *mut i16, b.len() / 2) })
}

/// An activation tensor's elements, by type.
pub(crate) enum In<'s> {
    I8(&'s [i8]),
    I16(&'s [i16]),
}

/// An activation output's elements, by type.
pub(crate) enum Out<'s> {
    I8(&'s mut [i8]),
    I16(&'s mut [i16]),
}

pub(crate) fn view(b: &[u8], d: DType) -> Option<In<'_>> {
    match d {
        DType::I8 => Some(In::I8(as_i8(b))),
        DType::I16 => as_i16(b).map(In::I16),
        DType::I32 => None,
    }
}

pub(crate) fn view_mut(b: &mut [u8], d: DType) -> Option<Out<'_>> {
    match d {
        DType::I8 => Some(Out::I8(as_i8_mut(b))),
        DType::I16 => as_i16_mut(b).map(Out::I16),
        DType::I32 => None,
    }
}

/// Runs `$body` with `$a` bound to the input's typed slice, for each input type.
macro_rules! each_input {
    ($x:expr, |$a:ident| $body:expr) => {
        match $x {
            In::I8($a) => $body,
            In::I16($a) => $body,
        }
    };
}

/// Runs `$body` with `$a` bound to the input's typed slice and `$b` to the output's, for
/// each of the four type pairs (each arm monomorphises the generic kernels it names).
macro_rules! each_pair {
    ($x:expr, $out:expr, |$a:ident, $b:ident| $body:expr) => {
        match ($x, $out) {
            (In::I8($a), Out::I8($b)) => $body,
            (In::I8($a), Out::I16($b)) => $body,
            (In::I16($a), Out::I8($b)) => $body,
            (In::I16($a), Out::I16($b)) => $body,
        }
    };
}
pub(crate) use each_pair;

/// The arena around one op's output: the bytes before it, the output, the bytes after it.
pub(crate) struct Split<'s> {
    left: &'s [u8],
    pub(crate) out: &'s mut [u8],
    right: &'s [u8],
    out_start: usize,
    out_end: usize,
}

impl<'s> Split<'s> {
    pub(crate) fn new(arena: &'s mut [u8], out: &Tensor) -> Option<Split<'s>> {
        let (s, e) = range(out);
        if s > e || e > arena.len() {
            return None;
        }
        let (left, rest) = arena.split_at_mut(s);
        let (out, right) = rest.split_at_mut(e - s);
        Some(Split {
            left,
            out,
            right,
            out_start: s,
            out_end: e,
        })
    }

    /// An input tensor's bytes, if they lie wholly before or after the output.
    pub(crate) fn input(&self, t: &Tensor) -> Option<&'s [u8]> {
        let (s, e) = range(t);
        if e <= self.out_start {
            self.left.get(s..e)
        } else if s >= self.out_end {
            self.right.get(s - self.out_end..e - self.out_end)
        } else {
            None
        }
    }
}

pub(crate) fn channel_quant<'a>(p: &Weights<'a>) -> ChannelQuant<'a> {
    ChannelQuant {
        bias: p.requant.bias,
        multiplier: p.requant.multiplier,
        shift: p.requant.shift,
    }
}

pub(crate) fn out_quant(i: &Tensor, o: &Tensor, act: Clamp) -> OutQuant {
    OutQuant {
        in_zp: i.zero_point,
        out_zp: o.zero_point,
        min: act.min as i32,
        max: act.max as i32,
    }
}

/// Geometry of a square-window 2-D op over `[H, W, C]` tensors.
fn conv2d_shape(i: &Tensor, o: &Tensor, kernel: u8, stride: u8, pad: u8) -> ConvShape {
    ConvShape {
        h: i.shape[0] as usize,
        w: i.shape[1] as usize,
        cin: i.shape[2] as usize,
        ho: o.shape[0] as usize,
        wo: o.shape[1] as usize,
        cout: o.shape[2] as usize,
        kh: kernel as usize,
        kw: kernel as usize,
        stride: stride as usize,
        pad_h: pad as usize,
        pad_w: pad as usize,
    }
}

/// The geometry and weights of a convolution (Conv2d, depthwise or dense; Conv1d) and
/// whether it is depthwise: the ops whose weights `crate::prepared` may repack; `None` for
/// any other op or an unresolved tensor id.
pub(crate) fn conv_weights<'a>(
    op: &Op<'a>,
    tensors: &[Tensor],
) -> Option<(ConvShape, &'a [i8], bool)> {
    let io = model_format::op_io(op);
    let i = tensors.get(*io.inputs().first()? as usize)?;
    let o = tensors.get(io.output as usize)?;
    match *op {
        Op::Conv2d {
            kernel,
            stride,
            pad,
            ref params,
            ..
        } => Some((
            conv2d_shape(i, o, kernel, stride, pad),
            as_i8(params.weights),
            false,
        )),
        Op::DepthwiseConv2d {
            kernel,
            stride,
            pad,
            ref params,
            ..
        } => Some((
            conv2d_shape(i, o, kernel, stride, pad),
            as_i8(params.weights),
            true,
        )),
        Op::Conv1d {
            kernel,
            pad,
            ref params,
            ..
        } => Some((
            conv1d_shape(i, o, kernel, pad),
            as_i8(params.weights),
            false,
        )),
        _ => None,
    }
}

/// The inputs, outputs and weights of a fully connected layer with an activation output
/// (the layers `crate::prepared` may repack; `None` for any other op, an int32 output or an
/// unresolved tensor id).
pub(crate) fn fc_weights<'a>(op: &Op<'a>, tensors: &[Tensor]) -> Option<(usize, usize, &'a [i8])> {
    let io = model_format::op_io(op);
    let i = tensors.get(*io.inputs().first()? as usize)?;
    let o = tensors.get(io.output as usize)?;
    match *op {
        Op::FullyConnected { ref params, .. } if o.dtype.is_activation() => Some((
            i.elements() as usize,
            o.shape[0] as usize,
            as_i8(params.weights),
        )),
        _ => None,
    }
}

/// Geometry of a Conv1d over `[T, C]`: `[H = T, W = 1, C]` with a k x 1 window.
pub(crate) fn conv1d_shape(i: &Tensor, o: &Tensor, kernel: u8, pad: u8) -> ConvShape {
    ConvShape {
        h: i.shape[0] as usize,
        w: 1,
        cin: i.shape[1] as usize,
        ho: o.shape[0] as usize,
        wo: 1,
        cout: o.shape[1] as usize,
        kh: kernel as usize,
        kw: 1,
        stride: 1,
        pad_h: pad as usize,
        pad_w: 0,
    }
}

/// Runs `op` with kernels `k` (the fast ones on `f`'s path; a dense convolution's or a
/// fully connected layer's weights as `crate::prepared` repacked them in `wt`, empty where
/// it did not). Returns false when
/// its tensors did not resolve (never for a validated file).
pub(crate) fn run(
    op: &Op<'_>,
    tensors: &[Tensor],
    arena: &mut [u8],
    k: Kernels,
    f: Fast,
    wt: &[i16],
) -> bool {
    let io = model_format::op_io(op);
    let Some(out_t) = tensors.get(io.output as usize) else {
        return false;
    };
    let Some(sp) = Split::new(arena, out_t) else {
        return false;
    };
    let mut ins: [&[u8]; model_format::MAX_CONCAT] = [&[]; model_format::MAX_CONCAT];
    let mut in_t = [*out_t; model_format::MAX_CONCAT];
    for (j, id) in io.inputs().iter().enumerate() {
        let Some(t) = tensors.get(*id as usize) else {
            return false;
        };
        let Some(b) = sp.input(t) else {
            return false;
        };
        ins[j] = b;
        in_t[j] = *t;
    }
    let i = &in_t[0];
    let o = out_t;
    let out = sp.out;
    let fast = (k == Kernels::Fast).then_some(f);
    let Some(x) = view(ins[0], i.dtype) else {
        return false;
    };
    // Ops whose output is an activation (all but a fully connected int32 one).
    let act_out = o.dtype.is_activation();
    match *op {
        Op::Conv2d {
            kernel,
            stride,
            pad,
            act,
            ref params,
            ..
        }
        | Op::DepthwiseConv2d {
            kernel,
            stride,
            pad,
            act,
            ref params,
            ..
        } => {
            let s = conv2d_shape(i, o, kernel, stride, pad);
            let (w, q, oq) = (
                as_i8(params.weights),
                channel_quant(params),
                out_quant(i, o, act),
            );
            let Some(y) = view_mut(out, o.dtype) else {
                return false;
            };
            let dw = matches!(op, Op::DepthwiseConv2d { .. });
            each_pair!(x, y, |a, b| match (dw, fast) {
                (false, Some(f)) => f.conv_prepared(&s, a, w, wt, &q, &oq, b),
                (false, None) => reference::conv(&s, a, w, &q, &oq, b),
                (true, Some(f)) => f.depthwise_prepared(&s, a, w, wt, &q, &oq, b),
                (true, None) => reference::depthwise(&s, a, w, &q, &oq, b),
            });
        }
        Op::FullyConnected {
            act, ref params, ..
        } => {
            let (n, cout) = (i.elements() as usize, o.shape[0] as usize);
            let (w, q) = (as_i8(params.weights), channel_quant(params));
            if !act_out {
                let zp = i.zero_point;
                each_input!(x, |a| match fast {
                    Some(f) => f.fc_i32(n, cout, a, w, &q, zp, out),
                    None => reference::fc_i32(n, cout, a, w, &q, zp, out),
                });
                return true;
            }
            let oq = out_quant(i, o, act);
            let Some(y) = view_mut(out, o.dtype) else {
                return false;
            };
            each_pair!(x, y, |a, b| match fast {
                Some(f) => f.fc_prepared(n, cout, a, w, wt, &q, &oq, b),
                None => reference::fc(n, cout, a, w, &q, &oq, b),
            });
        }
        Op::Conv1d {
            kernel,
            pad,
            act,
            ref params,
            ..
        } => {
            let s = conv1d_shape(i, o, kernel, pad);
            let (w, q, oq) = (
                as_i8(params.weights),
                channel_quant(params),
                out_quant(i, o, act),
            );
            let Some(y) = view_mut(out, o.dtype) else {
                return false;
            };
            each_pair!(x, y, |a, b| match fast {
                Some(f) => f.conv_prepared(&s, a, w, wt, &q, &oq, b),
                None => reference::conv(&s, a, w, &q, &oq, b),
            });
        }
        Op::Add {
            left_shift,
            a_multiplier,
            a_shift,
            b_multiplier,
            b_shift,
            out_multiplier,
            out_shift,
            act,
            ..
        } => {
            let p = AddParams {
                a_zp: i.zero_point,
                b_zp: in_t[1].zero_point,
                out_zp: o.zero_point,
                left_shift: left_shift as u32,
                a_multiplier,
                a_shift: a_shift as i32,
                b_multiplier,
                b_shift: b_shift as i32,
                out_multiplier,
                out_shift: out_shift as i32,
                min: act.min as i32,
                max: act.max as i32,
            };
            // Validated: a, b and the output share one type.
            match (x, view(ins[1], in_t[1].dtype), view_mut(out, o.dtype), fast) {
                (In::I8(a), Some(In::I8(b)), Some(Out::I8(y)), Some(f)) => f.add(&p, a, b, y),
                (In::I8(a), Some(In::I8(b)), Some(Out::I8(y)), None) => reference::add(&p, a, b, y),
                (In::I16(a), Some(In::I16(b)), Some(Out::I16(y)), Some(f)) => f.add(&p, a, b, y),
                (In::I16(a), Some(In::I16(b)), Some(Out::I16(y)), None) => {
                    reference::add(&p, a, b, y)
                }
                _ => return false,
            }
        }
        Op::Concat {
            multipliers,
            shifts,
            ..
        } => {
            let cout = o.channels() as usize;
            let rows = (o.elements() as usize).checked_div(cout).unwrap_or(0);
            let Some(mut y) = view_mut(out, o.dtype) else {
                return false;
            };
            let mut col = 0;
            for j in 0..io.n_inputs {
                let cin = in_t[j].channels() as usize;
                let r = Rescale {
                    in_zp: in_t[j].zero_point,
                    out_zp: o.zero_point,
                    multiplier: multipliers[j],
                    shift: shifts[j] as i32,
                };
                let Some(xj) = view(ins[j], in_t[j].dtype) else {
                    return false;
                };
                let y = match &mut y {
                    Out::I8(b) => Out::I8(b),
                    Out::I16(b) => Out::I16(b),
                };
                each_pair!(xj, y, |a, b| reference::concat_part(
                    &r, rows, cin, cout, col, a, b
                ));
                col += cin;
            }
        }
        Op::AvgPool {
            multiplier, shift, ..
        } => {
            let c = i.channels() as usize;
            let rows = (i.elements() as usize).checked_div(c).unwrap_or(0);
            let r = Rescale {
                in_zp: i.zero_point,
                out_zp: o.zero_point,
                multiplier,
                shift: shift as i32,
            };
            let Some(y) = view_mut(out, o.dtype) else {
                return false;
            };
            each_pair!(x, y, |a, b| reference::avg_pool(&r, rows, c, a, b));
        }
        Op::Lut { table, .. } => match (x, view_mut(out, o.dtype)) {
            (In::I8(a), Some(Out::I8(b))) => {
                let Ok(table) = <&[u8; 256]>::try_from(table) else {
                    return false;
                };
                crate::kernels::fast::lut(fast, table, a, b);
            }
            (In::I16(a), Some(Out::I16(b))) => {
                if table.len() != model_format::LUT16_BYTES {
                    return false;
                }
                crate::kernels::fast::lut16(fast, table, a, b);
            }
            _ => return false,
        },
    }
    true
}
