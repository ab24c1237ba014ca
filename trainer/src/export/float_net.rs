//! The policy network in plain f32 Rust: the reference the int8 graph is calibrated on and
//! checked against. Batch norm is already folded into the convolutions here.
//!
//! Weight layouts (HWC everywhere): dense conv `[cout][k][k][cin]`, depthwise `[k][k][c]`,
//! Conv1D `[cout][k][cin]`, dense `[out][in]`. The flatten before `latent` is HWC order.
//! The burn network converts into this (permuting NCHW) in `FloatNet::from_*` of the trainer.

use super::topology::{self, Part, Site, Step};
use crate::arch::ArchSpec;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A 2-D (or, with `h == 1` in use, 1-D) convolution with folded bias.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Conv {
    pub cout: usize,
    pub cin: usize,
    pub k: usize,
    pub stride: usize,
    pub pad: usize,
    pub depthwise: bool,
    pub w: Vec<f32>,
    pub b: Vec<f32>,
}

/// A fully connected layer, `w` is `[out][inp]`.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Dense {
    pub out: usize,
    pub inp: usize,
    pub w: Vec<f32>,
    pub b: Vec<f32>,
}

/// One inverted-residual block.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Block {
    pub expand: Option<Conv>,
    pub dw: Conv,
    pub project: Conv,
    pub hswish: bool,
    pub residual: bool,
}

/// The whole network of SPEC §3 for one [`ArchSpec`].
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FloatNet {
    pub arch: ArchSpec,
    pub stem: Conv,
    pub blocks: Vec<Block>,
    pub latent: Dense,
    /// Conv1D layers over `[T, C]`: `k` is the temporal kernel, `pad` 0, stride 1.
    pub temporal: Vec<Conv>,
    /// Per scalar: 1 -> hidden, hidden -> out (5 each).
    pub scalar_hidden: Vec<Dense>,
    pub scalar_out: Vec<Dense>,
    pub scalar_fusion: Dense,
    pub fusion: Dense,
    pub pi: Vec<Dense>,
    pub pi_out: Dense,
    pub vf: Vec<Dense>,
    pub vf_out: Dense,
}

/// Activations of the network.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Act {
    Linear,
    Relu,
    HSwish,
}

pub fn act(a: Act, x: f32) -> f32 {
    match a {
        Act::Linear => x,
        Act::Relu => x.max(0.0),
        Act::HSwish => x * (x + 3.0).clamp(0.0, 6.0) / 6.0,
    }
}

/// A feature map `[h][w][c]`.
#[derive(Clone, Debug, PartialEq)]
pub struct Map {
    pub h: usize,
    pub w: usize,
    pub c: usize,
    pub v: Vec<f32>,
}

impl Conv {
    /// Applies the convolution (and activation) to an HWC map.
    pub fn forward(&self, x: &Map, a: Act) -> Map {
        let ho = (x.h + 2 * self.pad - self.k) / self.stride + 1;
        let wo = if x.w == 1 && self.k > 1 && self.pad == 0 && self.stride == 1 {
            1 // Conv1D: [T, 1, C] treated as a column
        } else {
            (x.w + 2 * self.pad - self.k) / self.stride + 1
        };
        let kw = if x.w == 1 { 1 } else { self.k };
        let mut out = vec![0f32; ho * wo * self.cout];
        for oy in 0..ho {
            for ox in 0..wo {
                for co in 0..self.cout {
                    let mut acc = self.b[co];
                    for ky in 0..self.k {
                        let iy = (oy * self.stride + ky) as isize - self.pad as isize;
                        if iy < 0 || iy >= x.h as isize {
                            continue;
                        }
                        for kx in 0..kw {
                            let ix = (ox * self.stride + kx) as isize
                                - if x.w == 1 { 0 } else { self.pad as isize };
                            if ix < 0 || ix >= x.w as isize {
                                continue;
                            }
                            let px = ((iy as usize) * x.w + ix as usize) * x.c;
                            if self.depthwise {
                                acc += self.w[(ky * self.k + kx) * self.cout + co] * x.v[px + co];
                            } else {
                                let wrow = ((co * self.k + ky) * kw + kx) * self.cin;
                                for ci in 0..self.cin {
                                    acc += self.w[wrow + ci] * x.v[px + ci];
                                }
                            }
                        }
                    }
                    out[(oy * wo + ox) * self.cout + co] = act(a, acc);
                }
            }
        }
        Map {
            h: ho,
            w: wo,
            c: self.cout,
            v: out,
        }
    }
}

impl Dense {
    pub fn forward(&self, x: &[f32], a: Act) -> Vec<f32> {
        (0..self.out)
            .map(|o| {
                let row = &self.w[o * self.inp..(o + 1) * self.inp];
                let s: f32 = row.iter().zip(x).map(|(w, v)| w * v).sum();
                act(a, s + self.b[o])
            })
            .collect()
    }
}

/// Sees every intermediate tensor, in graph order (calibration, GPTQ's statistics); it may
/// change the values (fake quantization in the sensitivity studies).
pub type Probe<'p> = &'p mut dyn FnMut(Site, &mut [f32]);

/// A vector as a `1 x 1 x n` map.
fn vector(v: &[f32]) -> Map {
    Map {
        h: 1,
        w: 1,
        c: v.len(),
        v: v.to_vec(),
    }
}

/// The tensors of one pass by site (a few dozen: a linear search is cheapest).
struct Values(Vec<(Site, Map)>);

/// Shows `m` to `probe`, then keeps it as `site`.
fn put(vals: &mut Values, probe: Probe<'_>, site: Site, mut m: Map) {
    probe(site, &mut m.v);
    vals.0.push((site, m));
}

impl Values {
    fn get(&self, s: Site) -> &Map {
        &self
            .0
            .iter()
            .rev()
            .find(|(k, _)| *k == s)
            .expect("read after written")
            .1
    }
    fn take(&mut self, s: Site) -> Map {
        let i = self.0.iter().rposition(|(k, _)| *k == s).expect("written");
        self.0.swap_remove(i).1
    }
}

/// The layers that write a site: one body for [`FloatNet::conv`] and [`FloatNet::conv_mut`]
/// (`$m` is `mut` or nothing).
macro_rules! conv_at {
    ($net:ident, $at:ident, $($m:tt)?) => {
        match $at {
            Site::Stem => &$($m)? $net.stem,
            Site::Block(i, p) => {
                let b = &$($m)? $net.blocks[i as usize];
                match p {
                    Part::ExpandPre | Part::Expand => match &$($m)? b.expand {
                        Some(c) => c,
                        None => panic!("{} has no expansion in this network", $at),
                    },
                    Part::DwPre | Part::Dw => &$($m)? b.dw,
                    Part::Project => &$($m)? b.project,
                    Part::Add => panic!("{} is a sum, not a convolution", $at),
                }
            }
            Site::Temporal(i) => &$($m)? $net.temporal[i as usize],
            _ => panic!("{} is not written by a convolution", $at),
        }
    };
}

/// The same for the fully connected layers.
macro_rules! dense_at {
    ($net:ident, $at:ident, $($m:tt)?) => {
        match $at {
            Site::Latent => &$($m)? $net.latent,
            Site::ScalarFusion => &$($m)? $net.scalar_fusion,
            Site::Features => &$($m)? $net.fusion,
            Site::Pi(i) => &$($m)? $net.pi[i as usize],
            Site::Logits => &$($m)? $net.pi_out,
            Site::Vf(i) => &$($m)? $net.vf[i as usize],
            Site::Value => &$($m)? $net.vf_out,
            _ => panic!("{} is not written by a fully connected layer", $at),
        }
    };
}

impl FloatNet {
    /// Deterministic random weights (He-uniform from ChaCha8): the golden file and benches.
    pub fn random(arch: &ArchSpec, seed: u64) -> FloatNet {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let conv = |rng: &mut ChaCha8Rng,
                    cin: usize,
                    cout: usize,
                    k: usize,
                    stride: usize,
                    depthwise: bool,
                    pad: usize| {
            let fan_in = if depthwise { k * k } else { k * k * cin };
            let n = if depthwise {
                k * k * cout
            } else {
                cout * k * k * cin
            };
            let lim = (6.0 / fan_in as f32).sqrt();
            Conv {
                cout,
                cin,
                k,
                stride,
                pad,
                depthwise,
                w: (0..n).map(|_| rng.gen_range(-lim..lim)).collect(),
                b: (0..cout).map(|_| rng.gen_range(-0.1..0.1)).collect(),
            }
        };
        let dense = |rng: &mut ChaCha8Rng, inp: usize, out: usize| {
            let lim = (6.0 / inp as f32).sqrt();
            Dense {
                out,
                inp,
                w: (0..out * inp).map(|_| rng.gen_range(-lim..lim)).collect(),
                b: (0..out).map(|_| rng.gen_range(-0.1..0.1)).collect(),
            }
        };
        let stem = conv(
            &mut rng,
            arch.frame[2] as usize,
            arch.stem as usize,
            3,
            2,
            false,
            1,
        );
        let mut blocks = Vec::new();
        for b in arch.block_shapes() {
            let expand = b.expand.map(|e| conv(&mut rng, b.cin, e, 1, 1, false, 0));
            let dw = conv(&mut rng, b.width, b.width, 3, b.stride, true, 1);
            let project = conv(&mut rng, b.width, b.out, 1, 1, false, 0);
            blocks.push(Block {
                expand,
                dw,
                project,
                hswish: b.hswish,
                residual: b.residual,
            });
        }
        let latent = dense(&mut rng, arch.flat(), arch.latent as usize);
        let mut tc = arch.latent as usize;
        let mut temporal = Vec::new();
        for &(out, k) in &arch.temporal {
            // Conv1D weights are [cout][k][cin]: one kernel dimension, not two.
            let mut c1 = conv(&mut rng, tc, out as usize, k as usize, 1, false, 0);
            c1.w.truncate(out as usize * k as usize * tc);
            temporal.push(c1);
            tc = out as usize;
        }
        let (sh, so) = (arch.scalar_hidden as usize, arch.scalar_out as usize);
        let scalar_hidden = (0..5).map(|_| dense(&mut rng, 1, sh)).collect();
        let scalar_out = (0..5).map(|_| dense(&mut rng, sh, so)).collect();
        let scalar_fusion = dense(&mut rng, 5 * so, arch.scalar_fusion as usize);
        let feat = arch.features as usize;
        let fusion = dense(&mut rng, tc + arch.scalar_fusion as usize, feat);
        let head = |rng: &mut ChaCha8Rng, hidden: &[u16], outs: usize| {
            let mut layers = Vec::new();
            let mut i = feat;
            for &h in hidden {
                layers.push(dense(rng, i, h as usize));
                i = h as usize;
            }
            (layers, dense(rng, i, outs))
        };
        let n_actions = 42; // replaced by `with_actions` for the configuration at hand
        let (pi, pi_out) = head(&mut rng, &arch.pi_hidden, n_actions);
        let (vf, vf_out) = head(&mut rng, &arch.vf_hidden, 1);
        FloatNet {
            arch: arch.clone(),
            stem,
            blocks,
            latent,
            temporal,
            scalar_hidden,
            scalar_out,
            scalar_fusion,
            fusion,
            pi,
            pi_out,
            vf,
            vf_out,
        }
    }

    /// Keeps the first `n` policy outputs (random networks are made for the largest space).
    pub fn with_actions(mut self, n: usize) -> FloatNet {
        let inp = self.pi_out.inp;
        self.pi_out.w.truncate(n * inp);
        self.pi_out.b.truncate(n);
        self.pi_out.out = n;
        self
    }

    /// The convolution that writes `at` (a hard-swish stage's conv writes its `.pre`).
    pub fn conv(&self, at: Site) -> &Conv {
        conv_at!(self, at,)
    }

    /// [`FloatNet::conv`], mutably (GPTQ overwrites weights).
    pub fn conv_mut(&mut self, at: Site) -> &mut Conv {
        conv_at!(self, at, mut)
    }

    /// The fully connected layer that writes `at`.
    pub fn dense(&self, at: Site) -> &Dense {
        dense_at!(self, at,)
    }

    /// [`FloatNet::dense`], mutably.
    pub fn dense_mut(&mut self, at: Site) -> &mut Dense {
        dense_at!(self, at, mut)
    }

    /// Encodes one u8 HWC frame to its latent, reporting intermediates to `probe`.
    pub fn encode_probed(&self, frame: &[u8], probe: Probe<'_>) -> Vec<f32> {
        let [h, w, c] = self.arch.frame;
        let mut x = Map {
            h: h as usize,
            w: w as usize,
            c: c as usize,
            v: frame.iter().map(|b| *b as f32 / 255.0).collect(),
        };
        probe(Site::Frame, &mut x.v);
        let (encoder, _) = topology::split(&self.arch);
        let mut vals = Values(vec![(Site::Frame, x)]);
        self.run(&encoder, &mut vals, probe);
        vals.take(Site::Latent).v
    }

    pub fn encode(&self, frame: &[u8]) -> Vec<f32> {
        self.encode_probed(frame, &mut |_, _| {})
    }

    /// Runs the head on `stack` latents (oldest first) and the five scalars.
    pub fn head_probed(
        &self,
        latents: &[Vec<f32>],
        scalars: &[f32; 5],
        probe: Probe<'_>,
    ) -> (Vec<f32>, f32) {
        let mut x = Map {
            h: latents.len(),
            w: 1,
            c: self.arch.latent as usize,
            v: latents.concat(),
        };
        probe(Site::History, &mut x.v);
        let (_, head) = topology::split(&self.arch);
        let mut vals = Values(vec![(Site::History, x), (Site::Scalars, vector(scalars))]);
        self.run(&head, &mut vals, probe);
        let value = vals.take(Site::Value).v[0];
        (vals.take(Site::Logits).v, value)
    }

    pub fn head(&self, latents: &[Vec<f32>], scalars: &[f32; 5]) -> (Vec<f32>, f32) {
        self.head_probed(latents, scalars, &mut |_, _| {})
    }

    /// Runs `steps` on the tensors in `vals`, adding each output there after `probe` saw it
    /// (a probe may change what the next layers read).
    fn run(&self, steps: &[Step], vals: &mut Values, probe: Probe<'_>) {
        let relu = |r: bool| if r { Act::Relu } else { Act::Linear };
        for step in steps {
            match *step {
                Step::Conv {
                    input,
                    output,
                    relu: r,
                    ..
                } => {
                    let y = self.conv(output).forward(vals.get(input), relu(r));
                    put(vals, probe, output, y);
                }
                Step::HSwish { input, output } => {
                    let mut y = vals.get(input).clone();
                    y.v.iter_mut().for_each(|v| *v = act(Act::HSwish, *v));
                    put(vals, probe, output, y);
                }
                Step::Add { a, b, output } => {
                    let mut y = vals.get(a).clone();
                    for (o, v) in y.v.iter_mut().zip(&vals.get(b).v) {
                        *o += v;
                    }
                    put(vals, probe, output, y);
                }
                Step::Dense {
                    input,
                    output,
                    relu: r,
                } => {
                    let y = self.dense(output).forward(&vals.get(input).v, relu(r));
                    put(vals, probe, output, vector(&y));
                }
                Step::History => unreachable!("the encoder and the head are run apart"),
                Step::Pool { input } => {
                    let x = vals.get(input);
                    let mut pooled = vec![0f32; x.c];
                    for row in x.v.chunks(x.c) {
                        for (p, v) in pooled.iter_mut().zip(row) {
                            *p += v;
                        }
                    }
                    pooled.iter_mut().for_each(|v| *v /= x.h as f32);
                    put(vals, probe, Site::Pool, vector(&pooled));
                }
                Step::ScalarMlps => {
                    let mut scalars = vals.get(Site::Scalars).v.clone();
                    probe(Site::Scalars, &mut scalars);
                    let mut hidden = Vec::new();
                    for (k, l) in self.scalar_hidden.iter().enumerate() {
                        hidden.extend(l.forward(&scalars[k..k + 1], Act::Relu));
                    }
                    probe(Site::ScalarHidden, &mut hidden);
                    let mut outs = Vec::new();
                    let mut at = 0;
                    for l in &self.scalar_out {
                        outs.extend(l.forward(&hidden[at..at + l.inp], Act::Relu));
                        at += l.inp;
                    }
                    put(vals, probe, Site::ScalarOut, vector(&outs));
                }
                Step::Concat { inputs } => {
                    let cat: Vec<f32> = inputs
                        .iter()
                        .flat_map(|s| vals.get(*s).v.iter().copied())
                        .collect();
                    put(vals, probe, Site::Concat, vector(&cat));
                }
            }
        }
    }
}
