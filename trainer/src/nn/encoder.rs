//! The per-frame encoder of SPEC §3 in burn: stem conv, inverted-residual blocks, flatten in
//! HWC order (the layout `FloatNet` and the int8 graph use), dense latent.

use super::init::{Init, RELU_GAIN};
use crate::arch::ArchSpec;
use burn::nn::conv::Conv2d;
use burn::nn::{BatchNorm, Linear};
use burn::prelude::*;
use burn::tensor::activation::{hard_swish, relu};

/// A bias-free convolution followed by batch norm.
#[derive(Module, Debug)]
pub struct ConvBn {
    pub conv: Conv2d,
    pub bn: BatchNorm,
}

impl ConvBn {
    fn new(
        init: &mut Init,
        cin: usize,
        cout: usize,
        k: usize,
        stride: usize,
        depthwise: bool,
    ) -> ConvBn {
        let groups = if depthwise { cin } else { 1 };
        ConvBn {
            conv: init.conv2d(cin, cout, k, stride, groups),
            bn: init.batch_norm(cout),
        }
    }

    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        self.bn.forward(self.conv.forward(x))
    }
}

/// One inverted-residual block (see `arch::BlockSpec`).
#[derive(Module, Debug)]
pub struct IrBlock {
    pub expand: Option<ConvBn>,
    pub dw: ConvBn,
    pub project: ConvBn,
    pub hswish: bool,
    pub residual: bool,
}

impl IrBlock {
    fn act(&self, x: Tensor<4>) -> Tensor<4> {
        if self.hswish {
            hard_swish(x)
        } else {
            relu(x)
        }
    }

    pub fn forward(&self, input: Tensor<4>) -> Tensor<4> {
        let mut x = input.clone();
        if let Some(e) = &self.expand {
            x = self.act(e.forward(x));
        }
        x = self.act(self.dw.forward(x));
        x = self.project.forward(x);
        if self.residual {
            x = x + input;
        }
        x
    }
}

#[derive(Module, Debug)]
pub struct Encoder {
    pub stem: ConvBn,
    pub blocks: Vec<IrBlock>,
    pub latent: Linear,
}

impl Encoder {
    pub fn new(arch: &ArchSpec, init: &mut Init) -> Encoder {
        let stem = ConvBn::new(
            init,
            arch.frame[2] as usize,
            arch.stem as usize,
            3,
            2,
            false,
        );
        let blocks = arch
            .block_shapes()
            .iter()
            .map(|b| IrBlock {
                expand: b.expand.map(|e| ConvBn::new(init, b.cin, e, 1, 1, false)),
                dw: ConvBn::new(init, b.width, b.width, 3, b.stride, true),
                project: ConvBn::new(init, b.width, b.out, 1, 1, false),
                hswish: b.hswish,
                residual: b.residual,
            })
            .collect();
        let latent = init.linear(arch.flat(), arch.latent as usize, RELU_GAIN);
        Encoder {
            stem,
            blocks,
            latent,
        }
    }

    /// The last feature map, NCHW.
    pub fn features(&self, x: Tensor<4>) -> Tensor<4> {
        let mut x = relu(self.stem.forward(x));
        for b in &self.blocks {
            x = b.forward(x);
        }
        x
    }

    /// `x`: frames `[B, 3, H, W]` in [0, 1]; returns latents `[B, latent]`.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<2> {
        let f = self.features(x);
        let [b, c, h, w] = f.dims();
        // NCHW -> NHWC so the flatten order is FloatNet's.
        let flat = f.permute([0, 2, 3, 1]).reshape([b, h * w * c]);
        relu(self.latent.forward(flat))
    }
}

/// u8 HWC frames -> an NCHW float tensor in [0, 1] (the paper's input scaling, SPEC §2).
pub fn frames_to_tensor(frames: &[&[u8]], hwc: [usize; 3], device: &Device) -> Tensor<4> {
    let [h, w, c] = hwc;
    let mut v = Vec::with_capacity(frames.len() * h * w * c);
    for f in frames {
        v.extend(f.iter().map(|b| *b as f32 / 255.0));
    }
    Tensor::<4>::from_data(TensorData::new(v, [frames.len(), h, w, c]), device)
        .permute([0, 3, 1, 2])
}
