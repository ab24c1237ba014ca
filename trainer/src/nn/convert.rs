//! burn network -> [`FloatNet`]: batch norm folded with its running (eval) statistics, and
//! every weight permuted into FloatNet's HWC layouts (module docs of `export::float_net`).

use super::encoder::{ConvBn, Encoder};
use super::head::Head;
use crate::arch::ArchSpec;
use crate::export::float_net::{Block, Conv, Dense, FloatNet};
use burn::nn::Linear;
use burn::prelude::*;

pub fn to_vec<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .try_into_vec_as::<f32>()
        .expect("a float tensor converts to Vec<f32>")
}

/// burn's `[inp, out]` dense weight -> FloatNet's `[out][inp]`.
fn dense(l: &Linear) -> Dense {
    let [inp, out] = l.weight.dims();
    let w = to_vec(l.weight.val());
    let mut t = vec![0f32; inp * out];
    for i in 0..inp {
        for o in 0..out {
            t[o * inp + i] = w[i * out + o];
        }
    }
    let b = match &l.bias {
        Some(b) => to_vec(b.val()),
        None => vec![0.0; out],
    };
    Dense { out, inp, w: t, b }
}

/// Folds BN into the conv and permutes `[cout][cin/g][k][k]` to `[cout][k][k][cin]`
/// (dense) or `[k][k][c]` (depthwise).
fn conv_bn(cb: &ConvBn) -> Conv {
    let [cout, cpg, k, _] = cb.conv.weight.dims();
    let depthwise = cb.conv.groups > 1;
    let w = to_vec(cb.conv.weight.val());
    let gamma = to_vec(cb.bn.gamma.val());
    let beta = to_vec(cb.bn.beta.val());
    let mean = to_vec(cb.bn.running_mean.value());
    let var = to_vec(cb.bn.running_var.value());
    let eps = cb.bn.epsilon as f32;
    let scale: Vec<f32> = (0..cout)
        .map(|c| gamma[c] / (var[c] + eps).sqrt())
        .collect();
    let b: Vec<f32> = (0..cout).map(|c| beta[c] - mean[c] * scale[c]).collect();
    let mut out = vec![0f32; w.len()];
    for co in 0..cout {
        for ci in 0..cpg {
            for ky in 0..k {
                for kx in 0..k {
                    let v = w[((co * cpg + ci) * k + ky) * k + kx] * scale[co];
                    let dst = if depthwise {
                        (ky * k + kx) * cout + co
                    } else {
                        ((co * k + ky) * k + kx) * cpg + ci
                    };
                    out[dst] = v;
                }
            }
        }
    }
    Conv {
        cout,
        cin: if depthwise { cout } else { cpg },
        k,
        stride: cb.conv.stride[0],
        pad: k / 2,
        depthwise,
        w: out,
        b,
    }
}

/// The plain-f32 network the exporter quantizes, computing what `encoder` (eval mode) and
/// `head` compute.
pub fn to_float_net(arch: &ArchSpec, encoder: &Encoder, head: &Head) -> FloatNet {
    let blocks = encoder
        .blocks
        .iter()
        .map(|b| Block {
            expand: b.expand.as_ref().map(conv_bn),
            dw: conv_bn(&b.dw),
            project: conv_bn(&b.project),
            hswish: b.hswish,
            residual: b.residual,
        })
        .collect();
    let temporal = head
        .temporal
        .iter()
        .map(|t| {
            // Window input index j * cin + ci is FloatNet's [cout][k][cin] after transposing.
            let d = dense(&t.dense);
            Conv {
                cout: d.out,
                cin: d.inp / t.k,
                k: t.k,
                stride: 1,
                pad: 0,
                depthwise: false,
                w: d.w,
                b: d.b,
            }
        })
        .collect();
    let [_, hidden] = head.scalars.w1.dims();
    let [_, _, so] = head.scalars.w2.dims();
    let (w1, b1) = (to_vec(head.scalars.w1.val()), to_vec(head.scalars.b1.val()));
    let (w2, b2) = (to_vec(head.scalars.w2.val()), to_vec(head.scalars.b2.val()));
    let scalar_hidden = (0..5)
        .map(|k| Dense {
            out: hidden,
            inp: 1,
            w: w1[k * hidden..(k + 1) * hidden].to_vec(),
            b: b1[k * hidden..(k + 1) * hidden].to_vec(),
        })
        .collect();
    let scalar_out = (0..5)
        .map(|k| {
            let mut w = vec![0f32; so * hidden];
            for h in 0..hidden {
                for o in 0..so {
                    w[o * hidden + h] = w2[(k * hidden + h) * so + o];
                }
            }
            Dense {
                out: so,
                inp: hidden,
                w,
                b: b2[k * so..(k + 1) * so].to_vec(),
            }
        })
        .collect();
    FloatNet {
        arch: arch.clone(),
        stem: conv_bn(&encoder.stem),
        blocks,
        latent: dense(&encoder.latent),
        temporal,
        scalar_hidden,
        scalar_out,
        scalar_fusion: dense(&head.scalar_fusion),
        fusion: dense(&head.fusion),
        pi: head.pi.iter().map(dense).collect(),
        pi_out: dense(&head.pi_out),
        vf: head.vf.iter().map(dense).collect(),
        vf_out: dense(&head.vf_out),
    }
}
