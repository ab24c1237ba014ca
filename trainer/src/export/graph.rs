//! Lowers a calibrated [`FloatNet`] to the int8 op graph of a policy file.
//!
//! Tensor quantization comes from calibrated ranges (see `calibrate`); weights are quantized
//! per output channel. The five per-scalar MLPs become two block-diagonal fully connected
//! layers (exactly the same function; the zero blocks quantize to zero).

use std::collections::BTreeMap;

use model_format::{Clamp, DType, Op, Requant, Tensor, TensorId, Weights, MAX_CONCAT};

use super::float_net::{Conv, Dense, FloatNet};
use super::quant::{lut, quantize_multiplier, quantize_weights, requant_blobs, QParams};

/// Calibrated ranges by probe name (min, max).
pub type Ranges = BTreeMap<String, (f32, f32)>;

/// Fixed quantization of the scalars (SPEC §2 puts them in [-1, 1]).
pub const SCALAR_Q: QParams = QParams {
    scale: 1.0 / 127.0,
    zero_point: 0,
};

/// An op whose blobs are owned, before it is borrowed into a [`model_format::Op`].
pub enum OwnedOp {
    Conv {
        depthwise: bool,
        one_d: bool,
        input: TensorId,
        output: TensorId,
        kernel: u8,
        stride: u8,
        pad: u8,
        act: Clamp,
        blobs: [Vec<u8>; 4],
    },
    Fc {
        input: TensorId,
        output: TensorId,
        act: Clamp,
        blobs: [Vec<u8>; 4],
    },
    Other(Op<'static>),
    Lut {
        input: TensorId,
        output: TensorId,
        table: Vec<u8>,
    },
}

impl OwnedOp {
    pub fn as_op(&self) -> Op<'_> {
        fn w(b: &[Vec<u8>; 4]) -> Weights<'_> {
            Weights {
                weights: &b[0],
                requant: Requant {
                    bias: &b[1],
                    multiplier: &b[2],
                    shift: &b[3],
                },
            }
        }
        match self {
            OwnedOp::Conv {
                depthwise,
                one_d,
                input,
                output,
                kernel,
                stride,
                pad,
                act,
                blobs,
            } => {
                let (input, output, kernel, stride, pad, act) =
                    (*input, *output, *kernel, *stride, *pad, *act);
                if *one_d {
                    Op::Conv1d {
                        input,
                        output,
                        kernel,
                        pad,
                        act,
                        params: w(blobs),
                    }
                } else if *depthwise {
                    Op::DepthwiseConv2d {
                        input,
                        output,
                        kernel,
                        stride,
                        pad,
                        act,
                        params: w(blobs),
                    }
                } else {
                    Op::Conv2d {
                        input,
                        output,
                        kernel,
                        stride,
                        pad,
                        act,
                        params: w(blobs),
                    }
                }
            }
            OwnedOp::Fc {
                input,
                output,
                act,
                blobs,
            } => Op::FullyConnected {
                input: *input,
                output: *output,
                act: *act,
                params: w(blobs),
            },
            OwnedOp::Other(op) => *op,
            OwnedOp::Lut {
                input,
                output,
                table,
            } => Op::Lut {
                input: *input,
                output: *output,
                table,
            },
        }
    }
}

/// The graph under construction.
pub struct Graph {
    pub tensors: Vec<Tensor>,
    pub q: Vec<QParams>,
    pub ops: Vec<OwnedOp>,
    ranges: Ranges,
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

fn relu_clamp(q: QParams) -> Clamp {
    Clamp {
        min: q.zero_point.clamp(-128, 127) as i8,
        max: 127,
    }
}

impl Graph {
    fn range(&self, name: &str) -> QParams {
        let (lo, hi) = self.ranges.get(name).copied().unwrap_or((0.0, 1.0));
        QParams::from_range(lo, hi)
    }

    fn tensor(&mut self, dims: &[usize], dtype: DType, q: QParams) -> TensorId {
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
        (self.tensors.len() - 1) as TensorId
    }

    fn dims(&self, t: TensorId) -> Vec<usize> {
        self.tensors[t as usize]
            .dims()
            .iter()
            .map(|d| *d as usize)
            .collect()
    }

    /// A convolution writing a new tensor named `name` (its calibrated range).
    fn conv(&mut self, c: &Conv, input: TensorId, name: &str, relu: bool, one_d: bool) -> TensorId {
        let d = self.dims(input);
        let out_dims = if one_d {
            vec![d[0] + 2 * c.pad + 1 - c.k, c.cout]
        } else {
            let o = |n: usize| (n + 2 * c.pad - c.k) / c.stride + 1;
            vec![o(d[0]), o(d[1]), c.cout]
        };
        let qo = self.range(name);
        let out = self.tensor(&out_dims, DType::I8, qo);
        let (w, sw) = quantize_weights(&c.w, c.cout, c.depthwise);
        let (b, m, s) = requant_blobs(&c.b, self.q[input as usize].scale, &sw, qo.scale);
        self.ops.push(OwnedOp::Conv {
            depthwise: c.depthwise,
            one_d,
            input,
            output: out,
            kernel: c.k as u8,
            stride: c.stride as u8,
            pad: c.pad as u8,
            act: if relu { relu_clamp(qo) } else { Clamp::NONE },
            blobs: [w, b, m, s],
        });
        out
    }

    /// A fully connected layer; `name == None` makes an int32 output (logits, value).
    fn fc(&mut self, d: &Dense, input: TensorId, name: Option<&str>, relu: bool) -> TensorId {
        let (w, sw) = quantize_weights(&d.w, d.out, false);
        let s_in = self.q[input as usize].scale;
        let (out, qo, act) = match name {
            Some(n) => {
                let qo = self.range(n);
                let t = self.tensor(&[d.out], DType::I8, qo);
                (t, qo, if relu { relu_clamp(qo) } else { Clamp::NONE })
            }
            None => {
                // One unit = the coarsest channel's accumulator step: every multiplier <= 1.
                let max_w = sw.iter().copied().fold(0f32, f32::max);
                let qo = QParams {
                    scale: s_in * max_w,
                    zero_point: 0,
                };
                (self.tensor(&[d.out], DType::I32, qo), qo, Clamp::NONE)
            }
        };
        let (b, m, s) = requant_blobs(&d.b, s_in, &sw, qo.scale);
        self.ops.push(OwnedOp::Fc {
            input,
            output: out,
            act,
            blobs: [w, b, m, s],
        });
        out
    }

    fn hswish(&mut self, input: TensorId, name: &str) -> TensorId {
        let qi = self.q[input as usize];
        let qo = self.range(name);
        let dims = self.dims(input);
        let out = self.tensor(&dims, DType::I8, qo);
        let table = lut(qi, qo, |x| {
            super::float_net::act(super::float_net::Act::HSwish, x)
        });
        self.ops.push(OwnedOp::Lut {
            input,
            output: out,
            table,
        });
        out
    }

    fn add(&mut self, a: TensorId, b: TensorId, name: &str) -> TensorId {
        let (qa, qb, qo) = (self.q[a as usize], self.q[b as usize], self.range(name));
        let dims = self.dims(a);
        let out = self.tensor(&dims, DType::I8, qo);
        // TFLite's int8 ADD parameters.
        let left_shift = 20u8;
        let twice_max = 2.0 * (qa.scale.max(qb.scale) as f64);
        let (am, ash) = quantize_multiplier(qa.scale as f64 / twice_max);
        let (bm, bsh) = quantize_multiplier(qb.scale as f64 / twice_max);
        let (om, osh) =
            quantize_multiplier(twice_max / ((1u64 << left_shift) as f64 * qo.scale as f64));
        self.ops.push(OwnedOp::Other(Op::Add {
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
            act: Clamp::NONE,
        }));
        out
    }
}

/// Block-diagonal form of the five scalar MLP layers: `parts[k]` maps group `k` of the input.
fn block_diag(parts: &[Dense]) -> Dense {
    let (inp, out) = (
        parts.iter().map(|p| p.inp).sum(),
        parts.iter().map(|p| p.out).sum(),
    );
    let mut w = vec![0f32; inp * out];
    let mut b = Vec::with_capacity(out);
    let (mut r0, mut c0) = (0, 0);
    for p in parts {
        for r in 0..p.out {
            w[(r0 + r) * inp + c0..(r0 + r) * inp + c0 + p.inp]
                .copy_from_slice(&p.w[r * p.inp..(r + 1) * p.inp]);
        }
        b.extend_from_slice(&p.b);
        r0 += p.out;
        c0 += p.inp;
    }
    Dense { out, inp, w, b }
}

/// Lowers `net` with calibrated `ranges` to tensors and ops.
pub fn lower(net: &FloatNet, ranges: Ranges) -> (Graph, GraphIo) {
    let mut g = Graph {
        tensors: Vec::new(),
        q: Vec::new(),
        ops: Vec::new(),
        ranges,
    };
    let [h, w, c] = net.arch.frame.map(|d| d as usize);
    let frame = g.tensor(
        &[h, w, c],
        DType::I8,
        QParams {
            scale: 1.0 / 255.0,
            zero_point: -128,
        },
    );
    let mut x = g.conv(&net.stem, frame, "stem", true, false);
    for (i, blk) in net.blocks.iter().enumerate() {
        let input = x;
        let stage = |g: &mut Graph, conv: &Conv, x: TensorId, name: String| {
            if blk.hswish {
                let pre = g.conv(conv, x, &format!("{name}.pre"), false, false);
                g.hswish(pre, &name)
            } else {
                g.conv(conv, x, &name, true, false)
            }
        };
        if let Some(e) = &blk.expand {
            x = stage(&mut g, e, x, format!("b{i}.expand"));
        }
        x = stage(&mut g, &blk.dw, x, format!("b{i}.dw"));
        x = g.conv(&blk.project, x, &format!("b{i}.project"), false, false);
        if blk.residual {
            x = g.add(x, input, &format!("b{i}.add"));
        }
    }
    let latent = g.fc(&net.latent, x, Some("latent"), true);
    let encoder_ops = g.ops.len() as u16;
    let ql = g.q[latent as usize];
    let history = g.tensor(
        &[net.arch.stack as usize, net.arch.latent as usize],
        DType::I8,
        ql,
    );
    let mut t = history;
    for (i, conv) in net.temporal.iter().enumerate() {
        t = g.conv(conv, t, &format!("t{i}"), true, true);
    }
    let qp = g.range("pool");
    let pool = g.tensor(&[net.arch.temporal_out() as usize], DType::I8, qp);
    let steps = g.dims(t)[0];
    let (pm, ps) =
        quantize_multiplier(g.q[t as usize].scale as f64 / (qp.scale as f64 * steps as f64));
    g.ops.push(OwnedOp::Other(Op::AvgPool {
        input: t,
        output: pool,
        multiplier: pm,
        shift: ps,
    }));
    let scalars = g.tensor(&[5], DType::I8, SCALAR_Q);
    let sh = g.fc(
        &block_diag(&net.scalar_hidden),
        scalars,
        Some("scalar_hidden"),
        true,
    );
    let so = g.fc(&block_diag(&net.scalar_out), sh, Some("scalar_out"), true);
    let sf = g.fc(&net.scalar_fusion, so, Some("scalar_fusion"), true);
    let qc = g.range("concat");
    let cat = g.tensor(&[net.fusion.inp], DType::I8, qc);
    let mut inputs = [0; MAX_CONCAT];
    let mut multipliers = [0; MAX_CONCAT];
    let mut shifts = [0; MAX_CONCAT];
    for (k, src) in [pool, sf].into_iter().enumerate() {
        inputs[k] = src;
        let (m, s) = quantize_multiplier(g.q[src as usize].scale as f64 / qc.scale as f64);
        multipliers[k] = m;
        shifts[k] = s;
    }
    g.ops.push(OwnedOp::Other(Op::Concat {
        inputs,
        count: 2,
        output: cat,
        multipliers,
        shifts,
    }));
    let feat = g.fc(&net.fusion, cat, Some("features"), true);
    let mut p = feat;
    for (i, l) in net.pi.iter().enumerate() {
        p = g.fc(l, p, Some(&format!("pi{i}")), true);
    }
    let logits = g.fc(&net.pi_out, p, None, false);
    let mut v = feat;
    for (i, l) in net.vf.iter().enumerate() {
        v = g.fc(l, v, Some(&format!("vf{i}")), true);
    }
    let value = g.fc(&net.vf_out, v, None, false);
    let io = GraphIo {
        frame,
        latent,
        history,
        scalars,
        logits,
        value,
        encoder_ops,
    };
    (g, io)
}
