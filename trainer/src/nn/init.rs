//! Deterministic layer construction: every weight comes from one seeded ChaCha8 stream, so
//! the same seed gives the same network on any thread count (burn's own initializers draw
//! from a process-global RNG, which parallel tests would race on).

use burn::module::Param;
use burn::nn::conv::Conv2d;
use burn::nn::{BatchNorm, BatchNormConfig, Linear, PaddingConfig2d};
use burn::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// He-style gain for layers followed by ReLU/hard-swish (SB3 uses sqrt(2) for its hidden layers).
pub const RELU_GAIN: f32 = std::f32::consts::SQRT_2;

pub struct Init {
    rng: ChaCha8Rng,
    pub device: Device,
}

impl Init {
    pub fn new(seed: u64, device: &Device) -> Init {
        Init {
            rng: ChaCha8Rng::seed_from_u64(seed),
            device: device.clone(),
        }
    }

    /// Uniform values with standard deviation `gain / sqrt(fan_in)`.
    pub fn uniform(&mut self, n: usize, fan_in: usize, gain: f32) -> Vec<f32> {
        let lim = gain * (3.0 / fan_in as f32).sqrt();
        (0..n).map(|_| self.rng.gen_range(-lim..=lim)).collect()
    }

    pub fn tensor<const D: usize>(&self, v: Vec<f32>, shape: [usize; D]) -> Param<Tensor<D>> {
        Param::from_tensor(Tensor::from_data(TensorData::new(v, shape), &self.device))
    }

    /// A dense layer `inp -> out` (burn's weight layout is `[inp, out]`), zero bias.
    pub fn linear(&mut self, inp: usize, out: usize, gain: f32) -> Linear {
        let w = self.uniform(inp * out, inp, gain);
        Linear {
            weight: self.tensor(w, [inp, out]),
            bias: Some(self.tensor(vec![0.0; out], [out])),
        }
    }

    /// A bias-free conv (a batch norm follows every conv of the encoder).
    pub fn conv2d(
        &mut self,
        cin: usize,
        cout: usize,
        k: usize,
        stride: usize,
        groups: usize,
    ) -> Conv2d {
        let cpg = cin / groups;
        let w = self.uniform(cout * cpg * k * k, cpg * k * k, RELU_GAIN);
        let p = k / 2;
        Conv2d {
            weight: self.tensor(w, [cout, cpg, k, k]),
            bias: None,
            stride: [stride, stride],
            kernel_size: [k, k],
            dilation: [1, 1],
            groups,
            padding: PaddingConfig2d::Explicit(p, p, p, p),
        }
    }

    pub fn batch_norm(&self, c: usize) -> BatchNorm {
        BatchNormConfig::new(c).init(&self.device)
    }
}
