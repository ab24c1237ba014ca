//! Lowers a calibrated [`FloatNet`] to the integer op graph of a policy file.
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

use model_format::{Clamp, DType, Op, Requant, Tensor, TensorId, Weights, MAX_CONCAT};

use super::float_net::{Conv, Dense, FloatNet};
use super::gptq::Rounded;
use super::quant::{lut, lut16, quantize_multiplier, quantize_weights, requant_blobs, QParams};
use super::ExportError;

/// Calibrated ranges by probe name (min, max).
pub type Ranges = BTreeMap<String, (f32, f32)>;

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
const ACC_LIMIT: f64 = 2_147_000_000.0;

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
pub struct Graph<'r> {
    pub tensors: Vec<Tensor>,
    pub q: Vec<QParams>,
    pub ops: Vec<OwnedOp>,
    ranges: Ranges,
    /// The activation type.
    act: DType,
    /// int16 code range by tensor name, where an accumulator needed headroom (else
    /// [`QMAX16`]).
    qmax: BTreeMap<String, i32>,
    /// Per tensor: the calibrated name it was quantized from, and the largest
    /// `|code - zero point|` it can hold (from its producer's clamp or table).
    names: Vec<Option<String>>,
    bound: Vec<i64>,
    /// Weights already rounded to the int8 grid (GPTQ), by layer key; others round to nearest.
    rounded: &'r Rounded,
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
    fn qmax_of(&self, name: &str) -> i32 {
        self.qmax.get(name).copied().unwrap_or(QMAX16)
    }

    fn range(&self, name: &str) -> QParams {
        let (lo, hi) = self.ranges.get(name).copied().unwrap_or((0.0, 1.0));
        match self.act {
            DType::I16 => QParams::symmetric16(lo, hi, self.qmax_of(name)),
            _ => QParams::from_range(lo, hi),
        }
    }

    /// The fused activation of an output tensor named `name` (ReLU or none), within its
    /// codes: int16 ones stay within `[-qmax, qmax]`.
    fn clamp(&self, q: QParams, name: &str, relu: bool) -> Clamp {
        let (lo, hi) = match self.act {
            DType::I16 => {
                let m = self.qmax_of(name);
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

    /// A new activation tensor quantized from the range `name` (the graph's type).
    fn act_tensor(&mut self, dims: &[usize], q: QParams, name: &str) -> TensorId {
        let t = self.tensor(dims, self.act, q);
        self.names[t as usize] = Some(name.to_string());
        t
    }

    /// Records the code bound of `t`, written by a rescaling op (Concat, AvgPool: a mean or
    /// a copy of `inputs`, rescaled to `t`'s scale and rounded): each input's bound in `t`'s
    /// codes, plus one for the rounding, within `t`'s type.
    fn rescaled(&mut self, t: TensorId, inputs: &[TensorId]) {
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
    fn clamped(&mut self, t: TensorId, c: Clamp) {
        let zp = self.q[t as usize].zero_point as i64;
        self.bound[t as usize] = (c.min as i64 - zp).abs().max((c.max as i64 - zp).abs());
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
        self.names.push(None);
        // Until a producer says less: any code of the type, less the zero point.
        let (lo, hi) = dtype.range();
        let zp = q.zero_point as i64;
        self.bound.push((lo - zp).abs().max((hi - zp).abs()));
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
        let out = self.act_tensor(&out_dims, qo, name);
        let (w, sw) = self.weights(name, &c.w, c.cout, c.depthwise);
        let (b, m, s) = requant_blobs(&c.b, self.q[input as usize].scale, &sw, qo.scale);
        let act = self.clamp(qo, name, relu);
        self.clamped(out, act);
        self.ops.push(OwnedOp::Conv {
            depthwise: c.depthwise,
            one_d,
            input,
            output: out,
            kernel: c.k as u8,
            stride: c.stride as u8,
            pad: c.pad as u8,
            act,
            blobs: [w, b, m, s],
        });
        out
    }

    /// The int8 weights and per-channel scales of layer `key`: GPTQ's where given, else
    /// nearest rounding.
    fn weights(&self, key: &str, w: &[f32], cout: usize, depthwise: bool) -> (Vec<u8>, Vec<f32>) {
        match self.rounded.get(key) {
            Some((b, s)) if b.len() == w.len() && s.len() == cout => (b.clone(), s.clone()),
            _ => quantize_weights(w, cout, depthwise),
        }
    }

    /// A fully connected layer keyed `key`; with `int32` its output is int32 (logits, value),
    /// else an activation with `key`'s calibrated range.
    fn fc(&mut self, d: &Dense, input: TensorId, key: &str, int32: bool, relu: bool) -> TensorId {
        let (w, sw) = self.weights(key, &d.w, d.out, false);
        let s_in = self.q[input as usize].scale;
        let (out, qo, act) = match (!int32).then_some(key) {
            Some(n) => {
                let qo = self.range(n);
                let t = self.act_tensor(&[d.out], qo, n);
                let act = self.clamp(qo, n, relu);
                self.clamped(t, act);
                (t, qo, act)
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
        let out = self.act_tensor(&dims, qo, name);
        let f = |x| super::float_net::act(super::float_net::Act::HSwish, x);
        let table = if self.act == DType::I16 {
            // Samples within [-qmax, qmax], so every interpolated code is too.
            let m = self.qmax_of(name);
            let t = lut16(qi, qo, f);
            let t: Vec<u8> = t
                .chunks_exact(2)
                .flat_map(|b| {
                    let v = i16::from_le_bytes([b[0], b[1]]) as i32;
                    (v.clamp(-m, m) as i16).to_le_bytes()
                })
                .collect();
            self.bound[out as usize] = m as i64;
            t
        } else {
            lut(qi, qo, f)
        };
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
        let out = self.act_tensor(&dims, qo, name);
        // TFLite's ADD parameters (int8: left shift 20; int16: 15).
        let left_shift = if self.act == DType::I16 { 15u8 } else { 20 };
        let act = self.clamp(qo, name, false);
        self.clamped(out, act);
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
            act,
        }));
        out
    }

    /// Weighted ops whose i32 accumulator could overflow (empty for int8 graphs).
    fn overflow_risks(&self) -> Vec<Risk> {
        let mut out = Vec::new();
        for op in &self.ops {
            let (input, output, blobs, depthwise) = match op {
                OwnedOp::Conv {
                    input,
                    output,
                    blobs,
                    depthwise,
                    ..
                } => (*input, *output, blobs, *depthwise),
                OwnedOp::Fc {
                    input,
                    output,
                    blobs,
                    ..
                } => (*input, *output, blobs, false),
                _ => continue,
            };
            if self.tensors[input as usize].dtype != DType::I16 {
                continue;
            }
            let channels = blobs[1].len() / 4;
            let per = blobs[0].len() / channels.max(1);
            let mut worst = 0f64;
            for c in 0..channels {
                let at = |i: usize| {
                    if depthwise {
                        i * channels + c
                    } else {
                        c * per + i
                    }
                };
                let sum_w: i64 = (0..per).map(|i| (blobs[0][at(i)] as i8 as i64).abs()).sum();
                let bias = i32::from_le_bytes(blobs[1][4 * c..4 * c + 4].try_into().unwrap());
                let acc = (bias as i64).abs() as f64 + (self.bound[input as usize] * sum_w) as f64;
                worst = worst.max(acc);
            }
            if worst >= ACC_LIMIT {
                out.push(Risk {
                    layer: self.names[output as usize]
                        .clone()
                        .unwrap_or_else(|| format!("t{output} (int32 output)")),
                    input: self.names[input as usize].clone(),
                    factor: ACC_LIMIT / worst,
                });
            }
        }
        out
    }
}

/// A weighted op whose accumulator could overflow: its output's name, its input's (the
/// tensor to narrow; `None` if it has no calibrated range) and the factor its worst channel
/// exceeds the limit by (< 1).
struct Risk {
    layer: String,
    input: Option<String>,
    factor: f64,
}

/// Block-diagonal form of the five scalar MLP layers: `parts[k]` maps group `k` of the input.
pub fn block_diag(parts: &[Dense]) -> Dense {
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

/// Lowers `net` with calibrated `ranges` to tensors and ops with `act` activations (int8 or
/// int16). For int16, lowers again with less code range for each tensor that could overflow
/// a consumer's accumulator, until none can (a few rounds at most: each shrinks the tensor
/// past what its worst consumer needs).
///
/// `rounded` holds weights already on the int8 grid (GPTQ, [`super::gptq`]); layers not in
/// it round to nearest.
pub fn lower<'r>(
    net: &FloatNet,
    ranges: Ranges,
    act: DType,
    rounded: &'r Rounded,
) -> Result<(Graph<'r>, GraphIo), ExportError> {
    let mut qmax: BTreeMap<String, i32> = BTreeMap::new();
    for _ in 0..16 {
        let (g, io) = lower_once(net, ranges.clone(), act, qmax.clone(), rounded);
        let risks = g.overflow_risks();
        if risks.is_empty() {
            return Ok((g, io));
        }
        // Each input once per round, by its worst consumer (a tensor feeding two risky
        // layers must not shrink twice).
        let mut worst: BTreeMap<String, (f64, String)> = BTreeMap::new();
        for r in risks {
            let Some(input) = r.input else {
                return Err(ExportError::AccumulatorOverflow {
                    layer: r.layer,
                    input: "an input without a calibrated range".into(),
                });
            };
            let e = worst.entry(input).or_insert((1.0, String::new()));
            if r.factor < e.0 {
                *e = (r.factor, r.layer);
            }
        }
        for (name, (factor, layer)) in worst {
            let m = qmax.entry(name.clone()).or_insert(QMAX16);
            if *m <= 1 {
                return Err(ExportError::AccumulatorOverflow { layer, input: name });
            }
            *m = ((*m as f64 * factor * 0.98) as i32).clamp(1, *m - 1);
            tracing::info!(
                "int16 tensor {name}: codes narrowed to +-{} so that {layer}'s accumulator \
                 cannot overflow",
                *m
            );
        }
    }
    let (g, io) = lower_once(net, ranges, act, qmax, rounded);
    match g.overflow_risks().into_iter().next() {
        None => Ok((g, io)),
        Some(r) => Err(ExportError::AccumulatorOverflow {
            layer: r.layer,
            input: r.input.unwrap_or_default(),
        }),
    }
}

fn lower_once<'r>(
    net: &FloatNet,
    ranges: Ranges,
    act: DType,
    qmax: BTreeMap<String, i32>,
    rounded: &'r Rounded,
) -> (Graph<'r>, GraphIo) {
    let mut g = Graph {
        tensors: Vec::new(),
        q: Vec::new(),
        ops: Vec::new(),
        ranges,
        act,
        qmax,
        names: Vec::new(),
        bound: Vec::new(),
        rounded,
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
    let latent = g.fc(&net.latent, x, "latent", false, true);
    let encoder_ops = g.ops.len() as u16;
    let ql = g.q[latent as usize];
    let history = g.act_tensor(
        &[net.arch.stack as usize, net.arch.latent as usize],
        ql,
        "latent",
    );
    // The history holds copies of the latent's codes.
    g.bound[history as usize] = g.bound[latent as usize];
    let mut t = history;
    for (i, conv) in net.temporal.iter().enumerate() {
        t = g.conv(conv, t, &format!("t{i}"), true, true);
    }
    let qp = g.range("pool");
    let pool = g.act_tensor(&[net.arch.temporal_out() as usize], qp, "pool");
    let steps = g.dims(t)[0];
    let (pm, ps) =
        quantize_multiplier(g.q[t as usize].scale as f64 / (qp.scale as f64 * steps as f64));
    g.ops.push(OwnedOp::Other(Op::AvgPool {
        input: t,
        output: pool,
        multiplier: pm,
        shift: ps,
    }));
    g.rescaled(pool, &[t]);
    let scalars = if act == DType::I16 {
        // [-1, 1] onto +-qmax (32767 unless a bias needed a coarser scale); the runtime
        // quantizes them and clamps to the whole int16 range.
        let q = QParams {
            scale: SCALAR_Q16.scale * QMAX16 as f32 / g.qmax_of("scalars") as f32,
            zero_point: 0,
        };
        let t = g.tensor(&[5], DType::I16, q);
        g.names[t as usize] = Some("scalars".into());
        t
    } else {
        g.tensor(&[5], DType::I8, SCALAR_Q)
    };
    let sh = g.fc(
        &block_diag(&net.scalar_hidden),
        scalars,
        "scalar_hidden",
        false,
        true,
    );
    let so = g.fc(&block_diag(&net.scalar_out), sh, "scalar_out", false, true);
    let sf = g.fc(&net.scalar_fusion, so, "scalar_fusion", false, true);
    let qc = g.range("concat");
    let cat = g.act_tensor(&[net.fusion.inp], qc, "concat");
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
    g.rescaled(cat, &[pool, sf]);
    let feat = g.fc(&net.fusion, cat, "features", false, true);
    let mut p = feat;
    for (i, l) in net.pi.iter().enumerate() {
        p = g.fc(l, p, &format!("pi{i}"), false, true);
    }
    let logits = g.fc(&net.pi_out, p, "logits", true, false);
    let mut v = feat;
    for (i, l) in net.vf.iter().enumerate() {
        v = g.fc(l, v, &format!("vf{i}"), false, true);
    }
    let value = g.fc(&net.vf_out, v, "value", true, false);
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
