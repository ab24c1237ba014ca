//! Running one op of a validated file on the arena.
//!
//! An op reads up to eight tensors and writes one; all live in the same arena. The output's
//! bytes are split off with `split_at_mut`, and each input is found on the left or right of
//! it: `model_format` validated that an op's inputs and output are live together, hence
//! share no bytes, so every input lies wholly on one side. Nothing here can panic for a
//! validated file: ranges come from `get` and an op whose tensors did not resolve is skipped
//! (unreachable after validation, and still no panic if it were reached).

use crate::kernels::{fast, reference, AddParams, ChannelQuant, ConvShape, OutQuant, Rescale};
use model_format::{Clamp, DType, Op, Tensor, Weights};

/// Which kernel implementation runs the weighted ops.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kernels {
    /// The plain scalar kernels that define the bits.
    Reference,
    /// The optimised kernels (the default; same bits).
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

/// The arena around one op's output: the bytes before it, the output, the bytes after it.
struct Split<'s> {
    left: &'s [u8],
    out: &'s mut [u8],
    right: &'s [u8],
    out_start: usize,
    out_end: usize,
}

impl<'s> Split<'s> {
    fn new(arena: &'s mut [u8], out: &Tensor) -> Option<Split<'s>> {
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
    fn input(&self, t: &Tensor) -> Option<&'s [u8]> {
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

fn channel_quant<'a>(p: &Weights<'a>) -> ChannelQuant<'a> {
    ChannelQuant {
        bias: p.requant.bias,
        multiplier: p.requant.multiplier,
        shift: p.requant.shift,
    }
}

fn out_quant(i: &Tensor, o: &Tensor, act: Clamp) -> OutQuant {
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

/// Runs `op`. Returns false when its tensors did not resolve (never for a validated file).
pub(crate) fn run(op: &Op<'_>, tensors: &[Tensor], arena: &mut [u8], k: Kernels) -> bool {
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
    let (x, i) = (as_i8(ins[0]), &in_t[0]);
    let o = out_t;
    let out = sp.out;
    let fast = k == Kernels::Fast;
    match *op {
        Op::Conv2d {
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
            let f = if fast { fast::conv } else { reference::conv };
            f(&s, x, w, &q, &oq, as_i8_mut(out));
        }
        Op::DepthwiseConv2d {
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
            let f = if fast {
                fast::depthwise
            } else {
                reference::depthwise
            };
            f(&s, x, w, &q, &oq, as_i8_mut(out));
        }
        Op::FullyConnected {
            act, ref params, ..
        } => {
            let (n, cout) = (i.elements() as usize, o.shape[0] as usize);
            let (w, q) = (as_i8(params.weights), channel_quant(params));
            if o.dtype == DType::I32 {
                let f = if fast {
                    fast::fc_i32
                } else {
                    reference::fc_i32
                };
                f(n, cout, x, w, &q, i.zero_point, out);
            } else {
                let f = if fast { fast::fc_i8 } else { reference::fc_i8 };
                f(n, cout, x, w, &q, &out_quant(i, o, act), as_i8_mut(out));
            }
        }
        Op::Conv1d {
            kernel,
            pad,
            act,
            ref params,
            ..
        } => {
            // [T, C] is [H = T, W = 1, C] with a k x 1 window.
            let s = ConvShape {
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
            };
            let (w, q, oq) = (
                as_i8(params.weights),
                channel_quant(params),
                out_quant(i, o, act),
            );
            let f = if fast { fast::conv } else { reference::conv };
            f(&s, x, w, &q, &oq, as_i8_mut(out));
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
            let f = if fast { fast::add } else { reference::add };
            f(&p, x, as_i8(ins[1]), as_i8_mut(out));
        }
        Op::Concat {
            multipliers,
            shifts,
            ..
        } => {
            let cout = o.channels() as usize;
            let rows = (o.elements() as usize).checked_div(cout).unwrap_or(0);
            let out = as_i8_mut(out);
            let mut col = 0;
            for j in 0..io.n_inputs {
                let cin = in_t[j].channels() as usize;
                let r = Rescale {
                    in_zp: in_t[j].zero_point,
                    out_zp: o.zero_point,
                    multiplier: multipliers[j],
                    shift: shifts[j] as i32,
                };
                reference::concat_part(&r, rows, cin, cout, col, as_i8(ins[j]), out);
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
            reference::avg_pool(&r, rows, c, x, as_i8_mut(out));
        }
        Op::Lut { table, .. } => {
            let Ok(table) = <&[u8; 256]>::try_from(table) else {
                return false;
            };
            reference::lut(table, x, as_i8_mut(out));
        }
    }
    true
}
