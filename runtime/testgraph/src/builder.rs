//! The graph builder behind the test graphs: a fixed-seed generator, owned blobs, and [`Graph`],
//! which adds ops with quantization chosen so activations keep a useful spread.

use model_format::owned::{lut16_table, lut8_table, OwnedOp, OwnedWeights};
use model_format::{Clamp, DType, Header, Op, Tensor, MAX_CONCAT};
use runtime::quant::quantize_multiplier;

/// SplitMix64: tiny, seeded, the same stream on every platform.
#[derive(Clone, Debug)]
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in `[lo, hi]`.
    pub fn range(&mut self, lo: i64, hi: i64) -> i64 {
        lo + (self.next_u64() % (hi - lo + 1) as u64) as i64
    }
    /// Uniform in `[0, 1)`.
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Builds a graph op by op, choosing quantization so activations keep a useful spread.
pub struct Graph {
    pub rng: Rng,
    tensors: Vec<Tensor>,
    specs: Vec<OwnedOp>,
    /// The type of the activations [`Graph::act`] makes (int8, or int16 for 16x8 graphs).
    pub act_dtype: DType,
}

/// The clamp of a fused ReLU for an int8 output's zero point.
pub fn relu(zp: i32) -> Clamp {
    relu_of(DType::I8, zp)
}

/// The clamp of a fused ReLU for an output of type `d` and zero point `zp`.
pub fn relu_of(d: DType, zp: i32) -> Clamp {
    let (lo, hi) = d.range();
    Clamp {
        min: (zp as i64).clamp(lo, hi) as i16,
        max: hi as i16,
    }
}

/// Codes per int8 code: int16 activations spread 256 times wider.
fn widening(d: DType) -> f64 {
    if d == DType::I16 {
        256.0
    } else {
        1.0
    }
}

impl Graph {
    pub fn new(seed: u64) -> Graph {
        Graph::with_activations(seed, DType::I8)
    }

    /// A builder whose activations are of type `act_dtype` (int8 or int16).
    pub fn with_activations(seed: u64, act_dtype: DType) -> Graph {
        Graph {
            rng: Rng(seed),
            tensors: Vec::new(),
            specs: Vec::new(),
            act_dtype,
        }
    }

    fn dtype(&self, t: u16) -> DType {
        self.tensors[t as usize].dtype
    }

    /// The clamp of a fused ReLU (or none) on tensor `t`.
    fn clamp_for(&self, t: u16, relu_act: bool) -> Clamp {
        let t = self.tensors[t as usize];
        match (relu_act, t.dtype) {
            (_, DType::I32) => Clamp::NONE,
            (true, d) => relu_of(d, t.zero_point),
            (false, d) => Clamp::none(d),
        }
    }

    /// A new int8 (or int32) tensor; returns its id.
    pub fn tensor(&mut self, dims: &[u16], dtype: DType, scale: f32, zero_point: i32) -> u16 {
        let mut shape = [0u16; 3];
        shape[..dims.len()].copy_from_slice(dims);
        self.tensors.push(Tensor {
            shape,
            rank: dims.len() as u8,
            dtype,
            scale,
            zero_point,
            offset: 0,
        });
        (self.tensors.len() - 1) as u16
    }

    /// An activation of the builder's type: int8 with a random small zero point, or
    /// symmetric int16.
    pub fn act(&mut self, dims: &[u16]) -> u16 {
        let zp = self.rng.range(-20, 20) as i32;
        if self.act_dtype == DType::I16 {
            return self.tensor(dims, DType::I16, 0.05 / 256.0, 0);
        }
        self.tensor(dims, DType::I8, 0.05, zp)
    }

    fn dims(&self, t: u16) -> [u16; 3] {
        self.tensors[t as usize].shape
    }

    /// Random weights `[-127, 127]`, biases, and per-channel multipliers that map an
    /// accumulator over `fan_in` terms of `input` to about ±40 int8 output codes (±40 x 256
    /// int16 ones).
    fn blobs(
        &mut self,
        n_weights: usize,
        channels: usize,
        fan_in: usize,
        input: u16,
        output: u16,
    ) -> OwnedWeights {
        let weights = (0..n_weights)
            .map(|_| self.rng.range(-127, 127) as i8 as u8)
            .collect();
        let spread = (fan_in as f64).sqrt() * 73.0 * 30.0 * widening(self.dtype(input));
        let target = 40.0 * widening(self.dtype(output));
        let (mut bias, mut multiplier, mut shift) = (Vec::new(), Vec::new(), Vec::new());
        for _ in 0..channels {
            let b = self.rng.range(-(spread as i64) / 4, spread as i64 / 4) as i32;
            let (m, s) = quantize_multiplier(target / spread * (0.5 + 1.5 * self.rng.unit()));
            bias.extend_from_slice(&b.to_le_bytes());
            multiplier.extend_from_slice(&m.to_le_bytes());
            shift.push(s as u8);
        }
        OwnedWeights {
            weights,
            bias,
            multiplier,
            shift,
        }
    }

    /// Conv2d (`dw = false`) or depthwise (`dw = true`), `k x k`, `pad = k / 2`.
    pub fn conv(
        &mut self,
        input: u16,
        cout: u16,
        k: u8,
        stride: u8,
        dw: bool,
        relu_act: bool,
    ) -> u16 {
        let [h, w, cin] = self.dims(input);
        let pad = k / 2;
        let out_len = |n: u16| (n as usize + 2 * pad as usize - k as usize) / stride as usize + 1;
        let cout = if dw { cin } else { cout };
        let out = self.act(&[out_len(h) as u16, out_len(w) as u16, cout]);
        let k2 = (k as usize).pow(2);
        let (nw, fan) = if dw {
            (k2 * cout as usize, k2)
        } else {
            (k2 * cin as usize * cout as usize, k2 * cin as usize)
        };
        let params = self.blobs(nw, cout as usize, fan, input, out);
        let act = self.clamp_for(out, relu_act);
        let (output, kernel) = (out, k);
        self.specs.push(OwnedOp::Conv2d {
            depthwise: dw,
            input,
            output,
            kernel,
            stride,
            pad,
            act,
            params,
        });
        out
    }

    /// Fully connected to `cout`, int8 (`relu` or none) or int32 (`output` given).
    pub fn fc(&mut self, input: u16, cout: u16, relu_act: bool) -> u16 {
        let out = self.act(&[cout]);
        self.fc_into(input, out, relu_act);
        out
    }

    /// Fully connected into an existing tensor (the latent, the logits, the value).
    pub fn fc_into(&mut self, input: u16, out: u16, relu_act: bool) {
        let n: u64 = self.tensors[input as usize].elements();
        let cout = self.tensors[out as usize].shape[0] as usize;
        let params = self.blobs(n as usize * cout, cout, n as usize, input, out);
        let act = self.clamp_for(out, relu_act);
        self.specs.push(OwnedOp::FullyConnected {
            input,
            output: out,
            act,
            params,
        });
    }

    pub fn conv1d(&mut self, input: u16, cout: u16, k: u8, pad: u8) -> u16 {
        let [t, cin, _] = self.dims(input);
        let out = self.act(&[t + 2 * pad as u16 + 1 - k as u16, cout]);
        let params = self.blobs(
            cout as usize * k as usize * cin as usize,
            cout as usize,
            k as usize * cin as usize,
            input,
            out,
        );
        let act = self.clamp_for(out, true);
        self.specs.push(OwnedOp::Conv1d {
            input,
            output: out,
            kernel: k,
            pad,
            act,
            params,
        });
        out
    }

    /// A rescaling multiplier near `real` (jittered), as Q31 and shift.
    fn mult(&mut self, real: f64) -> (i32, i8) {
        quantize_multiplier(real * (0.8 + 0.4 * self.rng.unit()))
    }

    /// Residual add with TFLite-style parameters (left shift 20 for int8, 15 for int16).
    pub fn add(&mut self, a: u16, b: u16, relu_act: bool) -> u16 {
        let dims = self.dims(a);
        let rank = self.tensors[a as usize].rank as usize;
        let out = self.act(&dims[..rank]);
        let left_shift = if self.dtype(a) == DType::I16 { 15 } else { 20 };
        let (am, ash) = self.mult(0.5);
        let (bm, bsh) = self.mult(0.5);
        let (om, osh) = self.mult(2.0 / (1u32 << left_shift) as f64);
        let act = self.clamp_for(out, relu_act);
        self.specs.push(OwnedOp::Plain(Op::Add {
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

    /// A hard-swish-like table (any table would do; this one is smooth): 256 bytes for
    /// int8, 513 interpolated samples for int16.
    pub fn lut(&mut self, input: u16) -> u16 {
        let dims = self.dims(input);
        let rank = self.tensors[input as usize].rank as usize;
        let out = self.act(&dims[..rank]);
        let hs = |x: f64| x * (x + 3.0).clamp(0.0, 6.0) / 6.0;
        let table = if self.dtype(input) == DType::I16 {
            lut16_table(|q| {
                let x = q as f64 / (32.0 * 256.0);
                (hs(x) * 32.0 * 256.0).round().clamp(-32768.0, 32767.0) as i16
            })
        } else {
            lut8_table(|q| (hs(q as f64 / 32.0) * 32.0).round().clamp(-128.0, 127.0) as i8)
        };
        self.specs.push(OwnedOp::Lut {
            input,
            output: out,
            table,
        });
        out
    }

    pub fn avg_pool(&mut self, input: u16) -> u16 {
        let t = self.tensors[input as usize];
        let rows = t.elements() / t.channels() as u64;
        let out = self.act(&[t.channels()]);
        let (multiplier, shift) = self.mult(1.5 / rows as f64);
        self.specs.push(OwnedOp::Plain(Op::AvgPool {
            input,
            output: out,
            multiplier,
            shift,
        }));
        out
    }

    pub fn concat(&mut self, parts: &[u16]) -> u16 {
        let c: u16 = parts
            .iter()
            .map(|p| self.tensors[*p as usize].channels())
            .sum();
        let out = self.act(&[c]);
        let (mut inputs, mut multipliers, mut shifts) =
            ([0u16; MAX_CONCAT], [0i32; MAX_CONCAT], [0i8; MAX_CONCAT]);
        for (k, p) in parts.iter().enumerate() {
            inputs[k] = *p;
            (multipliers[k], shifts[k]) = self.mult(1.0);
        }
        self.specs.push(OwnedOp::Plain(Op::Concat {
            inputs,
            count: parts.len() as u8,
            output: out,
            multipliers,
            shifts,
        }));
        out
    }

    /// Encodes the file (plans the arena, counts MACs, validates).
    pub fn finish(mut self, header: Header<'_>) -> Vec<u8> {
        let ops: Vec<Op<'_>> = self.specs.iter().map(OwnedOp::as_op).collect();
        model_format::build(header, &mut self.tensors, &ops).expect("test graph must validate")
    }

    /// Ops added so far (to mark the end of the encoder).
    pub fn op_count(&self) -> u16 {
        self.specs.len() as u16
    }
}
