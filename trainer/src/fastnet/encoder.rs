//! The frozen encoder's forward pass for the rollout, on [`FloatNet`]'s folded weights
//! (batch norm inside the convolutions): 1x1 convolutions and the latent dense layer as matrix
//! products, the stem through copied 3x3 windows, depthwise 3x3 as a loop over channels.
//! The reference is `FloatNet::encode` (itself tested against burn's encoder); a test pins
//! that both give the same latents.

use super::gemm::{matmul, View};
use crate::export::float_net::{Act, Conv, FloatNet, Map};
use rayon::prelude::*;

pub struct FastEncoder {
    net: FloatNet,
}

impl FastEncoder {
    pub fn new(net: FloatNet) -> FastEncoder {
        FastEncoder { net }
    }

    pub fn latent(&self) -> usize {
        self.net.latent.out
    }

    /// One latent per u8 HWC frame, frames in parallel (each frame's result does not depend
    /// on the others or on the thread count).
    pub fn encode(&self, frames: &[&[u8]]) -> Vec<Vec<f32>> {
        frames.par_iter().map(|f| self.encode_one(f)).collect()
    }

    pub fn encode_one(&self, frame: &[u8]) -> Vec<f32> {
        let n = &self.net;
        let [h, w, c] = n.arch.frame;
        let mut x = Map {
            h: h as usize,
            w: w as usize,
            c: c as usize,
            v: frame.iter().map(|b| *b as f32 / 255.0).collect(),
        };
        x = conv(&n.stem, &x, Act::Relu);
        for blk in &n.blocks {
            let a = if blk.hswish { Act::HSwish } else { Act::Relu };
            let input = blk.residual.then(|| x.v.clone());
            if let Some(e) = &blk.expand {
                x = conv(e, &x, a);
            }
            x = conv(&blk.dw, &x, a);
            x = conv(&blk.project, &x, Act::Linear);
            if let Some(inp) = input {
                x.v.iter_mut().zip(&inp).for_each(|(o, v)| *o += v);
            }
        }
        let d = &n.latent;
        let mut z = vec![0.0; d.out];
        // `w` is `[out][inp]`: its transpose is the `[inp, out]` right-hand side.
        matmul(
            &mut z,
            View::rm(1, d.out),
            &x.v,
            View::rm(1, d.inp),
            &d.w,
            View::rm(d.out, d.inp).t(),
            false,
        );
        z.iter_mut().zip(&d.b).for_each(|(v, b)| *v += b);
        activate(&mut z, Act::Relu);
        z
    }
}

fn conv(c: &Conv, x: &Map, a: Act) -> Map {
    let ho = (x.h + 2 * c.pad - c.k) / c.stride + 1;
    let wo = (x.w + 2 * c.pad - c.k) / c.stride + 1;
    let mut out = Map {
        h: ho,
        w: wo,
        c: c.cout,
        v: vec![0.0; ho * wo * c.cout],
    };
    if c.depthwise {
        depthwise(c, x, &mut out);
    } else {
        let kk = c.k * c.k * c.cin;
        let rhs = View::rm(c.cout, kk).t();
        let dst = View::rm(ho * wo, c.cout);
        if c.k == 1 && c.stride == 1 && c.pad == 0 {
            matmul(
                &mut out.v,
                dst,
                &x.v,
                View::rm(ho * wo, c.cin),
                &c.w,
                rhs,
                false,
            );
        } else {
            let col = im2col(c, x, ho, wo);
            matmul(
                &mut out.v,
                dst,
                &col,
                View::rm(ho * wo, kk),
                &c.w,
                rhs,
                false,
            );
        }
        for px in out.v.chunks_exact_mut(c.cout) {
            px.iter_mut().zip(&c.b).for_each(|(v, b)| *v += b);
        }
    }
    activate(&mut out.v, a);
    out
}

/// The activation in place, with the match outside the loop so each arm vectorises.
fn activate(v: &mut [f32], a: Act) {
    match a {
        Act::Linear => {}
        Act::Relu => v.iter_mut().for_each(|x| *x = x.max(0.0)),
        Act::HSwish => v
            .iter_mut()
            .for_each(|x| *x = *x * (*x + 3.0).clamp(0.0, 6.0) / 6.0),
    }
}

/// Each output pixel's `k x k x cin` window in `[ky][kx][ci]` order (the weights' order),
/// zeros where the window leaves the map.
fn im2col(c: &Conv, x: &Map, ho: usize, wo: usize) -> Vec<f32> {
    let kk = c.k * c.k * c.cin;
    let mut col = vec![0.0; ho * wo * kk];
    for oy in 0..ho {
        for ox in 0..wo {
            let row = &mut col[(oy * wo + ox) * kk..(oy * wo + ox + 1) * kk];
            for ky in 0..c.k {
                let iy = (oy * c.stride + ky) as isize - c.pad as isize;
                if iy < 0 || iy >= x.h as isize {
                    continue;
                }
                for kx in 0..c.k {
                    let ix = (ox * c.stride + kx) as isize - c.pad as isize;
                    if ix < 0 || ix >= x.w as isize {
                        continue;
                    }
                    let src = (iy as usize * x.w + ix as usize) * x.c;
                    let dst = (ky * c.k + kx) * c.cin;
                    if c.cin == 3 {
                        // The stem's taps are 3 floats: a fixed-size copy is three moves, a
                        // slice copy of run-time length a library memcpy call per tap.
                        let s: [f32; 3] = x.v[src..src + 3].try_into().expect("3 floats");
                        row[dst..dst + 3].copy_from_slice(&s);
                    } else {
                        row[dst..dst + c.cin].copy_from_slice(&x.v[src..src + c.cin]);
                    }
                }
            }
        }
    }
    col
}

/// Depthwise `k x k`: weights `[ky][kx][c]`, channels innermost so the loop vectorises. On
/// x86 with AVX the same loop is compiled for 8 lanes: each output is still bias, then one
/// multiply and one add per tap in the same order (no fused multiply-add), so both builds give
/// the same bits.
fn depthwise(c: &Conv, x: &Map, out: &mut Map) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx") {
        // SAFETY: the CPU has AVX, the only feature the function is compiled with.
        unsafe { depthwise_avx(c, x, out) };
        return;
    }
    depthwise_portable(c, x, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn depthwise_avx(c: &Conv, x: &Map, out: &mut Map) {
    depthwise_portable(c, x, out)
}

#[inline(always)]
fn depthwise_portable(c: &Conv, x: &Map, out: &mut Map) {
    let ch = c.cout;
    for oy in 0..out.h {
        for ox in 0..out.w {
            let o = &mut out.v[(oy * out.w + ox) * ch..(oy * out.w + ox + 1) * ch];
            o.copy_from_slice(&c.b);
            for ky in 0..c.k {
                let iy = (oy * c.stride + ky) as isize - c.pad as isize;
                if iy < 0 || iy >= x.h as isize {
                    continue;
                }
                for kx in 0..c.k {
                    let ix = (ox * c.stride + kx) as isize - c.pad as isize;
                    if ix < 0 || ix >= x.w as isize {
                        continue;
                    }
                    let src = &x.v[(iy as usize * x.w + ix as usize) * ch..][..ch];
                    let w = &c.w[(ky * c.k + kx) * ch..][..ch];
                    for ((o, s), w) in o.iter_mut().zip(src).zip(w) {
                        *o += s * w;
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// The AVX build of the depthwise loop must give the portable loop's bits: training runs
    /// are reproducible across machines only if it does.
    #[test]
    fn depthwise_gives_the_same_bits_with_and_without_avx() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for (ch, stride, hw) in [(8, 2, 32), (48, 1, 8), (96, 1, 4), (12, 2, 7)] {
            let mut r =
                |n: usize| -> Vec<f32> { (0..n).map(|_| rng.gen_range(-1.0..1.0)).collect() };
            let conv = Conv {
                cin: ch,
                cout: ch,
                k: 3,
                stride,
                pad: 1,
                depthwise: true,
                w: r(9 * ch),
                b: r(ch),
            };
            let x = Map {
                h: hw,
                w: hw,
                c: ch,
                v: r(hw * hw * ch),
            };
            let ho = (hw + 2 - 3) / stride + 1;
            let blank = || Map {
                h: ho,
                w: ho,
                c: ch,
                v: vec![0.0; ho * ho * ch],
            };
            let (mut a, mut b) = (blank(), blank());
            depthwise(&conv, &x, &mut a);
            depthwise_portable(&conv, &x, &mut b);
            let bits = |m: &Map| m.v.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&a), bits(&b), "{ch} channels, stride {stride}");
        }
    }
}
