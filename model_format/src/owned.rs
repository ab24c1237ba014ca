//! Ops with owned blobs, for whoever builds a file (the exporter, the test-graph generator):
//! [`OwnedOp`] holds the bytes an [`Op`] borrows, [`OwnedWeights`] a weighted op's four
//! blobs, and [`lut8_table`] / [`lut16_table`] lay out lookup tables as the wire spec says.
//! The bytes themselves (quantized weights, requantization parameters, table samples) are
//! the builder's business; this module only owns and lays them out.

use alloc::vec::Vec;

use crate::{Clamp, Op, Requant, TensorId, Weights, LUT16_BYTES};

/// A weighted op's blobs: int8 weights, then per output channel an i32 bias, an i32
/// multiplier (both LE) and an i8 shift.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct OwnedWeights {
    pub weights: Vec<u8>,
    pub bias: Vec<u8>,
    pub multiplier: Vec<u8>,
    pub shift: Vec<u8>,
}

impl OwnedWeights {
    /// The blobs as an op borrows them.
    pub fn borrow(&self) -> Weights<'_> {
        Weights {
            weights: &self.weights,
            requant: Requant {
                bias: &self.bias,
                multiplier: &self.multiplier,
                shift: &self.shift,
            },
        }
    }

    /// Output channels (one bias each).
    pub fn channels(&self) -> usize {
        self.bias.len() / 4
    }

    /// Channel `c`'s bias.
    pub fn bias_of(&self, c: usize) -> i32 {
        crate::le_i32(&self.bias, c)
    }
}

/// An op whose blobs are owned until the file is encoded; [`OwnedOp::as_op`] borrows it.
#[derive(Clone, Debug, PartialEq)]
pub enum OwnedOp {
    /// A dense (`depthwise == false`) or depthwise 2-D convolution.
    Conv2d {
        depthwise: bool,
        input: TensorId,
        output: TensorId,
        kernel: u8,
        stride: u8,
        pad: u8,
        act: Clamp,
        params: OwnedWeights,
    },
    Conv1d {
        input: TensorId,
        output: TensorId,
        kernel: u8,
        pad: u8,
        act: Clamp,
        params: OwnedWeights,
    },
    FullyConnected {
        input: TensorId,
        output: TensorId,
        act: Clamp,
        params: OwnedWeights,
    },
    Lut {
        input: TensorId,
        output: TensorId,
        table: Vec<u8>,
    },
    /// An op without blobs (Add, AvgPool, Concat), as it is.
    Plain(Op<'static>),
}

impl OwnedOp {
    /// The op, borrowing the blobs.
    pub fn as_op(&self) -> Op<'_> {
        match self {
            OwnedOp::Conv2d {
                depthwise,
                input,
                output,
                kernel,
                stride,
                pad,
                act,
                params,
            } => {
                let (input, output, kernel, stride, pad, act) =
                    (*input, *output, *kernel, *stride, *pad, *act);
                let params = params.borrow();
                if *depthwise {
                    Op::DepthwiseConv2d {
                        input,
                        output,
                        kernel,
                        stride,
                        pad,
                        act,
                        params,
                    }
                } else {
                    Op::Conv2d {
                        input,
                        output,
                        kernel,
                        stride,
                        pad,
                        act,
                        params,
                    }
                }
            }
            OwnedOp::Conv1d {
                input,
                output,
                kernel,
                pad,
                act,
                params,
            } => Op::Conv1d {
                input: *input,
                output: *output,
                kernel: *kernel,
                pad: *pad,
                act: *act,
                params: params.borrow(),
            },
            OwnedOp::FullyConnected {
                input,
                output,
                act,
                params,
            } => Op::FullyConnected {
                input: *input,
                output: *output,
                act: *act,
                params: params.borrow(),
            },
            OwnedOp::Lut {
                input,
                output,
                table,
            } => Op::Lut {
                input: *input,
                output: *output,
                table,
            },
            OwnedOp::Plain(op) => *op,
        }
    }

    /// A weighted op's input, output, blobs and whether its weights are channel-minor
    /// (depthwise `[k][k][C]`); `None` for the others.
    pub fn weighted(&self) -> Option<(TensorId, TensorId, &OwnedWeights, bool)> {
        match self {
            OwnedOp::Conv2d {
                depthwise,
                input,
                output,
                params,
                ..
            } => Some((*input, *output, params, *depthwise)),
            OwnedOp::Conv1d {
                input,
                output,
                params,
                ..
            }
            | OwnedOp::FullyConnected {
                input,
                output,
                params,
                ..
            } => Some((*input, *output, params, false)),
            _ => None,
        }
    }
}

/// The int8 table of an elementwise function of codes: entry `i` is `f(i - 128)`, so the
/// runtime indexes it by `q + 128`.
pub fn lut8_table(f: impl Fn(i32) -> i8) -> Vec<u8> {
    (-128..128).map(|q| f(q) as u8).collect()
}

/// The int16 table of an elementwise function of codes: 513 samples `f(-32768 + 128 k)`,
/// little-endian; the runtime interpolates between neighbours.
pub fn lut16_table(f: impl Fn(i32) -> i16) -> Vec<u8> {
    let t: Vec<u8> = (0..513)
        .flat_map(|k| f(k * 128 - 32768).to_le_bytes())
        .collect();
    debug_assert_eq!(t.len(), LUT16_BYTES);
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lut8_entry_i_is_code_i_minus_128() {
        let t = lut8_table(|q| (q / 2) as i8);
        assert_eq!(t.len(), 256);
        assert_eq!(t[0] as i8, -64);
        assert_eq!(t[128] as i8, 0);
        assert_eq!(t[255] as i8, 63);
    }

    #[test]
    fn lut16_samples_every_128th_code_from_the_bottom() {
        let t = lut16_table(|q| (q / 256) as i16);
        assert_eq!(t.len(), LUT16_BYTES);
        assert_eq!(crate::le_i16(&t, 0), -128);
        assert_eq!(crate::le_i16(&t, 256), 0);
        assert_eq!(crate::le_i16(&t, 512), 128);
    }

    #[test]
    fn weighted_ops_lend_their_blobs() {
        let params = OwnedWeights {
            weights: alloc::vec![1, 2],
            bias: 7i32.to_le_bytes().to_vec(),
            multiplier: (1i32 << 30).to_le_bytes().to_vec(),
            shift: alloc::vec![0],
        };
        let op = OwnedOp::Conv2d {
            depthwise: true,
            input: 0,
            output: 1,
            kernel: 3,
            stride: 1,
            pad: 1,
            act: Clamp::NONE,
            params,
        };
        let (i, o, w, channel_minor) = op.weighted().unwrap();
        assert_eq!(
            (i, o, w.channels(), w.bias_of(0), channel_minor),
            (0, 1, 1, 7, true)
        );
        match op.as_op() {
            Op::DepthwiseConv2d { params, .. } => assert_eq!(params.weights, &[1, 2]),
            other => panic!("{other:?}"),
        }
        assert!(OwnedOp::Plain(Op::AvgPool {
            input: 0,
            output: 1,
            multiplier: 1,
            shift: 0
        })
        .weighted()
        .is_none());
    }
}
