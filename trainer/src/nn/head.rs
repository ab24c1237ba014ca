//! The policy/value head of SPEC §3 on cached frame latents: Conv1D temporal layers, average
//! pool, five scalar MLPs, fusions, policy logits and value.
//!
//! A Conv1D with kernel k over `[T, C]` is a dense layer on each window of k consecutive
//! latents concatenated (index `j * C + c`), which is exactly FloatNet's `[cout][k][cin]`
//! layout and runs as one matmul instead of a convolution kernel.

use super::init::{Init, RELU_GAIN};
use crate::arch::ArchSpec;
use burn::module::Param;
use burn::nn::Linear;
use burn::prelude::*;
use burn::tensor::activation::relu;

/// Conv1D (no padding, stride 1) as a dense layer over windows.
#[derive(Module, Debug)]
pub struct Temporal {
    pub dense: Linear,
    pub k: usize,
}

impl Temporal {
    /// `x`: `[B, T, C]` -> `[B, T - k + 1, cout]`, ReLU.
    pub fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        let [_, t, _] = x.dims();
        let to = t + 1 - self.k;
        let windows: Vec<Tensor<3>> = (0..self.k).map(|j| x.clone().narrow(1, j, to)).collect();
        relu(self.dense.forward(Tensor::cat(windows, 2)))
    }
}

/// The five per-scalar MLPs (1 -> hidden -> out, ReLU both) batched as one op each.
#[derive(Module, Debug)]
pub struct ScalarMlps {
    /// `[5, hidden]` (the input is one number per scalar).
    pub w1: Param<Tensor<2>>,
    pub b1: Param<Tensor<2>>,
    /// `[5, hidden, out]`.
    pub w2: Param<Tensor<3>>,
    pub b2: Param<Tensor<2>>,
}

impl ScalarMlps {
    fn new(init: &mut Init, hidden: usize, out: usize) -> ScalarMlps {
        let w1 = init.uniform(5 * hidden, 1, RELU_GAIN);
        let mut w2 = Vec::with_capacity(5 * hidden * out);
        for _ in 0..5 {
            w2.extend(init.uniform(hidden * out, hidden, RELU_GAIN));
        }
        ScalarMlps {
            w1: init.tensor(w1, [5, hidden]),
            b1: init.tensor(vec![0.0; 5 * hidden], [5, hidden]),
            w2: init.tensor(w2, [5, hidden, out]),
            b2: init.tensor(vec![0.0; 5 * out], [5, out]),
        }
    }

    /// `s`: `[B, 5]` -> `[B, 5 * out]` (scalar k's outputs at `k * out ..`).
    pub fn forward(&self, s: Tensor<2>) -> Tensor<2> {
        let [b, _] = s.dims();
        let h = relu(
            s.unsqueeze_dim::<3>(2) * self.w1.val().unsqueeze_dim(0)
                + self.b1.val().unsqueeze_dim(0),
        );
        let o = h.swap_dims(0, 1).matmul(self.w2.val()).swap_dims(0, 1); // [B, 5, out]
        let o = relu(o + self.b2.val().unsqueeze_dim(0));
        let [_, _, out] = o.dims();
        o.reshape([b, 5 * out])
    }
}

#[derive(Module, Debug)]
pub struct Head {
    pub temporal: Vec<Temporal>,
    pub scalars: ScalarMlps,
    pub scalar_fusion: Linear,
    pub fusion: Linear,
    pub pi: Vec<Linear>,
    pub pi_out: Linear,
    pub vf: Vec<Linear>,
    pub vf_out: Linear,
}

/// SB3's output gains: a near-uniform initial policy, a unit-scale value.
const PI_GAIN: f32 = 0.01;
const VF_GAIN: f32 = 1.0;

impl Head {
    pub fn new(arch: &ArchSpec, n_actions: usize, init: &mut Init) -> Head {
        let mut c = arch.latent as usize;
        let mut temporal = Vec::new();
        for &(out, k) in &arch.temporal {
            temporal.push(Temporal {
                dense: init.linear(k as usize * c, out as usize, RELU_GAIN),
                k: k as usize,
            });
            c = out as usize;
        }
        let so = arch.scalar_out as usize;
        let scalars = ScalarMlps::new(init, arch.scalar_hidden as usize, so);
        let scalar_fusion = init.linear(5 * so, arch.scalar_fusion as usize, RELU_GAIN);
        let feat = arch.features as usize;
        let fusion = init.linear(c + arch.scalar_fusion as usize, feat, RELU_GAIN);
        let mlp = |init: &mut Init, hidden: &[u16]| {
            let mut i = feat;
            let mut layers = Vec::new();
            for &h in hidden {
                layers.push(init.linear(i, h as usize, RELU_GAIN));
                i = h as usize;
            }
            (layers, i)
        };
        let (pi, pi_in) = mlp(init, &arch.pi_hidden);
        let (vf, vf_in) = mlp(init, &arch.vf_hidden);
        Head {
            temporal,
            scalars,
            scalar_fusion,
            fusion,
            pi_out: init.linear(pi_in, n_actions, PI_GAIN),
            pi,
            vf_out: init.linear(vf_in, 1, VF_GAIN),
            vf,
        }
    }

    /// `latents`: `[B, stack, latent]` oldest first; `scalars`: `[B, 5]`.
    /// Returns logits `[B, actions]` and values `[B]`.
    pub fn forward(&self, latents: Tensor<3>, scalars: Tensor<2>) -> (Tensor<2>, Tensor<1>) {
        let mut x = latents;
        for t in &self.temporal {
            x = t.forward(x);
        }
        let [b, _, c] = x.dims();
        let pooled = x.mean_dim(1).reshape([b, c]);
        let sf = relu(self.scalar_fusion.forward(self.scalars.forward(scalars)));
        let feat = relu(self.fusion.forward(Tensor::cat(vec![pooled, sf], 1)));
        let mut p = feat.clone();
        for l in &self.pi {
            p = relu(l.forward(p));
        }
        let mut v = feat;
        for l in &self.vf {
            v = relu(l.forward(v));
        }
        let value = self.vf_out.forward(v).reshape([b]);
        (self.pi_out.forward(p), value)
    }
}
